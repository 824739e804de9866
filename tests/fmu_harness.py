"""Test helpers for our FMUs: a thin importer over fmpy's FMI 2.0 wrappers, a log capture,
simple fixed-step drivers, the sanitizer subprocess and the linear reference of the paper.

Nothing here reuses the FMUs' C code: the reference solutions are computed from the paper's
equations (Hansen et al., eqs. 1-6) with scipy.
"""

from __future__ import annotations

import base64
import itertools
import json
import os
import subprocess
import sys
import weakref
import zipfile
from ctypes import byref
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, ClassVar
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np
import scipy.linalg

from fmpy import calloc, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from smartbrake.tempdirs import TempFolder

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent

MPa = 1e6
OK, WARNING, DISCARD, ERROR, FATAL = range(5)


# ---------------------------------------------------------------- unpacking

#: The folders :func:`unpack` made: removed when the process exits.
_UNPACKED: list[TempFolder] = []


@cache
def unpack(fmu: str | Path) -> Path:
    """Extract an FMU once per process into a private temporary folder (removed at exit)."""
    _UNPACKED.append(folder := TempFolder("test"))
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder.path)
    return folder.path


@cache
def description(fmu: str | Path):
    return read_model_description(str(fmu))


def vr_map(fmu: str | Path) -> dict[str, tuple[int, str]]:
    """name -> (value reference, type) of every variable."""
    return {v.name: (v.valueReference, v.type) for v in description(fmu).modelVariables}


# ---------------------------------------------------------------- log capture

@dataclass
class Log:
    """Every message an FMU sent to the logger callback."""

    messages: list[tuple[int, str, str]] = field(default_factory=list)

    def __call__(self, env, instance, status, category, message):  # the C callback
        self.messages.append((int(status), (category or b"").decode(errors="replace"),
                              (message or b"").decode(errors="replace")))

    def errors(self) -> list[str]:
        """The messages of refused calls: Discard (a value outside its range), Error and Fatal."""
        return [m for s, _, m in self.messages if s >= DISCARD]

    def clear(self) -> None:
        self.messages.clear()


#: Each instance's logger by the key its callbacks pass as componentEnvironment. fmpy's native proxy
#: (it formats the variadic message) holds one Python logger per process, the last one given to it:
#: every instance gets the one dispatcher below, and the FMU hands its key back with each message.
_LOGGERS: weakref.WeakValueDictionary[int, Callable[[Any, Any, int, Any, Any], None]] = weakref.WeakValueDictionary()
_KEYS = itertools.count(1)


def _dispatch(env, instance, status, category, message) -> None:
    log = _LOGGERS.get(env or 0)
    if log is not None:
        log(env, instance, status, category, message)


_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch)


def callbacks(log: Callable[[Any, Any, int, Any, Any], None]) -> fmi2CallbackFunctions:
    """Callbacks with ``log`` (a Log, or any callable of its signature, held weakly: keep it alive)
    as this instance's logger, fmpy's calloc and free as the memory functions."""
    from fmpy.logging import addLoggerProxy

    key = next(_KEYS)
    _LOGGERS[key] = log
    cb = fmi2CallbackFunctions()
    cb.logger = _DISPATCH
    cb.componentEnvironment = key
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    addLoggerProxy(byref(cb))
    return cb


# ---------------------------------------------------------------- an instance

class Importer:
    """What an instance of either FMI version offers the tests: fmpy's low-level object
    (``fmu``), the captured log, access by name, ``initialize``, a context manager.

    A subclass names fmpy's setters and getters per variable type (``ACCESS``), creates
    ``self.fmu`` and frees it. ``kind`` is ``"CS"`` or ``"ME"``. Bad statuses raise fmpy's
    ``FMICallException``.
    """

    #: variable type -> (fmpy's setter, fmpy's getter, the Python type of a value)
    ACCESS: ClassVar[Mapping[str, tuple[str, str, type]]] = {}

    def __init__(self, fmu: str | Path, kind: str):
        self.path = Path(fmu)
        self.md = description(fmu)
        self.kind = kind
        self.vrs = vr_map(fmu)
        self.log = Log()
        self.nx = self.md.numberOfContinuousStates
        self.time = 0.0

    def _identifier(self) -> str:
        return (self.md.coSimulation if self.kind == "CS" else self.md.modelExchange).modelIdentifier

    def set(self, **values: float | int | bool) -> None:
        for name, value in values.items():
            vr, t = self.vrs[name]
            setter, _, cast = self.ACCESS[t]
            getattr(self.fmu, setter)([vr], [cast(value)])

    def get(self, *names: str) -> list[float]:
        out = []
        for name in names:
            vr, t = self.vrs[name]
            out.append(getattr(self.fmu, self.ACCESS[t][1])([vr])[0])
        return out

    def _free_instance(self) -> None:
        raise NotImplementedError

    def free(self) -> None:
        if self.fmu.component is not None:
            self._free_instance()
            self.fmu.component = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.free()


