"""Fault injection over the emulated rig: each kind is detected, counted, and gets its reaction.

Truth: the emulator's own tallies of what it did to its frames (an independent count),
its trace of the true plant values and of the valve voltage it applied, and the BLF log
of what the master sent. Lock-step runs, so everything is exact and independent of the
wall clock: the emulator closes every period with a marker, so a missing answer is a
fault of that period, never a wait.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest

from smartbrake.errors import BusError, FeedbackAgeError, RunAborted
from smartbrake.hil import rig_slot as rig_slot_module
from smartbrake.hil.canlog import read_log, valve_commands as commands_in_log
from smartbrake.hil.codec import decode_numbers, quantize
from smartbrake.hil.emulator_control import MESSAGE as CONTROL, Request, load_database as control_database
from smartbrake.hil.emulator import EmulatorCounts, EmulatorTrace
from smartbrake.hil.faults import FaultKind, FaultSpec
from smartbrake.hil.realtime import OverrunPolicy
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot
from smartbrake.master.master import Event, FaultEvent
from smartbrake.master.recorder import Result

STEP = 1e-3
SIGNALS = {
    "p_ref": lambda t: np.where(t >= 0.02, 0.4e6, 0.0),
    "shaft_speed": lambda t: np.full_like(t, 20.94),
    "u_v_open_loop": lambda t: np.full_like(t, 7.0),
}
T0 = 0.1  # s, fault start
K0 = round(T0 / STEP)


@dataclass
class Run:
    result: Result
    aborted: RunAborted | None
    health: dict
    counts: EmulatorCounts
    trace: EmulatorTrace
    emulator_ended: str | None
    csv: Path
    blf: Path


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


def run(fmus: tuple[Path, Path], tmp_path: Path, events: list[Event] = (), *, duration: float = 0.2,
        policy: OverrunPolicy | None = None, faults: tuple[FaultSpec, ...] = (), transport: str = "virtual",
        feedback_age: bool = False) -> Run:
    plant, controller = fmus
    opts = RigOptions(transport=transport, lockstep=True, plant_fmu=plant, can_log=tmp_path / "can.blf",
                      overrun_policy=policy or OverrunPolicy(), faults=faults)
    aborted = None
    with open_rig(opts, STEP) as rig:
        emulator = rig.emulator
        try:
            result = closed_loop(rig.slot, controller_fmu_slot(controller, feedback_age=feedback_age), STEP).run(
                duration, SIGNALS, events=events, stream=tmp_path / "run.csv")
        except RunAborted as exc:
            aborted, result = exc, exc.result
        health = rig.health()
        process = rig.process
    if emulator is not None:
        counts, trace, ended = emulator.counts, emulator.trace, emulator.ended
    else:
        assert process is not None
        counts, trace, ended = EmulatorCounts(), EmulatorTrace(), f"exit {process.returncode}"
    return Run(result, aborted, health, counts, trace, ended, tmp_path / "run.csv", tmp_path / "can.blf")


def csv_rows(path: Path) -> int:
    return len(path.read_text().splitlines()) - 1


def fault_event(kind: str, duration: float, target: str | None = "RigFeedback",
                value: float | None = None) -> list[FaultEvent]:
    return [FaultEvent(T0, "plant", FaultSpec(FaultKind.parse(kind), value, 0.0, duration, target))]


def assert_held_exactly(r: Run, held: set[int]) -> None:
    """Row k+1 answers command k: the emulator's true value, quantized, or (held) the row before."""
    p_c = r.result["plant.p_c"]
    true = np.asarray(r.trace.p_c)
    for k in range(len(p_c) - 1):
        if k in held:
            assert p_c[k + 1] == p_c[k], f"command {k}: a rejected answer reached the outputs"
        else:
            assert p_c[k + 1] == quantize("RigFeedback", "CaliperPressure", true[k]), f"command {k}"


