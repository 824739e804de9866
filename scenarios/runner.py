"""Running a scenario: FMUs -> slots -> master run -> checks -> verdict.

:class:`Runner` owns what is shared by the runs of one invocation (the built FMUs and
their checksums, the target, the progress bar); :meth:`Runner.run` runs one scenario and
returns an :class:`Outcome` with the recorded result, every check and the verdict.

Data flow of one run::

    scenario --> plant slot     (HydraulicBrake FMU with the parameter set and overrides,
             |                   or the rig: a CAN bus, or the emulator behind one)
             --> controller slot (BrakeController FMU: mode, design -> parameters, overrides)
             --> master.run      (signals from the profiles, events)
             --> checks          --> verdict: "pass", "fail" or "error"

Targets: ``"sim"`` runs the scenario as written; ``"rig"`` runs a simulation scenario
against the built-in rig emulator over CAN, with the scenario's plant parameters, in
lock-step (deterministic, as fast as the machine allows) unless ``real_time=True``.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from smartbrake.errors import InputError, SmartbrakeError

from .checks import CheckResult, evaluate_check
from .parameters import design_inputs, plant_values
from .schema import FmuPlant, RigPlant, Scenario, SetParameter
from .signals import COLUMNS

__all__ = ["Target", "Verdict", "FmuFile", "Overrides", "Outcome", "Runner", "PLANT_MODEL", "CONTROLLER_MODEL"]

Target = Literal["sim", "rig"]
Verdict = Literal["pass", "fail", "error"]

PLANT_MODEL = "HydraulicBrake"
CONTROLLER_MODEL = "BrakeController"
#: The valve voltage fed to the controller's open-loop input outside mode 0 (its u_zero).
_IDLE_VOLTAGE = 7.0


@dataclass(frozen=True)
class FmuFile:
    """An FMU a run used, with its SHA-256."""

    path: Path
    sha256: str

    @classmethod
    def of(cls, path: Path) -> FmuFile:
        return cls(path, hashlib.sha256(path.read_bytes()).hexdigest())


@dataclass(frozen=True)
class Overrides:
    """Values a sweep sets on top of the scenario, by target (SI, scenario keys)."""

    plant: Mapping[str, Any] = field(default_factory=dict)
    controller: Mapping[str, Any] = field(default_factory=dict)
    design: Mapping[str, Any] = field(default_factory=dict)
    #: ``shaft_speed``: a constant speed in place of the scenario's profile.
    inputs: Mapping[str, Any] = field(default_factory=dict)


@dataclass
class Outcome:
    """One scenario run.

    Attributes
    ----------
    scenario : Scenario
    source : pathlib.Path or None
        The scenario file.
    target : {"sim", "rig"}
    result : smartbrake.master.recorder.Result or None
        Every recorded column (all rows recorded before an error); None if nothing ran.
    checks : list of CheckResult
        Empty when the run failed.
    error : str
        Why the run failed ("" if it completed).
    elapsed : float
        Wall-clock seconds of the run.
    plant_parameters, controller_parameters : dict
        What was set on the plant and (besides the design) on the controller.
    design : dict
        The design used (``Design.to_dict()``) and its ``"source"``.
    fmus : dict of str to FmuFile
    rig_health : dict or None
        ``rig.health()`` after a rig run.
    aborted, aborted_at : str, float or None
        Why and at which time a run that expects a safe stop stopped.
    rig_final_state : str or None
        ``"SAFE"``, ``"RUNNING"``, ... of the in-process emulator after the master stopped.
    """

    scenario: Scenario
    source: Path | None
    target: Target
    result: Any = None
    checks: list[CheckResult] = field(default_factory=list)
    error: str = ""
    elapsed: float = 0.0
    plant_parameters: dict[str, Any] = field(default_factory=dict)
    controller_parameters: dict[str, Any] = field(default_factory=dict)
    design: dict[str, Any] = field(default_factory=dict)
    fmus: dict[str, FmuFile] = field(default_factory=dict)
    rig_health: dict[str, Any] | None = None
    #: Why and when the run stopped early, where the scenario expects a safe stop.
    aborted: str = ""
    aborted_at: float | None = None
    #: The rig emulator's own state after the master stopped (in-process emulator only).
    rig_final_state: str | None = None

    @property
    def verdict(self) -> Verdict:
        """``"error"`` if the run failed, ``"fail"`` if a check failed, else ``"pass"``."""
        if self.error:
            return "error"
        return "pass" if all(check.passed for check in self.checks) else "fail"

    @property
    def failed(self) -> list[CheckResult]:
        return [check for check in self.checks if not check.passed]


def _design(scenario: Scenario, overrides: Mapping[str, Any]) -> tuple[Any, str, bool]:
    """The design a run uses, where it came from, and whether it must be set on the FMU."""
    from smartbrake.controller.design import Design, design_from_inputs, load_default_design

    source = scenario.controller.design
    if isinstance(source, Path):
        design, origin = Design.from_json(source), str(source)
    elif source is not None:
        design, origin = None, "[controller.design]"
    else:
        design, origin = load_default_design(), "default (controller/default_design.json)"
    if (source is not None and not isinstance(source, Path)) or overrides:
        base = design.inputs if design is not None else None
        values = {} if source is None or isinstance(source, Path) else source.values()
        design = design_from_inputs(design_inputs({**values, **overrides}, base))
        if overrides:
            origin += " with " + ", ".join(f"{key} = {value:g}" for key, value in overrides.items())
    # The FMU's start values are the default design: set the design only when it differs,
    # so that a design_speed override alone still interpolates the built-in design grid.
    return design, origin, source is not None or bool(overrides)


def _events(scenario: Scenario) -> list[Any]:
    from smartbrake.master.master import Event

    events = []
    for event in scenario.events:
        if isinstance(event, SetParameter):
            events.append(Event(event.at, event.target, {event.name: event.value}))
        else:
            events.append(Event(event.at, "plant", event.request()))
    return events


def _signals(scenario: Scenario, overrides: Mapping[str, float]) -> dict[str, Callable[[np.ndarray], np.ndarray]]:
    inputs = scenario.inputs

    def constant(value: float) -> Callable[[np.ndarray], np.ndarray]:
        return lambda t: np.full(np.shape(t), value)

    speed = overrides.get("shaft_speed")
    return {
        "p_ref": inputs.p_ref.evaluate if inputs.p_ref is not None else constant(0.0),
        "shaft_speed": inputs.shaft_speed_profile().evaluate if speed is None else constant(speed),
        "u_v_open_loop": inputs.u_v.evaluate if inputs.u_v is not None else constant(_IDLE_VOLTAGE),
    }


def _with_input_units(result: Any) -> Any:
    """Give the ``input.*`` columns their units (the recorder knows only slot outputs)."""
    units = dict(result.units)
    for column in result.columns:
        if column in COLUMNS and not units.get(column):
            units[column] = COLUMNS[column].symbol
    result.units = units
    return result


#: How long the in-process emulator gets to take the master's safe commands [s].
_SAFE_SETTLE = 0.05


def _final_state(rig: Any) -> str | None:
    """Stop the rig slot (the safe commands) and read the in-process emulator's own state."""
    rig.slot.stop()
    if rig.emulator is None:
        return None
    time.sleep(_SAFE_SETTLE)
    return rig.emulator.state.name