class Instance(Importer):
    """One FMI 2.0 instance (fmpy's FMU2Slave or FMU2Model)."""

    ACCESS: ClassVar[Mapping[str, tuple[str, str, type]]] = {
        "Real": ("setReal", "getReal", float), "Integer": ("setInteger", "getInteger", int),
        "Boolean": ("setBoolean", "getBoolean", bool)}

    def __init__(self, fmu: str | Path, kind: str = "CS", name: str = "inst", guid: str | None = None,
                 logging_on: bool = False):
        super().__init__(fmu, kind)
        self._cb = callbacks(self.log)
        cls = FMU2Slave if kind == "CS" else FMU2Model
        self.fmu = cls(guid=guid or self.md.guid, unzipDirectory=str(unpack(fmu)), modelIdentifier=self._identifier(),
                       instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=logging_on)

    def initialize(self, start: float = 0.0, **params: float | int | bool) -> None:
        self.fmu.setupExperiment(startTime=start)
        self.set(**params)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.time = start
        if self.kind == "ME":
            self.fmu.enterContinuousTimeMode()

    def _free_instance(self) -> None:
        self.fmu.fmi2FreeInstance(self.fmu.component)


def status_of(call, *args) -> int:
    """The FMI status of one call of fmpy's wrapper (0 when it did not raise)."""
    try:
        call(*args)
    except FMICallException as exc:
        return exc.status
    return OK


# ---------------------------------------------------------------- drivers

Schedule = Sequence[tuple[float, Mapping[str, float]]]


def cs_run(inst: Instance, t_end: float, h: float, outputs: Sequence[str],
           schedule: Schedule = ()) -> dict[str, np.ndarray]:
    """Step a CS instance from its time to ``t_end`` with step ``h``; apply ``schedule``
    (time, {input: value}) at the first communication point at or after each time.
    Returns the outputs at every communication point, the start included."""
    n = int(round((t_end - inst.time) / h))
    pending = sorted(schedule, key=lambda e: e[0])
    t0 = inst.time
    times, rows = [], []
    for k in range(n + 1):
        t = t0 + k * h
        while pending and pending[0][0] <= t + 1e-12:
            inst.set(**pending.pop(0)[1])
        times.append(t)
        rows.append(inst.get(*outputs))
        if k < n:
            inst.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
    inst.time = t0 + n * h
    data = np.array(rows)
    res = {"time": np.array(times)}
    res.update({name: data[:, j] for j, name in enumerate(outputs)})
    return res


#: cs_run in a new process, from a fresh instance set to a serialized state (stdin, base64);
#: the outputs go back as float.hex, so the comparison is exact.
_REPLAY = r"""
import base64, json, sys
from fmu_harness import Instance, cs_run
fmu, t, t_end, h, outputs = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]), sys.argv[5]
with Instance(fmu, "CS", name="fresh") as inst:
    state = inst.fmu.deSerializeFMUstate(base64.b64decode(sys.stdin.read()))
    inst.fmu.setFMUstate(state)
    inst.time = t
    r = cs_run(inst, t_end, h, json.loads(outputs))
    inst.fmu.freeFMUstate(state)
print(json.dumps({k: [float(x).hex() for x in v] for k, v in r.items()}))
"""


def replay_in_fresh_process(fmu: str | Path, blob: bytes, t: float, t_end: float, h: float,
                            outputs: Sequence[str]) -> dict[str, np.ndarray]:
    """``cs_run(inst, t_end, h, outputs)`` of a fresh instance in another process, set to the
    serialized FMU state ``blob`` taken at time ``t``: what the state carries, and nothing else."""
    proc = run_python(["-c", _REPLAY, str(fmu), repr(t), repr(t_end), repr(h), json.dumps(list(outputs))],
                      input=base64.b64encode(blob).decode())
    assert proc.returncode == 0, proc.stderr[-3000:]
    return {k: np.array([float.fromhex(x) for x in v]) for k, v in json.loads(proc.stdout).items()}


def me_euler_run(inst: Instance, t_end: float, h: float, outputs: Sequence[str],
                 schedule: Schedule = ()) -> dict[str, np.ndarray]:
    """A deterministic forward-Euler ME driver with time events (for exact-replay tests):
    inputs of ``schedule`` are set in event mode, the FMU's time events are hit exactly."""
    from fmpy.fmi2 import fmi2EventInfo

    fmu = inst.fmu
    pending = sorted(schedule, key=lambda e: e[0])
    x = np.zeros(inst.nx)
    dx = np.zeros(inst.nx)
    from ctypes import c_double
    xb = (c_double * inst.nx)()
    dxb = (c_double * inst.nx)()
    t = inst.time
    times, rows = [t], [inst.get(*outputs)]
    next_event = getattr(inst, "_next_event", np.inf)

    def event_mode():
        nonlocal next_event
        fmu.enterEventMode()
        while pending and pending[0][0] <= t + 1e-12:
            inst.set(**pending.pop(0)[1])
        info = fmi2EventInfo()
        info.newDiscreteStatesNeeded = 1
        while info.newDiscreteStatesNeeded:
            fmu.fmi2NewDiscreteStates(fmu.component, byref(info))
        next_event = info.nextEventTime if info.nextEventTimeDefined else np.inf
        fmu.enterContinuousTimeMode()

    n_grid = int(round((t_end - t) / h))
    t0 = t
    for k in range(1, n_grid + 1):
        t_target = t0 + k * h
        while True:
            t_stop = t_target
            sched = pending[0][0] if pending else np.inf
            t_ev = min(next_event, sched)
            if t_ev < t_stop - 1e-12:
                t_stop = t_ev
            fmu.fmi2GetContinuousStates(fmu.component, xb, inst.nx)
            fmu.fmi2GetDerivatives(fmu.component, dxb, inst.nx)
            x[:] = xb
            dx[:] = dxb
            x = x + (t_stop - t) * dx
            xb[:] = x
            t = t_stop
            fmu.setTime(t)
            fmu.fmi2SetContinuousStates(fmu.component, xb, inst.nx)
            fmu.completedIntegratorStep()
            if abs(t - min(next_event, sched)) <= 1e-12:
                event_mode()
            if t >= t_target - 1e-12:
                break
        times.append(t)
        rows.append(inst.get(*outputs))
    inst.time = t
    inst._next_event = next_event
    data = np.array(rows)
    res = {"time": np.array(times)}
    res.update({name: data[:, j] for j, name in enumerate(outputs)})
    return res


