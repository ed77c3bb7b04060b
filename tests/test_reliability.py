"""No hang, no false result: a scheduler that never answers times out with one line and
writes nothing; an engine that ignores a diverging unit (Ecos) still stops the run."""
from __future__ import annotations

import json
import socket
import threading
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from harness.cli import cli


def _server(reply: bytes | None):
    """A local TCP server that accepts and then says ``reply`` (None: nothing) and waits."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    kept: list[socket.socket] = []
    stop = threading.Event()

    def serve():
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                conn, _ = srv.accept()
            except OSError:
                continue
            kept.append(conn)  # kept open: the peer sees a connection that never speaks
            if reply:
                conn.sendall(reply)

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    return srv.getsockname()[1], lambda: (stop.set(), t.join(), [c.close() for c in kept], srv.close())


@pytest.mark.parametrize("reply", [None, b"\x05\x00\x00\x00"], ids=["silent", "partial-frame"])
def test_a_silent_scheduler_times_out_with_one_line_and_no_files(reply, tmp_path, monkeypatch):
    port, close = _server(reply)
    monkeypatch.chdir(tmp_path)
    try:
        t0 = time.monotonic()
        result = CliRunner().invoke(cli, ["sweep", "--samples", "2", "--engine", "reference", "--scheduler",
                                          f"tcp://127.0.0.1:{port}", "--timeout", "2", "--out", "o"])
        elapsed = time.monotonic() - t0
    finally:
        close()
    assert result.exit_code == 2, result.stderr
    assert result.stderr.startswith(f"error: --scheduler tcp://127.0.0.1:{port}: ")
    assert len(result.stderr.strip().splitlines()) == 1
    assert elapsed < 30, elapsed  # the timeout, not a hang (generous: a loaded machine)
    assert not (tmp_path / "o").exists()  # no store blocks the next command


@pytest.mark.integration
def test_ecos_on_a_diverging_system_stops_the_run_instead_of_completing(tmp_path):
    from harness.engines import ecos

    if ecos.available():
        pytest.skip(ecos.available())
    custom = {"set": "custom", "F0": 179.2, "F1": 1390.0, "K0": 5.71, "K1": 0.0307, "B0i": 1.01,
              "B1i": 0.00691, "B0d": 0.6, "B1d": -0.000803}  # F1 × 1000: the plant diverges
    lines = ["[shoulder]"] + [f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"' for k, v in custom.items()]
    (tmp_path / "diverging.toml").write_text("\n".join(lines) + "\n")
    result = CliRunner().invoke(cli, ["run", str(tmp_path / "diverging.toml"), "--engine", "ecos", "--no-plots",
                                      "--out", str(tmp_path / "o")])
    assert result.exit_code == 1, (result.stderr, result.stdout)
    assert result.stderr.strip().splitlines()[-1].startswith("error: run stopped: ")
    s = json.loads(Path(tmp_path / "o" / "summary.json").read_text())
    assert s["completed"] is False and s["error"]
