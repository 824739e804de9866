"""The fault matrix: every fault kind of the emulated rig, in lock-step, on both transports.

For each kind (and for drops of 1 % and 10 % of the frames) one ``smartbrake hil
--lockstep`` run with the fault from T0 to the end asserts, against truth that does not
come from the master's own verdict:

* the counter that detects it (zero before the fault in ``run.csv``, > 0 in ``health.json``);
* the period of detection: the policy's bounds give it exactly, in lock-step
  (data age (k - K0 + 2) periods after step k against the default bound of 10
  periods; a 5 ms delay gives a loop delay of 6 periods against the bound of 5);
* the safe state within 3 periods of detection, read from the CAN log: the first
  ValveCommand after the detecting one has Enable 0 at the safe 7 V, and nothing is
  enabled after it; a failed send is an error frame, never a sent frame;
* the verdict in ``health.json`` and the exit code (0 ridden through, 2 aborted);
* the same verdict, detection period and abort reason on the ``virtual`` (in-process)
  and the ``socketcand`` (subprocess, loopback TCP) transports.

And the ``safe stop`` check of a scenario passes only for an abort by the link's policy
at or after the fault's start.
"""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from smartbrake.cli import main
from smartbrake.hil.canlog import read_log
from smartbrake.hil.codec import decode_numbers, load_database
from smartbrake.scenarios.runner import LINK_CAUSES, Outcome, _safe_stop
from smartbrake.scenarios.schema import Scenario

STEP = 1e-3
T0 = 0.1  # s: every fault starts here and lasts to the end of the run
K0 = round(T0 / STEP)
DURATION = 0.2
AGE_ABORT = K0 + 9  # data age (k - K0 + 2) ms > 10 ms first at k = K0 + 9
DELAY_ABORT = K0 + 5  # answer K0 arrives in period K0 + 5: loop delay 6 ms > 5 ms


@dataclass(frozen=True)
class Case:
    spec: str
    counter: str  # the run.csv column (plant.*) that detects it
    abort_step: int | None  # None: ridden through
    reason: str = ""


CASES = {
    "drop-1%": Case("drop:0.01", "stale_steps", None),
    "drop-10%": Case("drop:0.1", "stale_steps", None),
    "drop": Case("drop", "stale_steps", AGE_ABORT, "ms old"),
    "delay-5ms": Case("delay:0.005", "late_frames", DELAY_ABORT, "late rig feedback"),
    "crc": Case("crc", "crc_errors", AGE_ABORT, "ms old"),
    "counter": Case("counter", "repeated", AGE_ABORT, "ms old"),
    "silent": Case("silent", "stale_steps", AGE_ABORT, "ms old"),
    "range": Case("range", "range_errors", AGE_ABORT, "ms old"),
    "die": Case("die", "stale_steps", AGE_ABORT, "ms old"),
}


@dataclass
class Run:
    code: int
    stderr: str
    health: dict
    csv: pd.DataFrame
    frames: list  # every ValveCommand in the BLF, in order: (is_error_frame, decoded signals)


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


def hil(fmus: tuple[Path, Path], out: Path, spec: str, transport: str) -> Run:
    plant, controller = fmus
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(["hil", "--lockstep", "--transport", transport, "--duration", str(DURATION), "-o", str(out),
                     "--plant-fmu", str(plant), "--controller-fmu", str(controller), "--fault", f"{spec}@{T0}"])
    message = load_database().get_message_by_name("ValveCommand")
    frames = [(m.is_error_frame, decode_numbers(message, bytes(m.data)))
              for m in read_log(out / "can.blf")
              if m.arbitration_id == message.frame_id and (m.is_error_frame or not m.is_rx)]  # error frame: failed send
    csv = pd.read_csv(out / "run.csv")
    return Run(code, err.getvalue(), json.loads((out / "health.json").read_text()), csv, frames)


def column(run: Run, name: str) -> np.ndarray:
    matches = [c for c in run.csv.columns if c.split(" [")[0] == name]
    assert len(matches) == 1, (name, list(run.csv.columns))
    return run.csv[matches[0]].to_numpy()


_RUNS: dict[tuple[str, str], Run] = {}


def run_case(fmus: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory, name: str, transport: str) -> Run:
    key = (name, transport)
    if key not in _RUNS:
        _RUNS[key] = hil(fmus, tmp_path_factory.mktemp(f"{name}-{transport}"), CASES[name].spec, transport)
    return _RUNS[key]


