"""The closed loop of the product: the controller FMU and a plant (FMU or rig) in a master.

Wiring (Gauss-Seidel order: controller, then plant)::

    p_ref, u_v_open_loop -----------------> controller
    plant.p_c, plant.p_o -----------------> controller.p_c, controller.p_o
    controller.u_v -----------------------> plant.u_v
    shaft_speed --------------------------> plant.shaft_speed
    plant.shaft_speed (a rig measures it)   -> controller.shaft_speed, else the signal
    plant.feedback_age (a rig's data age)   -> controller.feedback_age, where the controller
                                               slot has that input (controller_fmu_slot(...,
                                               feedback_age=True)); else the FMU's 0 s: fresh
"""

from __future__ import annotations

from collections.abc import Container
from pathlib import Path

from smartbrake.master.fmu_check import CONTROLLER_CONTRACT, PLANT_CONTRACT, check_fmu
from smartbrake.master.fmu_slot import FMUSlot
from smartbrake.master.master import Algorithm, Master
from smartbrake.master.slot import PLANT_INPUTS, PLANT_OUTPUTS, Slot

CONTROLLER_INPUTS: tuple[str, ...] = ("p_ref", "p_c", "p_o", "shaft_speed", "u_v_open_loop")
#: The controller's inputs in a HIL run: also the age of the rig's feedback (mode 2 freezes on stale data).
HIL_CONTROLLER_INPUTS: tuple[str, ...] = (*CONTROLLER_INPUTS, "feedback_age")
CONTROLLER_OUTPUTS: tuple[str, ...] = ("u_v", "p_c_hat", "p_o_hat", "w1_hat", "w1_filtered", "w2_hat", "w2_dot_hat")
#: Mode 2's guard, recorded besides :data:`CONTROLLER_OUTPUTS` in a mode-2 scenario run: why it holds
#: mode 1 (``w2_fallback``, ``controller.cancellation.GuardTrip``: 0 it does not, 1 the correction's bound,
#: 2 saturation, 3 the level, 4 the valve command rail to rail, 5 the per-tick steps grew the residual) and
#: the two levels it compares (``w2_level`` and ``w2_level_mode1``, Pa).
MODE2_GUARD_OUTPUTS: tuple[str, ...] = ("w2_fallback", "w2_level", "w2_level_mode1")
#: Recorded besides :data:`CONTROLLER_OUTPUTS` when the controller takes the rig's data age
#: (:data:`HIL_CONTROLLER_INPUTS`): 1 on a tick whose feedback was fresh, 0 on one where every
#: estimator predicted without correcting (``feedback_age`` above ``feedback_age_max``).
FEEDBACK_OUTPUTS: tuple[str, ...] = ("feedback_fresh",)
#: The external signals of the closed loop.
SIGNALS: tuple[str, ...] = ("p_ref", "shaft_speed", "u_v_open_loop")


def plant_fmu_slot(path: str | Path, name: str = "plant") -> FMUSlot:
    """The plant FMU (HydraulicBrake or any FMU with the plant's variables) in the plant slot."""
    return FMUSlot(check_fmu(path, PLANT_CONTRACT, name), name, PLANT_INPUTS, PLANT_OUTPUTS)


def controller_fmu_slot(path: str | Path, name: str = "controller", *, feedback_age: bool = False) -> FMUSlot:
    """The controller FMU (BrakeController) in the controller slot; with ``feedback_age`` the
    slot also takes that input (:data:`HIL_CONTROLLER_INPUTS`), for a plant that measures it, and
    records whether each tick's feedback was fresh (:data:`FEEDBACK_OUTPUTS`)."""
    checked = check_fmu(path, CONTROLLER_CONTRACT, name)
    return FMUSlot(checked, name, HIL_CONTROLLER_INPUTS if feedback_age else CONTROLLER_INPUTS,
                   controller_outputs(checked.variables, feedback_age=feedback_age))


def controller_outputs(variables: Container[str], *, mode2: bool = False, feedback_age: bool = False) -> tuple[str, ...]:
    """What a controller slot records: :data:`CONTROLLER_OUTPUTS`, and of :data:`MODE2_GUARD_OUTPUTS`
    (a mode-2 run) and :data:`FEEDBACK_OUTPUTS` (the rig's data age wired in) those in ``variables``."""
    extra = (*(MODE2_GUARD_OUTPUTS if mode2 else ()), *(FEEDBACK_OUTPUTS if feedback_age else ()))
    return (*CONTROLLER_OUTPUTS, *(n for n in extra if n in variables))


def closed_loop(plant: Slot, controller: Slot, step: float, algorithm: Algorithm = "gauss-seidel") -> Master:
    """A master with the product's closed-loop wiring; run it with the :data:`SIGNALS`."""
    m = Master([controller, plant], step, algorithm)
    m.connect(f"{plant.name}.p_c", f"{controller.name}.p_c")
    m.connect(f"{plant.name}.p_o", f"{controller.name}.p_o")
    m.connect(f"{controller.name}.u_v", f"{plant.name}.u_v")
    m.feed("shaft_speed", f"{plant.name}.shaft_speed")
    if "shaft_speed" in plant.output_names:
        m.connect(f"{plant.name}.shaft_speed", f"{controller.name}.shaft_speed")
    else:
        m.feed("shaft_speed", f"{controller.name}.shaft_speed")
    if "feedback_age" in plant.output_names and "feedback_age" in controller.input_names:
        m.connect(f"{plant.name}.feedback_age", f"{controller.name}.feedback_age")
    m.feed("p_ref", f"{controller.name}.p_ref")
    m.feed("u_v_open_loop", f"{controller.name}.u_v_open_loop")
    return m
