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

import json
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
from smartbrake.fmu_src import fmu_cache
from smartbrake.hil.bus import open_bus
from smartbrake.hil.emulator import Answer, RigEmulator
from smartbrake.hil.faults import FaultSpec
from smartbrake.hil.realtime import OverrunPolicy, RealTimePacer
from smartbrake.hil.rig_slot import RigSlot

#: How long the session waits for a ``smartbrake rig`` subprocess to listen [s]: it only bounds a
#: hang (one that exits is seen at once); a loaded machine took over 20 s to start one.
SPAWN_TIMEOUT = 120.0
#: Exit code of ``smartbrake rig`` that died by fault injection.
RIG_DIED_EXIT = 3
#: How long a rig subprocess that died by fault injection gets to exit by itself before it is terminated [s]:
#: it only bounds a hang (a loaded 2-core machine took over 5 s to let one exit, and it was then
#: reported as terminated, exit -15, not as died).
DIED_EXIT_GRACE = 60.0
#: SCHED_FIFO priority of the built-in emulator's real-time loop (the master's pacer's default).
RIG_PRIORITY = 10


@dataclass
class RigOptions:
    """How to reach the rig, and how the built-in emulator behaves.

    Attributes
    ----------
    bus
        python-can configuration (``interface``, ``channel``, ``bitrate``, ...) of a
        rig's bus; ``None`` starts the built-in emulator.
    transport
        How to reach the built-in emulator: ``"virtual"`` (same process, its own thread),
        ``"inline"`` (same process and thread, lock-step only: the master's thread runs each of
        its periods; the same frames and results as ``"virtual"``, faster) or ``"socketcand"``
        (a subprocess, over loopback TCP).
    lockstep
        Lock-step (deterministic, emulator only) instead of real time.
    answer
        Real time: the built-in emulator answers each command as it arrives
        (``"command"``) or on its own 1-period clock (``"schedule"``).
    plant_fmu
        The emulator's plant (default: from the FMU cache, :mod:`smartbrake.fmu_src.fmu_cache`).
    plant_parameters
        Start values of the emulator's plant parameters.
    noise_seed
        Seed of the emulator's sensor noise (``None``: no noise).
    noise
        Standard deviations of that noise by signal (SI), over the emulator's defaults
        (:data:`~smartbrake.hil.emulator.DEFAULT_NOISE`).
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
    transport: Literal["virtual", "inline", "socketcand"] = "socketcand"
    lockstep: bool = False
    answer: Answer = "command"
    plant_fmu: Path | None = None
    plant_parameters: Mapping[str, float | int | bool] = field(default_factory=dict)
    noise_seed: int | None = None
    noise: Mapping[str, float] = field(default_factory=dict)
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
        self._died = False
        #: The emulator's own counts (``steps``, ``watchdog_trips``, ``stalls``); a subprocess's once closed.
        self._rig_counts: dict[str, int] = {}

    def health(self) -> dict[str, float | int]:
        """Link counts, loop-delay, round-trip and lateness statistics (p50/p99/max), overruns, missed periods."""
        out = self.slot.health()
        if self.pacer is not None:
            out.update(self.pacer.summary())
        else:
            out.update(wakeups=0, overruns=0, missed_periods=0)
        if self.emulator is not None:
            c = self.emulator.counts
            self._rig_counts = {"steps": c.steps, "watchdog_trips": c.watchdog_trips, "stalls": c.stalls}
        out.update({f"rig_{name}": value for name, value in self._rig_counts.items()})
        return out

    def rig_died(self) -> bool:
        """Whether the built-in emulator ended by a ``die`` fault (thread or process); False for a bus."""
        if self.slot.rig_dead:
            return True
        if self.emulator is not None:
            return self.emulator.ended == "died"
        if self.process is not None:
            return self.process.poll() == RIG_DIED_EXIT
        return self._died

    def close(self) -> None:
        """Stop the slot, the emulator thread or subprocess. Safe to call twice."""
        self._died = self.rig_died()
        self._close()

    def _close(self) -> None:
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
                    # a rig that died by fault injection is exiting by itself (exit code 3): let it
                    # finish, so that its exit code and its own counts say what happened
                    self._rig_counts = _end_process(process, grace=DIED_EXIT_GRACE if self._died else 0.0)
                if self.pacer is not None:
                    self.pacer.release()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def rig_command(options: RigOptions, step: float, port: int = 0) -> list[str]:
    """The ``smartbrake rig`` command line of the built-in emulator for ``options``."""
    plant = options.plant_fmu or fmu_cache.fmu(fmu_cache.PLANT)
    cmd = [sys.executable, "-m", "smartbrake", "rig", "--port", str(port), "--step", repr(step),
           "--plant-fmu", str(plant), "--watchdog", repr(options.watchdog), "--exit-with-parent"]
    if options.lockstep:
        cmd.append("--lockstep")
    else:  # a real-time peer of the master: the same priority and locked memory, where permitted
        cmd += ["--priority", str(RIG_PRIORITY), "--lock-memory", "--answer", options.answer]
    if options.noise_seed is not None:
        cmd += ["--noise-seed", str(options.noise_seed)]
    for name, std in options.noise.items():
        cmd += ["--noise", f"{name}={std!r}"]
    for name, value in options.plant_parameters.items():
        cmd += ["--set", f"plant.{name}={value}"]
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
    if process.poll() is None and time.monotonic() < deadline:
        try:  # its stdout closed: it is exiting, so say why rather than blame a time-out
            process.wait(5.0)
        except subprocess.TimeoutExpired:
            pass
    code = process.poll()
    err = " ".join(process.stderr.read().split())[-300:] if code is not None and process.stderr else ""
    _end_process(process)
    what = (f"exited with code {code} before it listened" if code is not None
            else f"did not start listening within {SPAWN_TIMEOUT:g} s")
    raise BusError(f"the rig emulator subprocess {what}" + (f": {err}" if err else ""))


def _end_process(process: subprocess.Popen[str], grace: float = 0.0) -> dict[str, int]:
    """End a ``smartbrake rig`` subprocess; its own counts from its last ``counts {...}`` line (or empty).

    ``grace`` [s] is how long a process that is exiting by itself gets before it is terminated.
    """
    if grace > 0.0:
        try:
            process.wait(grace)
        except subprocess.TimeoutExpired:
            pass
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(5.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5.0)
    counts: dict[str, int] = {}
    if process.stdout is not None:
        for line in process.stdout.read().splitlines():
            if line.startswith("counts "):
                try:
                    data = json.loads(line[len("counts "):])
                except ValueError:
                    continue
                counts = {k: int(v) for k, v in data.items() if isinstance(v, int)}
    for stream in (process.stdout, process.stderr):
        if stream is not None:
            stream.close()
    return counts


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
    if options.transport not in ("virtual", "inline", "socketcand"):
        raise InputError(f"transport {options.transport!r}: use virtual, inline or socketcand")
    if options.transport == "inline" and options.bus is None and not options.lockstep:
        raise InputError("transport 'inline' runs the emulator in lock-step only")
    pacer = None if options.lockstep else RealTimePacer(options.overrun_policy)
    if pacer is not None:
        pacer.prepare()
    emulator: RigEmulator | None = None
    process: subprocess.Popen[str] | None = None
    if options.bus is not None:
        bus = dict(options.bus)
        open_bus(**bus).shutdown()  # a bad configuration fails here, in one line, before any run
        endpoint = str(bus)
    elif options.transport in ("virtual", "inline"):
        channel = f"smartbrake-rig-{os.getpid()}-{time.monotonic_ns()}"
        bus = {"interface": "virtual", "channel": channel}
        emulator = RigEmulator(options.plant_fmu or fmu_cache.fmu(fmu_cache.PLANT), bus, step=step, lockstep=options.lockstep,
                               answer=options.answer,
                               plant_parameters=options.plant_parameters, noise_seed=options.noise_seed,
                               noise=options.noise, watchdog=options.watchdog, priority=None if options.lockstep else RIG_PRIORITY,
                               lock_memory=not options.lockstep, inline=options.transport == "inline")
        emulator.start()
        endpoint = f"virtual:{channel}"
    else:
        process, port = _spawn(options, step)
        bus = {"interface": "socketcand", "channel": "can0", "host": "127.0.0.1", "port": port}
        endpoint = f"socketcand 127.0.0.1:{port}"
    slot = RigSlot(bus, lockstep=options.lockstep, pacer=pacer, policy=options.overrun_policy,
                   can_log=options.can_log, faults=options.faults, rig_watchdog=options.watchdog,
                   pump=emulator.pump if emulator is not None and options.transport == "inline" else None)
    return RigSession(slot, pacer, emulator, process, endpoint)