@pytest.mark.parametrize("kind, table, health_key, resync", [
    ("crc", "corrupted", "crc_errors", 1),
    ("counter", "frozen", "repeated", 1),
    ("range", "out_of_range", "range_errors", 0),
])
def test_feedback_fault_is_counted_and_never_reaches_the_controller(
        fmus, tmp_path: Path, kind: str, table: str, health_key: str, resync: int) -> None:
    n_bad = 5  # data age 1 + 5 + resync periods: under the default bound of 10, ridden through
    r = run(fmus, tmp_path, fault_event(kind, n_bad * STEP))
    assert r.aborted is None
    assert getattr(r.counts, table)["RigFeedback"] == n_bad
    assert r.health[health_key] == n_bad
    # after a CRC or frozen-counter episode the sender's counter has moved on: one frame
    # with a wrong sequence, discarded, before the receiver resynchronises
    assert r.health["counter_errors"] == resync
    assert_held_exactly(r, set(range(K0, K0 + n_bad + resync)))
    assert np.max(r.result["plant.p_c"]) < 25e6  # the range fault's 25.1 MPa never got through
    assert r.result["plant.range_errors"][-1] == r.health["range_errors"]


def test_dropped_status_frames_are_counted_as_lost(fmus, tmp_path: Path) -> None:
    r = run(fmus, tmp_path, fault_event("drop", 0.06, "RigStatus", value=0.5), duration=0.2)
    dropped = r.counts.dropped.get("RigStatus", 0)
    assert 0 < dropped < 6
    assert r.health["lost_frames"] == dropped
    assert r.health["counter_errors"] >= 1
    assert r.counts.dropped.get("RigFeedback", 0) == 0 and r.aborted is None


def test_short_delay_in_lockstep_is_seen_in_data_age_and_ends_without_reordering(fmus, tmp_path: Path) -> None:
    hold = 3  # periods: under the default loop-delay bound of 5, so ridden through
    r = run(fmus, tmp_path / "delay", fault_event("delay", 0.01, "RigFeedback", value=hold * STEP))
    assert r.aborted is None
    assert r.counts.delayed["RigFeedback"] == 10
    delay, age = r.result["plant.loop_delay"], r.result["plant.feedback_age"]
    # answer k arrives in period k + hold: loop delay (1 + hold) periods while held, 1 outside
    assert np.nanmax(delay) == pytest.approx((1 + hold) * STEP, abs=1e-12)
    assert np.max(age) == pytest.approx((1 + hold) * STEP, abs=1e-12)
    assert age[K0 + 1] == pytest.approx((1 + 1) * STEP) and age[-1] == pytest.approx(STEP)
    # held frames leave in order when the delay ends: nothing reordered, lost or late
    for key in ("stale_answers", "counter_errors", "wrong_sequence", "lost_frames", "late_frames"):
        assert r.health[key] == 0, key
    # the values shown are the true ones of the command echoed, never a fresher one
    true, p_c = np.asarray(r.trace.p_c), r.result["plant.p_c"]
    assert p_c[K0 + hold + 1] == quantize("RigFeedback", "CaliperPressure", true[K0])


def test_a_delay_the_controller_is_told_of_is_recorded_as_its_prediction_ticks(fmus, tmp_path: Path) -> None:
    # smartbrake hil's wiring: the rig slot's data age reaches the controller, and the run records on
    # which ticks the controller's estimators predicted without correcting (feedback_fresh 0)
    hold = 3  # periods: the data age reaches 4 ms, above the controller's feedback_age_max of 2.5 ms
    r = run(fmus, tmp_path / "delay", fault_event("delay", 0.01, "RigFeedback", value=hold * STEP), feedback_age=True)
    assert r.aborted is None
    age, fresh = r.result["plant.feedback_age"], r.result["controller.feedback_fresh"]
    # the controller steps first: tick k sees the data age the rig slot gave at k - 1
    np.testing.assert_array_equal(fresh[1:], (age[:-1] <= 2.5e-3).astype(float))
    assert 5 <= np.count_nonzero(fresh == 0.0) <= 12 and fresh[0] == 1.0
    header = r.csv.read_text().splitlines()[0]
    assert "controller.feedback_fresh" in header  # and it is on disk


