"""A fuzz driver for any of our FMI 2.0 FMUs: random call sequences with random values.

One module, two users: the hypothesis test (tests/test_plant_sanitized.py, a short CI budget)
and ``benchmarks/fuzz_fmu.py`` (10^5 seeded sequences). The FMU is described by its
modelDescription.xml only, so the driver works for HydraulicBrake (ME + CS) and for
BrakeController (CS only) alike.

A sequence is a JSON-serializable list of operations ``[name, *args]``, drawn through a
small ``Chooser`` (a seeded ``random.Random`` or hypothesis' ``data.draw``). It is executed
through fmpy's typed ctypes wrappers with valid pointers only: the FMU's job is to survive
bad *values* and bad *call order*, not bad pointers. Every call's status is accepted; what
counts as a problem is a crash, a sanitizer report (the caller runs the sanitizer build in a
subprocess), or a Python error of the driver.

Command line (run it in a subprocess with the sanitizer environment of fmu_harness):

    python fmu_fuzz.py run FMU --count N --seed S     # generate and execute, print a summary
    python fmu_fuzz.py worker FMU                      # execute JSON sequences read line by line

A sequence running longer than SEQUENCE_TIMEOUT counts as a hang: the process exits 1.
"""

from __future__ import annotations

import argparse
import ctypes
import faulthandler
import json
import math
import random
import sys
import zipfile
from ctypes import byref, c_double, c_int, c_size_t, c_uint
from pathlib import Path
from typing import Any, Protocol
from collections.abc import Sequence

SPECIAL = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 5e-324, 1e-300, -1.0, 1e9, -1e9]
STEP_SIZES = [1e-3] * 8 + [1e-4, 0.013, 0.05, 0.5, 2.0, 1e-12, 0.0, -1e-3, math.nan, math.inf, 1e12, 5e-324]
LOG_CATEGORIES = ["logStatusError", "logStatusDiscard", "logStatusWarning", "logEvents", "logCalls", "nonsense", ""]
OPS_ME = ["setTime", "setX", "getX", "getDer", "getNominals", "getZ", "enterEvent", "newDiscrete",
          "enterCT", "completed"]
OPS_CS = ["doStep"] * 6 + ["status", "cancelStep", "inputDerivatives", "outputDerivatives"]
OPS_COMMON = ["setReal", "setReal", "setReal", "setInteger", "setBoolean", "getReal", "getInteger",
              "getBoolean", "getString", "setString", "setup", "enterInit", "exitInit", "exitInit", "terminate",
              "reset", "getState", "setState", "freeState", "serialize", "deserialize", "dirDer", "debugLogging",
              "instantiate", "reinit", "reinit", "reinit"]


class Chooser(Protocol):
    def integer(self, lo: int, hi: int) -> int: ...
    def pick(self, items: Sequence[Any]) -> Any: ...
    def real(self, lo: float, hi: float) -> float: ...


class RandomChooser:
    """Choices from a seeded random generator."""

    def __init__(self, seed: int):
        self.rng = random.Random(seed)

    def integer(self, lo: int, hi: int) -> int:
        return self.rng.randint(lo, hi)

    def pick(self, items: Sequence[Any]) -> Any:
        return items[self.rng.randrange(len(items))]

    def real(self, lo: float, hi: float) -> float:
        return self.rng.uniform(lo, hi)


class HypothesisChooser:
    """Choices drawn from hypothesis' ``data`` object, so failing sequences shrink."""

    def __init__(self, data: Any):
        from hypothesis import strategies as st

        self.data, self.st = data, st

    def integer(self, lo: int, hi: int) -> int:
        return self.data.draw(self.st.integers(lo, hi))

    def pick(self, items: Sequence[Any]) -> Any:
        return items[self.data.draw(self.st.integers(0, len(items) - 1))]

    def real(self, lo: float, hi: float) -> float:
        return self.data.draw(self.st.floats(lo, hi))


# ---------------------------------------------------------------- what the FMU looks like

