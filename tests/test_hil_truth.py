"""What a HIL run writes to disk is true: one clock for the CSV and the CAN log, and the
valve voltage that went out, not only the one the controller wished.

Nothing here depends on the machine's timing. The clock test runs the rig slot in real
time against a scripted rig (``tests/test_hil_answer_wait.py``'s) with the wall clock
stepped back an hour and then forward two during the run (a fake ``time.time``): its
truth is that the BLF and the CSV hold the same readings of the one clock. The
failed-send test runs in lock-step against the emulator with a bus that refuses chosen
ValveCommands: its truth is the emulator's own trace of the voltage it applied, and the
CAN log's error frames.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest
from test_emulator_answer import MS
from test_hil_answer_wait import ScriptedRig
from test_identify_align import emulator_blf, staircase
from test_identify_time import sends

import smartbrake.scenarios
from smartbrake.hil import rig_slot as rig_slot_module
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil.emulator import DEFAULT_NOISE, RigEmulator
from smartbrake.hil.identify import PlantModel
from smartbrake.hil.canlog import read_log as read_frames
from smartbrake.hil.codec import decode_numbers, load_database, quantize
from smartbrake.hil.identify_blf import SENT, read_blf
from smartbrake.hil.identify_log import read_log
from smartbrake.hil.make_dbc import DBC_PATH
from smartbrake.hil.messages import NodeState
from smartbrake.hil.realtime import OverrunPolicy
from smartbrake.hil.rig_slot import OUTPUT_NAMES, RigSlot
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.errors import RunAborted
from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot
from smartbrake.scenarios.checks import CheckResult, evaluate_check
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.metrics import longest_hold
from smartbrake.scenarios.schema import RigPlant

EXCITATION = Path(smartbrake.scenarios.__file__).parent / "identify_excitation.toml"
STEP = 1e-3
SENT_AT = OUTPUT_NAMES.index("command_sent")
#: The emulated rig's sensor noise on p_c, Pa.
NOISE = DEFAULT_NOISE["p_c"]
#: The wall clock's steps during the clock test: (step index, seconds added from then on).
WALL_STEPS = ((80, -3600.0), (150, 7200.0))


def test_the_one_clocks_anchor_is_the_tightest_pair_of_readings(monkeypatch: pytest.MonkeyPatch) -> None:
    """A thread descheduled between reading the monotonic and the wall clock (5 ms here, on fake clocks) must not
    shift every frame time by that much: the anchor is the reading bracketed closest, at its bracket's middle."""
    mono = iter([0, 5_000_100, 6_000_000, 6_000_200, 7_000_000, 7_000_900])  # ns: brackets of 5 ms, 200 ns, 900 ns
    wall = iter([1000.005, 1000.0061, 1000.0070])  # s: each read when the bracket's first monotonic read was
    monkeypatch.setattr(time, "monotonic_ns", lambda: next(mono))
    monkeypatch.setattr(time, "time", lambda: next(wall))
    assert rig_slot_module.clock_pair() == (6_000_100, 1000.0061)
    mono = iter([0, 5_000_100, 6_000_000, 6_000_200, 7_000_000, 7_000_900])
    wall = iter([1000.005, 1000.0061, 1000.0070])
    slot = RigSlot({"interface": "virtual"})  # its anchor: the frame time of monotonic 6_000_100 ns is 1000.0061 s
    assert slot._log_time(6_000_100) == 1000.0061 and slot._log_time(7_000_100) == pytest.approx(1000.0071, abs=1e-9)


