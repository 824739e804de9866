"""An FMI 2.0 Co-Simulation FMU in a slot of the master.

Every FMI call goes through the master's own ctypes prototypes on the loaded binary
(:class:`~smartbrake.master.fmi2_library.FMI2Library`). The step path (set inputs, do
step, get outputs) uses value-reference and value arrays built once at construction, so
nothing is looked up or allocated per step, and the C step loop takes the same function
pointers and buffers (:attr:`~smartbrake.master.slot.Capability.FAST_LOOP`). A call that
returns Error or Fatal raises :class:`~smartbrake.errors.FMUError` naming the function,
its status and the FMU's last logged error.
"""

from __future__ import annotations

import ctypes
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi2 import (
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)
from fmpy.model_description import ScalarVariable

from smartbrake.errors import FMUError, fmi_status_name
from smartbrake.master.fast_loop import LoopSlot
from smartbrake.master.fmi2_library import FMI2_COSIMULATION, FMI2Library, library_path
from smartbrake.master.fmu_check import CheckedFMU, check_fmu
from smartbrake.master.fmu_log import Notices, split_time
from smartbrake.master.slot import Capability, ParameterValue, Slot
from smartbrake.tempdirs import TempFolder

_calloc = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
_free = fmi2CallbackFreeMemoryTYPE(fmpy.free)
_no_step_finished = fmi2StepFinishedTYPE()

_c_double_p = ctypes.POINTER(ctypes.c_double)
_c_uint_p = ctypes.POINTER(ctypes.c_uint)
_c_int_p = ctypes.POINTER(ctypes.c_int)