class Shape:
    """The facts of one FMU that the generator needs (from modelDescription.xml only)."""

    def __init__(self, fmu: str | Path):
        from fmpy import read_model_description

        md = read_model_description(str(fmu))
        self.guid = md.guid
        self.kinds = [k for k, present in (("ME", md.modelExchange), ("CS", md.coSimulation)) if present]
        self.identifier = {"ME": md.modelExchange.modelIdentifier if md.modelExchange else None,
                           "CS": md.coSimulation.modelIdentifier if md.coSimulation else None}
        self.nx = md.numberOfContinuousStates
        self.nz = md.numberOfEventIndicators
        self.vars = {t: [v for v in md.modelVariables if v.type == t] for t in ("Real", "Integer", "Boolean")}
        self.settable = {t: [v for v in vs if v.causality in ("parameter", "input")] for t, vs in self.vars.items()}
        self.all_vrs = [v.valueReference for v in md.modelVariables]
        self.max_vr = max(self.all_vrs, default=0)

    def value_for(self, ch: Chooser, var: Any) -> float:
        """A value for one variable: mostly sensible, sometimes in range, sometimes hostile."""
        kind = ch.integer(0, 19)
        lo = float(var.min) if var.min is not None else -1e3
        hi = float(var.max) if var.max is not None else 1e3
        if kind <= 3 and var.start is not None:
            start = float(var.start) if not isinstance(var.start, str) else 0.0
            return start if kind == 0 else start * ch.pick([0.5, 1.1, 2.0, -1.0])
        if kind <= 17:
            return ch.real(max(lo, -1e12), min(hi, 1e12))
        return ch.pick(SPECIAL)

    def vrs(self, ch: Chooser, type_: str, settable: bool = False) -> tuple[list[int], list[Any]]:
        """Value references (mostly of the type, sometimes any or out of range) and the variables."""
        own = self.vars[type_]
        n = ch.integer(0, 4)
        vrs, picked = [], []
        for _ in range(n):
            mode = ch.integer(0, 29)
            if settable and self.settable[type_] and mode < 22:
                v = ch.pick(self.settable[type_])
                vrs.append(v.valueReference)
                picked.append(v)
            elif own and mode < 27:
                v = ch.pick(own)
                vrs.append(v.valueReference)
                picked.append(v)
            elif mode < 29:
                vrs.append(ch.pick(self.all_vrs) if self.all_vrs else 0)
                picked.append(None)
            else:
                vrs.append(ch.pick([self.max_vr + 1, 2**31, 2**32 - 1, 10**6]))
                picked.append(None)
        return vrs, picked