def test_a_wall_clock_step_moves_neither_the_blf_nor_the_csv(monkeypatch: pytest.MonkeyPatch,
                                                              tmp_path: Path) -> None:
    rig = ScriptedRig()
    monkeypatch.setattr(rig_slot_module, "open_bus", lambda **_: rig)
    real_time = time.time
    offset = [0.0]
    monkeypatch.setattr(time, "time", lambda: real_time() + offset[0])  # what NTP or a user does to it
    # bounds far above any stall: the verdict is what the records hold, not when it came
    slot = RigSlot({"interface": "scripted"}, policy=OverrunPolicy(max_feedback_age=600.0, max_loop_delay=600.0),
                   answer_wait=60.0, rig_watchdog=600.0, can_log=tmp_path / "can.blf")
    slot.start(0, MS, {})
    sent = []
    steps = dict(WALL_STEPS)
    try:
        for k in range(240):
            offset[0] += steps.get(k, 0.0)
            slot.set_inputs((7.5 + 0.01 * (k % 50), 0.0))
            slot.do_step(k * MS, MS)
            sent.append(float(slot.get_outputs()[SENT_AT]))
    finally:
        slot.stop()
    assert offset[0] == 3600.0 and abs(time.time() - real_time() - 3600.0) < 1.0  # the clock did step
    columns, lockstep = read_blf(tmp_path / "can.blf", DBC_PATH)
    blf = columns[SENT][0]
    assert not lockstep and len(blf) == len(sent) == 240
    # the CSV's send times (s from the first command) are the BLF's frame times, to the resolution
    # of an epoch time in a double (0.24 us)
    np.testing.assert_allclose(blf - blf[0], sent, rtol=0, atol=5e-7)
    assert np.all(np.diff(sent) > 0)
    # and every frame of the log, received ones too, is on that clock: no hour jumps anywhere
    times = np.array([m.timestamp for m in read_frames(tmp_path / "can.blf")])
    assert np.all(np.diff(times) >= 0) and times[-1] - times[0] < 600.0


class FailingSends:
    """A bus whose send of the chosen frames of message ``name`` (the k-th sent, k in ``fail``; of a
    ValveCommand only the enabled ones are counted) raises, as a bus that has lost its link does;
    everything else is the real bus's."""

    def __init__(self, bus: can.BusABC, fail: set[int], name: str = "ValveCommand") -> None:
        self.bus, self.fail = bus, fail
        self.message = load_database().get_message_by_name(name)
        self.enabled = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == self.message.frame_id and \
                decode_numbers(self.message, bytes(msg.data)).get("Enable", 1):
            self.enabled += 1
            if self.enabled - 1 in self.fail:
                raise can.CanOperationError("injected: the frame did not go out")
        self.bus.send(msg, timeout)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.bus, name)


#: The steps whose ValveCommand does not go out (one at a time: two in a row would make the next
#: frame's E2E counter jump by 3, which the rig refuses; the run aborts there, see below).
FAILED = {60, 95, 130}
SIGNALS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "p_ref": lambda t: np.where(t >= 0.02, 0.4e6, 0.0) + np.where(t >= 0.1, 0.2e6, 0.0),
    "shaft_speed": lambda t: np.full_like(t, 20.94),
    "u_v_open_loop": lambda t: np.full_like(t, 7.0),
}


def run_until_abort(fmu_build, monkeypatch: pytest.MonkeyPatch, bus: Callable[[can.BusABC], FailingSends],
                    duration: float, can_log: Path | None = None) -> tuple[RunAborted, RigEmulator]:
    """A lock-step run against the emulator on ``bus`` (wrapping the real one), which must abort: the
    abort and the emulator."""
    opened = rig_slot_module.open_bus
    monkeypatch.setattr(rig_slot_module, "open_bus", lambda **config: bus(opened(**config)))
    options = RigOptions(transport="virtual", lockstep=True, plant_fmu=fmu_build("HydraulicBrake"), can_log=can_log)
    with open_rig(options, STEP) as rig:
        with pytest.raises(RunAborted) as caught:
            closed_loop(rig.slot, controller_fmu_slot(fmu_build("BrakeController")), STEP).run(duration, SIGNALS)
        emulator = rig.emulator
        assert emulator is not None
    return caught.value, emulator


