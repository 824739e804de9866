"""The slot contract: the base class's lifecycle, declared capabilities, fault events.

Every slot kind (the base with a counting backend, the FMU slot, the rig slot) is stopped
twice, and the second stop must do nothing: the FMU is not freed twice, the rig does not
command its safe state again (counted in the frames it sent).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pytest

from smartbrake.errors import FMUError, InputError
from smartbrake.hil.faults import FaultKind, FaultSpec
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.master.master import Event, FaultEvent, Master
from smartbrake.master.slot import Capability, ParameterValue, Slot

STEP_NS = 1_000_000


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


class Counting(Slot):
    """A slot whose backend counts its calls; ``fail_start`` makes ``_start`` raise."""

    def __init__(self, fail_start: bool = False) -> None:
        super().__init__("counting", ("x",), ("y",), {"x": "V"}, {"y": "Pa"})
        self.fail_start = fail_start
        self.starts = self.stops = 0
        self.y = np.zeros(1)

    def _start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        self.starts += 1
        if self.fail_start:
            raise FMUError("refused")

    def _stop(self) -> None:
        self.stops += 1

    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        self.y[0] = 2.0 * values[0]

    def do_step(self, t_ns: int, step_ns: int) -> None:
        pass

    def get_outputs(self) -> np.ndarray:
        return self.y


def test_the_base_stops_once_per_start_whatever_the_calls() -> None:
    s = Counting()
    s.stop()  # never started: nothing to release
    assert s.stops == 0 and not s.running
    s.start(0, STEP_NS, {})
    assert s.running
    s.stop()
    s.stop()
    assert (s.starts, s.stops) == (1, 1) and not s.running
    s.start(0, STEP_NS, {})
    s.start(0, STEP_NS, {})  # a restart releases the previous run first
    assert (s.starts, s.stops) == (3, 2)
    with s:
        pass
    assert s.stops == 3 and not s.running


def test_a_failed_start_releases_what_it_acquired() -> None:
    s = Counting(fail_start=True)
    with pytest.raises(FMUError, match="refused"):
        s.start(0, STEP_NS, {})
    assert (s.starts, s.stops) == (1, 1) and not s.running
    s.stop()
    assert s.stops == 1


def test_units_are_part_of_the_contract() -> None:
    class NoUnit(Counting):
        def __init__(self) -> None:
            Slot.__init__(self, "bad", ("x", "z"), ("y",), {"x": "V"}, {"y": "Pa"})

    with pytest.raises(InputError, match="bad slot: no unit for inputs z"):
        NoUnit()


def test_a_slot_without_a_capability_refuses_its_calls() -> None:
    s = Counting()
    s.start(0, STEP_NS, {})
    with pytest.raises(InputError, match=r"counting slot \(Counting\) cannot inject faults"):
        s.inject_fault(None)
    with pytest.raises(InputError, match="cannot run in the C step loop"):
        s.loop_slot()
    with pytest.raises(InputError, match="has no parameters to set"):
        s.set_parameters({"gain": 1.0})
    s.stop()
    with pytest.raises(InputError, match="before the slot was started"):
        s.set_parameters({"gain": 1.0})


def test_the_master_takes_only_slots() -> None:
    with pytest.raises(TypeError, match=r"is not a smartbrake\.master\.slot\.Slot"):
        Master([object()], 1e-3)  # type: ignore[list-item]


def test_a_stopped_fmu_slot_can_be_stopped_again(fmus) -> None:
    slot = plant_fmu_slot(fmus[0])
    assert Capability.FAST_LOOP in slot.capabilities and Capability.FAULTS not in slot.capabilities
    slot.start(0, STEP_NS, {})
    slot.set_inputs([9.0, 0.0])
    slot.do_step(0, STEP_NS)
    first = slot.get_outputs().copy()
    slot.stop()
    slot.stop()  # a second fmi2FreeInstance would be a double free (ASan runs find it)
    assert not slot.running
    with pytest.raises(FMUError, match="read before the slot was started"):
        slot.get(["p_c"])
    # and it starts again from scratch, as the first time
    with slot:
        slot.start(0, STEP_NS, {})
        slot.set_inputs([9.0, 0.0])
        slot.do_step(0, STEP_NS)
        np.testing.assert_array_equal(slot.get_outputs(), first)
    slot.stop()


def test_a_stopped_rig_slot_can_be_stopped_again(fmus) -> None:
    with open_rig(RigOptions(transport="virtual", lockstep=True, plant_fmu=fmus[0]), STEP_NS * 1e-9) as rig:
        slot = rig.slot
        assert Capability.FAULTS in slot.capabilities and Capability.FAST_LOOP not in slot.capabilities
        slot.start(0, STEP_NS, {})
        slot.set_inputs([7.0, 0.0])
        slot.do_step(0, STEP_NS)
        sent = slot.commands_sent
        slot.stop()
        assert slot.commands_sent == sent + 3  # the safe state, commanded three times
        slot.stop()
        assert slot.commands_sent == sent + 3  # and not again
        assert not slot.running
        with pytest.raises(InputError, match="fault request before the slot was started"):
            slot.inject_fault(FaultSpec(FaultKind.DROP))


def test_a_fault_event_for_a_slot_that_cannot_take_one_is_refused_before_anything_starts(fmus) -> None:
    plant, controller = plant_fmu_slot(fmus[0]), controller_fmu_slot(fmus[1])
    m = closed_loop(plant, controller, 1e-3)
    n = 10
    signals = {name: np.zeros(n + 1) for name in ("p_ref", "shaft_speed", "u_v_open_loop")}
    with pytest.raises(InputError, match=r"fault event at 0.005 s: the plant slot \(FMUSlot\) cannot inject faults"):
        m.run(n * 1e-3, signals, events=[FaultEvent(0.005, "plant", FaultSpec(FaultKind.CRC))])
    assert not plant.running and not controller.running
    # a parameter event for the same slot is fine
    r = m.run(n * 1e-3, signals, events=[Event(0.005, "plant", {"k_pc": 41.0})])
    assert len(r["time"]) == n + 1
