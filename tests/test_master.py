"""The project's master: the closed loop against an independent truth, its two step loops,
events, refusals of unfit FMUs, aborted runs and bad input.

The truth is a pure-Python closed loop, independent of both FMUs' C code:

- the controller is :class:`~smartbrake.controller.reference.ControllerReference` (the
  float64 reference of one tick);
- the plant is the 2-state linear model discretized exactly (``scipy.linalg.expm`` of the
  augmented matrix, zero-order hold), extended by the brake-disc disturbance as a linear
  oscillator (``S = A sin(theta)``, ``C = A cos(theta)``, ``dS = w C``, ``dC = -w S``) so a
  constant shaft speed stays exact too; the 20 ms dead time is a 20-sample input delay and
  the valve dead zone is ``u = max(clip(u_v, 0, 10) - 7, 0)``.

Delays of the two connections in the truth: the controller tick k reads the plant at
``t_k`` (``y_now=False``) or at ``t_{k+1}`` (``y_now=True``, when the plant stepped first);
the plant's step k takes the tick ``k - extra_delay``. Gauss-Seidel with the controller
first is (False, 0); Jacobi, where every connection carries the previous communication
point's value, is (False, 1): with the controller first only ``u_v`` arrives a step later,
and against Gauss-Seidel with the plant first (True, 1) it is ``p_c``/``p_o`` that do.
"""

from __future__ import annotations

import math
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from smartbrake.controller.design import load_default_design
from smartbrake.controller.reference import ControllerReference
from smartbrake.errors import FMUError, InputError, RunAborted
from smartbrake.master.closed_loop import SIGNALS, closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.master import fast_loop
from smartbrake.master.master import Event, Master

STEP = 1e-3
N = 2000
P_REF = 0.5e6
SPEED = 400.0 * 2.0 * math.pi / 60.0
TOLERANCE_PA = 1.0  # 1e-6 MPa

# the plant's defaults (variables.toml), used by the truth
K_PC, K_PO, K_DC, W2_AMPLITUDE, U_ZERO, DEAD_TIME_STEPS = 40.0, 70.0, 3.5e5, 1.5e5, 7.0, 20


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


def truth(n: int, p_ref: float, speed: float, *, y_now: bool = False, extra_delay: int = 0,
          h: float = STEP) -> dict[str, np.ndarray]:
    """The closed loop in pure Python; rows as the master records them (row 0 at t = 0)."""
    a = np.array([[-K_PC, K_PC, K_PC, 0.0],
                  [K_PC, -K_PO - K_PC, 0.0, 0.0],
                  [0.0, 0.0, 0.0, speed],
                  [0.0, 0.0, -speed, 0.0]])
    m = np.zeros((5, 5))
    m[:4, :4] = a
    m[1, 4] = K_PO * K_DC
    e = expm(m * h)
    ad, bd = e[:4, :4], e[:4, 4]
    ctrl = ControllerReference(load_default_design())
    x = np.array([0.0, 0.0, 0.0, W2_AMPLITUDE])  # p_c, p_o, w2 = A sin(0), A cos(0)
    states = [x.copy()]
    ticks: list[float] = []

    def valve(u_v: float) -> float:
        return max(min(max(u_v, 0.0), 10.0) - U_ZERO, 0.0)

    for k in range(n):
        if not y_now:
            ticks.append(ctrl.tick(p_ref * 1e-6, x[0] * 1e-6, x[1] * 1e-6))
        j = k - extra_delay - DEAD_TIME_STEPS  # the command that reaches the valve in step k
        x = ad @ x + bd * (valve(ticks[j]) if j >= 0 else 0.0)
        states.append(x.copy())
        if y_now:
            ticks.append(ctrl.tick(p_ref * 1e-6, x[0] * 1e-6, x[1] * 1e-6))
    s = np.array(states)
    return {"p_c": s[:, 0], "p_o": s[:, 1], "w2": s[:, 2], "u_v": np.array([U_ZERO, *ticks])}