def test_a_failed_send_is_recorded_as_the_voltage_the_rig_kept(fmu_build, monkeypatch: pytest.MonkeyPatch,
                                                                tmp_path: Path) -> None:
    opened = rig_slot_module.open_bus
    monkeypatch.setattr(rig_slot_module, "open_bus", lambda **config: FailingSends(opened(**config), FAILED))
    options = RigOptions(transport="virtual", lockstep=True, plant_fmu=fmu_build("HydraulicBrake"),
                         can_log=tmp_path / "can.blf")
    with open_rig(options, STEP) as rig:
        result = closed_loop(rig.slot, controller_fmu_slot(fmu_build("BrakeController")), STEP).run(
            0.2, SIGNALS, stream=tmp_path / "run.csv")
        health = rig.health()
        assert rig.emulator is not None
        applied = np.asarray(rig.emulator.trace.u_applied)
    n = 200
    assert health["send_errors"] == len(FAILED) and len(result.data) == n + 1
    sent_at, u_sent, wish = (np.asarray(result[c][1:]) for c in ("plant.command_sent", "plant.u_v_sent",
                                                                   "controller.u_v"))
    failed = np.isnan(sent_at)  # row k + 1: command k
    assert set(np.flatnonzero(failed)) == FAILED
    assert result.units["plant.u_v_sent"] == "V"
    # what went out is what the rig applied, period for period (lock-step: one per command it got)
    np.testing.assert_array_equal(u_sent[~failed], applied[:n - len(FAILED)])
    np.testing.assert_array_equal(u_sent[~failed], [quantize("ValveCommand", "ValveVoltage", u) for u in wish[~failed]])
    # a failed send: the record keeps the voltage the rig kept, while the controller's wish moved on
    for k in sorted(FAILED):
        assert u_sent[k] == u_sent[k - 1]
        assert abs(wish[k] - u_sent[k]) > 1e-3, "the test's commands must differ to show anything"
    # the CAN log agrees: an error frame for each, never a sent frame
    message = load_database().get_message_by_name("ValveCommand")
    frames = [m for m in read_frames(tmp_path / "can.blf") if m.arbitration_id == message.frame_id
              and (m.is_error_frame or not m.is_rx) and decode_numbers(message, bytes(m.data))["Enable"]]
    assert [i for i, m in enumerate(frames) if m.is_error_frame] == sorted(FAILED)
    # and `smartbrake identify` reads the CSV's voltage as the rig applied it
    log = read_log(tmp_path / "run.csv")
    assert np.array_equal(log.u_v[1:][sorted(FAILED)], u_sent[sorted(FAILED)])
    assert np.isnan(result["plant.u_v_sent"][0])  # nothing sent before row 1


def test_two_failed_sends_in_a_row_abort_safely_naming_the_e2e_counter(fmu_build, monkeypatch: pytest.MonkeyPatch,
                                                                         tmp_path: Path) -> None:
    """The alive counter counts send requests (AUTOSAR E2E profile 2), so two failed ValveCommand sends in a
    row make the next frame's counter step by 3, beyond the DBC's E2EMaxDeltaCounter 2: the rig would refuse
    it. The run stops there, at once (lock-step: no wait for a period that never ends), naming that cause;
    the rig ends in its safe state, and the CAN log holds the two failed frames as error frames only."""
    abort, emulator = run_until_abort(fmu_build, monkeypatch, lambda bus: FailingSends(bus, {60, 61}), 0.2,
                                      tmp_path / "can.blf")
    reason = str(abort)
    assert "2 ValveCommand sends failed in a row at t = 0.062000 s" in reason, reason
    assert "E2E alive counter would step by 3, beyond the rig's E2EMaxDeltaCounter 2" in reason, reason
    assert "is it in lock-step?" not in reason and len(abort.result.data) == 62  # rows 0..61: to step 61
    # the master's safe commands: the first one's counter steps by 3 and the rig refuses it (and resynchronises
    # on it, as the profile's receiver does); the next two are applied: valve at the safe voltage, not driven
    assert emulator.counts.commands_invalid == 1 and emulator.counts.commands_valid == 60 + 2
    assert emulator.trace.u_applied[-2:] == [U_ZERO, U_ZERO] and emulator.trace.u_applied[59] != U_ZERO
    message = load_database().get_message_by_name("ValveCommand")
    frames = [m for m in read_frames(tmp_path / "can.blf") if m.arbitration_id == message.frame_id
              and (m.is_error_frame or not m.is_rx)]
    enabled = [m for m in frames if decode_numbers(message, bytes(m.data))["Enable"]]
    assert [i for i, m in enumerate(enabled) if m.is_error_frame] == [60, 61] and len(enabled) == 62
    assert [decode_numbers(message, bytes(m.data))["Enable"] for m in frames[62:]] == [0, 0, 0]
    assert not any(m.is_error_frame for m in frames[62:])


