"""The SSP system in libcosim and Ecos: coupling semantics pinned with a toy chain.

Chain (tests/toy_fmus.py): src.y = a*t + b  →  hold.u;  hold.y(t_{k+1}) = k*u(t_k),
hold.z(t_{k+1}) = z(t_k) + h*u(t_k).  a = 2, b = 1, k = 3, h = 0.25, t = 0 … 1, so every
value is exact in binary floating point.

Hand-computed (Jacobi: the step from t_k sees src.y(t_k); initialization propagates
src.y(0) = 1 into hold.u before exitInitializationMode):

    t        0     0.25   0.5    0.75   1.0
    src.y    1     1.5    2      2.5    3
    hold.y   3     3      4.5    6      7.5     = 3*src.y(t_{k-1});  3*src.y(0) at t=0
    hold.z   0     0.25   0.625  1.125  1.75    = sum_{j<k} h*src.y(t_j)

Recorded input hold.u differs: libcosim shows the value used in the step that ended
at t_k (src.y(t_{k-1})), Ecos the value already transferred for the next step
(src.y(t_k)).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.engines import ecos as ecos_engine, libcosim as libcosim_engine
from harness.errors import EngineError
from harness.ssp import write_ssp
from harness.cosim.system import Component, Connection, ExperimentSetup, System

try:
    from toy_fmus import toy_fmus  # noqa: F401  (pytest fixture)
except ImportError:  # tests/ imported as a package
    from tests.toy_fmus import toy_fmus  # noqa: F401

pytestmark = pytest.mark.integration

ENGINES = {"libcosim": libcosim_engine, "ecos": ecos_engine}
VARIABLES = ["src.y", "src.count", "src.tag", "hold.u", "hold.y", "hold.z"]

T = [0.0, 0.25, 0.5, 0.75, 1.0]
SRC_Y = [1.0, 1.5, 2.0, 2.5, 3.0]
HOLD_Y = [3.0, 3.0, 4.5, 6.0, 7.5]
HOLD_Z = [0.0, 0.25, 0.625, 1.125, 1.75]
COUNT = [3.0, 4.0, 5.0, 6.0, 7.0]  # n0 = 3, +1 per step
TAG = [5.0] * 5  # len("hello") + 0 (enabled = False): String and Boolean parameters arrived
HOLD_U = {"libcosim": [1.0, 1.0, 1.5, 2.0, 2.5], "ecos": [1.0, 1.5, 2.0, 2.5, 3.0]}


def make_ssp(fmus, path: Path, **src) -> Path:
    starts = {"a": 2.0, "b": 1.0, "n0": 3, "enabled": False, "label": "hello", **src}
    system = System(
        components=(Component("src", fmus["source"], starts), Component("hold", fmus["hold"], {"k": 3.0})),
        connections=(Connection("src", "y", "hold", "u"),),
        experiment=ExperimentSetup(start_time=0.0, stop_time=1.0, step=0.25),
    )
    write_ssp(system, path)
    return path


@pytest.fixture(scope="module")
def chain_ssp(toy_fmus, tmp_path_factory) -> Path:
    return make_ssp(toy_fmus, tmp_path_factory.mktemp("ssp") / "chain.ssp")


@pytest.fixture(scope="module", params=list(ENGINES))
def engine(request):
    return request.param


def exact(actual, expected):
    np.testing.assert_allclose(np.asarray(actual, dtype=float), expected, rtol=0, atol=1e-12)


def test_chain_matches_hand_computation(engine, chain_ssp):
    r = ENGINES[engine].run_ssp(chain_ssp, VARIABLES)
    assert r.engine == engine and r.error is None
    assert r.names == VARIABLES
    exact(r.time, T)  # step 0.25 and stop 1.0 taken from the SSP
    exact(r["src.y"], SRC_Y)
    exact(r["hold.y"], HOLD_Y)  # Jacobi + initial propagation
    exact(r["hold.z"], HOLD_Z)
    exact(r["src.count"], COUNT)  # Integer parameter n0 applied
    exact(r["src.tag"], TAG)  # Boolean and String parameters applied
    exact(r["hold.u"], HOLD_U[engine])  # recorded input: before (libcosim) / after (ecos) transfer
    assert r.units == {
        "src.y": "m",
        "src.count": "",
        "src.tag": "",
        "hold.u": "m",
        "hold.y": "m",
        "hold.z": "m.s",
    }


def test_engines_agree_on_outputs(chain_ssp):
    a = libcosim_engine.run_ssp(chain_ssp, ["src.y", "hold.y", "hold.z"])
    b = ecos_engine.run_ssp(chain_ssp, ["src.y", "hold.y", "hold.z"])
    exact(a.time, b.time)
    for n in a.names:
        exact(a[n], b[n])


def test_step_and_stop_overrides(engine, chain_ssp):
    r = ENGINES[engine].run_ssp(chain_ssp, ["src.y", "hold.y"], stop_time=2.0, step=0.5)
    exact(r.time, [0.0, 0.5, 1.0, 1.5, 2.0])
    exact(r["src.y"], [1.0, 2.0, 3.0, 4.0, 5.0])
    exact(r["hold.y"], [3.0, 3.0, 6.0, 9.0, 12.0])


def test_in_process(engine, chain_ssp):
    """Both engines load pythonfmu FMUs into the calling Python process."""
    r = ENGINES[engine].run_ssp(chain_ssp, ["hold.y"], in_process=True)
    exact(r["hold.y"], HOLD_Y)


def test_no_parameter_set_means_fmu_defaults(engine, toy_fmus, tmp_path):
    """Sanity check that the parameter values above really come from the .ssv files."""
    system = System(
        (Component("src", toy_fmus["source"]), Component("hold", toy_fmus["hold"])),
        (Connection("src", "y", "hold", "u"),),
        ExperimentSetup(0.0, 0.5, 0.25),
    )
    path = tmp_path / "defaults.ssp"
    write_ssp(system, path)
    r = ENGINES[engine].run_ssp(path, ["src.y", "hold.y", "src.tag"])
    exact(r["src.y"], [0.0, 0.25, 0.5])  # a = 1, b = 0
    exact(r["hold.y"], [0.0, 0.0, 0.25])  # k = 1
    exact(r["src.tag"], [104.0] * 3)  # label "none", enabled


def test_bad_requests(engine, chain_ssp, tmp_path):
    run = ENGINES[engine].run_ssp
    with pytest.raises(ValueError, match="no variable 'nope'"):
        run(chain_ssp, ["src.nope"])
    with pytest.raises(ValueError, match="no instance"):
        run(chain_ssp, ["ghost.y"])
    with pytest.raises(ValueError, match="String"):
        run(chain_ssp, ["src.label"])
    with pytest.raises(EngineError) as info:
        run(tmp_path / "missing.ssp", ["src.y"])
    assert info.value.engine == engine


def test_boolean_recording(chain_ssp):
    """Ecos records Booleans (as 0/1); libcosim's time-series observer cannot."""
    exact(ecos_engine.run_ssp(chain_ssp, ["src.enabled"])["src.enabled"], [0.0] * 5)
    with pytest.raises(ValueError, match="Real/Integer variables"):
        libcosim_engine.run_ssp(chain_ssp, ["src.enabled"])