def signals(n: int, p_ref: float = P_REF, speed: float = SPEED, u_v_open_loop: float = 7.0) -> dict[str, np.ndarray]:
    return {"p_ref": np.full(n + 1, p_ref), "shaft_speed": np.full(n + 1, speed),
            "u_v_open_loop": np.full(n + 1, u_v_open_loop)}


def run(fmus: tuple[Path, Path], algorithm: str = "gauss-seidel", n: int = N, **kwargs):
    m = closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), STEP, algorithm)  # type: ignore[arg-type]
    sig = kwargs.pop("signals", None) or signals(n)
    return m.run(n * STEP, sig, **kwargs)


@pytest.fixture(params=["c", "python"])
def loop(request, monkeypatch) -> str:
    """Run a test with the C step loop and with the Python loop."""
    if request.param == "python":
        monkeypatch.setenv("SMARTBRAKE_PYTHON_LOOP", "1")
    else:
        monkeypatch.delenv("SMARTBRAKE_PYTHON_LOOP", raising=False)
    return request.param


# ---------------------------------------------------------------------------- against the truth

def test_gauss_seidel_equals_the_independent_truth(fmus, loop: str) -> None:
    r = run(fmus)
    t = truth(N, P_REF, SPEED)
    np.testing.assert_array_equal(r["time"], np.arange(N + 1) * 1_000_000 * 1e-9)  # integer-ns clock
    assert np.max(np.abs(r["plant.p_c"] - t["p_c"])) < TOLERANCE_PA
    assert np.max(np.abs(r["plant.p_o"] - t["p_o"])) < TOLERANCE_PA
    np.testing.assert_allclose(r["controller.u_v"], t["u_v"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(r["plant.w2"], t["w2"], rtol=0, atol=TOLERANCE_PA)
    # a real closed-loop step: saturated at first, then p_c settles on p_ref with w2 on top
    assert r["controller.u_v"].max() == 10.0
    assert abs(np.mean(r["plant.p_c"][1500:]) - P_REF) < 0.05e6
    assert np.ptp(r["plant.w2"]) > 0.25e6


def test_jacobi_equals_the_truth_with_one_more_step_of_delay(fmus, loop: str) -> None:
    r = run(fmus, "jacobi")
    t = truth(N, P_REF, SPEED, extra_delay=1)
    assert np.max(np.abs(r["plant.p_c"] - t["p_c"])) < TOLERANCE_PA
    np.testing.assert_allclose(r["controller.u_v"], t["u_v"], rtol=0, atol=1e-6)
    # and not the Gauss-Seidel truth: the delay is visible
    assert np.max(np.abs(r["plant.p_c"] - truth(N, P_REF, SPEED)["p_c"])) > 1e3 * TOLERANCE_PA


def test_gauss_seidel_with_the_plant_first_reads_the_new_plant_outputs(fmus) -> None:
    plant, controller = plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1])
    m = Master([plant, controller], STEP, "gauss-seidel")
    m.connect("plant.p_c", "controller.p_c")
    m.connect("plant.p_o", "controller.p_o")
    m.connect("controller.u_v", "plant.u_v")
    m.feed("shaft_speed", "plant.shaft_speed")
    m.feed("shaft_speed", "controller.shaft_speed")
    m.feed("p_ref", "controller.p_ref")
    m.feed("u_v_open_loop", "controller.u_v_open_loop")
    r = m.run(N * STEP, signals(N))
    t = truth(N, P_REF, SPEED, y_now=True, extra_delay=1)
    assert np.max(np.abs(r["plant.p_c"] - t["p_c"])) < TOLERANCE_PA


def test_the_c_loop_and_the_python_loop_give_identical_results(fmus, monkeypatch) -> None:
    for algorithm in ("gauss-seidel", "jacobi"):
        monkeypatch.delenv("SMARTBRAKE_PYTHON_LOOP", raising=False)
        fast = run(fmus, algorithm, n=500)
        monkeypatch.setenv("SMARTBRAKE_PYTHON_LOOP", "1")
        slow = run(fmus, algorithm, n=500)
        assert fast.columns == slow.columns
        for c in fast.columns:
            np.testing.assert_array_equal(fast[c], slow[c], err_msg=f"{algorithm}: {c}")