@pytest.mark.parametrize(("name", "fail", "steps"), [
    # RigSetpoint (the servo's shaft speed) every 10 ms, steps 0, 10, ...: the 4th and 5th, at steps 30 and 40
    ("RigSetpoint", {3, 4}, (30, 40)),
    # MasterHeartbeat (the master's liveness) every 100 ms, the first (READY) at the start: at steps 100 and 200
    ("MasterHeartbeat", {2, 3}, (100, 200)),
])
def test_two_failed_sends_in_a_row_of_any_master_frame_abort_safely(fmu_build, monkeypatch: pytest.MonkeyPatch,
                                                                    tmp_path: Path, name: str, fail: set[int],
                                                                    steps: tuple[int, int]) -> None:
    """Every frame the master sends has an E2E alive counter that the rig checks with E2EMaxDeltaCounter 2 (the
    DBC's default, none of them sets its own); two failed sends in a row of the same frame would make its next
    counter step by 3, and the rig would refuse it (keep an old shaft speed, or see the master dead). The run
    ends at the second failure, in the safe state, naming the frame; the log holds the failed frames as error
    frames, and no frame of that message after them (none the rig would refuse)."""
    database = load_database()
    message = database.get_message_by_name(name)
    assert "E2EMaxDeltaCounter" not in message.dbc.attributes  # the default, 2, holds (as the reason says)
    abort, emulator = run_until_abort(fmu_build, monkeypatch, lambda bus: FailingSends(bus, fail, name), 0.25,
                                      tmp_path / "can.blf")
    reason = str(abort)
    assert f"2 {name} sends failed in a row at t = {(steps[1] + 1) * STEP:.6f} s" in reason, reason
    assert "E2E alive counter would step by 3, beyond the rig's E2EMaxDeltaCounter 2" in reason, reason
    assert len(abort.result.data) == steps[1] + 1  # rows 0..steps[1]: stopped at the second failure
    assert emulator.counts.commands_invalid == 0 and emulator.trace.u_applied[-1] == U_ZERO  # the safe state
    assert emulator.trace.u_applied[steps[1] - 1] != U_ZERO  # driven until then
    frames = [m for m in read_frames(tmp_path / "can.blf") if m.arbitration_id == message.frame_id
              and (m.is_error_frame or not m.is_rx)]
    failed = [i for i, m in enumerate(frames) if m.is_error_frame]
    assert failed == sorted(fail), failed
    counters = [decode_numbers(message, bytes(m.data))["AliveCounter"] for m in frames]
    assert np.all(np.diff(counters) % 16 == 1)  # the counter counts send requests: the failed ones made the gap
    # after the failures only the stop's SAFE heartbeats: twice after failed heartbeats (the rig refuses the
    # first, whose counter steps by 3, and resynchronises on it); the rig took one and is SAFE
    after = [decode_numbers(message, bytes(m.data)).get("NodeState") for m in frames[failed[-1] + 1:]]
    assert after == ([] if name == "RigSetpoint" else [NodeState.SAFE] * 2), after
    assert emulator.state == NodeState.SAFE
    assert not [m for m in read_frames(tmp_path / "can.blf") if m.is_error_frame and m.arbitration_id !=
                message.frame_id]


class CorruptingSends(FailingSends):
    """A bus that flips the CRC byte of the chosen enabled ValveCommands on the wire (they go out, and fail the
    rig's E2E check)."""

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == self.message.frame_id and decode_numbers(self.message, bytes(msg.data))["Enable"]:
            self.enabled += 1
            if self.enabled - 1 in self.fail:
                msg = can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False,
                                  data=bytes([msg.data[0] ^ 0xFF, *msg.data[1:]]), dlc=msg.dlc)
        self.bus.send(msg, timeout)


