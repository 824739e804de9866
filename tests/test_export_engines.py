"""The exported closed loop in third-party engines, against the project's master.

Each engine loads the files of ``smartbrake export`` unchanged and runs a closed-loop step
(constant p_ref = 0.5 MPa as a start value, mode 1, shaft at 400 rpm so that w2 is not
trivial) for 2 s at 1 ms. Every engine exchanges connected values at communication points,
one step late, so each one is compared with the master's ``algorithm="jacobi"``, and the
comparison is shown to tell the algorithms apart (Gauss-Seidel differs by far more).

Recording semantics, and how each is aligned with the master's row k (the values at
t_k = k * h, row 0 after initialization):

- libcosim time-series observer: sample ``n`` is taken after step n at time ``n * h``
  (integer nanoseconds), sample 0 after initialization: sample n <-> row n.
- Ecos: ``get_time()`` and ``get_real()`` after ``step()`` are t_{k+1} and the outputs there;
  the time is a float sum of steps, so the row is ``round(t / h)``.
- fmpy.ssp: the row stamped ``time`` holds the outputs *after* the step that starts there:
  fmpy row i <-> row i + 1. Its clock is a float sum too, so it may run one step more than
  asked (``while time < stop``); extra rows are dropped.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.master.export import ClosedLoopSystem, fmpy_parameter_set, write_osp, write_ssp
from smartbrake.master.fmu_check import CONTROLLER_CONTRACT, PLANT_CONTRACT, check_fmu

STEP = 1e-3
STEP_NS = 1_000_000
DURATION = 2.0
N = 2000
P_REF = 0.5e6  # Pa
SPEED = 400.0 * 2.0 * math.pi / 60.0  # rad/s
MODE = 1
TOLERANCE_MPA = 1e-6


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    plant, controller = fmu_build("HydraulicBrake"), fmu_build("BrakeController")
    # libcosimpy and ecospy crash on an FMU they cannot load: refuse it here first
    check_fmu(plant, PLANT_CONTRACT, "plant")
    check_fmu(controller, CONTROLLER_CONTRACT, "controller")
    return plant, controller


@pytest.fixture(scope="module")
def system(fmus: tuple[Path, Path]) -> ClosedLoopSystem:
    return ClosedLoopSystem(fmus[0], fmus[1], step=STEP, p_ref=P_REF, shaft_speed=SPEED,
                            parameters={"controller": {"mode": MODE}}, stop_time=DURATION)


@pytest.fixture(scope="module")
def ssp(system: ClosedLoopSystem, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_ssp(system, tmp_path_factory.mktemp("export") / "smartbrake.ssp")


@pytest.fixture(scope="module")
def osp(system: ClosedLoopSystem, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_osp(system, tmp_path_factory.mktemp("export") / "osp")


def _master(fmus: tuple[Path, Path], algorithm: str) -> dict[str, np.ndarray]:
    m = closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), STEP, algorithm)  # type: ignore[arg-type]
    r = m.run(DURATION, {"p_ref": np.full(N + 1, P_REF), "shaft_speed": np.full(N + 1, SPEED),
                         "u_v_open_loop": np.full(N + 1, 7.0)}, {"controller": {"mode": MODE}})
    return {"time": r["time"], "p_c": r["plant.p_c"], "u_v": r["controller.u_v"]}


@pytest.fixture(scope="module")
def jacobi(fmus: tuple[Path, Path]) -> dict[str, np.ndarray]:
    return _master(fmus, "jacobi")


@pytest.fixture(scope="module")
def gauss_seidel(fmus: tuple[Path, Path]) -> dict[str, np.ndarray]:
    return _master(fmus, "gauss-seidel")


def _agree(rows: np.ndarray, p_c: np.ndarray, u_v: np.ndarray, jacobi: dict[str, np.ndarray],
           gauss_seidel: dict[str, np.ndarray]) -> float:
    """Compare an engine's samples (master row numbers ``rows``) with both master runs."""
    assert len(rows) >= N and rows.min() == 0 and rows.max() == N
    err = np.max(np.abs(p_c - jacobi["p_c"][rows])) * 1e-6
    assert err < TOLERANCE_MPA, f"p_c differs from the master's jacobi run by {err:.3g} MPa"
    np.testing.assert_allclose(u_v, jacobi["u_v"][rows], rtol=0, atol=1e-9)
    # the comparison can tell the algorithms apart
    assert np.max(np.abs(p_c - gauss_seidel["p_c"][rows])) * 1e-6 > 1e3 * TOLERANCE_MPA
    # and the run is a real closed-loop step: p_c settles near p_ref with w2 on top
    assert abs(np.mean(p_c[rows > 1500]) - P_REF) < 0.05e6
    return err


# ---------------------------------------------------------------------------- libcosim

