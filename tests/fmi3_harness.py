"""Test helpers for the FMI 3.0 builds: fmu_harness.Importer over fmpy's FMI 3 wrappers
(access by name, initialize, the captured log), so the same drivers run both versions."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import ClassVar

from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback
from fmu_harness import Importer, unpack


class Instance3(Importer):
    """One FMI 3.0 instance (fmpy's FMU3Slave or FMU3Model)."""

    ACCESS: ClassVar[Mapping[str, tuple[str, str, type]]] = {
        "Float64": ("setFloat64", "getFloat64", float), "Int32": ("setInt32", "getInt32", int),
        "Boolean": ("setBoolean", "getBoolean", bool)}

    def __init__(self, fmu: str | Path, kind: str = "CS", name: str = "inst", token: str | None = None):
        super().__init__(fmu, kind)
        cls = FMU3Slave if kind == "CS" else FMU3Model
        self.fmu = cls(guid=token or self.md.guid, unzipDirectory=str(unpack(fmu)),
                       modelIdentifier=self._identifier(), instanceName=name)
        self._logger = self._log_message  # kept alive while the instance lives
        self.fmu.instantiate(logMessage=fmi3LogMessageCallback(self._logger))

    def _log_message(self, env, status, category, message):  # the C callback: FMI 3.0 has no instance name
        self.log(env, None, status, category, message)

    def initialize(self, start: float = 0.0, **params: float | int | bool) -> None:
        self.set(**params)
        self.fmu.enterInitializationMode(startTime=start)
        self.fmu.exitInitializationMode()
        self.time = start
        if self.kind == "ME":
            self.fmu.updateDiscreteStates()
            self.fmu.enterContinuousTimeMode()

    def _free_instance(self) -> None:
        self.fmu.freeInstance()