def test_a_command_the_lockstep_emulator_refuses_aborts_at_once_naming_it(fmu_build, monkeypatch: pytest.MonkeyPatch
                                                                          ) -> None:
    """The emulator ends one period per ValveCommand it gets; a refused one (here: its CRC corrupted on the
    wire) ends on the command before. The master says so at once, not after a 30 s wait for a period end."""
    abort, emulator = run_until_abort(fmu_build, monkeypatch, lambda bus: CorruptingSends(bus, {40}), 0.2)
    assert emulator.counts.commands_invalid == 1
    assert ("the emulator ended the period of ValveCommand 40 (t = 0.040000 s) on the command with sequence 39: "
            "it refused ValveCommand 40") in str(abort)
    assert emulator.trace.u_applied[-1] == U_ZERO  # the safe state


def excitation_check(metric: str, column: np.ndarray) -> CheckResult:
    """The excitation's check with ``metric`` on a log's column (one value per row)."""
    (check,) = [c for c in load_scenario(EXCITATION).checks if c.metric == metric]
    result = np.zeros(len(column), dtype=[("time", float), (check.column, float)])
    result["time"], result[check.column] = np.arange(len(column)) * STEP, column
    return evaluate_check(check, result)


def hold_check(result_sent: np.ndarray) -> tuple[CheckResult, float]:
    """The excitation's check "commands held within the rig's watchdog" on a log's send times
    (s, one per row), and the emulated rig's watchdog the excitation sets."""
    scenario = load_scenario(EXCITATION)
    (check,) = [c for c in scenario.checks if c.metric == "max_command_hold"]
    assert isinstance(scenario.plant, RigPlant)
    plant = scenario.plant
    # the bound is the rig's watchdog, and so are the link's abort bounds (open loop: see the scenario)
    assert check.max == plant.watchdog == plant.max_feedback_age == plant.max_loop_delay == pytest.approx(0.05)
    return excitation_check("max_command_hold", result_sent), plant.watchdog


def test_the_excitation_fails_a_log_whose_rig_did_not_hold_its_commands(fmu_build, tmp_path: Path) -> None:
    """A stalling master against the emulated rig on a fake clock (``tests/test_identify_time.py``'s:
    sends 0.05-0.4 ms late, one in 60 stalled 2-8 ms), with the excitation's watchdog. Its
    stalls are far below the watchdog: the hold check passes (and such a log fits within the
    goal: ``test_a_stalling_masters_log_is_fitted_on_its_send_times``). One stall of 60 ms more
    and the rig went to its safe state: the log's commands are not what the rig did (at the
    hidden plant's own parameters the log's model is off by far more than the noise from the
    stall on: no fit can be the plant's), and the check fails. A log without send times fails
    it too (its fit would hold every command one period)."""
    plant, seed, n = fmu_build("HydraulicBrake"), 2, 1500
    rng = np.random.default_rng(seed)
    arrivals, volts = np.array(sends(n, rng)), staircase(rng, n, 150)
    fine = read_log(emulator_blf(plant, tmp_path / "fine.blf", list(arrivals), volts, hidden_plant(seed), seed,
                                 watchdog=0.05), DBC_PATH, "on-arrival")
    assert fine.sent is not None
    check, watchdog = hold_check(fine.sent)
    assert check.passed and 2e-3 < check.value < 0.2 * watchdog, check
    arrivals[1200:] += 60 * MS  # the master stalls 60 ms before command 1200
    stalled = read_log(emulator_blf(plant, tmp_path / "stalled.blf", list(arrivals), volts, hidden_plant(seed), seed,
                                    watchdog=0.05), DBC_PATH, "on-arrival")
    assert stalled.sent is not None
    check, _ = hold_check(stalled.sent)
    assert not check.passed and check.value == pytest.approx((arrivals[1200] - arrivals[1199]) / 1e9, abs=1e-9)
    # what the fit takes each log for (each command held from its send to the next) at the hidden
    # plant's own parameters: the first log is that, to the sensor noise; the stalled one is not,
    # from the stall on (the rig stayed safe: the valve at its safe voltage), so no fit of it is the plant's
    for log, true_from_1200 in ((fine, True), (stalled, False)):
        model = PlantModel(log, plant)
        try:
            p_c, _ = model.feedback(hidden_plant(seed), n)
        finally:
            model.close()
        error = np.abs(log.p_c - p_c)
        assert np.sqrt(np.mean(error[:1200] ** 2)) < 1.5 * NOISE
        assert bool(np.sqrt(np.mean(error[1200:] ** 2)) < 1.5 * NOISE) is true_from_1200
    check, _ = hold_check(np.full(n, np.nan))
    assert not check.passed and "send times" in check.message


