"""The slot protocol: what the co-simulation master needs from one simulator.

A slot is one participant of the closed loop: the plant FMU, the CAN rig interface,
or the controller FMU. The master only ever talks to slots through this protocol, so a
rig interface fills the plant slot without any change to the master.

Time is an integer count of nanoseconds everywhere in the master (no drift in step
counting); slots convert to seconds where an FMI call needs it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

ParameterValue = float | int | bool
#: What a timed event may set on a slot: parameter values, or for the rig slot a fault
#: request, whose kind and target are strings (``{"fault": "drop", "target": "RigStatus"}``).
EventValue = ParameterValue | str

#: Names the plant slot must provide (inputs, outputs). Contract with the controller.
PLANT_INPUTS: tuple[str, ...] = ("u_v", "shaft_speed")
PLANT_OUTPUTS: tuple[str, ...] = ("p_c", "p_o", "brake_torque", "w2")


@runtime_checkable
class Slot(Protocol):
    """One simulator in the loop, stepped by the master at a fixed communication step.

    ``input_names`` and ``output_names`` are fixed at construction; values are passed
    as float arrays in that order, so nothing is looked up by name per step.
    """

    name: str
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        """Instantiate (or connect), apply parameters, and initialize at ``start_ns``."""

    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        """Set every input, in ``input_names`` order."""

    def do_step(self, t_ns: int, step_ns: int) -> None:
        """Advance from ``t_ns`` to ``t_ns + step_ns``."""

    def get_outputs(self) -> np.ndarray:
        """Every output, in ``output_names`` order, at the slot's current time."""

    def set_parameters(self, parameters: Mapping[str, EventValue]) -> None:
        """Change tunable parameters during a run (timed events)."""

    def stop(self) -> None:
        """Terminate and release everything. Safe to call twice and after a failure."""
