"""The rig emulator checks the master's RigSetpoint and MasterHeartbeat as a real rig does (the DBC's
FaultTimeout, FaultCrc and FaultCounter bits of RigStatus), and the master stops on what it reports.

Lock-step or the real-time emulator on a fake clock: the timeouts run on simulated time, so nothing here
depends on the machine's timing (one real-time link start is judged on the order of events only).
The truth is the DBC (each message's cycle time, its E2E parameters) and the emulator's own trace of
what it applied; the master's view is its abort reason and the fault bits it saw in RigStatus.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import can
import numpy as np
import pytest
from test_emulator_answer import MS, FakeClock, ScriptedBus
from test_hil_truth import SIGNALS, STEP, run_until_abort

from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.hil import rig_slot as rig_slot_module
from smartbrake.hil.codec import Codec, load_database
from smartbrake.hil.e2e import COUNTER_MASK, compute_crc
from smartbrake.hil.emulator import TIMEOUT_CYCLES, RigEmulator
from smartbrake.hil.rig_slot import RigSlot
from smartbrake.hil.messages import MasterHeartbeat, NodeState, RigFault, RigSetpoint, RigStatus, ValveCommand
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot

#: What a tampered bus does to the k-th frame of its message: the frame to put on the wire, or None (lost).
Tamper = Callable[[int, can.Message], can.Message | None]


class TamperingBus:
    """A bus on which the frames of message ``name`` go through ``tamper`` (numbered from 0 in the order
    the master sends them, the link's start included); the master's sends succeed; everything else is
    the real bus's."""

    def __init__(self, bus: can.BusABC, name: str, tamper: Tamper) -> None:
        self.bus, self.tamper = bus, tamper
        self.frame_id = load_database().get_message_by_name(name).frame_id
        self.k = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == self.frame_id:
            self.k += 1
            out = self.tamper(self.k - 1, msg)
            if out is None:
                return
            msg = out
        self.bus.send(msg, timeout)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.bus, name)


def cycle_steps(name: str) -> int:
    """The message's cycle time (the DBC's GenMsgCycleTime), in periods."""
    return round(load_database().get_message_by_name(name).cycle_time * 1e-3 / STEP)


@pytest.mark.parametrize(("name", "lost_from", "duration"), [
    # RigSetpoint every 10 ms from step 0: the 3rd on are lost, the last one the rig got is step 10's
    ("RigSetpoint", 2, 0.2),
    # MasterHeartbeat: READY at the link's start, then every 100 ms from step 0: the last one the rig got is step 0's
    ("MasterHeartbeat", 2, 1.1),
])
def test_a_master_message_that_stops_sends_the_rig_safe_at_its_timeout(fmu_build, monkeypatch: pytest.MonkeyPatch,
                                                                      name: str, lost_from: int,
                                                                      duration: float) -> None:
    """ValveCommands go on, the other message is lost on the bus: the rig goes SAFE in the period after its
    timeout (10 cycle times since the last valid frame, on simulated time), reports FaultTimeout in RigStatus,
    and the run stops non-zero (RunAborted: exit 2) in the safe state, naming the timeout."""
    every = cycle_steps(name)
    last_valid = (lost_from - 1 - (name == "MasterHeartbeat")) * every  # the step of the last frame the rig got
    trip = last_valid + round(TIMEOUT_CYCLES) * every + 1  # the first period more than the timeout after it
    abort, emulator = run_until_abort(fmu_build, monkeypatch,
                                      lambda bus: TamperingBus(bus, name, lambda k, m: None if k >= lost_from else m),
                                      duration)
    assert emulator.counts.timeout_trips == [(pytest.approx(trip * STEP), name)]
    safe = np.asarray(emulator.trace.safe)
    assert not safe[:trip].any() and safe[trip:].all(), np.flatnonzero(safe)[:3]
    assert emulator.trace.u_applied[trip - 1] != U_ZERO and set(emulator.trace.u_applied[trip:]) == {U_ZERO}
    assert emulator.state == NodeState.SAFE and emulator.counts.watchdog_trips == 0
    reason = str(abort)
    assert "the rig went to its SAFE state by itself at t = " in reason, reason
    assert "(TIMEOUT: A master message (ValveCommand, RigSetpoint, heartbeat) timed out)" in reason, reason
    t = float(reason.split("at t = ")[1].split(" s")[0])
    status_every = cycle_steps("RigStatus")
    assert trip * STEP < t <= (trip + status_every + 1) * STEP  # seen in the next RigStatus
    assert len(abort.result.data) < trip + status_every + 2


