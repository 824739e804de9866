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
against the built-in rig emulator over CAN, with the scenario's plant parameters.

Timing: the built-in rig emulator runs in lock-step (deterministic, as fast as the
machine allows) unless the runner is asked for real time (``real_time=True``) or the
scenario says ``real_time = true``; ``lockstep=True`` forces lock-step whatever the file
says. A real rig on a bus always runs in real time. :attr:`Outcome.timing` records the
mode, and :meth:`Outcome.timing_summary` the measured lateness and missed deadlines.
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from smartbrake.controller.design import Design, DesignInputs, design_from_inputs, load_default_design
from smartbrake.errors import InputError, RunAborted, SmartbrakeError
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.build import build
from smartbrake.fmu_src.controller_defaults import applied_mode2, design_parameters
from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil.stop_signals import interrupted
from smartbrake.master.closed_loop import (CONTROLLER_INPUTS, HIL_CONTROLLER_INPUTS, closed_loop,
                                           controller_outputs)
from smartbrake.master.fmu_check import CONTROLLER_CONTRACT, PLANT_CONTRACT, CheckedFMU, check_fmu
from smartbrake.master.fmu_slot import FMUSlot
from smartbrake.master.master import AnyEvent, Event, FaultEvent
from smartbrake.master.recorder import Result
from smartbrake.master.slot import PLANT_INPUTS, PLANT_OUTPUTS

from .checks import CheckResult, evaluate_check
from .parameters import plant_values
from .schema import Check, FmuPlant, RigPlant, Scenario, SetParameter

__all__ = ["Target", "Verdict", "Timing", "FmuFile", "Overrides", "Outcome", "Runner", "PLANT_MODEL", "CONTROLLER_MODEL"]

Target = Literal["sim", "rig"]
Verdict = Literal["pass", "fail", "error", "interrupted"]
#: How a run was paced: ``"simulation"`` (no rig), ``"lock-step"`` or ``"real-time"``.
Timing = Literal["simulation", "lock-step", "real-time"]

PLANT_MODEL = "HydraulicBrake"
CONTROLLER_MODEL = "BrakeController"
#: The valve voltage fed to the controller's open-loop input outside mode 0 (its u_zero).
_IDLE_VOLTAGE = U_ZERO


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
        ``"SAFE"``, ``"RUNNING"``, ... of the in-process emulator after the master stopped,
        ``"DIED"`` for an emulator (thread or process) that died by a ``die`` fault.
    abort_cause : str
        The exception type that stopped the run (``FeedbackAgeError``, ``DeadlineError``, ...).
    interrupted : bool
        SIGINT or SIGTERM ended the run (after the safe state was commanded).
    timing : {"simulation", "lock-step", "real-time"}
        How the run was paced.
    started_at : float
        Wall-clock time (s since the epoch) the run started.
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
    abort_cause: str = ""
    interrupted: bool = False
    timing: Timing = "simulation"
    started_at: float = 0.0
    #: Wall-clock seconds each check's evaluation took (in the order of ``checks``).
    check_seconds: list[float] = field(default_factory=list)
    #: What the FMUs logged at Warning or worse, one line per distinct message (:mod:`smartbrake.master.fmu_log`).
    fmu_log: list[str] = field(default_factory=list)
    #: What the run did other than the scenario says, one line each (mode 2 shipped as mode 1 by its design).
    notes: list[str] = field(default_factory=list)

    @property
    def verdict(self) -> Verdict:
        """``"interrupted"`` (SIGINT/SIGTERM), ``"error"`` if the run failed, ``"fail"`` if a check failed, else ``"pass"``."""
        if self.interrupted:
            return "interrupted"
        if self.error:
            return "error"
        return "pass" if all(check.passed for check in self.checks) else "fail"

    @property
    def failed(self) -> list[CheckResult]:
        return [check for check in self.checks if not check.passed]

    def timing_summary(self) -> dict[str, Any]:
        """The timing mode and, in real time, what the pacer measured.

        Keys: ``mode``; in real time also ``lateness_p50_s``, ``lateness_p99_s``,
        ``lateness_max_s`` (wake-up lateness), ``overruns``, ``missed_periods`` and
        ``deadlines_missed`` (True when the machine missed a period or overran one: a
        failed control check may then be the machine's, not the controller's).
        """
        out: dict[str, Any] = {"mode": self.timing}
        if self.timing == "real-time":
            health = self.rig_health or {}
            for key in ("lateness_p50", "lateness_p99", "lateness_max"):
                out[f"{key}_s"] = float(health.get(key, math.nan))
            out["overruns"] = int(health.get("overruns", 0))
            out["missed_periods"] = int(health.get("missed_periods", 0))
            out["deadlines_missed"] = out["overruns"] > 0 or out["missed_periods"] > 0
        return out

    def timing_text(self) -> str:
        """One line for people: ``lock-step``, or ``real time, wake-up lateness p99 0.41 ms, ...``."""
        timing = self.timing_summary()
        if timing["mode"] != "real-time":
            return str(timing["mode"])
        text = (f"real time, wake-up lateness p99 {timing['lateness_p99_s'] * 1e3:.3g} ms, "
                f"max {timing['lateness_max_s'] * 1e3:.3g} ms, {timing['overruns']} overruns, "
                f"{timing['missed_periods']} missed periods")
        if timing["deadlines_missed"]:
            text += " (the machine missed deadlines: a failed control check may be the machine's)"
        return text