def test_signals_are_recorded_and_columns_named(fmus) -> None:
    r = run(fmus, n=10)
    assert r.columns[0] == "time" and {f"input.{s}" for s in SIGNALS} <= set(r.columns)
    assert {"plant.p_c", "plant.w2", "controller.u_v", "controller.w2_dot_hat"} <= set(r.columns)
    assert r.units["plant.p_c"] == "Pa" and r.units["controller.u_v"] == "V"
    np.testing.assert_array_equal(r["input.p_ref"], np.full(11, P_REF))


# ---------------------------------------------------------------------------- events

def test_an_event_changes_the_parameter_before_the_step_that_starts_there(fmus, loop: str) -> None:
    # open loop (mode 0) at 8.5 V from t = 0.5 s; t = 0.5004 s is not on the grid: the next step
    for at, k in ((0.5, 500), (0.5004, 501)):
        r = run(fmus, n=800, signals=signals(800, u_v_open_loop=8.5),
                events=[Event(at, "controller", {"mode": 0})])
        u_v = r["controller.u_v"]
        closed = truth(800, P_REF, SPEED)["u_v"]
        np.testing.assert_allclose(u_v[: k + 1], closed[: k + 1], rtol=0, atol=1e-6)  # rows 0..k: closed loop
        assert np.all(u_v[k + 1:] == 8.5)  # the step from t_k on runs in mode 0
        assert u_v[k] != 8.5


def test_a_plant_event_takes_effect_in_the_same_step(fmus, loop: str) -> None:
    r = run(fmus, n=400, signals=signals(400, speed=0.0), parameters={"plant": {"w1": 0.0}},
            events=[Event(0.2, "plant", {"w2_amplitude": 0.0, "k_pc": 80.0})])
    p_c = r["plant.p_c"]
    # before the event: the default plant
    t = truth(400, P_REF, 0.0)
    assert np.max(np.abs(p_c[:201] - t["p_c"][:201])) < TOLERANCE_PA
    assert np.max(np.abs(p_c[201:] - t["p_c"][201:])) > 100 * TOLERANCE_PA


# ---------------------------------------------------------------------------- unfit FMUs

