"""Test helpers for the FMI 3.0 builds: fmu_harness.Instance's interface over fmpy's FMI 3
wrappers (access by name, initialize, the captured log), so the same drivers run both."""

from __future__ import annotations

from pathlib import Path

from fmpy import read_model_description
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback
from fmu_harness import Log, unpack


class Instance3:
    """One FMI 3.0 instance: ``kind`` is ``"CS"`` or ``"ME"``; bad statuses raise
    fmpy's ``FMICallException``."""

    def __init__(self, fmu: str | Path, kind: str = "CS", name: str = "inst", token: str | None = None):
        self.path = Path(fmu)
        md = read_model_description(str(fmu))
        self.md = md
        self.kind = kind
        self.vrs = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
        self.log = Log()
        ident = (md.coSimulation if kind == "CS" else md.modelExchange).modelIdentifier
        cls = FMU3Slave if kind == "CS" else FMU3Model
        self.fmu = cls(guid=token or md.guid, unzipDirectory=str(unpack(fmu)), modelIdentifier=ident,
                       instanceName=name)
        self._logger = self._log_message  # kept alive while the instance lives
        self.fmu.instantiate(logMessage=fmi3LogMessageCallback(self._logger))
        self.nx = md.numberOfContinuousStates

    def _log_message(self, env, status, category, message):  # the C callback
        self.log.messages.append((int(status), (category or b"").decode(errors="replace"),
                                  (message or b"").decode(errors="replace")))

    def set(self, **values: float | int | bool) -> None:
        for name, value in values.items():
            vr, t = self.vrs[name]
            if t == "Float64":
                self.fmu.setFloat64([vr], [float(value)])
            elif t == "Int32":
                self.fmu.setInt32([vr], [int(value)])
            else:
                self.fmu.setBoolean([vr], [bool(value)])

    def get(self, *names: str) -> list[float]:
        out = []
        for name in names:
            vr, t = self.vrs[name]
            getter = {"Float64": self.fmu.getFloat64, "Int32": self.fmu.getInt32, "Boolean": self.fmu.getBoolean}[t]
            out.append(getter([vr])[0])
        return out

    def initialize(self, start: float = 0.0, **params: float | int | bool) -> None:
        self.set(**params)
        self.fmu.enterInitializationMode(startTime=start)
        self.fmu.exitInitializationMode()
        if self.kind == "ME":
            self.fmu.updateDiscreteStates()
            self.fmu.enterContinuousTimeMode()

    def free(self) -> None:
        if self.fmu.component is not None:
            self.fmu.freeInstance()
            self.fmu.component = None

    def __enter__(self) -> Instance3:
        return self

    def __exit__(self, *exc) -> None:
        self.free()
