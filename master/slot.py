"""The slot contract: what the co-simulation master needs from one simulator.

A slot is one participant of the loop: the plant FMU, the CAN rig interface, the
controller FMU, a drivetrain FMU. The master only ever talks to slots through
:class:`Slot`, so a rig interface fills the plant slot without any change to the master,
and a loop of three or more slots runs like one of two.

The base class has the shape of python-can's ``BusABC``: the public methods own the
behaviour every slot shares (a restart releases the previous run, a failed start releases
what it acquired, ``stop`` runs once however often it is called, a context manager), and
a backend fills in small hooks (``_start``, ``_stop``, ...). What a slot can do beyond
stepping is declared in :attr:`Slot.capabilities`, not discovered by the master:

- every slot states the unit of each input and output (:attr:`Slot.input_units`,
  :attr:`Slot.output_units`; ``"1"`` for a count or a code, ``""`` where the simulator
  declares none);
- :attr:`Capability.FAST_LOOP`: the slot hands its FMI step functions to the master's C
  step loop (:meth:`Slot.loop_slot`);
- :attr:`Capability.FAULTS`: the slot injects faults (:meth:`Slot.inject_fault`; the rig).

Time is an integer count of nanoseconds everywhere in the master (no drift in step
counting); slots convert to seconds where an FMI call needs it.
"""

from __future__ import annotations

import abc
import enum
from collections.abc import Mapping, Sequence
from types import TracebackType
from typing import Protocol

import numpy as np

from smartbrake.errors import InputError, SmartbrakeError
from smartbrake.fmu_src.vartable import ParameterValue
from smartbrake.master.fast_loop import LoopSlot

#: Names the plant slot must provide (inputs, outputs). Contract with the controller.
PLANT_INPUTS: tuple[str, ...] = ("u_v", "shaft_speed")
PLANT_OUTPUTS: tuple[str, ...] = ("p_c", "p_o", "brake_torque", "w2")


class Capability(enum.Flag):
    """What a slot can do beyond being started, stepped and stopped."""

    NONE = 0
    #: :meth:`Slot.loop_slot` gives the C step loop the slot's FMI functions and buffers.
    FAST_LOOP = enum.auto()
    #: :meth:`Slot.inject_fault` takes a fault request (the rig and its emulator).
    FAULTS = enum.auto()


class Fault(Protocol):
    """A fault request for a slot with :attr:`Capability.FAULTS` (the rig's is
    :class:`smartbrake.hil.faults.FaultSpec`); the master only needs to name it."""

    def text(self) -> str: ...


