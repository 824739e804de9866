"""The real-time emulator answering each command as it arrives, on a fake clock.

The bus is scripted: each ValveCommand arrives at a chosen time, and waiting on the bus
moves the fake clock to the next arrival or to the end of the wait. So the emulator's
real-time loop runs exactly as on a rig, with nothing depending on the machine's timing.
The truth is a second instance of the plant FMU stepped from each arrival to the next
with the voltage that was in force (the safe voltage before the first command).
"""

from __future__ import annotations

from collections import deque
from pathlib import Path

import can
import numpy as np
import pytest

from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.hil.codec import Codec
from smartbrake.hil.emulator import EVENT_TICK_NS, RigEmulator
from smartbrake.hil.messages import NodeState, RigFault, RigFeedback, RigHeartbeat, RigStatus, ValveCommand
from smartbrake.master.closed_loop import plant_fmu_slot

MS = 1_000_000
#: Half the DBC resolution of the pressures (25 Pa), plus rounding.
HALF_LSB = 12.5 + 1e-6


class FakeClock:
    def __init__(self) -> None:
        self.now = 0

    def __call__(self) -> int:
        return self.now


class ScriptedBus(can.BusABC):
    """Frames that arrive at given fake-clock times; ``recv`` moves the clock, ``send`` records."""

    def __init__(self, clock: FakeClock, script: list[tuple[int, can.Message]]) -> None:
        super().__init__(channel="scripted")
        self.clock = clock
        self.script = deque(script)
        self.sent: list[tuple[int, can.Message]] = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        limit = self.clock.now + (round(timeout * 1e9) if timeout is not None else 1 << 62)
        if self.script and self.script[0][0] <= limit:
            t, msg = self.script.popleft()
            self.clock.now = max(self.clock.now, t)
            return msg
        self.clock.now = limit
        return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append((self.clock.now, msg))


@pytest.fixture(scope="module")
def plant(fmu_build) -> Path:
    return fmu_build("HydraulicBrake")


def run_script(plant: Path, arrivals: list[int], voltages: list[float], end: int,
               watchdog: float = 0.01) -> tuple[RigEmulator, list[tuple[int, object]]]:
    """Run the emulator over scripted commands until ``end`` (ns); the frames it sent, decoded, with times."""
    clock, master = FakeClock(), Codec()
    script = [(t, master.encode(ValveCommand(v, True, k % 256))) for k, (t, v) in enumerate(zip(arrivals, voltages,
                                                                                              strict=True))]
    bus = ScriptedBus(clock, script)
    rig = RigEmulator(plant, bus, watchdog=watchdog, clock=clock, should_stop=lambda: clock.now > end)
    assert rig.run() == "stopped"
    rig_side = Codec()
    frames = []
    for t, msg in bus.sent:
        rec = rig_side.decode(msg)
        assert rec is not None and rec.value is not None, "the emulator sent a frame that fails its own checks"
        frames.append((t, rec.value))
    return rig, frames


def truth(plant: Path, arrivals: list[int], voltages: list[float]) -> np.ndarray:
    """(p_c, p_o) at each arrival: the plant stepped from arrival to arrival with the voltage in force."""
    slot = plant_fmu_slot(plant, name="truth")
    slot.start(0, MS, {})
    out, t, u = [], 0, U_ZERO
    try:
        for t_k, u_k in zip(arrivals, voltages, strict=True):
            slot.set_inputs((u, 0.0))
            slot.do_step(t, t_k - t)
            out.append(slot.get_outputs()[:2].copy())
            t, u = t_k, u_k
    finally:
        slot.stop()
    return np.array(out)


def script(n: int, seed: int = 3) -> tuple[list[int], list[float]]:
    """Command k at k ms plus a random phase (whole microseconds), random voltages 7-10 V
    (as the DBC carries them: what the rig applies)."""
    rng = np.random.default_rng(seed)
    arrivals = [k * MS + int(rng.integers(50, 950)) * 1000 for k in range(n)]
    codec = Codec()
    carried = [codec.decode(codec.encode(ValveCommand(float(v), True, 0))) for v in rng.uniform(7.0, 10.0, n)]
    return arrivals, [rec.value.voltage for rec in carried if rec is not None and isinstance(rec.value, ValveCommand)]