def test_a_libcosim_step_failure_returns_the_rows_until_then_and_why(toy_fmus, tmp_path):
    path = make_ssp(toy_fmus, tmp_path / "fail.ssp", fail_at=3)
    r = libcosim_engine.run_ssp(path, ["src.y", "hold.y"])
    assert r.engine == "libcosim" and not r.interrupted
    # the partial result holds the two completed steps
    exact(r.time, [0.0, 0.25, 0.5])
    exact(r["src.y"], SRC_Y[:3])
    assert r.error and "Step not complete" in r.error


def test_ecos_ignores_fmi2error_from_dostep(toy_fmus, tmp_path):
    """Known Ecos limitation: the status of fmi2DoStep is discarded.

    The source refuses its 3rd and later steps (returns fmi2Error, time stays at 0.5);
    Ecos carries on and the run "completes". If this ever starts raising, Ecos has fixed
    it: update ecos_engine's docstring and this test.
    """
    path = make_ssp(toy_fmus, tmp_path / "fail.ssp", fail_at=3)
    r = ecos_engine.run_ssp(path, ["src.y"])
    assert r.error is None
    exact(r["src.y"], [1.0, 1.5, 2.0, 2.0, 2.0])


def test_fatal_fmu_error_stops_the_run(engine, toy_fmus, tmp_path):
    """An exception inside the FMU (fmi2Fatal) stops the run: libcosim returns the rows
    until then and the unit's message; Ecos crashes (SIGSEGV) on it, which the child
    process turns into an EngineError instead of killing us.
    """
    path = make_ssp(toy_fmus, tmp_path / "fatal.ssp", fail_at=3, fail_raises=True)
    if engine == "libcosim":
        r = ENGINES[engine].run_ssp(path, ["src.y"])
        assert r.error and "toy failure" in r.error
        exact(r["src.y"], SRC_Y[:3])
    else:
        with pytest.raises(EngineError) as info:
            ENGINES[engine].run_ssp(path, ["src.y"])
        assert info.value.engine == engine