class Slot(abc.ABC):
    """One simulator in the loop, stepped by the master at a fixed communication step.

    ``input_names`` and ``output_names`` are fixed at construction; values are passed
    as float arrays in that order, so nothing is looked up by name per step.

    Parameters
    ----------
    name
        The slot's name: the prefix of its result columns, the target of events.
    input_names, output_names
        The variables set before and read after every step, in this order.
    input_units, output_units
        The unit of every input and output (SI symbols, ``"1"`` for counts).
    """

    #: What the slot can do beyond stepping; the master reads nothing else to decide.
    capabilities: Capability = Capability.NONE

    def __init__(self, name: str, input_names: Sequence[str], output_names: Sequence[str],
                 input_units: Mapping[str, str], output_units: Mapping[str, str]) -> None:
        self.name = name
        self.input_names = tuple(input_names)
        self.output_names = tuple(output_names)
        for kind, names, units in (("input", self.input_names, input_units),
                                   ("output", self.output_names, output_units)):
            missing = [n for n in names if n not in units]
            if missing:
                raise InputError(f"{name} slot: no unit for {kind}s {', '.join(missing)}")
        self.input_units: dict[str, str] = {n: input_units[n] for n in self.input_names}
        self.output_units: dict[str, str] = {n: output_units[n] for n in self.output_names}
        self._running = False
        #: The simulated time [ns] the slot is at where the master knows it (its start, a step of the
        #: Python loop, an event); None in the C step loop. What the slot reports is stamped with it.
        self.now_ns: int | None = None

    # ------------------------------------------------------------------ lifecycle
    @property
    def running(self) -> bool:
        """Started and not stopped since."""
        return self._running

    def start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        """Instantiate (or connect), apply ``parameters``, and initialize at ``start_ns``.

        A running slot is stopped first (a restart begins from scratch); a start that
        fails releases whatever it had acquired before the error propagates.
        """
        self.stop()
        self._running = True
        try:
            self._start(start_ns, step_ns, parameters)
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        """Terminate and release everything. Idempotent: only the first call after a start acts."""
        if not self._running:
            return
        self._running = False
        self._stop()

    def __enter__(self) -> Slot:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 traceback: TracebackType | None) -> None:
        self.stop()

    # ------------------------------------------------------------------ during a run
    def set_parameters(self, parameters: Mapping[str, ParameterValue]) -> None:
        """Change tunable parameters during a run (timed events).

        Raises
        ------
        InputError
            Before :meth:`start`, or for a parameter the slot does not have.
        """
        if not self._running:
            raise InputError(f"{self.name} slot: parameters set before the slot was started")
        self._set_parameters(parameters)

    def inject_fault(self, fault: Fault | None) -> None:
        """Inject ``fault`` now (``None`` clears every fault); needs :attr:`Capability.FAULTS`.

        Raises
        ------
        InputError
            The slot cannot inject faults, or it is not started.
        """
        if Capability.FAULTS not in self.capabilities:
            raise InputError(f"{self.name} slot ({type(self).__name__}) cannot inject faults")
        if not self._running:
            raise InputError(f"{self.name} slot: fault request before the slot was started")
        self._inject_fault(fault)

    def loop_slot(self) -> LoopSlot:
        """The slot's FMI functions and buffers for the C step loop; needs :attr:`Capability.FAST_LOOP`.

        Valid from :meth:`start` to :meth:`stop`.
        """
        if Capability.FAST_LOOP not in self.capabilities:
            raise InputError(f"{self.name} slot ({type(self).__name__}) cannot run in the C step loop")
        if not self._running:
            raise InputError(f"{self.name} slot: C step loop requested before the slot was started")
        return self._loop_slot()

    def loop_failure(self, function: str, t_ns: int, status: int) -> SmartbrakeError:
        """The error for ``function`` (``"fmi2DoStep"``, ...) that returned ``status`` in the C step loop."""
        return SmartbrakeError(f"{self.name}: {function} at t = {t_ns * 1e-9:.6f} s returned status {status}")

    # ------------------------------------------------------------------ step path
    @abc.abstractmethod
    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        """Set every input, in ``input_names`` order."""

    @abc.abstractmethod
    def do_step(self, t_ns: int, step_ns: int) -> None:
        """Advance from ``t_ns`` to ``t_ns + step_ns``."""

    @abc.abstractmethod
    def get_outputs(self) -> np.ndarray:
        """Every output, in ``output_names`` order, at the slot's current time."""

    # ------------------------------------------------------------------ backend hooks
    @abc.abstractmethod
    def _start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        """Acquire and initialize; called on a slot that is stopped."""

    @abc.abstractmethod
    def _stop(self) -> None:
        """Release; called once per start, also after a failed one (release what exists)."""

    def _set_parameters(self, parameters: Mapping[str, ParameterValue]) -> None:
        raise InputError(f"{self.name} slot ({type(self).__name__}) has no parameters to set "
                         f"(got {', '.join(parameters)})")

    def _inject_fault(self, fault: Fault | None) -> None:
        raise NotImplementedError(f"{type(self).__name__} declares Capability.FAULTS but has no _inject_fault")

    def _loop_slot(self) -> LoopSlot:
        raise NotImplementedError(f"{type(self).__name__} declares Capability.FAST_LOOP but has no _loop_slot")