def assert_safe_after(r: Run, last_enabled: int) -> None:
    """The master's log: enabled commands up to ``last_enabled``, then only safe ones (7 V, enable off)."""
    commands = [c for c in commands_in_log(r.blf) if c["Sequence"] != 255 or c["Enable"]]
    enabled = [c for c in commands if c["Enable"]]
    assert enabled[-1]["Sequence"] == last_enabled % 256
    tail = commands[len(enabled):]
    assert len(tail) >= 3 and all(not c["Enable"] and c["ValveVoltage"] == pytest.approx(7.0) for c in tail)
    assert commands[: len(enabled)] == enabled  # nothing enabled after the first safe command


def test_stale_feedback_aborts_and_commands_the_safe_state_within_3_periods(fmus, tmp_path: Path) -> None:
    limit = 2.5e-3
    r = run(fmus, tmp_path, fault_event("crc", 0.0), policy=OverrunPolicy(max_feedback_age=limit))
    assert r.aborted is not None and isinstance(r.aborted.__cause__, FeedbackAgeError)
    k_detect = K0 + int(limit / STEP) - 1  # data ages 2, 3 ms after the lost answers to K0, K0+1
    assert k_detect - K0 <= 3
    assert len(r.result.data) == k_detect + 1  # rows up to the last completed step
    cause = r.aborted.__cause__
    assert (cause.what, cause.limit) == ("feedback", limit) and cause.age > limit
    assert cause.time == pytest.approx((k_detect + 1) * STEP)  # the end of the step that found it
    assert r.aborted.time == pytest.approx(k_detect * STEP) and r.aborted.reason == str(cause)
    assert_safe_after(r, k_detect)
    # the emulator applied the safe voltage from the first safe command on
    assert r.trace.u_applied[k_detect + 1:] == [7.0] * (len(r.trace.u_applied) - k_detect - 1)
    assert not r.trace.safe[k_detect]
    assert csv_rows(r.csv) == len(r.result.data)


#: The step at which the default data-age bound (10 periods) aborts a rig silent from K0:
#: data age (k - K0 + 2) periods after step k > 10 periods.
K_DEFAULT_ABORT = K0 + 9


def test_silent_rig_in_lockstep_aborts_on_data_age_without_waiting(fmus, tmp_path: Path) -> None:
    r = run(fmus, tmp_path, fault_event("silent", 0.0, None))
    assert r.aborted is not None and isinstance(r.aborted.__cause__, FeedbackAgeError)
    assert "11.0 ms old" in str(r.aborted)
    assert r.counts.silenced["RigFeedback"] >= 1
    assert len(r.result.data) == K_DEFAULT_ABORT + 1
    assert_safe_after(r, K_DEFAULT_ABORT)
    assert r.trace.safe[-1] and r.trace.u_applied[-1] == 7.0  # silent, but still listening
    assert csv_rows(r.csv) == K_DEFAULT_ABORT + 1
    assert "did not end the period" not in str(r.aborted)  # no reply timeout was waited for (that aborts too)


def test_silent_rig_aborts_on_data_age_with_a_bound_longer_than_the_sequence_wrap(fmus, tmp_path: Path) -> None:
    """ValveCommand's sequence counts to 256: with a bound of 300 periods the data in use must
    still grow old (before, the echo's send time was looked up by sequence, overwritten every 256
    sends, so the age never passed 256 ms and a silent rig went unnoticed)."""
    r = run(fmus, tmp_path, fault_event("silent", 0.0, None), duration=0.6, policy=OverrunPolicy(max_feedback_age=0.3))
    abort = K0 + 299  # data age (k - K0 + 2) periods after step k > 300 periods
    assert r.aborted is not None and isinstance(r.aborted.__cause__, FeedbackAgeError), r.aborted
    assert "301.0 ms old" in str(r.aborted)
    assert len(r.result.data) == abort + 1
    assert_safe_after(r, abort)