def jump_counter(codec: Codec, name: str, msg: can.Message) -> can.Message:
    """The frame with its alive counter 8 ahead (beyond E2EMaxDeltaCounter) and a matching CRC."""
    data = bytearray(msg.data)
    counter = (data[1] + 8) & COUNTER_MASK
    data[1] = (data[1] & ~COUNTER_MASK & 0xFF) | counter
    data[0] = compute_crc(data, counter, codec.e2e_config(name))
    return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False, data=bytes(data), dlc=msg.dlc)


def flip_crc(msg: can.Message) -> can.Message:
    return can.Message(arbitration_id=msg.arbitration_id, is_extended_id=False,
                       data=bytes([msg.data[0] ^ 0xFF, *msg.data[1:]]), dlc=msg.dlc)


@pytest.mark.parametrize(("name", "k", "kind", "bit", "refused"), [
    # a wrong CRC: that frame refused; a counter 8 ahead: that one and the next (the receiver resynchronises)
    ("RigSetpoint", 3, "crc", "CRC", 1),
    ("RigSetpoint", 3, "counter", "COUNTER", 2),
    ("MasterHeartbeat", 2, "crc", "CRC", 1),
    ("MasterHeartbeat", 1, "counter", "COUNTER", 2),
])
def test_a_refused_setpoint_or_heartbeat_sets_its_fault_bit(fmu_build, monkeypatch: pytest.MonkeyPatch, name: str,
                                                            k: int, kind: str, bit: str, refused: int) -> None:
    """A RigSetpoint or MasterHeartbeat that fails the rig's E2E check is refused, counted, and reported in the
    next RigStatus's FaultCrc or FaultCounter bit, as a refused ValveCommand is; it is not a timeout, and the
    run goes on."""
    codec = Codec()

    def tamper(i: int, msg: can.Message) -> can.Message:
        if i != k:
            return msg
        return flip_crc(msg) if kind == "crc" else jump_counter(codec, name, msg)

    opened = rig_slot_module.open_bus
    monkeypatch.setattr(rig_slot_module, "open_bus", lambda **config: TamperingBus(opened(**config), name, tamper))
    options = RigOptions(transport="virtual", lockstep=True, plant_fmu=fmu_build("HydraulicBrake"))
    with open_rig(options, STEP) as rig:
        result = closed_loop(rig.slot, controller_fmu_slot(fmu_build("BrakeController")), STEP).run(0.25, SIGNALS)
        health = rig.slot.rig_health()
        emulator = rig.emulator
        assert emulator is not None
    assert health["fault_bits_seen"] == [bit], health["fault_bits_seen"]
    assert len(result.data) == 251
    assert emulator.counts.refused == {name: refused} and emulator.counts.commands_invalid == 0
    assert emulator.counts.timeout_trips == [] and "SAFE" not in health["states_seen"]


@pytest.mark.parametrize("watchdog", [0.01, 0.2])
def test_in_real_time_a_setpoint_that_stops_sends_the_rig_safe_at_its_timeout(fmu_build, watchdog: float) -> None:
    """Real time, answering each command as it arrives, on a fake clock (no real timing): commands every
    1 ms for 300 ms, RigSetpoints every 10 ms up to 40 ms. The rig goes SAFE at the timeout (10 cycle times,
    100 ms, or the watchdog if longer) after the last set point, woken for it: from then on the valve is at
    the safe voltage, RigStatus says SAFE with FaultTimeout, and Enable-0 commands do not re-enable it while
    the set point is stale."""
    master = Codec()
    last_setpoint = 40 * MS
    script = [(k * MS, master.encode(ValveCommand(8.0 if k < 250 else 7.0, k < 250, k % 256))) for k in range(300)]
    script += [(t, master.encode(RigSetpoint(10.0, True))) for t in range(0, last_setpoint + 1, 10 * MS)]
    script.sort(key=lambda entry: entry[0])  # a set point before the command of its millisecond
    clock = FakeClock()
    bus = ScriptedBus(clock, script)
    rig = RigEmulator(fmu_build("HydraulicBrake"), bus, watchdog=watchdog, clock=clock,
                      should_stop=lambda: clock.now > 300 * MS)
    assert rig.run() == "stopped"
    timeout = max(round(TIMEOUT_CYCLES) * cycle_steps("RigSetpoint") * MS, round(watchdog * 1e9))
    trip = last_setpoint + timeout  # the loop wakes at the timeout (1 ns past it: the plant's time, in us, is it)
    t = np.asarray(rig.trace.t)
    safe = np.asarray(rig.trace.safe)
    assert not safe[(t > 1e-3) & (t <= trip / 1e9)].any() and safe[t > trip / 1e9].all()
    rig_side = Codec()
    statuses = [(at, rec.value) for at, msg in bus.sent
                if (rec := rig_side.decode(msg, at)) is not None and isinstance(rec.value, RigStatus)]
    assert all(s.state == NodeState.RUNNING and not s.faults for at, s in statuses if MS < at <= trip)
    after = [s for at, s in statuses if at > trip]
    assert after and all(s.state == NodeState.SAFE and RigFault.TIMEOUT in s.faults for s in after)
    assert rig.counts.timeout_trips == [(pytest.approx(trip / 1e9), "RigSetpoint")]