def test_the_excitation_fails_a_log_whose_rig_took_commands_late(fmu_build, tmp_path: Path) -> None:
    """A master that sends on time (0.2 ms into each period) to a rig whose process stalls 2-10 ms
    at each level change of a staircase (the commands sent meanwhile arrive together at the
    stall's end: the emulator on a fake clock applies and answers each as it arrives), as the
    emulator in a subprocess did on a loaded machine. The fit holds each command from its send
    time: at the hidden plant's own parameters the log is that on time, to the noise, and far
    from it with the late rig; the loop delays (answer minus send) say so, and the excitation's
    check "loop delay within 5 periods" fails that log and passes the other."""
    plant, seed, n = fmu_build("HydraulicBrake"), 3, 1500
    rng = np.random.default_rng(seed)
    sent = np.arange(n) * MS + 200_000
    volts = staircase(rng, n, 100)
    late = sent.copy()
    for start in range(100, n, 100):  # the rig stalls from the command that changes the level
        until = sent[start] + int(rng.integers(2, 11)) * MS
        late[start:][late[start:] < until] = until
    errors = {}
    for name, arrivals in (("on time", sent), ("late", late)):
        log = read_log(emulator_blf(plant, tmp_path / f"{name}.blf", list(arrivals), volts, hidden_plant(seed), seed,
                                    sent=list(sent)), DBC_PATH, "on-arrival")
        assert log.sent is not None and np.allclose(log.sent, (sent - sent[0]) / 1e9, atol=1e-9)
        model = PlantModel(log, plant)
        try:
            p_c, _ = model.feedback(hidden_plant(seed), n)
        finally:
            model.close()
        errors[name] = float(np.sqrt(np.mean((log.p_c - p_c) ** 2)))
        check = excitation_check("max_loop_delay", (arrivals - sent) / 1e9)  # on arrival: answered as it came
        assert check.passed is (name == "on time"), check
    assert errors["on time"] < 1.5 * NOISE < 3 * NOISE < errors["late"], errors


def test_the_excitations_loop_delay_check_judges_every_row_of_the_run() -> None:
    """Its window is the whole run: row 0, the link's start, has no loop delay (NaN) and the metric skips it
    without a t_start; an answer more than 5 periods late fails it in any row, the first included."""
    delays = np.full(100, 1e-3)
    delays[0] = np.nan
    check = excitation_check("max_loop_delay", delays)
    assert check.passed and check.value == pytest.approx(1e-3), check
    delays[0] = 6e-3
    check = excitation_check("max_loop_delay", delays)
    assert not check.passed and check.value == pytest.approx(6e-3), check


def test_the_hold_spans_a_failed_send_and_send_times_that_go_back_are_refused() -> None:
    """Row 3's send failed (NaN): the rig kept row 2's command until row 4's went out, 2.8 ms."""
    assert longest_hold(np.array([np.nan, 0.0, 1.2e-3, np.nan, 4.0e-3, 5.0e-3])) == pytest.approx(2.8e-3)
    with pytest.raises(ValueError, match="go back"):
        longest_hold(np.array([0.0, 2e-3, 1e-3]))
