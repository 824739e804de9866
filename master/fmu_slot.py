"""An FMI 2.0 Co-Simulation FMU in a slot of the master.

Lifecycle calls go through fmpy's ``FMU2Slave``. The step path (set inputs, do step, get
outputs) calls the FMU's C functions directly through ctypes with value-reference and
value arrays built once in :meth:`FMUSlot.start`, so nothing is looked up or allocated
per step.
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
import weakref
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import fmpy
import numpy as np
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)

from smartbrake.errors import FMUError
from smartbrake.master.fmu_check import CheckedFMU, check_fmu
from smartbrake.master.slot import EventValue, ParameterValue

if TYPE_CHECKING:
    from smartbrake.master.fast_loop import LoopSlot

_STATUS = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
_libc = ctypes.CDLL(None)
_libc.calloc.restype = ctypes.c_void_p
_libc.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
_libc.free.argtypes = [ctypes.c_void_p]
_calloc = fmi2CallbackAllocateMemoryTYPE(lambda n, size: _libc.calloc(n, size))
_free = fmi2CallbackFreeMemoryTYPE(lambda p: _libc.free(p))

_c_double_p = ctypes.POINTER(ctypes.c_double)
_c_uint_p = ctypes.POINTER(ctypes.c_uint)


class FMUSlot:
    """One FMU instance, stepped by the master.

    Parameters
    ----------
    fmu
        The FMU, already checked against its slot's contract (:func:`check_fmu`), or a path
        together with ``contract``.
    name
        The slot's name (``"plant"``, ``"controller"``): the prefix of its result columns.
    input_names, output_names
        The Real variables set before and read after every step, in this order.
    contract
        With a path for ``fmu``: the variables the slot needs (name -> causality).
    """

    def __init__(self, fmu: CheckedFMU | str | Path, name: str, input_names: Sequence[str],
                 output_names: Sequence[str], contract: Mapping[str, str] | None = None) -> None:
        if not isinstance(fmu, CheckedFMU):
            contract = contract or {**{n: "input" for n in input_names}, **{n: "output" for n in output_names}}
            fmu = check_fmu(fmu, contract, name)
        self.fmu = fmu
        self.name = name
        self.input_names = tuple(input_names)
        self.output_names = tuple(output_names)
        for n in (*self.input_names, *self.output_names):
            if n not in fmu.variables:
                raise FMUError(f"{fmu.path} ({name} slot): missing variable {n!r}")
        self.units = {n: _unit(fmu.variables[n]) for n in self.output_names}
        self.input_units = {n: _unit(fmu.variables[n]) for n in self.input_names}
        self._input_starts = [float(fmu.variables[n].start or 0.0) for n in self.input_names]
        self.messages: deque[str] = deque(maxlen=200)
        self._slave: FMU2Slave | None = None
        self._unzip: str | None = None
        self._in = np.zeros(len(self.input_names))
        self._out = np.zeros(len(self.output_names))
        self._in_vr = (ctypes.c_uint * len(self.input_names))(*(fmu.variables[n].valueReference for n in self.input_names))
        self._out_vr = (ctypes.c_uint * len(self.output_names))(*(fmu.variables[n].valueReference for n in self.output_names))
        self._in_ptr = self._in.ctypes.data_as(_c_double_p)
        self._out_ptr = self._out.ctypes.data_as(_c_double_p)
        self._logger = fmi2CallbackLoggerTYPE(self._log)

    # ------------------------------------------------------------------ logging
    def _log(self, env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        text = message.decode(errors="replace") if message else ""
        self.messages.append(f"[{_STATUS[status] if 0 <= status < len(_STATUS) else status}] {text}")
        if status >= 3:
            self._last_error = text

    def _fail(self, what: str, status: int) -> FMUError:
        detail = getattr(self, "_last_error", "") or "no message logged"
        return FMUError(f"{self.name} ({self.fmu.path.name}): {what} returned {_STATUS[status] if 0 <= status < 6 else status}: {detail}")

    # ------------------------------------------------------------------ lifecycle
    def start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        """Instantiate, set ``parameters`` (by name, any type), initialize at ``start_ns``."""
        self.stop()
        self._last_error = ""
        md = self.fmu.model_description
        if self._unzip is None:  # unpacked once per slot, removed when the slot goes away
            self._unzip = tempfile.mkdtemp(prefix=f"smartbrake-{self.name}-")
            fmpy.extract(str(self.fmu.path), self._unzip)
            self._cleanup = weakref.finalize(self, shutil.rmtree, self._unzip, True)
        self._in[:] = self._input_starts  # a restarted slot starts from the FMU's start values again
        slave = FMU2Slave(guid=md.guid, unzipDirectory=self._unzip,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self._slave = slave
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = _calloc
        callbacks.freeMemory = _free
        callbacks.stepFinished = fmi2StepFinishedTYPE()
        callbacks.componentEnvironment = None
        self._callbacks = callbacks
        try:
            slave.instantiate(callbacks=callbacks)
            slave.setupExperiment(startTime=start_ns * 1e-9)
            slave.enterInitializationMode()
            self._apply(parameters)
            slave.exitInitializationMode()
        except FMUError:
            raise
        except Exception as exc:  # fmpy raises FMICallException (a bare Exception subclass)
            raise FMUError(f"{self.name} ({self.fmu.path.name}): {exc}: {self._last_error or 'no message logged'}") from None
        dll = slave.dll
        self._c_set = dll.fmi2SetReal
        self._c_set.argtypes = [ctypes.c_void_p, _c_uint_p, ctypes.c_size_t, _c_double_p]
        self._c_set.restype = ctypes.c_int
        self._c_get = dll.fmi2GetReal
        self._c_get.argtypes = [ctypes.c_void_p, _c_uint_p, ctypes.c_size_t, _c_double_p]
        self._c_get.restype = ctypes.c_int
        self._c_step = dll.fmi2DoStep
        self._c_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
        self._c_step.restype = ctypes.c_int
        self._component = ctypes.c_void_p(slave.component)
        self._n_in = len(self.input_names)
        self._n_out = len(self.output_names)

    def _apply(self, parameters: Mapping[str, EventValue]) -> None:
        assert self._slave is not None
        for name, value in parameters.items():
            v = self.fmu.variables.get(name)
            if v is None:
                raise FMUError(f"{self.name} ({self.fmu.path.name}): no variable {name!r}")
            try:
                if v.type == "Real":
                    self._slave.setReal([v.valueReference], [float(value)])
                elif v.type == "Integer":
                    self._slave.setInteger([v.valueReference], [int(value)])
                elif v.type == "Boolean":
                    self._slave.setBoolean([v.valueReference], [bool(value)])
                else:
                    raise FMUError(f"{self.name}: cannot set {name!r} of type {v.type}")
            except FMUError:
                raise
            except Exception:
                raise FMUError(f"{self.name} ({self.fmu.path.name}): setting {name} = {value!r} failed: "
                               f"{self._last_error or 'no message logged'}") from None

    def set_parameters(self, parameters: Mapping[str, EventValue]) -> None:
        """Change tunable parameters during the run."""
        self._apply(parameters)

    def get(self, names: Sequence[str]) -> list[float | int | bool]:
        """Read any variables by name (not for the step path)."""
        assert self._slave is not None
        out: list[float | int | bool] = []
        for n in names:
            v = self.fmu.variables[n]
            getter = {"Real": self._slave.getReal, "Integer": self._slave.getInteger,
                      "Boolean": self._slave.getBoolean}[v.type]
            out.append(getter([v.valueReference])[0])
        return out

    # ------------------------------------------------------------------ step path
    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        self._in[:] = values
        status = self._c_set(self._component, self._in_vr, self._n_in, self._in_ptr)
        if status > 1:
            raise self._fail("fmi2SetReal", status)

    def do_step(self, t_ns: int, step_ns: int) -> None:
        status = self._c_step(self._component, t_ns * 1e-9, step_ns * 1e-9, 1)
        if status > 1:
            raise self._fail(f"fmi2DoStep at t = {t_ns * 1e-9:.6f} s", status)

    def get_outputs(self) -> np.ndarray:
        """The outputs, in ``output_names`` order. The array is reused: copy it to keep it."""
        status = self._c_get(self._component, self._out_vr, self._n_out, self._out_ptr)
        if status > 1:
            raise self._fail("fmi2GetReal", status)
        return self._out

    def loop_slot(self) -> "LoopSlot":
        """The slot for the C step loop (:mod:`smartbrake.master.fast_loop`), after :meth:`start`."""
        from smartbrake.master.fast_loop import LoopSlot

        addr = lambda f: ctypes.cast(f, ctypes.c_void_p).value  # noqa: E731
        self._prev = np.zeros(len(self.output_names))
        return LoopSlot(self._component.value, addr(self._c_set), addr(self._c_get), addr(self._c_step),
                        self._n_in, ctypes.addressof(self._in_vr), self._in.ctypes.data,
                        self._n_out, ctypes.addressof(self._out_vr), self._out.ctypes.data, self._prev.ctypes.data)

    def describe_failure(self, call: str, t_ns: int, status: int) -> FMUError:
        """The error for a failed call of the C step loop."""
        return self._fail(f"{call} at t = {t_ns * 1e-9:.6f} s", status)

    def stop(self) -> None:
        slave, self._slave = self._slave, None
        if slave is not None:
            try:
                slave.terminate()
            except Exception:  # noqa: BLE001 - terminate after an error may be refused; free anyway
                pass
            try:
                slave.freeInstance()
            except Exception:  # noqa: BLE001
                pass


def _unit(v: object) -> str:
    unit = getattr(v, "unit", None)
    declared = getattr(v, "declaredType", None)
    if unit is None and declared is not None:
        unit = getattr(declared, "unit", None)
    return unit or ""