def design_inputs(values: Mapping[str, Any], base: DesignInputs | None = None) -> DesignInputs:
    """The :class:`smartbrake.controller.design.DesignInputs` for ``[controller.design]`` values.

    Parameters
    ----------
    values : mapping
        Design inputs by scenario key, SI (``DesignTable.values()``, or a sweep's).
    base : smartbrake.controller.design.DesignInputs, optional
        What the missing inputs are taken from (default: the design's defaults).

    Returns
    -------
    smartbrake.controller.design.DesignInputs
        In the design's units (MPa/V for ``k_dc``).
    """
    base = base if base is not None else DesignInputs()
    changes: dict[str, Any] = {}
    if "q_pc" in values or "q_po" in values:
        q_pc, q_po = values.get("q_pc", base.Q[0][0]), values.get("q_po", base.Q[1][1])
        changes["Q"] = ((float(q_pc), 0.0), (0.0, float(q_po)))
    if "r" in values:
        changes["R"] = float(values["r"])
    renamed = {"w1_filter_cutoff": "filter_cutoff_hz", "w1_filter_order": "filter_order"}
    for key, value in values.items():
        if key not in ("q_pc", "q_po", "r"):
            changes[renamed.get(key, key)] = value * 1e-6 if key == "k_dc" else value
    return replace(base, **changes)


def _design(scenario: Scenario, overrides: Mapping[str, Any]) -> tuple[Design, str, bool]:
    """The design a run uses, where it came from, and whether it must be set on the FMU."""
    source = scenario.controller.design
    design: Design | None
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
    assert design is not None  # a [controller.design] table, or overrides, made one above
    return design, origin, source is not None or bool(overrides)


def _events(scenario: Scenario) -> list[AnyEvent]:
    """The master's events: parameter changes, and rig faults for the plant slot."""
    return [Event(event.at, event.target, {event.name: event.value}) if isinstance(event, SetParameter)
            else FaultEvent(event.at, "plant", event.fault()) for event in scenario.events]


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


#: Causes of an abort that a rig fault can produce (the link's policy); a
#: ``DeadlineError`` (the machine stalled) or an FMU error is not the fault's doing.
LINK_CAUSES = frozenset({"FeedbackAgeError", "BusError"})


def _first_fault(scenario: Scenario) -> float | None:
    """Start (s) of the scenario's first rig fault, if any."""
    times = [event.at for event in scenario.events if not isinstance(event, SetParameter)]
    return min(times) if times else None


def _safe_stop(outcome: Outcome) -> CheckResult:
    """The check of ``expect_safe_stop``: the run stopped because of the fault, at or after its start,
    through the link's policy (not a machine stall), and the rig is SAFE (or died) where known."""
    duration = outcome.scenario.duration
    at = outcome.aborted_at
    fault = _first_fault(outcome.scenario)
    state = f"; rig state afterwards {outcome.rig_final_state}" if outcome.rig_final_state else ""
    if at is None:
        passed, message = False, "the run did not stop: the fault went unnoticed"
    elif fault is None or at < fault:
        passed, message = False, f"stopped before the fault (due at {fault} s), for another reason: {outcome.aborted}"
    elif outcome.abort_cause not in LINK_CAUSES:
        passed, message = False, f"stopped by {outcome.abort_cause or 'an error'}, not by the fault: {outcome.aborted}"
    else:
        passed = outcome.rig_final_state in (None, "SAFE", "DIED")
        message = f"{outcome.aborted}{state}"
    return CheckResult("safe stop", "stop_time", at if at is not None else math.inf, (fault, duration), passed, "s",
                       "time", (0.0, duration), message)


