"""A scenario's closed loop against a rig: the built-in emulator over CAN, or a real rig on a bus.

:func:`run_on_rig` is the rig branch of :meth:`smartbrake.scenarios.runner.Runner.run`. It
lives apart from the runner because the rig's layer imports python-can (and with it
asammdf, pandas and pyarrow: about 1 s and 100 MB), which a simulation never needs; the
runner imports this module only for a rig run.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from smartbrake.hil.messages import NodeState
from smartbrake.hil.realtime import OverrunPolicy
from smartbrake.hil.session import RigOptions, RigSession, open_rig
from smartbrake.master.closed_loop import closed_loop
from smartbrake.master.master import AnyEvent
from smartbrake.master.recorder import Result
from smartbrake.master.slot import Slot

from .schema import FmuPlant, RigPlant

if TYPE_CHECKING:
    from .runner import Outcome

__all__ = ["rig_options", "run_on_rig"]

#: How long the in-process emulator gets to take the master's safe commands and go SAFE [s]: it does
#: as soon as its thread is scheduled, which a loaded machine may delay by far more than a period;
#: this bounds only a rig that never goes safe (then reported in the state it stays in). 60 s, as the HIL
#: tests' hang bounds: with 5 s, a thread starved that long was reported RUNNING, and a check of the final
#: state would have failed on the machine's timing.
_SAFE_SETTLE = 60.0


def _final_state(rig: RigSession) -> str | None:
    """Stop the rig slot (the safe commands) and read the emulator's own state: ``"DIED"`` after a ``die``
    on any transport, else the in-process emulator's state (``None`` for a subprocess or a real rig)."""
    rig.slot.stop()
    if rig.rig_died():
        return "DIED"
    if rig.emulator is None:
        return None
    deadline = time.monotonic() + _SAFE_SETTLE
    while rig.emulator.state != NodeState.SAFE and time.monotonic() < deadline:
        time.sleep(0.001)
    return str(rig.emulator.state.name)


def rig_options(plant: FmuPlant | RigPlant, plant_fmu: Path, plant_parameters: Mapping[str, Any],
                can_log: Path | None, lockstep: bool) -> RigOptions:
    """The rig session's options: the scenario's rig, or the emulator for ``target="rig"``."""
    if not isinstance(plant, RigPlant):
        return RigOptions(lockstep=lockstep, plant_fmu=plant_fmu, plant_parameters=plant_parameters, can_log=can_log)
    policy = OverrunPolicy(max_feedback_age=plant.max_feedback_age, max_loop_delay=plant.max_loop_delay)
    if plant.bus is not None:
        return RigOptions(bus=plant.bus.bus_kwargs(), can_log=can_log, overrun_policy=policy)
    return RigOptions(transport=plant.transport, lockstep=lockstep, plant_fmu=plant_fmu,
                      plant_parameters=plant_parameters, noise_seed=plant.noise_seed,
                      noise=plant.noise.values() if plant.noise is not None else {}, can_log=can_log,
                      overrun_policy=policy, watchdog=plant.watchdog, answer=plant.answer)


def run_on_rig(options: RigOptions, controller: Slot, step: float, duration: float,
               signals: Mapping[str, Callable[[np.ndarray], np.ndarray]], start_values: Mapping[str, Any],
               events: Sequence[AnyEvent], progress: Callable[[int, int], None] | None, stream: Path | None,
               outcome: Outcome) -> Result:
    """Run the closed loop on the rig; the rig's final state and health go to ``outcome``, also when it fails."""
    with open_rig(options, step) as rig:
        master = closed_loop(rig.slot, controller, step)
        try:
            return master.run(duration, signals, {"controller": start_values}, events, pacer=rig.pacer,
                              progress=progress, stream=stream)
        finally:
            link = rig.health()
            outcome.rig_final_state = _final_state(rig)
            # and what the master saw of the rig: states, fault bits, watchdog trips, worst data age
            outcome.rig_health = {**link, "rig": {**rig.slot.rig_health(), "final_state": outcome.rig_final_state}}
