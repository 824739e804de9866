"""The rig slot in real time waits on the bus for the answer to its command.

A scripted rig answers every ValveCommand with a RigFeedback that is still on its way
when the command has been sent: only a reader that waits (a receive with a timeout, as a
blocked thread that lets an in-process emulator run) gets it in the same period; a poll
sees it by the next period. Nothing depends on the machine's timing: the verdicts are
which command's answer the outputs carry.
"""

from __future__ import annotations

from collections import deque

import can
import pytest

from smartbrake.hil import rig_slot as rig_slot_module
from smartbrake.hil.codec import Codec
from smartbrake.hil.messages import NodeState, RigFault, RigFeedback, RigStatus, ValveCommand
from smartbrake.hil.realtime import OverrunPolicy
from smartbrake.hil.rig_slot import OUTPUT_NAMES, RigSlot

MS = 1_000_000
P_C = OUTPUT_NAMES.index("p_c")


def pressure(sequence: int) -> float:
    """The scripted rig's caliper pressure in the answer to command ``sequence``, Pa."""
    return 1.0e5 + 1.0e3 * sequence


class ScriptedRig(can.BusABC):
    """Answers each ValveCommand; an answer is visible to a poll only once the next frame is sent."""

    def __init__(self) -> None:
        super().__init__(channel="scripted-rig")
        self.codec = Codec()
        self.in_flight: deque[can.Message] = deque()
        self.arrived: deque[can.Message] = deque()
        self.waits: list[float] = []

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.arrived.extend(self.in_flight)
        self.in_flight.clear()
        rec = self.codec.decode(msg)
        if rec is not None and isinstance(rec.value, ValveCommand):
            seq = rec.value.sequence
            self.in_flight.append(self.codec.encode(RigFeedback(pressure(seq), 2.0e5, 0, seq)))
            self.in_flight.append(self.codec.encode(RigStatus(0.0, 0.0, 25.0, NodeState.RUNNING, RigFault.NONE)))

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.arrived:
            return self.arrived.popleft()
        if timeout and self.in_flight:
            self.waits.append(timeout)
            return self.in_flight.popleft()
        return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.recv(timeout), True


# waiting: a bound that only bounds a hang (the slot returns once the answer is in; a stall
# of the test process longer than the default 30 % of the period must not change the verdict)
@pytest.mark.parametrize("answer_wait, lag", [(60.0, 0), (0.0, 1)])
def test_outputs_carry_this_periods_answer_when_the_slot_waits(monkeypatch: pytest.MonkeyPatch,
                                                               answer_wait: float, lag: int) -> None:
    rig = ScriptedRig()
    monkeypatch.setattr(rig_slot_module, "open_bus", lambda **_: rig)
    # bounds far above any stall: the verdict is which answer is in use, not when it came
    policy = OverrunPolicy(max_feedback_age=600.0, max_loop_delay=600.0)
    slot = RigSlot({"interface": "scripted"}, policy=policy, answer_wait=answer_wait, rig_watchdog=600.0)
    slot.start(0, MS, {})
    used = []
    try:
        for k in range(40):
            slot.set_inputs((7.5, 0.0))
            slot.do_step(k * MS, MS)
            used.append(slot.get_outputs()[P_C])
    finally:
        slot.stop()
    # waiting: the answer to command k; polling: the answer to command k - 1 (step 0's is start()'s)
    assert used[1:] == [pressure(k - lag) for k in range(1, 40)]
    if answer_wait:
        assert rig.waits and all(w > 0 for w in rig.waits)
