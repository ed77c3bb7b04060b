"""No test can hang CI: pytest-timeout fails a test that runs past its limit (pyproject.toml)."""
from __future__ import annotations

import subprocess
import sys


def test_the_suite_has_a_time_limit_of_a_few_minutes(pytestconfig):
    assert pytestconfig.pluginmanager.hasplugin("timeout")
    assert 60 <= float(pytestconfig.getini("timeout")) <= 300


def test_a_hanging_test_fails_at_its_limit(tmp_path):
    (tmp_path / "test_hang.py").write_text(
        "import threading\n\n"
        "def test_hangs():\n"
        "    threading.Event().wait()  # forever\n")
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--timeout=2",
                           str(tmp_path / "test_hang.py")], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "Timeout" in proc.stdout and "1 failed" in proc.stdout, proc.stdout