def rig_statuses(sent: list[tuple[int, can.Message]]) -> list[tuple[int, RigStatus]]:
    """The RigStatus frames a scripted bus recorded, decoded, with their fake-clock times."""
    rig_side = Codec()
    return [(at, rec.value) for at, msg in sent
            if (rec := rig_side.decode(msg, at)) is not None and isinstance(rec.value, RigStatus)]


@pytest.mark.parametrize("lockstep", [True, False], ids=["lockstep", "real-time"])
@pytest.mark.parametrize("name", ["RigSetpoint", "MasterHeartbeat"])
def test_a_message_the_rig_never_receives_times_out_from_its_start(fmu_build, name: str, lockstep: bool) -> None:
    """Commands every 1 ms from the start and the other timed message every cycle, but never ``name``: the
    rig goes SAFE with FaultTimeout once 10 of its cycle times have passed since the emulator started, as if
    its last frame had come then (lock-step: in the period after that many periods; real time on a fake
    clock: at that time, woken for it), and stays SAFE."""
    other = "MasterHeartbeat" if name == "RigSetpoint" else "RigSetpoint"
    every, other_every = cycle_steps(name), cycle_steps(other)
    # lock-step: the first period more than the timeout after the start; real time: the timeout itself (ms)
    trip = round(TIMEOUT_CYCLES) * every + lockstep
    n = trip + 20
    master = Codec()
    frames = {"RigSetpoint": RigSetpoint(10.0, True), "MasterHeartbeat": MasterHeartbeat(NodeState.RUNNING, 0.0)}
    script = [(k * MS, master.encode(frames[other])) for k in range(0, n, other_every)]
    script += [(k * MS, master.encode(ValveCommand(8.0, True, k % 256))) for k in range(n)]
    script.sort(key=lambda entry: entry[0])  # the other message before the command of its millisecond
    clock = FakeClock()
    bus = ScriptedBus(clock, script)
    rig = RigEmulator(fmu_build("HydraulicBrake"), bus, lockstep=lockstep, clock=clock,
                      should_stop=lambda: not bus.script and clock.now >= n * MS)
    assert rig.run() == "stopped"
    assert rig.counts.timeout_trips == [(pytest.approx(trip * STEP), name)]
    assert rig.counts.watchdog_trips == 0 and rig.state == NodeState.SAFE
    if lockstep:
        safe = np.asarray(rig.trace.safe)
        assert len(safe) == n and not safe[:trip].any() and safe[trip:].all(), np.flatnonzero(safe)[:3]
        assert set(rig.trace.u_applied[trip:]) == {U_ZERO}
    else:
        t, safe = np.asarray(rig.trace.t), np.asarray(rig.trace.safe)
        assert not safe[(t > 1e-3) & (t <= trip * STEP)].any() and safe[t > trip * STEP].all()
    statuses = rig_statuses(bus.sent)
    after = [s for at, s in statuses if at > trip * MS] if not lockstep else [s for _, s in statuses[trip // 10 + 1:]]
    assert after and all(s.state == NodeState.SAFE and RigFault.TIMEOUT in s.faults for s in after)


def test_a_rig_that_never_hears_a_master_goes_safe_with_the_setpoint_timeout(fmu_build) -> None:
    """Real time on a fake clock, nothing on the bus: the rig reports READY without faults until 100 ms (the
    RigSetpoint's timeout since it started), SAFE with FaultTimeout from the next RigStatus on, and the
    heartbeat's own timeout (1 s) follows; both trips are counted once."""
    clock = FakeClock()
    bus = ScriptedBus(clock, [])
    rig = RigEmulator(fmu_build("HydraulicBrake"), bus, clock=clock, should_stop=lambda: clock.now > 1200 * MS)
    assert rig.run() == "stopped"
    setpoint_timeout = round(TIMEOUT_CYCLES) * cycle_steps("RigSetpoint") * MS
    statuses = rig_statuses(bus.sent)
    assert [at for at, _ in statuses][:12] == [k * 10 * MS for k in range(12)]
    assert all(s.state == NodeState.READY and not s.faults for at, s in statuses if at <= setpoint_timeout)
    after = [s for at, s in statuses if at > setpoint_timeout]
    assert len(after) > 100 and all(s.state == NodeState.SAFE and RigFault.TIMEOUT in s.faults for s in after)
    assert rig.counts.timeout_trips == [(0.0, "RigSetpoint"), (0.0, "MasterHeartbeat")]


def test_a_master_that_comes_after_the_rig_timed_out_brings_it_up(fmu_build) -> None:
    """Real time, but judged on the order of events only: an emulator that no master has talked to reports
    SAFE with FaultTimeout (its set point's timeout since it started; how soon is the scheduler's business,
    60 s only bound a hang). A master's link start then brings it up: its READY heartbeats, coasting set
    points and Enable-0 commands re-enable it, and the start ends on a RigStatus, sent after the rig answered
    this master, that is not SAFE."""
    config = {"interface": "virtual", "channel": f"never-heard-{time.monotonic_ns()}"}
    with can.Bus(**config) as observer, RigEmulator(fmu_build("HydraulicBrake"), config) as rig:
        observed = Codec()
        deadline = time.monotonic() + 60.0
        status: RigStatus | None = None
        while time.monotonic() < deadline and not (status is not None and status.state == NodeState.SAFE):
            msg = observer.recv(0.05)
            rec = observed.decode(msg) if msg is not None else None
            if rec is not None and isinstance(rec.value, RigStatus):
                status = rec.value
        assert status is not None and status.state == NodeState.SAFE and RigFault.TIMEOUT in status.faults, status
        assert rig.counts.timeout_trips[0] == (0.0, "RigSetpoint")
        slot = RigSlot(config)
        slot.start(0, round(STEP * 1e9), {})
        try:
            assert slot.rig_status is not None and slot.rig_status.state != NodeState.SAFE, slot.rig_status
        finally:
            slot.stop()


def test_in_real_time_the_rig_goes_safe_at_the_timeout_itself_not_at_its_next_wake_up(fmu_build) -> None:
    """Real time on a fake clock: commands every 7 ms (8 V, within a 50-ms watchdog), never a set point. The
    loop wakes at the set point's timeout itself (100 ms after the start; a deadline of its own, as the
    watchdog's): the plant runs on the command up to 100 ms and at the safe voltage from there, not on to the
    next command's arrival at 105 ms."""
    master = Codec()
    script = [(k * 7 * MS, master.encode(ValveCommand(8.0, True, k % 256))) for k in range(30)]
    clock = FakeClock()
    bus = ScriptedBus(clock, script)
    rig = RigEmulator(fmu_build("HydraulicBrake"), bus, watchdog=0.05, clock=clock,
                      should_stop=lambda: clock.now > 200 * MS)
    assert rig.run() == "stopped"
    timeout = round(TIMEOUT_CYCLES) * cycle_steps("RigSetpoint") * MS
    t, safe, u = np.asarray(rig.trace.t), np.asarray(rig.trace.safe), np.asarray(rig.trace.u_applied)
    driven = (t > 7e-3) & (t <= timeout / 1e9 + 1e-12)
    assert driven.any() and not safe[driven].any() and set(u[driven]) == {8.0}
    assert safe[t > timeout / 1e9 + 1e-12].all() and set(u[t > timeout / 1e9 + 1e-12]) == {U_ZERO}
    assert rig.counts.timeout_trips == [(pytest.approx(timeout / 1e9), "RigSetpoint")] and rig.counts.watchdog_trips == 0