def _libcosim(execution_factory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    ex = execution_factory()
    plant, controller = ex.slave_index_from_instance_name("plant"), ex.slave_index_from_instance_name("controller")
    p_vr = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
    c_vr = {v.name.decode(): v.reference for v in ex.slave_variables(controller)}
    observer = CosimObserver.create_time_series(buffer_size=N + 10)
    ex.add_observer(observer)
    assert observer.start_time_series(plant, p_vr["p_c"], CosimVariableType.REAL)
    assert observer.start_time_series(controller, c_vr["u_v"], CosimVariableType.REAL)
    assert ex.step(N)
    # libcosimpy 0.0.6 trims the returned arrays by counting the zeros in the step numbers,
    # so a read that includes step 0 loses its last sample: read step 0 (of two) and 1..N apart
    def samples(slave: int, vr: int) -> tuple[list[int], list[int], list[float]]:
        t0, s0, v0 = observer.time_series_real_samples(slave, vr, 0, 2)
        assert list(s0) == [0]
        t1, s1, v1 = observer.time_series_real_samples(slave, vr, 1, N)
        return [*t0, *t1], [*s0, *s1], [*v0, *v1]

    t_ns, steps, p_c = samples(plant, p_vr["p_c"])
    _, steps_u, u_v = samples(controller, c_vr["u_v"])
    assert list(steps) == list(range(N + 1)) == list(steps_u)
    # integer-nanosecond clock: sample n is at exactly n steps
    assert list(t_ns) == [n * STEP_NS for n in range(N + 1)]
    return np.array(steps), np.array(p_c), np.array(u_v)


def test_libcosim_runs_the_ssp_archive_like_the_masters_jacobi(ssp: Path, jacobi, gauss_seidel) -> None:
    from libcosimpy.CosimExecution import CosimExecution

    rows, p_c, u_v = _libcosim(lambda: CosimExecution.from_ssp_file(str(ssp), STEP_NS))
    _agree(rows, p_c, u_v, jacobi, gauss_seidel)


def test_libcosim_takes_the_step_size_from_the_ssp_annotation(ssp: Path, jacobi, gauss_seidel) -> None:
    from libcosimpy.CosimExecution import CosimExecution

    rows, p_c, u_v = _libcosim(lambda: CosimExecution.from_ssp_file(str(ssp)))
    _agree(rows, p_c, u_v, jacobi, gauss_seidel)


def test_libcosim_runs_the_osp_structure_like_the_masters_jacobi(osp: Path, jacobi, gauss_seidel) -> None:
    from libcosimpy.CosimExecution import CosimExecution

    rows, p_c, u_v = _libcosim(lambda: CosimExecution.from_osp_config_file(str(osp.parent)))
    _agree(rows, p_c, u_v, jacobi, gauss_seidel)


# ---------------------------------------------------------------------------- Ecos

def test_ecos_runs_the_ssp_archive_like_the_masters_jacobi(ssp: Path, jacobi, gauss_seidel, ecospy) -> None:
    EcosSimulation = ecospy.EcosSimulation

    sim = EcosSimulation(ssp_path=str(ssp), step_size=STEP)
    try:
        assert sim.init(parameter_set="smartbrake")
        # the parameter set reached both FMUs
        assert sim.get_integer("controller::mode") == MODE
        assert sim.get_real("controller::p_ref") == P_REF
        assert sim.get_real("plant::shaft_speed") == SPEED
        samples = [(sim.get_time(), sim.get_real("plant::p_c"), sim.get_real("controller::u_v"))]
        for _ in range(N):
            sim.step(1)
            samples.append((sim.get_time(), sim.get_real("plant::p_c"), sim.get_real("controller::u_v")))
        sim.terminate()
    finally:
        sim.free()
    a = np.array(samples)
    rows = np.rint(a[:, 0] / STEP).astype(int)
    assert np.max(np.abs(a[:, 0] - rows * STEP)) < 1e-9  # a float sum of steps, close to the grid
    _agree(rows, a[:, 1], a[:, 2], jacobi, gauss_seidel)


# ---------------------------------------------------------------------------- fmpy.ssp

def test_fmpy_ssp_runs_the_ssp_archive_like_the_masters_jacobi(ssp: Path, jacobi, gauss_seidel) -> None:
    from fmpy.ssp.simulation import simulate_ssp

    # fmpy.ssp ignores ssd:ParameterBinding: it takes the archive's values as one parameter set
    parameters = fmpy_parameter_set(ssp)
    assert {p.name for p in parameters.parameters} >= {"controller.mode", "controller.p_ref", "plant.shaft_speed"}
    r = simulate_ssp(str(ssp), stop_time=DURATION, step_size=STEP, parameter_set=parameters)
    assert len(r) in (N, N + 1)  # N, or N + 1 when the float clock falls short of the stop time
    r = r[:N]
    # row i is stamped t_i but holds the outputs after the step from t_i: master row i + 1
    np.testing.assert_allclose(r["time"], np.arange(N) * STEP, rtol=0, atol=1e-9)
    rows = np.arange(1, N + 1)
    err = np.max(np.abs(r["plant.p_c"] - jacobi["p_c"][rows])) * 1e-6
    assert err < TOLERANCE_MPA
    np.testing.assert_allclose(r["controller.u_v"], jacobi["u_v"][rows], rtol=0, atol=1e-9)
    assert np.max(np.abs(r["plant.p_c"] - gauss_seidel["p_c"][rows])) * 1e-6 > 1e3 * TOLERANCE_MPA