def draw_sequence(shape: Shape, ch: Chooser, max_len: int = 40) -> list[list[Any]]:
    """One random call sequence; it starts with an instantiation (of a random interface)."""
    kind = ch.pick(shape.kinds)
    ops: list[list[Any]] = [["instantiate", kind, ch.integer(0, 1), ch.integer(0, 12) == 0]]
    # a sane prefix half of the time, so that deep states are reached often
    if ch.integer(0, 1):
        ops += [["setup", 1, 1e-6, 0.0, 0, 0.0], ["enterInit"], ["exitInit"]]
        if kind == "ME":
            ops.append(["enterCT"])
    n = ch.integer(0, max_len)
    specific = OPS_ME if kind == "ME" else OPS_CS
    for _ in range(n):
        name = ch.pick(OPS_COMMON + specific * 3)
        if name in ("setReal", "setInteger", "setBoolean"):
            t = {"setReal": "Real", "setInteger": "Integer", "setBoolean": "Boolean"}[name]
            vrs, picked = shape.vrs(ch, t, settable=True)
            if t == "Real":
                vals = [shape.value_for(ch, v) if v is not None else ch.pick(SPECIAL) for v in picked]
            elif t == "Integer":
                vals = [ch.integer(-3, 5) if ch.integer(0, 3) else ch.pick([2**31 - 1, -2**31]) for _ in vrs]
            else:
                vals = [ch.pick([0, 1, 2, -1]) for _ in vrs]
            ops.append([name, vrs, vals])
        elif name in ("getReal", "getInteger", "getBoolean", "getString", "setString"):
            vrs, _ = shape.vrs(ch, {"getReal": "Real", "getInteger": "Integer"}.get(name, "Boolean"))
            ops.append([name, vrs])
        elif name == "doStep":
            ops.append([name, ch.pick(["now"] * 12 + [0.0, -1.0, 1e300, math.nan, "now+"]),
                        ch.pick(STEP_SIZES), ch.integer(0, 1)])
        elif name == "setup":
            ops.append([name, ch.integer(0, 1), ch.pick([1e-6, 0.0, -1.0, math.nan]),
                        ch.pick([0.0, 0.0, 1.0, -5.0, math.nan, math.inf, 1e300]), ch.integer(0, 1),
                        ch.pick([10.0, 0.0, -1.0, math.nan, math.inf])])
        elif name == "setTime":
            ops.append([name, ch.pick(["now+"] * 8 + [0.0, -1.0, 1e6, math.nan, math.inf, 1e300])])
        elif name == "setX":
            n_x = shape.nx if ch.integer(0, 5) else ch.integer(0, shape.nx + 2)
            ops.append([name, n_x, [ch.pick(SPECIAL) if ch.integer(0, 15) == 0 else ch.real(-1e7, 1e7)
                                    for _ in range(n_x)]])
        elif name in ("getX", "getDer", "getNominals"):
            ops.append([name, shape.nx if ch.integer(0, 5) else ch.integer(0, shape.nx + 2)])
        elif name == "getZ":
            ops.append([name, shape.nz if ch.integer(0, 3) else ch.integer(0, 3)])
        elif name in ("getState", "setState", "freeState", "serialize"):
            ops.append([name, ch.integer(0, 2)])
        elif name == "deserialize":
            ops.append([name, ch.integer(0, 2), ch.pick(["intact", "intact", "flip", "truncate", "random",
                                                          "empty", "header"]), ch.integer(0, 10**6)])
        elif name == "dirDer":
            unk, _ = shape.vrs(ch, "Real")
            kn, _ = shape.vrs(ch, "Real")
            ops.append([name, unk, kn, [ch.pick(SPECIAL) if ch.integer(0, 5) == 0 else ch.real(-10, 10)
                                        for _ in kn]])
        elif name == "status":
            ops.append([name, ch.pick(["status", "real", "integer", "boolean", "string"]), ch.integer(-1, 4)])
        elif name == "debugLogging":
            ops.append([name, ch.integer(0, 1), [ch.pick(LOG_CATEGORIES) for _ in range(ch.integer(0, 3))]])
        elif name == "instantiate":
            ops.append([name, ch.pick(["ME", "CS"]), ch.integer(0, 1), ch.integer(0, 8) == 0])
        elif name == "reinit":  # back to a running instance, so deep states stay reachable
            ops += [["reset"], ["setup", 1, 1e-6, 0.0, 0, 0.0]]
            for _ in range(ch.integer(0, 3)):
                vrs, picked = shape.vrs(ch, "Real", settable=True)
                ops.append(["setReal", vrs, [shape.value_for(ch, v) if v else 0.0 for v in picked]])
            ops += [["enterInit"], ["exitInit"]] + ([["enterCT"]] if kind == "ME" else [])
        elif name in ("inputDerivatives", "outputDerivatives"):
            vrs, _ = shape.vrs(ch, "Real")
            ops.append([name, vrs, [ch.integer(-1, 3) for _ in vrs]])
        else:
            ops.append([name])
    return ops


# ---------------------------------------------------------------- execution

