"""The native `ecos` command line (C++, from the ecospy wheel) runs an SSP of
shimmed pythonfmu FMUs with no LD_PRELOAD and no Python environment.

Command (cwd = where the CSV goes):
    ecos simulate --path <ssp dir or .ssp> --stepSize H --stopTime T [--parameterSet NAME]
writes <cwd>/<stem of --path>.csv with the header
    iterations, time, <instance>::<variable>[REAL], ...   (", " separated,
reals printed with 6 decimals, time with 6 significant digits).
stopTime/stepSize must give >= 10 steps: fewer crash ecos 0.7.2 with SIGFPE
(its progress report divides by numSteps/10).  Time is accumulated, so a
last step that would end a rounding error past stopTime is skipped: pass
stopTime + stepSize/2.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ecos_cli, read_ecos_csv_columns, run_ecos_cli

pytestmark = pytest.mark.integration

K, A, Y0 = 0.5, 3.0, 1.0  # integrator gain from the parameter set, source level, y(0)
STEP, STOP = 0.1, 1.0

SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    name="Toy" version="1.0">
  <ssd:System name="ToySystem">
    <ssd:Elements>
      <ssd:Component name="source" source="{source}">
        <ssd:Connectors>
          <ssd:Connector name="s" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="integrator" source="resources/Integrator.fmu">
        <ssd:Connectors>
          <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="ssv/integrator.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="source" startConnector="s" endElement="integrator" endConnector="u"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="1"/>
</ssd:SystemStructureDescription>
"""

SSV = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    version="1.0" name="integratorParams">
  <ssv:Parameters>
    <ssv:Parameter name="k"><ssv:Real value="{K}"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


@pytest.fixture(scope="module")
def ecos_exe(tmp_path_factory) -> Path:
    """ecos and proxyfmu from the ecospy wheel, copied with the run bit set
    (the wheel ships them without it; harness.crosscheck.native.ecos_cli)."""
    return ecos_cli(tmp_path_factory.mktemp("ecos_bin"))


def write_ssp(root: Path, fmus: dict[str, Path], proxy_source: bool = False) -> Path:
    (root / "resources").mkdir(parents=True)
    (root / "ssv").mkdir()
    for name in ("Source", "Integrator"):
        shutil.copy2(fmus[name], root / "resources" / f"{name}.fmu")
    source = "proxyfmu://localhost?file=resources/Source.fmu" if proxy_source else "resources/Source.fmu"
    (root / "SystemStructure.ssd").write_text(SSD.format(source=source))
    (root / "ssv" / "integrator.ssv").write_text(SSV)
    return root


def run_ecos(ecos: Path, ssp: Path, cwd: Path) -> subprocess.CompletedProcess:
    return run_ecos_cli(ecos, ssp, cwd, STEP, STOP, "integratorParams")


def test_ecos_cli_fails_without_shim(ecos_exe, toy_fmus, tmp_path):
    """The 'before': ecos crashes (SIGSEGV) loading the plain pythonfmu binaries."""
    ssp = write_ssp(tmp_path / "plain_ssp", toy_fmus)
    proc = run_ecos(ecos_exe, ssp, tmp_path / "run")
    assert proc.returncode != 0, proc.stdout + proc.stderr


@pytest.mark.parametrize("proxy_source", [False, True], ids=["in-process", "proxyfmu"])
def test_ecos_cli_runs_shimmed_ssp(ecos_exe, shimmed_fmus, tmp_path, proxy_source):
    ssp = write_ssp(tmp_path / "toy_ssp", shimmed_fmus, proxy_source)
    proc = run_ecos(ecos_exe, ssp, tmp_path / "run")
    assert proc.returncode == 0, proc.stdout + proc.stderr

    csv = tmp_path / "run" / "toy_ssp.csv"
    assert csv.is_file(), list((tmp_path / "run").iterdir())
    data = read_ecos_csv_columns(csv, ["iterations", "time", "integrator::y[REAL]", "integrator::u[REAL]",
                                       "integrator::k[REAL]", "source::s[REAL]", "source::a[REAL]"])
    t = np.arange(round(STOP / STEP) + 1) * STEP
    np.testing.assert_array_equal(data["iterations"], np.arange(len(t)))
    np.testing.assert_allclose(data["time"], t, atol=1e-9)
    np.testing.assert_allclose(data["integrator::k[REAL]"], K)  # the parameter set was applied
    np.testing.assert_allclose(data["integrator::u[REAL]"], A)
    np.testing.assert_allclose(data["integrator::y[REAL]"], Y0 + K * A * t, atol=1e-6)


def test_ecospy_in_process_runs_shimmed_ssp(shimmed_fmus, tmp_path):
    """Inside a Python process (ecospy's libecosc) the shim just forwards."""
    from ecospy import EcosSimulation

    ssp = write_ssp(tmp_path / "toy_ssp", shimmed_fmus)
    with EcosSimulation(step_size=STEP, ssp_path=str(ssp)) as sim:
        sim.init(parameter_set="integratorParams")
        sim.step(round(STOP / STEP))
        y = sim.get_real("integrator::y")
        sim.terminate()
    assert y == pytest.approx(Y0 + K * A * STOP, abs=1e-12)
