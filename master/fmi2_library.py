"""An FMI 2.0 Co-Simulation binary, loaded with the master's own ctypes prototypes.

The master calls the FMU's C functions through :class:`FMI2Library`, whose function
objects are its own (``CFUNCTYPE`` prototypes bound to the loaded library), never FMPy's
cached ones; FMPy provides the memory callbacks (``fmpy.calloc``, ``fmpy.free``), the
callback structure and the platform's folder and library suffix. The step loop in C
takes the same function pointers (:meth:`FMI2Library.address`).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import fmpy

from smartbrake.errors import FMUError

fmi2Component = ctypes.c_void_p
fmi2Status = ctypes.c_int
_vr_p = ctypes.POINTER(ctypes.c_uint)
_real_p = ctypes.POINTER(ctypes.c_double)
_int_p = ctypes.POINTER(ctypes.c_int)

#: fmi2Type: the Co-Simulation interface.
FMI2_COSIMULATION = 1
_PROTOTYPES = {
    "fmi2Instantiate": ctypes.CFUNCTYPE(fmi2Component, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                                         ctypes.c_char_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_int),
    "fmi2FreeInstance": ctypes.CFUNCTYPE(None, fmi2Component),
    "fmi2SetupExperiment": ctypes.CFUNCTYPE(fmi2Status, fmi2Component, ctypes.c_int, ctypes.c_double,
                                             ctypes.c_double, ctypes.c_int, ctypes.c_double),
    "fmi2EnterInitializationMode": ctypes.CFUNCTYPE(fmi2Status, fmi2Component),
    "fmi2ExitInitializationMode": ctypes.CFUNCTYPE(fmi2Status, fmi2Component),
    "fmi2Terminate": ctypes.CFUNCTYPE(fmi2Status, fmi2Component),
    "fmi2Reset": ctypes.CFUNCTYPE(fmi2Status, fmi2Component),
    "fmi2SetReal": ctypes.CFUNCTYPE(fmi2Status, fmi2Component, _vr_p, ctypes.c_size_t, _real_p),
    "fmi2SetInteger": ctypes.CFUNCTYPE(fmi2Status, fmi2Component, _vr_p, ctypes.c_size_t, _int_p),
    "fmi2SetBoolean": ctypes.CFUNCTYPE(fmi2Status, fmi2Component, _vr_p, ctypes.c_size_t, _int_p),
    "fmi2GetReal": ctypes.CFUNCTYPE(fmi2Status, fmi2Component, _vr_p, ctypes.c_size_t, _real_p),
    "fmi2GetInteger": ctypes.CFUNCTYPE(fmi2Status, fmi2Component, _vr_p, ctypes.c_size_t, _int_p),
    "fmi2GetBoolean": ctypes.CFUNCTYPE(fmi2Status, fmi2Component, _vr_p, ctypes.c_size_t, _int_p),
    "fmi2DoStep": ctypes.CFUNCTYPE(fmi2Status, fmi2Component, ctypes.c_double, ctypes.c_double, ctypes.c_int),
}


def library_path(unzip_dir: Path, model_identifier: str) -> Path:
    """Where an unpacked FMU keeps its binary for this platform."""
    return unzip_dir / "binaries" / fmpy.platform / f"{model_identifier}{fmpy.sharedLibraryExtension}"


class FMI2Library:
    """The FMI 2.0 functions of one loaded FMU binary; :meth:`close` unloads it.

    Raises
    ------
    FMUError
        The binary cannot be loaded or lacks an FMI 2.0 Co-Simulation function.
    """

    def __init__(self, path: Path, label: str) -> None:
        try:
            self._dll: ctypes.CDLL | None = ctypes.CDLL(str(path))
        except OSError as exc:
            raise FMUError(f"{label}: cannot load {path.name}: {exc}") from None
        self.functions: dict[str, ctypes._FuncPointer] = {}
        for name, prototype in _PROTOTYPES.items():
            try:
                self.functions[name] = prototype((name, self._dll))
            except AttributeError:
                self.close()
                raise FMUError(f"{label}: {path.name} has no function {name}") from None

    def __getitem__(self, name: str) -> ctypes._FuncPointer:
        return self.functions[name]

    def address(self, name: str) -> int:
        """The C function pointer of ``name``, for the step loop in C."""
        address = ctypes.cast(self.functions[name], ctypes.c_void_p).value
        assert address is not None
        return address

    def close(self) -> None:
        """Unload the binary (once); no function may be called afterwards."""
        dll, self._dll = self._dll, None
        self.functions = {}
        if dll is not None:
            fmpy.freeLibrary(dll._handle)