class Runner:
    """Runs scenarios against one set of FMUs.

    Parameters
    ----------
    fmu_dir : pathlib.Path, optional
        Where the FMUs are built (once, on first use), unless ``fmus`` gives them; default:
        the FMU cache (:mod:`smartbrake.fmu_src.fmu_cache`), built there once per source.
    fmus : mapping of str to pathlib.Path, optional
        Prebuilt FMUs by model identifier (``"HydraulicBrake"``, ``"BrakeController"``).
    target : {"sim", "rig"}
        ``"rig"`` runs simulation scenarios against the rig emulator over CAN.
    real_time : bool
        Pace every run on the built-in rig emulator in real time instead of lock-step
        (``target="rig"`` and ``kind = "rig"`` scenarios alike).
    lockstep : bool
        Run every built-in-emulator rig in lock-step, also where a scenario asks for real
        time: deterministic, whatever the machine's timing.
    progress : bool
        Show a progress bar (tqdm; only on a terminal, and only for runs longer than a
        second).
    keep_loaded : bool
        Keep one instance per FMU and slot for every run, reset with ``fmi2Reset`` between
        runs (sweep workers): the FMU is unpacked and loaded once, and the rows are the
        same as with fresh instances.
    """

    def __init__(self, fmu_dir: Path | None = None, *, fmus: Mapping[str, Path] | None = None,
                 target: Target = "sim", real_time: bool = False, lockstep: bool = False,
                 progress: bool = False, keep_loaded: bool = False) -> None:
        if target not in ("sim", "rig"):
            raise InputError(f"unknown target {target!r}: use sim or rig")
        self.fmu_dir = fmu_dir
        self.target: Target = target
        self.real_time = real_time and not lockstep
        self.lockstep = lockstep
        self.progress = progress
        self._given = dict(fmus or {})
        self._files: dict[Path, FmuFile] = {}
        self._checked: dict[tuple[str, Path], CheckedFMU] = {}
        self.keep_loaded = keep_loaded
        self._kept: dict[tuple[str, Path, bool, bool], FMUSlot] = {}
        self._designs: dict[tuple[Any, ...], tuple[str, dict[str, Any], dict[str, float], Design]] = {}

    def fmu(self, identifier: str) -> FmuFile:
        """The built FMU ``identifier`` (built into ``fmu_dir``, or taken from the FMU cache, on first use)."""
        path = self._given.get(identifier)
        if path is None:
            path = build(identifier, self.fmu_dir).path if self.fmu_dir is not None else fmu_cache.fmu(identifier)
            self._given[identifier] = path
        return self._file(path)

    def _file(self, path: Path) -> FmuFile:
        if path not in self._files:
            self._files[path] = FmuFile.of(path)
        return self._files[path]

    def _slot(self, kind: str, path: Path, *, rig: bool = False, mode2: bool = False) -> FMUSlot:
        """The FMU slot for ``path``; the FMU is checked (its model description read) once.

        A fresh slot per run, or with ``keep_loaded`` the one slot of ``(kind, path, rig, mode2)``,
        whose instance is reset at its next start (with the FMU's start values for its inputs).
        A controller for a rig also takes the rig's ``feedback_age`` and records ``feedback_fresh``; one in
        mode 2 also records its guard (:func:`~smartbrake.master.closed_loop.controller_outputs`).
        The start mode is the run's only one: neither a ``set_parameter`` event nor a sweep's grid
        can name ``mode`` (:data:`~smartbrake.scenarios.parameters.CONTROLLER_PARAMETERS` leaves it out).
        """
        key = (kind, path, rig, mode2)
        if key in self._kept:
            return self._kept[key]
        if (kind, path) not in self._checked:
            self._checked[(kind, path)] = check_fmu(path, PLANT_CONTRACT if kind == "plant" else CONTROLLER_CONTRACT, kind)
        checked = self._checked[(kind, path)]
        inputs, outputs = ((PLANT_INPUTS, PLANT_OUTPUTS) if kind == "plant" else
                           (HIL_CONTROLLER_INPUTS if rig else CONTROLLER_INPUTS,
                            controller_outputs(checked.variables, mode2=mode2, feedback_age=rig)))
        slot = FMUSlot(checked, kind, inputs, outputs, keep_loaded=self.keep_loaded)
        if self.keep_loaded:
            self._kept[key] = slot
        return slot

    # ------------------------------------------------------------------ one run
    def run(self, scenario: Scenario, source: Path | None = None, *, overrides: Overrides | None = None,
            can_log: Path | None = None, stream: Path | None = None) -> Outcome:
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
        stream : pathlib.Path, optional
            CSV file the rows go to as the run goes (flushed every 100 ms of run time),
            so a killed run keeps them.

        Returns
        -------
        Outcome
            A failed run (an FMU that refuses a value, a rig that does not answer) has
            ``verdict == "error"`` and the rows recorded before it failed; one that SIGINT or
            SIGTERM ended inside the master's loop has ``verdict == "interrupted"`` (the
            safe state commanded first). It raises nothing but :class:`KeyboardInterrupt`
            from outside that loop.
        """
        overrides = overrides or Overrides()
        outcome = Outcome(scenario, source, self.target, started_at=time.time())
        started = time.perf_counter()
        try:
            self._run(scenario, overrides, can_log, stream, outcome)
        except SmartbrakeError as exc:
            if isinstance(exc, RunAborted):
                outcome.result = exc.result
                outcome.abort_cause = type(exc.__cause__).__name__ if exc.__cause__ is not None else ""
                outcome.interrupted = interrupted(exc)
            if outcome.interrupted:
                outcome.error = str(exc)
            elif isinstance(exc, RunAborted) and scenario.expect_safe_stop and len(exc.result.data):
                outcome.aborted = str(exc)
                outcome.aborted_at = float(exc.result.data["time"][-1])
            else:
                outcome.error = str(exc) or type(exc).__name__
        finally:
            outcome.elapsed = time.perf_counter() - started
        if not outcome.error and not outcome.interrupted:
            for check in scenario.checks:
                began = time.perf_counter()
                outcome.checks.append(self._check(check, outcome.result))
                outcome.check_seconds.append(time.perf_counter() - began)
            if scenario.expect_safe_stop:
                began = time.perf_counter()
                outcome.checks.append(_safe_stop(outcome))
                outcome.check_seconds.append(time.perf_counter() - began)
        return outcome

    @staticmethod
    def _check(check: Check, result: Result | None) -> CheckResult:
        try:
            if result is None:
                raise InputError("the run recorded nothing")
            return evaluate_check(check, result.data)
        except InputError as exc:
            return CheckResult(check.name, check.metric, math.nan, (check.min, check.max), False, "",
                               check.column, (check.t_start, check.t_end or math.nan), str(exc))

    def _run(self, scenario: Scenario, overrides: Overrides, can_log: Path | None, stream: Path | None,
             outcome: Outcome) -> None:
        plant = scenario.plant
        hidden = hidden_plant(plant.hidden_plant) if isinstance(plant, RigPlant) and plant.hidden_plant is not None else {}
        plant_parameters = {**hidden, **plant_values(plant.parameter_set, plant.parameters.values())}
        plant_parameters.update(overrides.plant)
        origin, design_dict, design_values, design = self._controller_design(scenario, overrides.design)
        controller_parameters: dict[str, Any] = {"mode": scenario.controller.mode}
        mode2_parameters: dict[str, Any] = {}
        if scenario.controller.mode2_design is not None:
            applied = applied_mode2(scenario.controller.mode2_design, design, scenario.controller.mode, origin)
            mode2_parameters, controller_parameters["mode"] = applied.parameters, applied.mode
            outcome.notes.extend(applied.notes)
        controller_parameters.update(scenario.controller.parameters.values())
        controller_parameters.update(overrides.controller)
        outcome.plant_parameters = plant_parameters
        outcome.controller_parameters = controller_parameters
        outcome.design = {"source": origin, **design_dict}
        if scenario.controller.mode2_design is not None:
            outcome.design["mode2_design"] = scenario.controller.mode2_design

        controller_file = self._file(scenario.controller.fmu) if scenario.controller.fmu else self.fmu(CONTROLLER_MODEL)
        plant_file = self._file(plant.fmu) if isinstance(plant, FmuPlant) and plant.fmu else self.fmu(PLANT_MODEL)
        on_rig = isinstance(plant, RigPlant) or self.target == "rig"
        outcome.target = "rig" if on_rig else "sim"
        if on_rig:
            outcome.timing = "lock-step" if self._rig_lockstep(plant) else "real-time"
        outcome.fmus = {"controller": controller_file}
        if not (isinstance(plant, RigPlant) and plant.bus is not None):
            outcome.fmus["plant"] = plant_file

        controller = self._slot("controller", controller_file.path, rig=on_rig, mode2=controller_parameters["mode"] == 2)
        start_values = {**design_values, **mode2_parameters,
                        **controller_parameters}
        step = scenario.communication_step
        duration = scenario.steps() * step
        events = _events(scenario)
        fmu_slots = [controller] if on_rig else [controller, self._slot("plant", plant_file.path)]
        try:
            with self._progress(scenario) as progress:
                if not on_rig:
                    master = closed_loop(fmu_slots[1], controller, step)
                    result = master.run(duration, _signals(scenario, overrides.inputs), {"plant": plant_parameters, "controller": start_values},
                                        events, progress=progress, stream=stream)
                else:
                    if any(isinstance(e, SetParameter) and e.target == "plant" for e in scenario.events):
                        raise InputError("set_parameter events on the plant cannot run on a rig (the rig slot takes faults only)")
                    from . import rig_run  # python-can and what it imports, for a rig run only

                    options = rig_run.rig_options(plant, plant_file.path, plant_parameters, can_log, self._rig_lockstep(plant))
                    result = rig_run.run_on_rig(options, controller, step, duration, _signals(scenario, overrides.inputs),
                                                start_values, events, progress, stream, outcome)
        finally:  # what the FMUs logged at Warning or worse, also in a run that failed
            outcome.fmu_log = [line for slot in fmu_slots for line in slot.notices.lines(slot.name)]
        outcome.result = result

    def _controller_design(self, scenario: Scenario, overrides: Mapping[str, Any]
                           ) -> tuple[str, dict[str, Any], dict[str, float], Design]:
        """The design of a run: where it came from, ``Design.to_dict()``, the controller parameters
        that set it (empty for the FMU's built-in default), and the design itself. Computed once per design source and
        overrides: the runs of a sweep that varies no design input share it."""
        source = scenario.controller.design
        source_key = (str(source) if isinstance(source, Path) or source is None
                      else tuple(sorted(source.values().items())))
        key = (source_key, *sorted(overrides.items()))
        if key not in self._designs:
            design, origin, set_design = _design(scenario, overrides)
            self._designs[key] = (origin, design.to_dict(), design_parameters(design) if set_design else {}, design)
        origin, as_dict, values, design = self._designs[key]
        return origin, dict(as_dict), dict(values), design  # new top-level dicts: a run may add keys to its own

    def _rig_lockstep(self, plant: FmuPlant | RigPlant) -> bool:
        """Whether a rig run is in lock-step: the emulator unless real time is asked for; a real rig never."""
        if isinstance(plant, RigPlant) and plant.bus is not None:
            return False
        if self.lockstep:
            return True
        return not (self.real_time or (isinstance(plant, RigPlant) and plant.real_time))

    def _progress(self, scenario: Scenario) -> AbstractContextManager[Callable[[int, int], None] | None]:
        """A context manager yielding the master's progress callback (or None)."""
        if not self.progress:
            return nullcontext(None)

        @contextmanager
        def bar() -> Iterator[Callable[[int, int], None]]:
            from tqdm import tqdm

            with tqdm(total=scenario.steps(), desc=scenario.name, unit="step", leave=False, disable=None,
                      delay=1.0, dynamic_ncols=True) as progress_bar:
                def update(k: int, n: int) -> None:
                    progress_bar.update(k - progress_bar.n)

                yield update

        return bar()