class Executor:
    """Runs sequences against one FMU; the libraries are loaded once per process."""

    def __init__(self, fmu: str | Path):
        from fmpy.fmi2 import FMU2Model, FMU2Slave

        from smartbrake.tempdirs import TempFolder

        self.shape = Shape(fmu)
        self._unzipped = TempFolder("fuzz")  # removed with the executor, or at exit
        self.dir = self._unzipped.path
        with zipfile.ZipFile(fmu) as z:
            z.extractall(self.dir)
        self.messages = 0
        self.libs = {}
        for kind, cls in (("ME", FMU2Model), ("CS", FMU2Slave)):
            ident = self.shape.identifier[kind]
            if ident:
                self.libs[kind] = cls(guid=self.shape.guid, unzipDirectory=str(self.dir), modelIdentifier=ident,
                                      instanceName="fuzz")
        self.cb = self._callbacks()

    def _callbacks(self):
        from fmu_harness import callbacks

        def logger(env, name, status, category, message):
            self.messages += 1
            if message is not None:
                message.decode(errors="replace")

        self._logger_ref = logger
        return callbacks(logger)

    def run(self, ops: list[list[Any]]) -> None:
        """Execute one sequence; FMI error statuses are expected and ignored."""
        from fmpy.fmi1 import FMICallException

        self.fmu = None
        self.c = None
        self.kind = None
        self.time = 0.0
        self.states: dict[int, ctypes.c_void_p] = {}
        self.blobs: dict[int, bytes] = {}
        try:
            for op in ops:
                try:
                    self._op(op)
                except FMICallException:
                    pass
        finally:
            self._free()

    def _free(self) -> None:
        if self.c:
            for s in self.states.values():
                if s:
                    self.fmu.fmi2FreeFMUstate(self.c, byref(s))
            self.fmu.fmi2FreeInstance(self.c)
        self.c = None
        self.states.clear()

    # the operations -------------------------------------------------------------------
    def _op(self, op: list[Any]) -> None:  # one dispatcher, flat on purpose
        name, args = op[0], op[1:]
        if name == "instantiate":
            kind, logging_on, wrong_guid = args
            self._free()
            if kind not in self.libs:
                # the interface is missing: instantiate through the other library with its type code
                other = next(iter(self.libs.values()))
                c = other.fmi2Instantiate(b"fuzz", 0 if kind == "ME" else 1, self.shape.guid.encode(), b"",
                                          byref(self.cb), 0, logging_on)
                if c:
                    other.fmi2FreeInstance(c)
                return
            self.fmu, self.kind = self.libs[kind], kind
            guid = b"{wrong}" if wrong_guid else self.shape.guid.encode()
            self.c = self.fmu.fmi2Instantiate(b"fuzz", 0 if kind == "ME" else 1, guid, b"", byref(self.cb), 0,
                                              logging_on)
            self.time = 0.0
            return
        if not self.c:
            return
        f, c = _Bound(self), self.c
        if name in ("setReal", "setInteger", "setBoolean"):
            vrs, vals = args
            ctype = {"setReal": c_double, "setInteger": c_int, "setBoolean": c_int}[name]
            conv = float if name == "setReal" else int
            getattr(f, "fmi2" + name[0].upper() + name[1:])(c, (c_uint * len(vrs))(*vrs), len(vrs),
                                                              (ctype * len(vrs))(*[conv(v) for v in vals]))
        elif name in ("getReal", "getInteger", "getBoolean"):
            (vrs,) = args
            ctype = c_double if name == "getReal" else c_int
            getattr(f, "fmi2" + name[0].upper() + name[1:])(c, (c_uint * len(vrs))(*vrs), len(vrs),
                                                              (ctype * max(len(vrs), 1))())
        elif name == "getString":
            (vrs,) = args
            f.fmi2GetString(c, (c_uint * len(vrs))(*vrs), len(vrs), (ctypes.c_char_p * max(len(vrs), 1))())
        elif name == "setString":
            (vrs,) = args
            f.fmi2SetString(c, (c_uint * len(vrs))(*vrs), len(vrs),
                            (ctypes.c_char_p * max(len(vrs), 1))(*([b"x"] * len(vrs))))
        elif name == "setup":
            tol_def, tol, start, stop_def, stop = args
            f.fmi2SetupExperiment(c, tol_def, tol, start, stop_def, stop)
            if math.isfinite(start):
                self.time = start
        elif name == "enterInit":
            f.fmi2EnterInitializationMode(c)
        elif name == "exitInit":
            f.fmi2ExitInitializationMode(c)
        elif name == "terminate":
            f.fmi2Terminate(c)
        elif name == "reset":
            f.fmi2Reset(c)
            self.time = 0.0
        elif name == "doStep":
            t, h, no_set = args
            if t == "now":
                t = self.time
            elif t == "now+":
                t = self.time + 1e-6
            f.fmi2DoStep(c, t, h, no_set)
            self.time = t + h
        elif name == "status":
            which, kind = args
            if which in ("status", "integer"):
                out = c_int()
            elif which == "real":
                out = c_double()
            elif which == "boolean":
                out = c_int()
            else:
                out = ctypes.c_char_p()
            getattr(f, {"status": "fmi2GetStatus", "real": "fmi2GetRealStatus", "integer": "fmi2GetIntegerStatus",
                        "boolean": "fmi2GetBooleanStatus", "string": "fmi2GetStringStatus"}[which])(c, kind, byref(out))
        elif name == "cancelStep":
            f.fmi2CancelStep(c)
        elif name in ("inputDerivatives", "outputDerivatives"):
            vrs, orders = args
            n = len(vrs)
            fn = f.fmi2SetRealInputDerivatives if name == "inputDerivatives" else f.fmi2GetRealOutputDerivatives
            fn(c, (c_uint * n)(*vrs), n, (c_int * max(n, 1))(*orders), (c_double * max(n, 1))())
        elif name == "setTime":
            (t,) = args
            if t == "now+":
                t = self.time + 1e-3
            f.fmi2SetTime(c, t)
            if isinstance(t, float) and math.isfinite(t):
                self.time = t
        elif name == "setX":
            n, xs = args
            f.fmi2SetContinuousStates(c, (c_double * max(n, 1))(*xs), n)
        elif name in ("getX", "getDer", "getNominals"):
            (n,) = args
            fn = {"getX": f.fmi2GetContinuousStates, "getDer": f.fmi2GetDerivatives,
                  "getNominals": f.fmi2GetNominalsOfContinuousStates}[name]
            fn(c, (c_double * max(n, 1))(), n)
        elif name == "getZ":
            (n,) = args
            f.fmi2GetEventIndicators(c, (c_double * max(n, 1))(), n)
        elif name == "enterEvent":
            f.fmi2EnterEventMode(c)
        elif name == "newDiscrete":
            from fmpy.fmi2 import fmi2EventInfo

            f.fmi2NewDiscreteStates(c, byref(fmi2EventInfo()))
        elif name == "enterCT":
            f.fmi2EnterContinuousTimeMode(c)
        elif name == "completed":
            a, b = c_int(), c_int()
            f.fmi2CompletedIntegratorStep(c, 1, byref(a), byref(b))
        elif name == "getState":
            (slot,) = args
            s = self.states.setdefault(slot, ctypes.c_void_p())
            f.fmi2GetFMUstate(c, byref(s))
        elif name == "setState":
            (slot,) = args
            if self.states.get(slot):
                f.fmi2SetFMUstate(c, self.states[slot])
        elif name == "freeState":
            (slot,) = args
            if slot in self.states:
                s = self.states.pop(slot)
                f.fmi2FreeFMUstate(c, byref(s))
        elif name == "serialize":
            (slot,) = args
            s = self.states.get(slot)
            if s:
                size = c_size_t()
                f.fmi2SerializedFMUstateSize(c, s, byref(size))
                n = size.value
                if n > 10**7:
                    raise RuntimeError(f"serialized size {n} is implausible")
                small = n > 0 and slot == 2  # sometimes claim a smaller buffer than needed
                buf = ctypes.create_string_buffer(n if n else 1)
                f.fmi2SerializeFMUstate(c, s, buf, n - 1 if small else n)
                self.blobs[slot] = buf.raw[:n]
        elif name == "deserialize":
            slot, how, salt = args
            blob = self.blobs.get(slot, b"")
            rng = random.Random(salt)
            if how == "flip" and blob:
                b = bytearray(blob)
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
                blob = bytes(b)
            elif how == "truncate":
                blob = blob[: rng.randrange(len(blob) + 1)] if blob else b""
            elif how == "random":
                blob = bytes(rng.randrange(256) for _ in range(rng.choice([0, 1, 16, 64, len(blob) or 8])))
            elif how == "empty":
                blob = b""
            elif how == "header":
                blob = blob[:32] + bytes(rng.randrange(256) for _ in range(max(len(blob) - 32, 0)))
            s = self.states.setdefault(slot, ctypes.c_void_p())
            buf = ctypes.create_string_buffer(blob, max(len(blob), 1))
            f.fmi2DeSerializeFMUstate(c, buf, len(blob), byref(s))
        elif name == "dirDer":
            unk, kn, dv = args
            f.fmi2GetDirectionalDerivative(c, (c_uint * len(unk))(*unk), len(unk), (c_uint * len(kn))(*kn), len(kn),
                                           (c_double * max(len(kn), 1))(*dv), (c_double * max(len(unk), 1))())
        elif name == "debugLogging":
            on, cats = args
            arr = (ctypes.c_char_p * max(len(cats), 1))(*[x.encode() for x in cats])
            f.fmi2SetDebugLogging(c, on, len(cats), arr)
        else:
            raise ValueError(f"unknown fuzz operation {name!r}")