# ---------------------------------------------------------------- the paper's linear model

@dataclass(frozen=True)
class Linear:
    """Eqs. (1)-(2) of the paper with x = [p_c, p_o] in Pa, u = u_v - u_zero in V,
    w = [w1 (V), w2 (Pa)]."""

    k_pc: float = 40.0
    k_po: float = 70.0
    k_dc: float = 0.35e6

    @property
    def A(self) -> np.ndarray:
        return np.array([[-self.k_pc, self.k_pc], [self.k_pc, -self.k_pc - self.k_po]])

    @property
    def Bu(self) -> np.ndarray:
        return np.array([0.0, self.k_po * self.k_dc])

    @property
    def Bw2(self) -> np.ndarray:
        return np.array([self.k_pc, 0.0])

    def zoh_step(self, x0: np.ndarray, u: float, dt: float) -> np.ndarray:
        """x(dt) from x0 under a constant u, exactly: expm of the augmented [[A, B], [0, 0]]."""
        M = np.zeros((3, 3))
        M[:2, :2] = self.A
        M[:2, 2] = self.Bu
        E = scipy.linalg.expm(M * dt)
        return E[:2, :2] @ x0 + E[:2, 2] * u

    def step_response(self, t: np.ndarray, u0: float, u1: float, t_step: float, dead_time: float) -> np.ndarray:
        """[p_c, p_o] at times t: at rest under u0, the command u1 from t_step, acting after the dead time."""
        x_rest = np.array([self.k_dc * u0, self.k_dc * u0])
        t_act = t_step + dead_time
        out = np.empty((len(t), 2))
        for i, ti in enumerate(t):
            out[i] = x_rest if ti <= t_act else self.zoh_step(x_rest, u1, ti - t_act)
        return out

    def w2_gain(self, omega: float) -> complex:
        """G(j omega) from w2 (at the caliper, eq. 1) to p_c."""
        G = np.linalg.solve(1j * omega * np.eye(2) - self.A, self.Bw2)
        return complex(G[0])


# ---------------------------------------------------------------- sanitizer subprocess

def sanitizer_env(extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment that runs Python with an ASan+UBSan FMU loaded."""
    libasan = subprocess.run(["gcc", "-print-file-name=libasan.so"], capture_output=True, text=True,
                             check=True).stdout.strip()
    # libstdc++ right after libasan: otherwise ASan's __cxa_throw interceptor finds no real
    # __cxa_throw and aborts when any C++ extension (matplotlib's ft2font) throws
    libstdcxx = subprocess.run(["gcc", "-print-file-name=libstdc++.so.6"], capture_output=True, text=True,
                               check=True).stdout.strip()
    env = dict(os.environ)
    env.update({
        "LD_PRELOAD": " ".join(p for p in (libasan, libstdcxx) if os.path.isabs(p)),
        "ASAN_OPTIONS": "detect_leaks=0",
        "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1",
        "PYTHONPATH": os.pathsep.join([str(TESTS), env.get("PYTHONPATH", "")]).rstrip(os.pathsep),
    })
    env.update(extra or {})
    return env


SANITIZER_MARKS = ("ERROR: AddressSanitizer", "runtime error", "ERROR: LeakSanitizer",
                   "UndefinedBehaviorSanitizer")


def sanitizer_reports(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if any(m in line for m in SANITIZER_MARKS)]


def run_python(args: Iterable[str], sanitized: bool = False, timeout: float = 300,
               env: Mapping[str, str] | None = None, cwd: Path | None = None,
               input: str | None = None) -> subprocess.CompletedProcess:
    e = sanitizer_env(env) if sanitized else {**os.environ,
                                              "PYTHONPATH": str(TESTS), **(env or {})}
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=e,
                          timeout=timeout, cwd=cwd or REPO, input=input)


def dump(obj) -> str:
    return json.dumps(obj)
