"""One HIL session for callers: the rig slot, its pacer, and (by default) the built-in emulator.

Usage::

    with open_rig(RigOptions(), 1e-3) as rig:
        result = closed_loop(rig.slot, controller_slot, 1e-3).run(
            duration, signals, params, events, pacer=rig.pacer, stream=csv)
        print(rig.health())

With ``bus=None`` the session starts the built-in emulator: in this process on a
python-can ``virtual`` bus (``transport="virtual"``; the emulator runs in a thread that
:func:`open_rig` starts and :meth:`RigSession.close` joins), or as a ``smartbrake rig``
subprocess serving socketcand on a free loopback port (``transport="socketcand"``, the
default; the subprocess exits with the session, or when its parent dies). With a
``bus`` configuration the slot talks to whatever is on that bus: a real rig, or an
emulator started elsewhere.
"""

from __future__ import annotations

import os
import select
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, Literal, Self

from smartbrake.errors import BusError, InputError
from smartbrake.hil.bus import open_bus
from smartbrake.hil.emulator import RigEmulator
from smartbrake.hil.faults import FaultSpec
from smartbrake.hil.realtime import OverrunPolicy, RealTimePacer
from smartbrake.hil.rig_slot import RigSlot

#: The plant FMU the emulator runs by default.
DEFAULT_PLANT_FMU = Path("build/fmu/HydraulicBrake.fmu")
#: How long the session waits for a ``smartbrake rig`` subprocess to listen [s].
SPAWN_TIMEOUT = 20.0


@dataclass
class RigOptions:
    """How to reach the rig, and how the built-in emulator behaves.

    Attributes
    ----------
    bus
        python-can configuration (``interface``, ``channel``, ``bitrate``, ...) of a
        rig's bus; ``None`` starts the built-in emulator.
    transport
        How to reach the built-in emulator: ``"virtual"`` (same process) or
        ``"socketcand"`` (a subprocess, over loopback TCP).
    lockstep
        Lock-step (deterministic, emulator only) instead of real time.
    plant_fmu
        The emulator's plant (default :data:`DEFAULT_PLANT_FMU`).
    plant_parameters
        Start values of the emulator's plant parameters.
    noise_seed
        Seed of the emulator's sensor noise (``None``: no noise).
    watchdog
        The emulator's command watchdog, s.
    overrun_policy
        Count overruns and stale feedback, or abort on them.
    can_log
        BLF file of every frame the master sends and receives.
    faults
        Faults injected at their times (s of run time), through EmulatorControl.
    """

    bus: Mapping[str, Any] | None = None
    transport: Literal["virtual", "socketcand"] = "socketcand"
    lockstep: bool = False
    plant_fmu: Path | None = None
    plant_parameters: Mapping[str, float | int | bool] = field(default_factory=dict)
    noise_seed: int | None = None
    watchdog: float = 0.01
    overrun_policy: OverrunPolicy = field(default_factory=OverrunPolicy)
    can_log: Path | None = None
    faults: Sequence[FaultSpec] = ()


class RigSession:
    """The rig slot, its pacer (``None`` in lock-step) and the emulator behind them.

    Made by :func:`open_rig`; a context manager whose exit calls :meth:`close`.
    """

    def __init__(self, slot: RigSlot, pacer: RealTimePacer | None, emulator: RigEmulator | None = None,
                 process: subprocess.Popen[str] | None = None, endpoint: str = "") -> None:
        self.slot = slot
        self.pacer = pacer
        self.emulator = emulator
        self.process = process
        #: Where the rig is, for messages (``virtual:...``, ``socketcand 127.0.0.1:PORT``, or the bus).
        self.endpoint = endpoint

    def health(self) -> dict[str, float | int]:
        """Link counts, loop-delay, round-trip and lateness statistics (p50/p99/max), overruns, missed periods."""
        out = self.slot.health()
        if self.pacer is not None:
            out.update(self.pacer.summary())
        else:
            out.update(wakeups=0, overruns=0, missed_periods=0)
        if self.emulator is not None:
            c = self.emulator.counts
            out.update(rig_steps=c.steps, rig_watchdog_trips=c.watchdog_trips,
                       rig_commands_invalid=c.commands_invalid)
        return out

    def close(self) -> None:
        """Stop the slot, the emulator thread or subprocess. Safe to call twice."""
        try:
            self.slot.stop()
        finally:
            emulator, self.emulator = self.emulator, None
            process, self.process = self.process, None
            try:
                if emulator is not None:
                    emulator.stop()
            finally:
                if process is not None:
                    _end_process(process)
                if self.pacer is not None:
                    self.pacer.release()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def rig_command(options: RigOptions, step: float, port: int = 0) -> list[str]:
    """The ``smartbrake rig`` command line of the built-in emulator for ``options``."""
    plant = options.plant_fmu or DEFAULT_PLANT_FMU
    cmd = [sys.executable, "-m", "smartbrake", "rig", "--port", str(port), "--step", repr(step),
           "--plant-fmu", str(plant), "--watchdog", repr(options.watchdog), "--exit-with-parent"]
    if options.lockstep:
        cmd.append("--lockstep")
    if options.noise_seed is not None:
        cmd += ["--noise-seed", str(options.noise_seed)]
    for name, value in options.plant_parameters.items():
        cmd += ["--param", f"{name}={value}"]
    return cmd


