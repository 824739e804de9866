"""The project's exception types. Every user-facing error derives from SmartbrakeError.

The command line turns a SmartbrakeError into one line on stderr and exit code 2.
"""


class SmartbrakeError(Exception):
    """Base of every error that the command line reports as one line with exit code 2."""


class InputError(SmartbrakeError, ValueError):
    """Bad user input: a file, a parameter value, a command-line argument."""


class FMUError(SmartbrakeError):
    """An FMU that cannot be used, or an FMI call that failed."""


class BuildError(SmartbrakeError):
    """Building an FMU failed."""


class BusError(SmartbrakeError):
    """A CAN bus that cannot be opened or that failed during a run."""
