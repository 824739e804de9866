"""The master's real-time link start ends on a RigStatus the rig sent after answering this master, in
a state other than SAFE: a status from before the answer may be stale.

A scripted bus hands the slot the rig's frames in a fixed order, whatever the master sends, on a fake
clock that moves only while the slot waits on an empty bus (nothing here depends on the machine's
timing): the verdict is which status the start ended on and how many of the rig's frames it read,
against the script.
"""

from __future__ import annotations

from collections import deque

import can
import pytest

from smartbrake.errors import BusError
from smartbrake.hil import rig_slot as rig_slot_module
from smartbrake.hil.codec import Codec
from smartbrake.hil.messages import NodeState, RigFault, RigFeedback, RigStatus
from smartbrake.hil.rig_slot import SYNC_SEQUENCE, RigSlot

STEP_NS = 1_000_000


class FakeTime:
    """The rig slot's ``time`` module: a clock (s) that only :class:`OrderedRigBus` moves."""

    def __init__(self) -> None:
        self.now = 1000.0

    def monotonic(self) -> float:
        return self.now

    def monotonic_ns(self) -> int:
        return round(self.now * 1e9)

    def time(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


class OrderedRigBus(can.BusABC):
    """The rig's frames, one per ``recv`` in the script's order, at once; then nothing, the clock moved by the
    wait asked for. What the master sends is recorded."""

    def __init__(self, clock: FakeTime, frames: list[can.Message]) -> None:
        super().__init__(channel="ordered-rig")
        self.clock = clock
        self.frames = deque(frames)
        self.sent: list[can.Message] = []

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.frames:
            return self.frames.popleft()
        self.clock.now += max(timeout or 0.0, 1e-6)
        return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)


def _patched(monkeypatch: pytest.MonkeyPatch, frames: list[can.Message]) -> OrderedRigBus:
    """The rig slot on a fake clock, its bus the rig's ``frames`` in order."""
    clock = FakeTime()
    bus = OrderedRigBus(clock, frames)
    monkeypatch.setattr(rig_slot_module, "time", clock)
    monkeypatch.setattr(rig_slot_module, "open_bus", lambda **config: bus)
    return bus


def test_a_status_from_before_the_rig_answered_does_not_end_the_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """The rig's frames: a READY status from before it heard this master (stale: it has since timed the
    set point out), its answer to the master's first command, SAFE with FaultTimeout, then READY once the
    master's safe commands, heartbeat and set point re-enabled it. The start reads all four and ends on the
    last; the READY before the answer does not end it (with the old rule, any frame once an answer had come
    and the last status was not SAFE, it ended on the answer with the stale READY)."""
    rig = Codec()
    stale = RigStatus(3.0, 0.0, 25.0, NodeState.READY)
    final = RigStatus(0.0, 0.0, 25.0, NodeState.READY)
    frames = [rig.encode(stale),
              rig.encode(RigFeedback(0.0, 0.0, 0, SYNC_SEQUENCE)),
              rig.encode(RigStatus(0.0, 0.0, 25.0, NodeState.SAFE, RigFault.TIMEOUT)),
              rig.encode(final)]
    bus = _patched(monkeypatch, frames)
    slot = RigSlot({"interface": "virtual", "channel": "ordered-rig"}, connect_timeout=1.0)
    slot.start(0, STEP_NS, {})
    try:
        assert not bus.frames  # every frame of the script read: the start did not end before the last
        assert slot.rig_status is not None and slot.rig_status.state == NodeState.READY
        assert slot.rig_status.shaft_speed == pytest.approx(final.shaft_speed, abs=0.01), slot.rig_status
        assert not slot.rig_status.faults
    finally:
        slot.stop()


def test_a_rig_that_stays_safe_after_answering_does_not_end_the_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """An answer, then SAFE statuses only: no start (BusError naming that the rig stays SAFE), though a
    READY status came before the answer."""
    rig = Codec()
    frames = [rig.encode(RigStatus(0.0, 0.0, 25.0, NodeState.READY)),
              rig.encode(RigFeedback(0.0, 0.0, 0, SYNC_SEQUENCE)),
              *(rig.encode(RigStatus(0.0, 0.0, 25.0, NodeState.SAFE, RigFault.TIMEOUT)) for _ in range(3))]
    bus = _patched(monkeypatch, frames)
    slot = RigSlot({"interface": "virtual", "channel": "ordered-rig"}, connect_timeout=1.0)
    with pytest.raises(BusError, match="it stays SAFE"):
        slot.start(0, STEP_NS, {})
    assert not bus.frames