def _spawn(options: RigOptions, step: float) -> tuple[subprocess.Popen[str], int]:
    process = subprocess.Popen(rig_command(options, step), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert process.stdout is not None
    deadline = time.monotonic() + SPAWN_TIMEOUT
    line = ""
    while time.monotonic() < deadline:
        ready, _, _ = select.select([process.stdout], [], [], 0.1)
        if ready:
            line = process.stdout.readline()
            if line.startswith("listening "):
                return process, int(line.rsplit(":", 1)[1])
            if not line:
                break
        if process.poll() is not None:
            break
    err = ""
    if process.poll() is not None and process.stderr is not None:
        err = " ".join(process.stderr.read().split())[-300:]
    _end_process(process)
    raise BusError(f"the rig emulator subprocess did not start listening within {SPAWN_TIMEOUT:g} s"
                   + (f": {err}" if err else ""))


def _end_process(process: subprocess.Popen[str]) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(5.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5.0)
    for stream in (process.stdout, process.stderr):
        if stream is not None:
            stream.close()


def open_rig(options: RigOptions, step: float) -> RigSession:
    """Make the rig slot (and start the built-in emulator) for runs at communication step ``step``.

    Parameters
    ----------
    options
        Where the rig is and how it behaves.
    step
        The master's communication step in s (the emulator's period).

    Returns
    -------
    RigSession
        ``slot`` for the plant position of ``closed_loop``, ``pacer`` for ``Master.run``.

    Raises
    ------
    BusError
        A bus that cannot be opened (it is opened once and closed again to check), or
        an emulator that does not start.
    InputError
        A bad option. (Lock-step against a ``bus`` works only if an emulator in
        lock-step mode is on it, e.g. ``smartbrake rig --lockstep --interface ...``.)
    """
    if not step > 0:
        raise InputError(f"communication step must be positive, got {step}")
    if options.transport not in ("virtual", "socketcand"):
        raise InputError(f"transport {options.transport!r}: use virtual or socketcand")
    pacer = None if options.lockstep else RealTimePacer(options.overrun_policy)
    if pacer is not None:
        pacer.prepare()
    emulator: RigEmulator | None = None
    process: subprocess.Popen[str] | None = None
    if options.bus is not None:
        bus = dict(options.bus)
        open_bus(**bus).shutdown()  # a bad configuration fails here, in one line, before any run
        endpoint = str(bus)
    elif options.transport == "virtual":
        channel = f"smartbrake-rig-{os.getpid()}-{time.monotonic_ns()}"
        bus = {"interface": "virtual", "channel": channel}
        emulator = RigEmulator(options.plant_fmu or DEFAULT_PLANT_FMU, bus, step=step, lockstep=options.lockstep,
                               plant_parameters=options.plant_parameters, noise_seed=options.noise_seed,
                               watchdog=options.watchdog)
        emulator.start()
        endpoint = f"virtual:{channel}"
    else:
        process, port = _spawn(options, step)
        bus = {"interface": "socketcand", "channel": "can0", "host": "127.0.0.1", "port": port}
        endpoint = f"socketcand 127.0.0.1:{port}"
    slot = RigSlot(bus, lockstep=options.lockstep, pacer=pacer, policy=options.overrun_policy,
                   can_log=options.can_log, faults=options.faults)
    return RigSession(slot, pacer, emulator, process, endpoint)
