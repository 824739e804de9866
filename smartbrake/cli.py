"""The ``smartbrake`` command line: one verb per job.

Every verb is a function ``(argv) -> exit code`` in the module that owns the job; this
module only dispatches, sets up what library log records show (:mod:`smartbrake.logs`:
one line each, python-can's dropped), and turns a :class:`SmartbrakeError`, or an
``OSError`` on a file or folder (an output folder that cannot be made), into one line
and exit 2.
Output cut short by a closed pipe (``smartbrake -h | head -2``) ends quietly, with exit
code 141 as for a command killed by SIGPIPE.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable

from smartbrake import __version__, logs
from smartbrake.errors import SmartbrakeError

#: The exit code of output cut short by a closed pipe: 128 + SIGPIPE, as a shell reports it.
EXIT_BROKEN_PIPE = 141

#: verb -> (module, function, one-line help)
VERBS: dict[str, tuple[str, str, str]] = {
    "build": ("smartbrake.fmu_src.build", "main", "build the FMUs from fmu_src/"),
    "design": ("smartbrake.scenarios.predict", "design_main", "design the controller and write a design file"),
    "demo": ("smartbrake.demo", "main", "the showcase: build, simulate, report"),
    "simulate": ("smartbrake.master.cli", "simulate_main", "run the closed loop (controller FMU + plant FMU) once"),
    "export": ("smartbrake.master.export", "main", "write the closed loop as SSP and OSP system structures"),
    "validate": ("smartbrake.scenarios.validate_cli", "validate_main", "check scenario files without running them"),
    "run": ("smartbrake.scenarios.cli", "run_main", "run scenario files and write reports"),
    "sweep": ("smartbrake.scenarios.cli", "sweep_main", "run a scenario's parameter sweep on Dask"),
    "scenarios": ("smartbrake.scenarios.shipped_cli", "scenarios_main", "list the shipped scenario files, or copy them out"),
    "compare": ("smartbrake.scenarios.compare", "main", "emergency stops with full, soft and smart braking, compared"),
    "rig": ("smartbrake.hil.cli", "rig_main", "run the rig emulator: the plant FMU behind a CAN bus"),
    "hil": ("smartbrake.hil.cli", "hil_main", "run the controller against a rig over CAN, in real time"),
    "identify": ("smartbrake.hil.identify_cli", "identify_main", "fit the plant's parameters to a logged run"),
}


def _usage() -> str:
    lines = ["usage: smartbrake [--version] VERB [options]", "", "verbs:"]
    lines += [f"  {verb:<10} {text}" for verb, (_, _, text) in VERBS.items()]
    lines += ["", "smartbrake VERB --help shows a verb's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run one verb and return its exit code (0 ok, 1 a check failed, 2 bad input or error)."""
    # pydantic looks for plugins in every installed distribution's entry points when it builds
    # its first validator (a tenth of `smartbrake validate`'s CPU time); the commands use none.
    os.environ.setdefault("PYDANTIC_DISABLE_PLUGINS", "__all__")
    logs.configure()
    try:
        code = _dispatch(list(sys.argv[1:] if argv is None else argv))
        sys.stdout.flush()
    except BrokenPipeError:
        # The reader went away: drop what is still buffered (flushing it at exit would raise again).
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    return code


def _dispatch(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    if argv[0] in ("-V", "--version"):
        print(f"smartbrake {__version__}")
        return 0
    verb, rest = argv[0], argv[1:]
    if verb not in VERBS:
        print(f"smartbrake: unknown verb {verb!r}; one of {', '.join(VERBS)}", file=sys.stderr)
        return 2
    module, name, _ = VERBS[verb]
    try:
        func: Callable[[list[str]], int] = getattr(importlib.import_module(module), name)
    except ModuleNotFoundError as exc:
        if exc.name != module:
            raise
        print(f"smartbrake: {verb} is not available in this version", file=sys.stderr)
        return 2
    try:
        return func(rest)
    except SmartbrakeError as exc:
        print(f"smartbrake {verb}: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        raise  # the reader went away: main() ends quietly
    except OSError as exc:  # a file or folder the verb could not make, read or write (an -o under a file)
        where = f"{exc.filename}: " if exc.filename is not None else ""
        print(f"smartbrake {verb}: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"smartbrake {verb}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