@pytest.mark.parametrize("transport", ["virtual", "socketcand"])
@pytest.mark.parametrize("name", list(CASES))
def test_fault_is_detected_and_ends_safe(fmus, tmp_path_factory, name: str, transport: str) -> None:
    case = CASES[name]
    r = run_case(fmus, tmp_path_factory, name, transport)
    counter = column(r, f"plant.{case.counter}")
    assert counter[K0] == 0, "counted before the fault"
    assert r.health[case.counter] > 0, f"{case.counter} did not detect {case.spec}"  # the detecting row is not recorded
    rows = r.health["rows"]
    commands = [c for error, c in r.frames if not error]
    if case.abort_step is None:  # ridden through: no abort, every period enabled, ended safe
        assert r.code == 0 and r.health["verdict"] == "pass" and r.health["aborted"] is None
        assert rows == round(DURATION / STEP) + 1
        assert r.health["feedback_age_max"] <= r.health["feedback_age_limit"]
        assert r.health["lost_frames"] > 0
        enabled = [c for c in commands if c["Enable"]]
        assert len(enabled) == round(DURATION / STEP)
        assert commands[-1]["Enable"] == 0
        return
    # aborted: the step that raised is the first one not recorded
    detected = rows - 1
    assert detected == case.abort_step, (detected, r.health["aborted"])
    assert r.code == 2 and r.health["verdict"] == "aborted"
    assert case.reason in r.health["aborted"]
    assert len(r.stderr.strip().splitlines()) == 2 and "Traceback" not in r.stderr  # "rig: ..." and the reason
    # the CAN log: enabled commands up to the detecting one, then the safe state, nothing enabled after
    # (lock-step: one ValveCommand per period; a failed send is an error frame and does not count as safe)
    i_detect = max(i for i, (error, c) in enumerate(r.frames) if not error and c["Enable"])
    assert r.frames[i_detect][1]["Sequence"] == detected % 256
    i_safe = next(i for i, (error, c) in enumerate(r.frames) if i > i_detect and not error and not c["Enable"])
    assert 1 <= i_safe - i_detect <= 3, "safe state not within 3 periods of detection"
    assert r.frames[i_safe][1]["ValveVoltage"] == pytest.approx(7.0)
    assert sum(c["Enable"] for c in commands) == detected + 1  # commands 0..detected, nothing enabled later


@pytest.mark.parametrize("name", list(CASES))
def test_same_verdict_on_every_transport(fmus, tmp_path_factory, name: str) -> None:
    a = run_case(fmus, tmp_path_factory, name, "virtual")
    b = run_case(fmus, tmp_path_factory, name, "socketcand")
    assert (a.code, a.health["verdict"], a.health["rows"], a.health["aborted"]) == \
        (b.code, b.health["verdict"], b.health["rows"], b.health["aborted"])
    assert a.health["rig_died"] == b.health["rig_died"] == (name == "die")


def test_drop_counters_are_exact(fmus, tmp_path_factory) -> None:
    """A dropped answer is one stale step and one lost frame, never a stall or an error."""
    for name in ("drop-1%", "drop-10%"):
        r = run_case(fmus, tmp_path_factory, name, "virtual")
        stale = int(column(r, "plant.stale_steps")[-1])
        assert 0 < stale < (40 if name == "drop-10%" else 8)
        assert r.health["RigFeedback_valid"] == round(DURATION / STEP) + 1 - stale
        assert r.health["aborted"] is None  # no reply timeout waited for: that aborts a lock-step run


def outcome(at: float | None, cause: str, fault_at: float = 1.0) -> Outcome:
    scenario = Scenario.model_validate({
        "name": "s", "duration": 2.0, "expect_safe_stop": True,
        "plant": {"kind": "rig", "emulator": True},
        "inputs": {"p_ref": {"kind": "constant", "value": 0.0}},
        "events": [{"action": "rig_fault", "kind": "die", "at": fault_at}],
    })
    o = Outcome(scenario, None, "rig")
    o.aborted_at, o.abort_cause, o.aborted = at, cause, "run aborted"
    return o


@pytest.mark.parametrize("at, cause, passed", [
    (1.011, "FeedbackAgeError", True),  # by the fault, through the link's policy
    (1.0, "BusError", True),  # at its start
    (0.204, "DeadlineError", False),  # a machine stall before the fault (the issue's case)
    (0.204, "FeedbackAgeError", False),  # before the fault: another reason
    (1.2, "DeadlineError", False),  # after the fault, but a stall, not the fault
    (1.2, "FMUError", False),
    (None, "", False),  # never stopped: the fault went unnoticed
])
def test_safe_stop_passes_only_for_an_abort_by_the_fault(at: float | None, cause: str, passed: bool) -> None:
    assert ("FeedbackAgeError" in LINK_CAUSES) and ("DeadlineError" not in LINK_CAUSES)
    check = _safe_stop(outcome(at, cause))
    assert check.passed is passed, check.message
