"""The project's exception types, all in one place. Every user-facing error derives from SmartbrakeError.

The command line turns a SmartbrakeError into one line on stderr and exit code 2. Each
error carries what went wrong as fields, not only as text, so that a caller can act on it
(FMPy's ``FMICallException`` carries the FMI function and status in the same way)::

    SmartbrakeError
    +-- InputError (also a ValueError)      bad user input: a file, a value, an argument
    |   +-- ScenarioError                   a scenario file with problems (.problems)
    |   +-- SignalRangeError                a value a CAN signal cannot carry (.message, .signal, .value)
    +-- FMUError                            an unusable FMU, or a failed FMI call (.function, .status)
    +-- BuildError                          building an FMU failed
    +-- BusError                            a CAN bus that cannot be opened or failed
    |   +-- FeedbackAgeError                the rig's feedback (or loop delay) got too old (.age, .limit, .time)
    +-- DeadlineError                       too many consecutive overruns of a real-time period
    +-- RunAborted                          a run that stopped early (.time, .reason, .result)

This module is at the bottom of the import layers (docs/architecture.md): it imports
nothing of the package.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

__all__ = [
    "SmartbrakeError", "InputError", "Problem", "ScenarioError", "SignalRangeError", "FMUError", "FMI_STATUS",
    "fmi_status_name",
    "BuildError", "BusError", "FeedbackAgeError", "DeadlineError", "RunAborted",
]


class SmartbrakeError(Exception):
    """Base of every error that the command line reports as one line with exit code 2."""


class InputError(SmartbrakeError, ValueError):
    """Bad user input: a file, a parameter value, a command-line argument."""


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a scenario file.

    Parameters
    ----------
    file : str
        The file as given.
    line : int
        1-based line of the key (or of its nearest ancestor written in the file).
    key : str
        Dotted key path such as ``inputs.p_ref.steps[2][1]``; ``""`` for the file
        itself (a TOML syntax error).
    message : str
        What is wrong.
    """

    file: str
    line: int
    key: str
    message: str

    def __str__(self) -> str:
        if self.key:
            return f"{self.file}:{self.line}: {self.key}: {self.message}"
        return f"{self.file}:{self.line}: {self.message}"


class ScenarioError(InputError):
    """A scenario file with problems; ``problems`` holds them, ``str()`` is one line each."""

    def __init__(self, problems: Sequence[Problem]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(str(problem) for problem in self.problems))


class SignalRangeError(InputError):
    """A value that a CAN signal cannot carry, or outside its valid range.

    Attributes
    ----------
    message, signal : str
        DBC names of the message and the signal.
    value : float
        The offending physical value, in the signal's unit.
    reason : str
        Why it does not fit.
    """

    def __init__(self, message: str, signal: str, value: float, reason: str) -> None:
        super().__init__(f"{message}.{signal} = {value!r}: {reason}")
        self.message = message
        self.signal = signal
        self.value = value
        self.reason = reason


#: FMI 2 status codes (``fmi2Status``) by value.
FMI_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")


def fmi_status_name(status: int) -> str:
    """The name FMI gives a status code (``3`` -> ``"Error"``); ``"status 7"`` for a code it does not have."""
    return FMI_STATUS[status] if 0 <= status < len(FMI_STATUS) else f"status {status}"


class FMUError(SmartbrakeError):
    """An FMU that cannot be used, or an FMI call that failed.

    Attributes
    ----------
    function : str or None
        The FMI function that failed (``"fmi2DoStep"``); None when no call failed (a
        missing file, a missing variable).
    status : int or None
        Its ``fmi2Status`` (3 Error, 4 Fatal, ...); None as for ``function``.
    """

    def __init__(self, message: str, *, function: str | None = None, status: int | None = None) -> None:
        super().__init__(message)
        self.function = function
        self.status = status

    @property
    def status_name(self) -> str | None:
        """The status as FMI names it (``"Error"``), or None."""
        return None if self.status is None else fmi_status_name(self.status)


class BuildError(SmartbrakeError):
    """Building an FMU failed."""


class BusError(SmartbrakeError):
    """A CAN bus that cannot be opened or that failed during a run."""


class FeedbackAgeError(BusError):
    """The rig's feedback (or its loop delay) got older than the policy allows.

    Attributes
    ----------
    what : str
        ``"feedback"`` (the age of the newest RigFeedback) or ``"loop delay"``.
    age, limit : float
        The age and the policy's limit [s].
    time : float
        Simulation time of the step that found it [s].
    """

    def __init__(self, message: str, *, what: str, age: float, limit: float, time: float) -> None:
        super().__init__(message)
        self.what = what
        self.age = age
        self.limit = limit
        self.time = time


class DeadlineError(SmartbrakeError):
    """The loop overran its deadline more often in a row than the policy allows.

    Attributes
    ----------
    overruns : int
        Consecutive overruns when the run stopped.
    step : int
        The step that overran last.
    late : float
        How late that step started [s].
    """

    def __init__(self, message: str, *, overruns: int, step: int, late: float) -> None:
        super().__init__(message)
        self.overruns = overruns
        self.step = step
        self.late = late


class RunAborted(SmartbrakeError):
    """A run that stopped early.

    Attributes
    ----------
    time : float
        Start of the step that failed [s].
    reason : str
        Why (the message of the error that stopped it, or ``"interrupted"``).
    result : smartbrake.master.recorder.Result
        Every row recorded before it stopped. (Typed loosely: this module sits below the
        master, whose recorder defines the type.)
    """

    def __init__(self, message: str, result: Any, *, time: float = float("nan"), reason: str = "") -> None:
        super().__init__(message)
        self.result = result
        self.time = time
        self.reason = reason or message