def test_each_command_is_answered_at_once_by_one_feedback_with_the_state_at_its_arrival(plant: Path) -> None:
    arrivals, voltages = script(120)
    end = arrivals[-1] + MS // 2
    rig, frames = run_script(plant, arrivals, voltages, end, watchdog=1.0)
    feedback = [(t, v) for t, v in frames if isinstance(v, RigFeedback)]
    assert len(feedback) == len(arrivals)  # exactly one answer per command, none on the own schedule
    assert [t for t, _ in feedback] == arrivals  # sent at the command's arrival
    assert [v.echo_sequence for _, v in feedback] == list(range(len(arrivals)))
    measured = np.array([(v.caliper_pressure, v.outlet_pressure) for _, v in feedback])
    expected = truth(plant, arrivals, voltages)
    assert np.ptp(expected[:, 0]) > 3e5  # the commands move the caliper pressure by hundreds of kPa
    assert np.abs(measured - expected).max() <= HALF_LSB
    # the voltage over each plant step: the newest command arrived by the step's start (before the first: safe)
    ends = np.round(np.asarray(rig.trace.t) * 1e9).astype(np.int64)
    starts = np.r_[0, ends[:-1]]
    newest = np.searchsorted(arrivals, starts, side="right") - 1
    in_force = np.where(newest >= 0, np.asarray(voltages)[np.maximum(newest, 0)], U_ZERO)
    assert np.array_equal(np.asarray(rig.trace.u_applied), in_force)
    assert set(arrivals) <= set(ends.tolist())  # a step ends at every arrival


def test_status_and_heartbeat_keep_their_cadence_between_commands(plant: Path) -> None:
    arrivals, voltages = script(250, seed=5)
    end = arrivals[-1] + MS // 2
    _, frames = run_script(plant, arrivals, voltages, end, watchdog=1.0)
    status = [t for t, v in frames if isinstance(v, RigStatus)]
    heartbeat = [t for t, v in frames if isinstance(v, RigHeartbeat)]
    stop = (end // (100 * MS) + 1) * 100 * MS  # the first stop check after the end, every 100 ms
    assert status == list(range(0, stop + 1, 10 * MS))
    assert heartbeat == list(range(0, stop + 1, 100 * MS))


def test_watchdog_trips_on_its_own_deadline_when_commands_stop(plant: Path) -> None:
    arrivals, voltages = script(30, seed=7)
    voltages = [9.0] * len(voltages)
    end = arrivals[-1] + 40 * MS
    rig, frames = run_script(plant, arrivals, voltages, end, watchdog=0.01)
    trip = arrivals[-1] + 10 * MS + 1  # one ns past the watchdog after the last valid command
    status = [(t, v) for t, v in frames if isinstance(v, RigStatus)]
    assert all(v.state == NodeState.RUNNING for t, v in status if arrivals[0] < t < trip)
    after = [v for t, v in status if t > trip]
    assert after and all(v.state == NodeState.SAFE and RigFault.WATCHDOG in v.faults for v in after)
    assert rig.counts.watchdog_trips == 1
    # the plant was stepped to the trip (in whole ticks) on the last command, from then on the safe voltage
    ends = np.round(np.asarray(rig.trace.t) * 1e9).astype(np.int64)
    u = np.asarray(rig.trace.u_applied)
    trip_tick = trip // EVENT_TICK_NS * EVENT_TICK_NS
    assert trip_tick in ends.tolist()
    assert (u[(ends > arrivals[0]) & (ends <= trip_tick)] == 9.0).all()
    assert (u[ends > trip_tick] == U_ZERO).all() and (ends > trip_tick).sum() >= 3


class RefusingBus(ScriptedBus):
    """A scripted bus that refuses to send the RigFeedback answers to the commands in ``refused``."""

    def __init__(self, clock: FakeClock, script: list[tuple[int, can.Message]], refused: set[int]) -> None:
        super().__init__(clock, script)
        self.refused, self.feedbacks = refused, 0
        self.feedback_id = Codec().frame_id("RigFeedback")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.arbitration_id == self.feedback_id:
            self.feedbacks += 1
            if self.feedbacks - 1 in self.refused:
                raise can.CanOperationError("injected: the frame did not go out")
        super().send(msg, timeout)


def test_a_send_the_bus_refuses_is_counted_as_failed_never_as_sent(plant: Path) -> None:
    """The emulator's sends are counted by what the bus took: a refused one in ``send_failed``, not in ``sent``."""
    arrivals, voltages = script(20)
    clock, master = FakeClock(), Codec()
    frames = [(t, master.encode(ValveCommand(v, True, k))) for k, (t, v) in enumerate(zip(arrivals, voltages,
                                                                                             strict=True))]
    bus = RefusingBus(clock, frames, refused={3, 7})
    rig = RigEmulator(plant, bus, clock=clock, should_stop=lambda: clock.now > 25 * MS)
    assert rig.run() == "stopped"
    fed = [msg for _, msg in bus.sent if msg.arbitration_id == bus.feedback_id]
    assert bus.feedbacks == 20 and len(fed) == 18  # one answer per command, two of them refused
    assert rig.counts.send_failed == {"RigFeedback": 2} and rig.counts.sent["RigFeedback"] == 18
    assert sum(rig.counts.sent.values()) == len(bus.sent)