class _Bound:
    """The current instance's library functions, including those of the other interface when
    both interfaces live in the same binary (an ME call on a CS instance is a legal bad call)."""

    def __init__(self, ex: Executor):
        self.ex = ex

    def __getattr__(self, name: str):
        own = self.ex.fmu
        if hasattr(own, name):
            return getattr(own, name)
        for lib in self.ex.libs.values():
            if lib.modelIdentifier == own.modelIdentifier and hasattr(lib, name):
                return getattr(lib, name)
        return lambda *args: None  # not in this binary: nothing to call


# ---------------------------------------------------------------- command line

#: a sequence that runs longer than this is a hang: the process dumps its stack and exits 1
SEQUENCE_TIMEOUT = 20.0


def _guarded(ex: Executor, ops: list[list[Any]]) -> None:
    faulthandler.dump_traceback_later(SEQUENCE_TIMEOUT, exit=True)
    try:
        ex.run(ops)
    finally:
        faulthandler.cancel_dump_traceback_later()


def _worker(fmu: str) -> int:
    ex = Executor(fmu)
    out = sys.stdout
    out.write("ready\n")
    out.flush()
    for line in sys.stdin:
        _guarded(ex, json.loads(line))
        out.write("ok\n")
        out.flush()
    return 0


def _run(fmu: str, count: int, seed: int, start: int, max_len: int) -> int:
    """Generate and execute sequences seed*1e6+start ..; print one JSON summary line."""
    ex = Executor(fmu)
    driver_errors = []
    for k in range(start, count):
        sub = seed * 1_000_003 + k
        ops = draw_sequence(ex.shape, RandomChooser(sub), max_len)
        sys.stderr.write(f"#seq {k}\n")  # the parent finds a crashing or hanging sequence by it
        sys.stderr.flush()
        try:
            _guarded(ex, ops)
        except Exception as exc:  # a driver problem, not an FMU crash: report and go on
            driver_errors.append({"sequence": k, "error": repr(exc), "ops": ops})
    print(json.dumps({"count": count - start, "messages": ex.messages, "driver_errors": driver_errors[:10],
                      "n_driver_errors": len(driver_errors)}))
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("fmu")
    r.add_argument("--count", type=int, default=1000)
    r.add_argument("--start", type=int, default=0)
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--max-len", type=int, default=40)
    w = sub.add_parser("worker")
    w.add_argument("fmu")
    a = p.parse_args(argv)
    if a.cmd == "worker":
        return _worker(a.fmu)
    return _run(a.fmu, a.count, a.seed, a.start, a.max_len)


if __name__ == "__main__":
    sys.exit(main())