def _safe_stop(outcome: Outcome) -> CheckResult:
    """The check of ``expect_safe_stop``: the run stopped before its end, and the rig is SAFE where known."""
    duration = outcome.scenario.duration
    at = outcome.aborted_at
    passed = at is not None and outcome.rig_final_state in (None, "SAFE")
    if at is None:
        message = "the run did not stop: the fault went unnoticed"
    else:
        state = f"; rig state afterwards {outcome.rig_final_state}" if outcome.rig_final_state else ""
        message = f"{outcome.aborted}{state}"
    return CheckResult("safe stop", "stop_time", at if at is not None else math.inf, (None, duration), passed, "s",
                       "time", (0.0, duration), message)


class Runner:
    """Runs scenarios against one set of FMUs.

    Parameters
    ----------
    fmu_dir : pathlib.Path
        Where the FMUs are built (once, on first use), unless ``fmus`` gives them.
    fmus : mapping of str to pathlib.Path, optional
        Prebuilt FMUs by model identifier (``"HydraulicBrake"``, ``"BrakeController"``).
    target : {"sim", "rig"}
        ``"rig"`` runs simulation scenarios against the rig emulator over CAN.
    real_time : bool
        With ``target="rig"``: pace the run in real time instead of lock-step.
    lockstep : bool
        Run every built-in-emulator rig in lock-step, also where a scenario asks for real
        time: deterministic, whatever the machine's timing (the project's own test suite).
    progress : bool
        Show a progress bar (tqdm; only on a terminal, and only for runs longer than a
        second).
    """

    def __init__(self, fmu_dir: Path | None = None, *, fmus: Mapping[str, Path] | None = None,
                 target: Target = "sim", real_time: bool = False, lockstep: bool = False,
                 progress: bool = False) -> None:
        if target not in ("sim", "rig"):
            raise InputError(f"unknown target {target!r}: use sim or rig")
        self.fmu_dir = fmu_dir if fmu_dir is not None else Path("build") / "fmu"
        self.target: Target = target
        self.real_time = real_time and not lockstep
        self.lockstep = lockstep
        self.progress = progress
        self._given = dict(fmus or {})
        self._files: dict[Path, FmuFile] = {}
        self._checked: dict[tuple[str, Path], Any] = {}

    def fmu(self, identifier: str) -> FmuFile:
        """The built FMU ``identifier`` (built into ``fmu_dir`` on first use)."""
        path = self._given.get(identifier)
        if path is None:
            from smartbrake.fmu_src.build import build

            path = build(identifier, self.fmu_dir).path
            self._given[identifier] = path
        return self._file(path)

    def _file(self, path: Path) -> FmuFile:
        if path not in self._files:
            self._files[path] = FmuFile.of(path)
        return self._files[path]

    def _slot(self, kind: str, path: Path) -> Any:
        """A fresh FMU slot for ``path``; the FMU is checked (its model description read) once.

        Slots are not reused across runs: a restarted slot would begin with the previous
        run's last inputs.
        """
        from smartbrake.master.closed_loop import CONTROLLER_INPUTS, CONTROLLER_OUTPUTS
        from smartbrake.master.fmu_check import CONTROLLER_CONTRACT, PLANT_CONTRACT, check_fmu
        from smartbrake.master.fmu_slot import FMUSlot
        from smartbrake.master.slot import PLANT_INPUTS, PLANT_OUTPUTS

        key = (kind, path)
        if key not in self._checked:
            self._checked[key] = check_fmu(path, PLANT_CONTRACT if kind == "plant" else CONTROLLER_CONTRACT, kind)
        if kind == "plant":
            return FMUSlot(self._checked[key], kind, PLANT_INPUTS, PLANT_OUTPUTS)
        return FMUSlot(self._checked[key], kind, CONTROLLER_INPUTS, CONTROLLER_OUTPUTS)

    # ------------------------------------------------------------------ one run
    def run(self, scenario: Scenario, source: Path | None = None, *, overrides: Overrides | None = None,
            can_log: Path | None = None) -> Outcome:
        """Run one scenario and evaluate its checks.

        Parameters
        ----------
        scenario : Scenario
            A loaded scenario.
        source : pathlib.Path, optional
            Its file, for reports.
        overrides : Overrides, optional
            Parameter values of one sweep run.
        can_log : pathlib.Path, optional
            Where a rig run logs the CAN traffic (BLF).

        Returns
        -------
        Outcome
            A failed run (an FMU that refuses a value, a rig that does not answer) has
            ``verdict == "error"`` and the rows recorded before it failed; it raises nothing
            but :class:`KeyboardInterrupt`.
        """
        overrides = overrides or Overrides()
        outcome = Outcome(scenario, source, self.target)
        started = time.perf_counter()
        try:
            self._run(scenario, overrides, can_log, outcome)
        except SmartbrakeError as exc:
            from smartbrake.master.master import RunAborted

            if isinstance(exc, RunAborted):
                outcome.result = _with_input_units(exc.result)
            if isinstance(exc, RunAborted) and scenario.expect_safe_stop and len(exc.result.data):
                outcome.aborted = str(exc)
                outcome.aborted_at = float(exc.result.data["time"][-1])
            else:
                outcome.error = str(exc) or type(exc).__name__
        finally:
            outcome.elapsed = time.perf_counter() - started
        if not outcome.error:
            outcome.checks = [self._check(check, outcome.result) for check in scenario.checks]
            if scenario.expect_safe_stop:
                outcome.checks.append(_safe_stop(outcome))
        return outcome

    @staticmethod
    def _check(check: Any, result: Any) -> CheckResult:
        try:
            return evaluate_check(check, result.data)
        except InputError as exc:
            return CheckResult(check.name, check.metric, math.nan, (check.min, check.max), False, "",
                               check.column, (check.t_start, check.t_end or math.nan), str(exc))

    def _run(self, scenario: Scenario, overrides: Overrides, can_log: Path | None, outcome: Outcome) -> None:
        from smartbrake.fmu_src.controller_defaults import design_parameters
        from smartbrake.master.closed_loop import closed_loop

        plant = scenario.plant
        plant_parameters = plant_values(plant.parameter_set, plant.parameters.values())
        plant_parameters.update(overrides.plant)
        design, origin, set_design = _design(scenario, overrides.design)
        controller_parameters: dict[str, Any] = {"mode": scenario.controller.mode}
        mode2_parameters: dict[str, Any] = {}
        if scenario.controller.mode2_design is not None:
            from smartbrake.controller.cancellation import named_mode2_design

            mode2_parameters = named_mode2_design(scenario.controller.mode2_design)
        controller_parameters.update(scenario.controller.parameters.values())
        controller_parameters.update(overrides.controller)
        outcome.plant_parameters = plant_parameters
        outcome.controller_parameters = controller_parameters
        outcome.design = {"source": origin, **design.to_dict()}
        if scenario.controller.mode2_design is not None:
            outcome.design["mode2_design"] = scenario.controller.mode2_design

        controller_file = self._file(scenario.controller.fmu) if scenario.controller.fmu else self.fmu(CONTROLLER_MODEL)
        plant_file = self._file(plant.fmu) if isinstance(plant, FmuPlant) and plant.fmu else self.fmu(PLANT_MODEL)
        on_rig = isinstance(plant, RigPlant) or self.target == "rig"
        outcome.target = "rig" if on_rig else "sim"
        outcome.fmus = {"controller": controller_file}
        if not (isinstance(plant, RigPlant) and plant.bus is not None):
            outcome.fmus["plant"] = plant_file

        controller = self._slot("controller", controller_file.path)
        start_values = {**(design_parameters(design) if set_design else {}), **mode2_parameters,
                        **controller_parameters}
        step = scenario.communication_step
        duration = scenario.steps() * step
        events = _events(scenario)
        with self._progress(scenario) as progress:
            if not on_rig:
                master = closed_loop(self._slot("plant", plant_file.path), controller, step)
                result = master.run(duration, _signals(scenario, overrides.inputs), {"plant": plant_parameters, "controller": start_values},
                                    events, progress=progress)
            else:
                if any(isinstance(e, SetParameter) and e.target == "plant" for e in scenario.events):
                    raise InputError("set_parameter events on the plant cannot run on a rig (the rig slot takes faults only)")
                from smartbrake.hil.session import RigOptions, open_rig

                with open_rig(self._rig_options(plant, plant_file.path, plant_parameters, can_log), step) as rig:
                    master = closed_loop(rig.slot, controller, step)
                    try:
                        result = master.run(duration, _signals(scenario, overrides.inputs), {"controller": start_values},
                                            events, pacer=rig.pacer, progress=progress)
                    finally:
                        outcome.rig_health = rig.health()
                        outcome.rig_final_state = _final_state(rig)
        outcome.result = _with_input_units(result)

    def _rig_options(self, plant: Any, plant_fmu: Path, plant_parameters: Mapping[str, Any],
                     can_log: Path | None) -> Any:
        """The rig session's options: the scenario's rig, or the emulator for ``target="rig"``."""
        from smartbrake.hil.realtime import OverrunPolicy
        from smartbrake.hil.session import RigOptions

        if not isinstance(plant, RigPlant):
            return RigOptions(lockstep=not self.real_time, plant_fmu=plant_fmu, plant_parameters=plant_parameters,
                              can_log=can_log)
        if plant.bus is not None:
            return RigOptions(bus=plant.bus.bus_kwargs(), can_log=can_log,
                              overrun_policy=OverrunPolicy(max_feedback_age=plant.max_feedback_age))
        return RigOptions(transport=plant.transport, lockstep=self.lockstep or not plant.real_time, plant_fmu=plant_fmu,
                          plant_parameters=plant_parameters, noise_seed=plant.noise_seed, can_log=can_log,
                          overrun_policy=OverrunPolicy(max_feedback_age=plant.max_feedback_age))

    def _progress(self, scenario: Scenario) -> Any:
        """A context manager yielding the master's progress callback (or None)."""
        from contextlib import contextmanager, nullcontext

        if not self.progress:
            return nullcontext(None)

        @contextmanager
        def bar() -> Any:
            from tqdm import tqdm

            with tqdm(total=scenario.steps(), desc=scenario.name, unit="step", leave=False, disable=None,
                      delay=1.0, dynamic_ncols=True) as progress_bar:
                def update(k: int, n: int) -> None:
                    progress_bar.update(k - progress_bar.n)

                yield update

        return bar()