def _rewrite(src: Path, dst: Path, *, xml: tuple[str, str] | None = None, drop_binary: bool = False,
             corrupt_binary: bool = True, extra: dict[str, bytes] | None = None) -> Path:
    """A copy of the FMU with its modelDescription edited (regex, one substitution required),
    its binary dropped or replaced by bytes no loader accepts, and extra members."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename.startswith("binaries/"):
                if drop_binary:
                    continue
                if corrupt_binary:
                    data = b"not a shared library: the master must refuse before it loads this"
            if item.filename == "modelDescription.xml" and xml is not None:
                text, count = re.subn(xml[0], xml[1], data.decode(), count=1)
                assert count == 1, xml
                data = text.encode()
            zout.writestr(item, data)
        for name, data in (extra or {}).items():
            zout.writestr(zipfile.ZipInfo(name), data)
    return dst


PLANT_FAULTS = {
    "missing variable": ({"xml": (r'name="p_o"', 'name="p_out"')}, "missing variable 'p_o'"),
    "wrong causality": ({"xml": (r'(name="u_v"[^>]*causality=")input"', r'\1output"')},
                        "variable 'u_v' is output, the slot needs input"),
    "FMI 1.0": ({"xml": (r'fmiVersion="2.0"', 'fmiVersion="1.0"')}, "FMI version 1.0, the master needs 2.0"),
    "FMI 3.0": ({"xml": (r'fmiVersion="2.0"', 'fmiVersion="3.0"')}, "FMI version 3.0"),
    "no binary": ({"drop_binary": True}, "no binary for this platform"),
    "parent path": ({"extra": {"../x": b"x"}}, "unsafe path '../x'"),
    "absolute path": ({"extra": {"/etc/x": b"x"}}, "unsafe path '/etc/x'"),
    "drive path": ({"extra": {"C:/x": b"x"}}, "unsafe path 'C:/x'"),
    "nested parent path": ({"extra": {"resources/../../x": b"x"}}, "unsafe path"),
}


@pytest.mark.parametrize("fault", PLANT_FAULTS)
def test_an_unfit_plant_fmu_is_refused_in_one_line_before_its_binary_is_loaded(fmus, tmp_path: Path,
                                                                               fault: str) -> None:
    changes, message = PLANT_FAULTS[fault]
    bad = _rewrite(fmus[0], tmp_path / "Bad.fmu", **changes)
    with pytest.raises(FMUError) as info:
        plant_fmu_slot(bad)
    text = str(info.value)
    assert message in text and str(bad) in text and "plant slot" in text and "\n" not in text


def test_the_rewrite_helper_alone_does_not_make_an_fmu_unfit(fmus, tmp_path: Path) -> None:
    # same FMU with its real binary: accepted, and it runs; with the corrupt binary the check
    # still passes, which is why the faults above prove the refusal comes before any load
    good = _rewrite(fmus[0], tmp_path / "Good.fmu", corrupt_binary=False)
    plant_fmu_slot(good)
    plant_fmu_slot(_rewrite(fmus[0], tmp_path / "Corrupt.fmu"))


def test_the_controller_slot_refuses_a_plant(fmus) -> None:
    with pytest.raises(FMUError, match=r"controller slot\): missing variable 'p_ref'"):
        controller_fmu_slot(fmus[0])


def test_not_a_zip_and_no_file_are_refused(tmp_path: Path) -> None:
    junk = tmp_path / "junk.fmu"
    junk.write_text("hello")
    with pytest.raises(FMUError, match="not a zip archive"):
        plant_fmu_slot(junk)
    with pytest.raises(FMUError, match="no such file"):
        plant_fmu_slot(tmp_path / "none.fmu")


# ---------------------------------------------------------------------------- aborted runs

def test_a_failing_fmu_mid_run_aborts_with_the_partial_result(fmus, loop: str) -> None:
    # a valve gain of 100 MPa/V with the fastest line and valve: in its first step the
    # pressure leaves any sensor's range, and the controller refuses it in fmi2SetReal
    with pytest.raises(RunAborted) as info:
        run(fmus, n=1000, events=[Event(0.3, "plant", {"k_pc": 1e5, "k_po": 1e5, "k_dc": 1e8})])
    exc = info.value
    assert "\n" not in str(exc)
    assert str(exc).startswith("run aborted at t = 0.301000 s: controller (BrakeController.fmu): fmi2SetReal")
    assert "is out of range" in str(exc)
    cause = exc.__cause__  # the C loop and the Python loop name the same call and status
    # a pressure outside the controller's sensor range is discarded (FMI 2.0 section 2.1.3), and the
    # master stops on a Discard as on an Error
    assert isinstance(cause, FMUError) and (cause.function, cause.status, cause.status_name) == ("fmi2SetReal", 2, "Discard")
    r = exc.result
    assert len(r["time"]) == 302  # rows 0..301: the plant's bad step is recorded, the failed one not
    np.testing.assert_array_equal(r["time"], np.arange(len(r["time"])) * 1_000_000 * 1e-9)
    assert np.all(np.isfinite(r["plant.p_c"][:300]))
    assert "aborted" in r.metadata
    # the rows before the fault are the normal run's
    np.testing.assert_allclose(r["plant.p_c"][:301], truth(300, P_REF, SPEED)["p_c"], rtol=0, atol=TOLERANCE_PA)


def test_a_failure_at_the_first_step_keeps_row_0(fmus, tmp_path: Path) -> None:
    # a 1.5 ms step is not a whole number of the controller's 1 ms ticks
    m = closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), 1.5e-3)
    with pytest.raises(RunAborted, match="not a whole multiple of Ts") as info:
        m.run(0.015, signals(10))
    assert len(info.value.result["time"]) == 1


# ---------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("step", [0.0, -1e-3, float("nan"), float("inf"), 1e-10])
def test_a_bad_step_is_an_input_error(fmus, step: float) -> None:
    with pytest.raises(InputError):
        closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), step)


@pytest.mark.parametrize("duration", [0.0, -1.0, 0.0105, float("nan"), float("inf")])
def test_a_bad_duration_is_an_input_error(fmus, duration: float) -> None:
    m = closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), STEP)
    with pytest.raises(InputError):
        m.run(duration, signals(10))


def test_bad_signals_and_unknown_names_are_input_errors(fmus) -> None:
    m = closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), STEP)
    with pytest.raises(InputError, match="expected 11"):
        m.run(0.01, {**signals(10), "p_ref": np.zeros(5)})
    with pytest.raises(InputError, match="not finite"):
        m.run(0.01, {**signals(10), "p_ref": np.full(11, np.nan)})
    with pytest.raises(InputError, match="was not given"):
        m.run(0.01, {"p_ref": np.zeros(11)})
    with pytest.raises(InputError, match="no slot 'rig'"):
        m.run(0.01, signals(10), events=[Event(0.0, "rig", {"x": 1})])
    with pytest.raises(InputError, match="unknown algorithm"):
        Master([], STEP, "newton")  # type: ignore[arg-type]


def test_a_restarted_loop_reproduces_its_first_run(fmus) -> None:
    """Slots keep nothing from one run to the next (inputs start from the FMUs' start values)."""
    plant, controller = fmus
    loop = closed_loop(plant_fmu_slot(plant), controller_fmu_slot(controller), 1e-3)
    first = loop.run(0.3, signals(300))
    second = loop.run(0.3, signals(300))
    for column in first.columns:
        np.testing.assert_array_equal(first[column], second[column], err_msg=column)
    assert first.units["input.p_ref"] == "Pa" and first.units["input.shaft_speed"] == "rad/s"


# ---------------------------------------------------------------------------- the C loop's calls

class CountingLoop:
    """The compiled C loop, with every call of ``sb_run`` counted (its step range)."""

    def __init__(self) -> None:
        self.lib = fast_loop.library()
        assert self.lib is not None, "no C compiler: the C loop cannot be tested here"
        self.calls: list[tuple[int, int]] = []

    def sb_run(self, *args):  # type: ignore[no-untyped-def]
        self.calls.append((args[10], args[11]))
        return self.lib.sb_run(*args)


@pytest.fixture
def counting(monkeypatch) -> CountingLoop:
    monkeypatch.delenv("SMARTBRAKE_PYTHON_LOOP", raising=False)
    loop = CountingLoop()
    monkeypatch.setattr(fast_loop, "library", lambda: loop)
    return loop


def test_the_c_loop_runs_in_one_call_when_nothing_asks_for_progress(fmus, counting: CountingLoop) -> None:
    run(fmus, n=1000)
    assert counting.calls == [(0, 1000)]


def test_events_alone_split_the_c_loop(fmus, counting: CountingLoop) -> None:
    run(fmus, n=1000, events=[Event(0.25, "controller", {"mode": 0}), Event(0.2504, "plant", {"k_pc": 41.0})])
    assert counting.calls == [(0, 250), (250, 251), (251, 1000)]


def test_progress_is_a_callback_inside_the_one_c_call(fmus, counting: CountingLoop, monkeypatch) -> None:
    seen: list[tuple[int, int]] = []
    fast = run(fmus, n=1050, progress=lambda k, n: seen.append((k, n)))
    assert counting.calls == [(0, 1050)]
    expected = [(k, 1050) for k in range(10, 1051, 10)]  # every n // 100 steps, and at the end
    assert seen == expected
    # the same calls from the Python loop, and the same rows as a run without progress
    monkeypatch.setenv("SMARTBRAKE_PYTHON_LOOP", "1")
    seen_python: list[tuple[int, int]] = []
    slow = run(fmus, n=1050, progress=lambda k, n: seen_python.append((k, n)))
    assert seen_python == expected
    for c in fast.columns:
        np.testing.assert_array_equal(fast[c], slow[c], err_msg=c)


def test_an_interrupt_in_the_progress_callback_aborts_with_the_rows_so_far(fmus, loop: str) -> None:
    def interrupt(k: int, n: int) -> None:
        if k == 300:
            raise KeyboardInterrupt

    with pytest.raises(RunAborted, match=r"run aborted at t = 0.300000 s: interrupted") as info:
        run(fmus, n=1000, progress=interrupt)
    r = info.value.result
    assert len(r["time"]) == 301  # rows 0..300: the step that reported 300 steps done is kept
    np.testing.assert_allclose(r["plant.p_c"], truth(300, P_REF, SPEED)["p_c"], rtol=0, atol=TOLERANCE_PA)


def test_a_streamed_c_loop_run_writes_every_row(fmus, tmp_path: Path, counting: CountingLoop) -> None:
    r = run(fmus, n=1234, stream=tmp_path / "run.csv")
    assert counting.calls == [(0, 1234)]
    lines = (tmp_path / "run.csv").read_text().splitlines()
    assert lines[0].split(",")[:2] == ["time [s]", "input.p_ref [Pa]"]
    rows = np.loadtxt(lines[1:], delimiter=",")
    assert rows.shape == (1235, len(r.columns))
    np.testing.assert_allclose(rows[:, r.columns.index("plant.p_c")], r["plant.p_c"], rtol=1e-9)


def test_three_slots_in_both_loops(fmus, monkeypatch) -> None:
    """A second plant on the same command: the master is not built for two slots."""
    def three() -> Master:
        m = closed_loop(plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1]), STEP)
        twin = plant_fmu_slot(fmus[0], name="twin")
        m = Master([*m.slots, twin], STEP)
        for source, destination in (("plant.p_c", "controller.p_c"), ("plant.p_o", "controller.p_o"),
                                    ("controller.u_v", "plant.u_v"), ("controller.u_v", "twin.u_v")):
            m.connect(source, destination)
        for signal, destination in (("shaft_speed", "plant.shaft_speed"), ("shaft_speed", "twin.shaft_speed"),
                                    ("shaft_speed", "controller.shaft_speed"), ("p_ref", "controller.p_ref"),
                                    ("u_v_open_loop", "controller.u_v_open_loop")):
            m.feed(signal, destination)
        return m

    results = {}
    for name in ("c", "python"):
        if name == "python":
            monkeypatch.setenv("SMARTBRAKE_PYTHON_LOOP", "1")
        else:
            monkeypatch.delenv("SMARTBRAKE_PYTHON_LOOP", raising=False)
        results[name] = three().run(500 * STEP, signals(500))
    fast, slow = results["c"], results["python"]
    for c in fast.columns:
        np.testing.assert_array_equal(fast[c], slow[c], err_msg=c)
    np.testing.assert_array_equal(fast["twin.p_c"], fast["plant.p_c"])  # same inputs, same outputs
    assert np.max(np.abs(fast["plant.p_c"] - truth(500, P_REF, SPEED)["p_c"])) < TOLERANCE_PA
    assert fast.units["twin.p_c"] == "Pa"


def test_a_signal_has_one_unit(fmus) -> None:
    m = Master([controller_fmu_slot(fmus[1]), plant_fmu_slot(fmus[0])], STEP)
    m.feed("p_ref", "controller.p_ref")
    m.feed("p_ref", "plant.u_v")  # Pa into V
    with pytest.raises(InputError, match=r"signal 'p_ref' drives controller.p_ref \[Pa\] and plant.u_v \[V\]"):
        m.run(10 * STEP, signals(10))