def test_dying_emulator_thread(fmus, tmp_path: Path) -> None:
    r = run(fmus, tmp_path, fault_event("die", 0.0, None))
    assert r.emulator_ended == "died"
    assert r.aborted is not None and isinstance(r.aborted.__cause__, FeedbackAgeError)
    assert len(r.result.data) == K_DEFAULT_ABORT + 1 and csv_rows(r.csv) == K_DEFAULT_ABORT + 1
    assert_safe_after(r, K_DEFAULT_ABORT)


def test_dying_emulator_process_over_socketcand(fmus, tmp_path: Path) -> None:
    r = run(fmus, tmp_path, faults=(FaultSpec(FaultKind.DIE, time=T0),), transport="socketcand")
    assert r.emulator_ended == "exit 3"  # smartbrake rig exits with 3 when killed by a fault
    assert r.aborted is not None and isinstance(r.aborted.__cause__, FeedbackAgeError)
    assert len(r.result.data) == K_DEFAULT_ABORT + 1 and csv_rows(r.csv) == K_DEFAULT_ABORT + 1
    # the master tried to command safe; a send to the dead process is an error frame, never a sent frame
    frames = [m for m in read_log(r.blf) if m.arbitration_id == 0x100]
    tail = frames[-3:]
    assert all(m.is_error_frame or (m.data[1] >> 4) & 1 == 0 for m in tail)


class InjectsFail:
    """The rig's bus, on which every EmulatorControl Inject frame fails to go out (as on a bus that has just lost
    its link); everything else, the lock-step Reset among it, is the real bus's."""

    def __init__(self, bus: can.BusABC) -> None:
        self.bus = bus
        self.control = control_database().get_message_by_name(CONTROL)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == self.control.frame_id and \
                decode_numbers(self.control, bytes(msg.data))["Request"] == Request.INJECT:
            raise can.CanOperationError("injected: the frame did not go out")
        self.bus.send(msg, timeout)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.bus, name)


@pytest.mark.parametrize("scheduled", [True, False], ids=["faults=", "FaultEvent"])
def test_a_fault_request_that_does_not_go_out_aborts_into_the_safe_state(fmus, tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch,
                                                                         scheduled: bool) -> None:
    """The rig would run on without the fault, and the run would show another run's outcome (a drop the link
    rides through would pass without a frame dropped): the run stops at the fault's step, safe, and says why."""
    opened = rig_slot_module.open_bus
    monkeypatch.setattr(rig_slot_module, "open_bus", lambda **config: InjectsFail(opened(**config)))
    drop = FaultSpec(FaultKind.DROP, 0.5, T0 if scheduled else 0.0, 0.05, "RigFeedback")
    r = run(fmus, tmp_path, [] if scheduled else [FaultEvent(T0, "plant", drop)], faults=(drop,) if scheduled else ())
    assert r.aborted is not None and isinstance(r.aborted.__cause__, BusError), r.aborted
    reason = str(r.aborted.__cause__)
    assert reason.startswith(f"the request to inject {drop.text()} did not go out to the rig at t = {T0:.6f} s")
    assert reason.endswith("injected: the frame did not go out): the run would go on without it")
    assert (r.health["faults_requested"], r.health["fault_requests_failed"], r.health["send_errors"]) == (1, 1, 1)
    assert r.counts.controls == 1 and not r.counts.dropped  # the emulator got the Reset only, and dropped nothing
    assert len(r.result.data) == K0 + 1  # rows 0..K0: the step of the fault did not run
    assert_safe_after(r, K0 - 1)
    control_id = control_database().get_message_by_name(CONTROL).frame_id
    controls = [m for m in read_log(r.blf) if m.arbitration_id == control_id]
    assert [m.is_error_frame for m in controls] == [False, True]  # the Reset went out; the Inject is an error frame


def test_the_rig_slot_has_no_parameters_to_set(fmus, tmp_path: Path) -> None:
    r = run(fmus, tmp_path, [Event(T0, "plant", {"w1": 0.3})])
    assert r.aborted is not None and "plant slot (RigSlot) has no parameters to set (got w1)" in str(r.aborted)