class FMUSlot(Slot):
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
    keep_loaded
        Keep the instance between runs: :meth:`stop` terminates it, and the next
        :meth:`start` resets it with ``fmi2Reset`` instead of loading and instantiating the
        FMU again (sweep workers). :meth:`release` frees it.
    """

    capabilities = Capability.FAST_LOOP

    def __init__(self, fmu: CheckedFMU | str | Path, name: str, input_names: Sequence[str],
                 output_names: Sequence[str], contract: Mapping[str, str] | None = None,
                 keep_loaded: bool = False) -> None:
        if not isinstance(fmu, CheckedFMU):
            contract = contract or {**{n: "input" for n in input_names}, **{n: "output" for n in output_names}}
            fmu = check_fmu(fmu, contract, name)
        self.fmu = fmu
        for n in (*input_names, *output_names):
            if n not in fmu.variables:
                raise FMUError(f"{fmu.path} ({name} slot): missing variable {n!r}")
        super().__init__(name, input_names, output_names,
                         {n: _unit(fmu.variables[n]) for n in input_names},
                         {n: _unit(fmu.variables[n]) for n in output_names})
        self._label = f"{name} ({fmu.path.name})"
        self._input_starts = [float(fmu.variables[n].start or 0.0) for n in self.input_names]
        self.messages: deque[str] = deque(maxlen=200)
        #: What the FMU logged at Warning or worse in this run, once per message (:mod:`.fmu_log`).
        self.notices = Notices()
        self._last_error = ""
        self._library: FMI2Library | None = None
        self._unzip: TempFolder | None = None
        self._component = ctypes.c_void_p()
        self._in = np.zeros(len(self.input_names))
        self._out = np.zeros(len(self.output_names))
        self._prev = np.zeros(len(self.output_names))
        self._n_in = len(self.input_names)
        self._n_out = len(self.output_names)
        self._in_vr = (ctypes.c_uint * self._n_in)(*(fmu.variables[n].valueReference for n in self.input_names))
        self._out_vr = (ctypes.c_uint * self._n_out)(*(fmu.variables[n].valueReference for n in self.output_names))
        self._in_ptr = self._in.ctypes.data_as(_c_double_p)
        self._out_ptr = self._out.ctypes.data_as(_c_double_p)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        callbacks.allocateMemory = _calloc
        callbacks.freeMemory = _free
        callbacks.stepFinished = _no_step_finished
        callbacks.componentEnvironment = None
        self._callbacks = callbacks
        self.keep_loaded = keep_loaded

    # ------------------------------------------------------------------ logging
    def _log(self, env: object, instance: bytes, status: int, category: bytes, message: bytes) -> None:
        text = message.decode(errors="replace") if message else ""
        self.messages.append(f"[{fmi_status_name(status)}] {text}")
        self.notices.add(status, text, self.now_ns)
        if status >= 2:  # Discard (a value outside its range: the call changed nothing), Error, Fatal
            self._last_error = split_time(text)[1]  # its call's error names the time where it matters

    def _error(self, function: str, status: int, where: str = "") -> FMUError:
        detail = self._last_error or "no message logged"
        return FMUError(f"{self._label}: {function}{where} returned {fmi_status_name(status)}: {detail}",
                        function=function, status=status)

    def _check(self, function: str, status: int) -> None:
        if status > 1:
            raise self._error(function, status)

    # ------------------------------------------------------------------ lifecycle
    def _reset(self) -> bool:
        """Reset the kept instance to its instantiated state; False if there is none or it refused."""
        if not self.keep_loaded or self._library is None or not self._component:
            return False
        if self._library["fmi2Reset"](self._component) > 1:  # refused: replaced by a fresh instance
            self.release()
            return False
        return True

    def _start(self, start_ns: int, step_ns: int, parameters: Mapping[str, ParameterValue]) -> None:
        """Load and instantiate (or, kept loaded, reset), set ``parameters`` (by name, any type),
        initialize at ``start_ns``."""
        self._last_error = ""
        self.messages.clear()
        self.notices.clear()
        self.now_ns = start_ns
        md = self.fmu.model_description
        identifier = md.coSimulation.modelIdentifier
        self._in[:] = self._input_starts  # a restarted slot starts from the FMU's start values again
        if not self._reset():
            self.release()
            if self._unzip is None:  # unpacked once per slot, removed when the slot goes away
                self._unzip = TempFolder("fmu")
                fmpy.extract(str(self.fmu.path), str(self._unzip.path))
            unzip = self._unzip.path
            self._library = FMI2Library(library_path(unzip, identifier), self._label)
            component = self._library["fmi2Instantiate"](self.name.encode(), FMI2_COSIMULATION, md.guid.encode(),
                                                         (unzip / "resources").as_uri().encode(),
                                                         ctypes.addressof(self._callbacks), 0, 0)
            if not component:
                raise FMUError(f"{self._label}: fmi2Instantiate failed: {self._last_error or 'no message logged'}",
                               function="fmi2Instantiate")
            self._component = ctypes.c_void_p(component)
        lib = self._library
        assert lib is not None
        self._check("fmi2SetupExperiment", lib["fmi2SetupExperiment"](self._component, 0, 0.0, start_ns * 1e-9, 0, 0.0))
        self._check("fmi2EnterInitializationMode", lib["fmi2EnterInitializationMode"](self._component))
        self._apply(parameters)
        self._check("fmi2ExitInitializationMode", lib["fmi2ExitInitializationMode"](self._component))
        self._c_set = lib["fmi2SetReal"]
        self._c_get = lib["fmi2GetReal"]
        self._c_step = lib["fmi2DoStep"]

    def _stop(self) -> None:
        """Terminate; unless the slot keeps its instance loaded, free it and unload."""
        if self.keep_loaded:
            if self._library is not None and self._component:
                self._library["fmi2Terminate"](self._component)  # refused after an error: reset anyway
            return
        self.release()

    def release(self) -> None:
        """Terminate (refused after an error: the instance is freed anyway), free, unload. Idempotent."""
        lib, self._library = self._library, None
        component, self._component = self._component, ctypes.c_void_p()
        if lib is None:
            return
        if component:
            lib["fmi2Terminate"](component)
            lib["fmi2FreeInstance"](component)
        lib.close()

    def _apply(self, parameters: Mapping[str, ParameterValue]) -> None:
        lib = self._library
        assert lib is not None
        for name, value in parameters.items():
            v = self.fmu.variables.get(name)
            if v is None:
                raise FMUError(f"{self._label}: no variable {name!r}")
            vr = (ctypes.c_uint * 1)(v.valueReference)
            if v.type == "Real":
                function, status = "fmi2SetReal", lib["fmi2SetReal"](self._component, vr, 1, (ctypes.c_double * 1)(float(value)))
            elif v.type in ("Integer", "Boolean"):
                function = f"fmi2Set{v.type}"
                number = int(value) if v.type == "Integer" else int(bool(value))
                status = lib[function](self._component, vr, 1, (ctypes.c_int * 1)(number))
            else:
                raise FMUError(f"{self._label}: cannot set {name!r} of type {v.type}")
            if status > 1:
                raise self._error(function, status, f" ({name} = {value!r})")

    def _set_parameters(self, parameters: Mapping[str, ParameterValue]) -> None:
        self._apply(parameters)

    def get(self, names: Sequence[str]) -> list[float | int | bool]:
        """Read any variables by name (not for the step path)."""
        lib = self._library
        if lib is None or not self.running:
            raise FMUError(f"{self._label}: read before the slot was started")
        out: list[float | int | bool] = []
        for n in names:
            v = self.fmu.variables[n]
            vr = (ctypes.c_uint * 1)(v.valueReference)
            value: ctypes.Array[ctypes.c_double] | ctypes.Array[ctypes.c_int]
            value = (ctypes.c_double * 1)() if v.type == "Real" else (ctypes.c_int * 1)()
            function = f"fmi2Get{v.type}"
            self._check(function, lib[function](self._component, vr, 1, value))
            out.append(float(value[0]) if v.type == "Real" else bool(value[0]) if v.type == "Boolean" else int(value[0]))
        return out

    # ------------------------------------------------------------------ step path
    def set_inputs(self, values: Sequence[float] | np.ndarray) -> None:
        self._in[:] = values
        status = self._c_set(self._component, self._in_vr, self._n_in, self._in_ptr)
        if status > 1:
            raise self._error("fmi2SetReal", status)

    def do_step(self, t_ns: int, step_ns: int) -> None:
        self.now_ns = t_ns
        status = self._c_step(self._component, t_ns * 1e-9, step_ns * 1e-9, 1)
        if status > 1:
            raise self._error("fmi2DoStep", status, f" at t = {t_ns * 1e-9:.6f} s")

    def get_outputs(self) -> np.ndarray:
        """The outputs, in ``output_names`` order. The array is reused: copy it to keep it."""
        status = self._c_get(self._component, self._out_vr, self._n_out, self._out_ptr)
        if status > 1:
            raise self._error("fmi2GetReal", status)
        return self._out

    # ------------------------------------------------------------------ the C step loop
    def _loop_slot(self) -> LoopSlot:
        lib = self._library
        assert lib is not None
        self.now_ns = None  # the C loop steps without Python: only a message that carries its model time has one
        return LoopSlot(self._component.value, lib.address("fmi2SetReal"), lib.address("fmi2GetReal"),
                        lib.address("fmi2DoStep"), self._n_in, ctypes.addressof(self._in_vr), self._in.ctypes.data,
                        self._n_out, ctypes.addressof(self._out_vr), self._out.ctypes.data, self._prev.ctypes.data)

    def loop_failure(self, function: str, t_ns: int, status: int) -> FMUError:
        return self._error(function, status, f" at t = {t_ns * 1e-9:.6f} s")


def _unit(v: ScalarVariable) -> str:
    """The variable's unit, or its declared type's; ``""`` where the FMU declares none."""
    if v.unit:
        return str(v.unit)
    declared = v.declaredType
    return str(declared.unit) if declared is not None and declared.unit else ""
