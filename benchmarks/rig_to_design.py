"""From the rig to its controller over many hidden plants: issue 15's end-to-end goal table.

For each hidden plant (:func:`smartbrake.hil.hidden_plant.hidden_plant`, seeds 1..N), in
lock-step against the rig emulator playing that plant with the rig's sensor noise, the
user's flow, through the CLI as a user types it:

1. ``smartbrake run`` the shipped ``identify_excitation.toml`` (``identification.py``'s runs:
   ``--logs DIR`` keeps them, and a second call with the same DIR reuses them);
2. ``smartbrake identify`` its ``timeseries.csv`` -> ``fit.toml``;
3. ``smartbrake design --plant`` for the fit, and for the TRUE hidden parameters (written as a
   parameter-set file);
4. the scenarios of ``scenarios/identified/`` as templates, pointed at this plant and its
   design: the tracking scenario with the fit's design and with the true plant's, and the
   w2 scenario in mode 1 and in mode 2 (``mode2_design`` the fit) with the fit's design.

Table 1 gives, per plant, the tracking RMS with the fit's design over the true plant's design's
(goal <= 1.2) and the mode-2 residual p_c peak-to-peak over mode 1's (goal <= 0.15; 0.7 MPa,
w2 0.15 MPa, 400 rpm, the last second of 3 s) with the mode 2 ``design --plant`` ships (its
prediction's choice, :mod:`smartbrake.scenarios.predict`; the design is made anew with
``--mode2-only`` too). Beside it: mode 2 as designed, without the choice ("as designed", a run of
its own where the choice changes mode 2), the ratio the prediction gave for it at the scenario's
speed ("predicted"), what ships ("ships") and the ratio the prediction gave for that ("pred. ships":
1 where mode 1 ships), and whether the choice made table 1's ratio better or worse ("choice"),
with a summary of both. Table 1's convergence ("converged 2/1"; issue 15: the residual within 2x
its final value within 1.0 s of a speed or reference change), from the same w2 runs, timed from
the scenario's start (p_ref steps to 0.7 MPa with w2 on, at 400 rpm) with the goal table's
definition and code (``w2_cancellation.settling_time``: 0.3-s sliding windows, the final value the
last 1 s): mode 2 as it ships, beside mode 1's, a summary counting the reachable plants apart, and
a mark where the runs are shorter than 6 s (at 3 s a residual still falling counts as final);
its verdict needs the final residual to meet its own goal too (table 1's ratio), as the goal
table's convergence rows do.
Each bound is also written into the scenario as
its check (the reference run first), and a row passes only when its scenario passes every check
(the steady state, no rig fault bits) and its reference runs pass theirs.

Table 2 runs the paper's shipped design (no design file, mode 2's ``"paper"`` schedule) against
each hidden plant, a plant it was not designed for: mode 2 with its default settings (the online
identification of the loop's response) and per tick (the design's kappa, ``w2_cancellation.py``'s
:data:`PER_TICK`: :data:`PAPER_VARIANTS`), over mode 1 with the same design, in the last second of
6 s (the identification needs a few windows); goal <= 0.2 (issue 15: the adaptive canceller on
plants it was not designed for). Its "never worse than mode 1" is judged on the 1-s residuals of the
runs' last half (:data:`PAPER_JUDGED`: 3 s of 6; ``w2_cancellation.above_mode1``): mode 2's mean above
1.005 x mode 1's and above it by more than 2 standard errors of mode 1's mean, since with the paper's
design mode 1 itself beats or limit-cycles on some plants and one second's ratio is then where its
cycle happens to be; the row prints mode 1's judged mean, range and that margin beside the last
second's ratio and the ratio of the means.

Table 3 times issue 15's convergence from a change once mode 2 has adapted: the w2 scenario with
a speed step from 200 rpm to its 400 rpm, and with a reference step from its 0.7 MPa to 0.5 MPa
(the goal table's changes, ``w2_cancellation.convergence_rows``), each at :data:`STEP_AT` = 4 s
(table 1's convergence from the scenario's start took 0.8-3.75 s over the 20 hidden plants;
``--step-at T`` moves it), the runs 3 s on after it (the goal table's ``CONVERGENCE_RUN``, whatever
``--mode2-duration``), mode 2 as ``design --plant`` ships it (the fit's design file with its
choice) and mode 1 on the same run: per change the residual over the second before it ("before",
mode 2 / mode 1: adapted or not), the final residual mode 2 / mode 1 (table 1's goal, as the
scenario's check), and both settling times from the change (``w2_cancellation.settling_time``). A
change passes only when mode 2 settles within 1 s AND its final residual meets table 1's goal (and
every other check): within 2x of a final value that misses its goal is no pass. A failing change
of table 3 fails the exit code, as table 1 does.

The valve at the w2 scenario's operating point (a table before both): the u_v exact cancellation
needs on each TRUE plant (``scenarios.valve_bound.plant_voltage``: the regulator equations on its mean
linearisation, and the peak on its rising and on its falling valve model alone), the plant
"reachable" when that fits in the valve's range, "voltage-limited" when not, and there the LP's
bound on the mean linearisation (``valve_bound.voltage_floor``): the smallest residual any
u_v in range gives, over table 1's and table 2's mode 1. The mode-2 summaries count the reachable
plants apart.

Everything is lock-step, so no figure depends on the machine's timing. Only the excitation runs
are reused from ``--logs DIR``: every other run is made anew (a changed canceller changes them).
Per plant about 58 s of simulated lock-step runs after the excitation run (~25 s
CPU, once), 28 s of them table 3's. ``--mode2-only`` re-runs only the w2 scenarios (modes 1 and 2,
all three tables) on the fits, designs and tracking runs an earlier run kept in ``--logs DIR``
(52 s of lock-step runs per plant); ``--mode2-duration`` lengthens table 1's w2 runs (the template's 3 s; table 2's
take the longer of it and 6 s), the residual always the last second; ``--only 13,16,17`` runs
those of the plants 1..N alone (the tables count only them); ``--table2`` runs and prints table 2
alone (3 runs of 6 s per plant, no fit or kept run needed; its exit code by table 2's rule). Progress per plant on
stderr; the exit code is 0 when every row of table 1, the default column of table 2 and both
changes of every row of table 3 pass and no column of table 2 is above mode 1 (over its judged
seconds, ``w2_cancellation.above_mode1``, the goal table's rule: verdict WORSE), 1 otherwise, 2 for bad
arguments (one line). Table 1's convergence column and table 2's per-tick column are otherwise figures,
not part of it.

    .venv/bin/python benchmarks/rig_to_design.py --plants 20 --logs out/identification --jobs 2 --plot out/rig_to_design.png
    .venv/bin/python benchmarks/rig_to_design.py --plants 20 --logs out/identification --mode2-only --mode2-duration 6
    .venv/bin/python benchmarks/rig_to_design.py --plants 20 --only 13,16,17 --logs out/identification --mode2-only
    .venv/bin/python benchmarks/rig_to_design.py --plants 20 --only 3,5 --table2          # table 2 alone, fast
    .venv/bin/python benchmarks/rig_to_design.py --plants 2                 # while developing
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import math
import multiprocessing
import shutil
import sys
import tomllib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from identification import emulator_run  # the lock-step excitation runs, reused from --logs DIR
from w2_cancellation import (CONVERGENCE_FLOOR, CONVERGENCE_GOAL, CONVERGENCE_RUN, PER_TICK, SPREAD_ERRORS, STEP_FROM_RPM,
                             STEP_TO_P_REF, NEVER_WORSE, Settled, above_mode1, controller_settings, final_residual,
                             mean_error, settling_time, window_residuals)

import smartbrake.scenarios
from smartbrake import units
from smartbrake.arguments import Parser, Quantity, WholeNumber
from smartbrake.cli import main as cli_main
from smartbrake.controller.design import RPM_TO_RAD_S
from smartbrake.controller.mode2_choice import Mode2Choice
from smartbrake.errors import InputError
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.parameter_sets import parameter_set_text
from smartbrake.fmu_src.plant_defaults import PLANT_STARTS
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.scenarios import metrics, predict
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.valve_bound import Voltage, plant_voltage
from smartbrake.tempdirs import TempFolder

IDENTIFIED = Path(smartbrake.scenarios.__file__).parent / "identified"
#: The shipped end-to-end scenarios (hidden plant 7) the runs are made from.
TRACKING_TEMPLATE = IDENTIFIED / "tracking_hidden_plant_7.toml"
W2_TEMPLATE = IDENTIFIED / "mode2_hidden_plant_7.toml"
#: The issue's goals: tracking RMS fit design / true design, and residual mode 2 / mode 1 of
#: the end-to-end flow; mode 2 / mode 1 of the paper's design on a plant it was not designed for.
TRACKING_GOAL = 1.2
MODE2_GOAL = 0.15
PAPER_GOAL = 0.2
#: Mode 2's settings of table 2: the shipped defaults (the online identification of the loop's
#: response), and the per-tick Newton step with the design's kappa (``w2_cancellation.PER_TICK``).
DEFAULT = "default"
PAPER_VARIANTS: dict[str, Mapping[str, str | float]] = {DEFAULT: {}, "per tick": PER_TICK}
#: Table 2's runs' shortest duration, and the window of every w2 run's residual, its last (s).
PAPER_DURATION, WINDOW = 6.0, 1.0
#: Table 2 judges "above mode 1" on the 1-s residuals of its runs' last half (whole seconds: 3 of 6 s), not
#: on the last second alone: with the paper's design mode 1 itself beats or limit-cycles on some plants (3:
#: 341-375 kPa, 13: 682-962 kPa per second over 2-6 s), and one second's ratio is then the phase of that.
#: Measured (``--table2``, mean ratio over the judged seconds): at 6 s plants 3 and 13 default 0.990 and
#: 0.931 (1.014 and 1.056 in the last second), and plant 3 per tick 1.101 (0.992 in the last second: 1.23
#: and 1.07 x mode 1 at 3-5 s, its loop back on mode 1's trajectory after the saturation trip only by 6-7
#: s; since the growth trip, model.c GUARD_WHY_GROWTH, it trips at 0.70 s and reads 0.996, and plant 13 per
#: tick, which then follows mode 1's cycle, 1.067, 1.230 in the last second, inside mode 1's spread of 177 kPa
#: at 2 s.e.); at ``--mode2-duration 16`` (8 s judged) 3 and 13 1.000 and 0.991, but 18 default 1.052 and 20 per
#: tick 1.021 above their margins, which over the last 20 s of 40 are 1.016 and 1.002, within them: where
#: mode 2 fell back onto another phase of mode 1's cycle its seconds swing wider than mode 1's, whose spread
#: alone sets the margin, so the rule errs towards WORSE (2 of the 40 cells at 16 s).
PAPER_JUDGED = 0.5
#: Table 1's mode 2 with the prediction's choice against without it: closer than this (relative) is the same.
CHOICE_TOLERANCE = 0.005
#: The bound written into a reference run's first check (it only measures).
LOOSE_BOUND = "10 MPa"
#: The quantities the first check of each template measures.
TRACKING_RMS, RESIDUAL = "tracking RMS", "residual p-p at 400 rpm"
#: The tracking template's check that a held step does not hide a limit cycle (its value is reported).
LIMIT_CYCLE = "no limit cycle at 0.4 MPa"
#: The w2 scenario's change (s), from which table 1's convergence is timed: its start, where p_ref
#: steps to its constant value and w2 is on, at a constant speed (:func:`operating_point` checks it).
CHANGE = 0.0
#: Table 1's w2 runs from this length (s) on give the convergence a final value that is final: at
#: 3 s (the goal table's 3 s after its change) plants 3, 4, 18 and 20 still fall (0.163, 0.163,
#: 0.165, 0.259 x mode 1 at 3 s; 0.069, 0.105, 0.099, 0.123 at 6 s), so a slow convergence counts
#: as settled at its 3-s level; shorter runs mark the column.
CONVERGENCE_DURATION = 6.0
#: Table 3's changes come at this time (s) of their w2 runs, once mode 2 has adapted from its cold start:
#: table 1's convergence from the scenario's start took 0.8-3.75 s over the 20 hidden plants (6-s runs).
#: The runs go on :data:`~w2_cancellation.CONVERGENCE_RUN` s after it (the goal table's), the final value
#: their last 1 s.
STEP_AT = 4.0


@dataclass(frozen=True)
class Change:
    """One of table 3's changes: its name in the run files, its label, and the w2 scenario's
    ``[inputs]`` tables it replaces (as a scenario file writes them)."""

    stem: str
    label: str
    inputs: Mapping[str, Mapping[str, Any]]


def changes(rpm: float, p_ref: float, at: float = STEP_AT) -> tuple[Change, ...]:
    """Table 3's changes at ``at`` s into the w2 scenario's operating point ``rpm``, ``p_ref`` (MPa): the
    speed from :data:`STEP_FROM_RPM`, and the reference from ``p_ref`` to :data:`STEP_TO_P_REF`."""
    def steps(initial: str, final: str) -> dict[str, Any]:
        return {"kind": "steps", "initial": initial, "steps": [[f"{at:g} s", final]]}

    return (Change("speed_step", f"speed {STEP_FROM_RPM:g} -> {rpm:g} rpm",
                   {"shaft_speed": steps(f"{STEP_FROM_RPM:g} rpm", f"{rpm:g} rpm")}),
            Change("p_ref_step", f"p_ref {p_ref:g} -> {STEP_TO_P_REF:g} MPa",
                   {"p_ref": steps(f"{p_ref:g} MPa", f"{STEP_TO_P_REF:g} MPa")}))


@dataclass(frozen=True)
class OperatingPoint:
    """Where the w2 scenario measures: the constant reference (MPa) and shaft speed (rpm) at its
    end, and its duration (s)."""

    p_ref: float
    rpm: float
    duration: float


def operating_point(template: Path) -> OperatingPoint:
    """The operating point of a w2 scenario file, read as the runner reads it; its p_ref and shaft
    speed must be constant from :data:`CHANGE` on (the change table 1's convergence is timed from)."""
    scenario = load_scenario(template)
    t = np.linspace(CHANGE, scenario.duration, 301)
    p_ref, speed = scenario.inputs.p_ref.evaluate(t), scenario.inputs.shaft_speed_profile().evaluate(t)
    if np.ptp(p_ref) or np.ptp(speed):
        raise ValueError(f"{template.name}: p_ref and the shaft speed must be constant from {CHANGE:g} s on")
    return OperatingPoint(float(p_ref[-1]) / 1e6, float(speed[-1]) / RPM_TO_RAD_S, float(scenario.duration))


@dataclass(frozen=True)
class Plan:
    """What a benchmark run does: its folder, whether it re-runs only the w2 scenarios on the kept
    fits and designs, the w2 scenario's operating point with table 1's w2 run length (s), further
    controller parameters of every mode-2 run (``--set``, e.g. ``{"w2_afc": 1}``), and the time of
    table 3's changes (s, ``--step-at``)."""

    folder: Path
    point: OperatingPoint
    mode2_only: bool = False
    w2_duration: float | None = None  # None: the template's
    mode2_set: Mapping[str, int | float] = field(default_factory=dict)
    step_at: float = STEP_AT  # table 3's change (s)
    table2: bool = False  # only table 2's runs (``--table2``)

    @property
    def duration(self) -> float:
        """Table 1's w2 runs (s)."""
        return self.point.duration if self.w2_duration is None else self.w2_duration

    @property
    def paper_duration(self) -> float:
        """Table 2's runs (s): the identification needs a few windows."""
        return max(PAPER_DURATION, self.duration)

    @property
    def paper_judged(self) -> int:
        """How many 1-s windows at the end of table 2's runs its "above mode 1" judges (:data:`PAPER_JUDGED`)."""
        return max(1, int(PAPER_JUDGED * self.paper_duration / WINDOW + 1e-9))


@dataclass(frozen=True)
class Setup:
    """One scenario of a plant's flow: its template and what the run changes in it."""

    template: Path
    mode: int
    design: str | None  # a design file beside the scenario, or None: the controller's shipped design
    mode2_design: str | None = None
    parameters: Mapping[str, str | float] = field(default_factory=dict)
    duration: float | None = None  # None: the template's
    inputs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  # [inputs] tables replaced


@dataclass(frozen=True)
class Outcome:
    """One scenario run: its first check's value (SI), the names of the checks that failed, the
    share of that check's window the valve command sits at the design's limits (1), the value
    of its :data:`LIMIT_CYCLE` check (p_c peak to peak at the held step, Pa; NaN without one),
    its ``timeseries.csv`` (None: none kept) and, for table 2, the residuals (Pa) of the 1-s windows
    of its judged seconds (:data:`PAPER_JUDGED`, :func:`judged`; none: its value alone)."""

    value: float
    failed: tuple[str, ...]
    at_limits: float = 0.0
    held: float = math.nan
    series: Path | None = None
    windows: tuple[float, ...] = ()

    @property
    def residuals(self) -> tuple[float, ...]:
        """The residuals ``above_mode1`` judges: the judged windows', else the first check's value alone."""
        return self.windows or (self.value,)


@dataclass(frozen=True)
class Settling:
    """How a w2 run's residual settles after :data:`CHANGE` (``w2_cancellation.settling_time``, the
    goal table's convergence): the time (s) from which its p_c peak to peak in sliding windows stays
    within 2x its final value, and that final value (Pa, the last 1 s); NaN where not measured."""

    time: float = math.nan
    final: float = math.nan


@dataclass(frozen=True)
class Convergence:
    """Tables 1's and 3's convergence: mode 2 as it ships and mode 1, on the same w2 scenario, under the
    goal table's rule (``w2_cancellation.Settled``): mode 2 passes when it settles within
    :data:`~w2_cancellation.CONVERGENCE_GOAL`, not above mode 1's final residual (``NEVER_WORSE``), to a
    final residual within ``goal`` x mode 1's (table 1's goal; inf: none), and its run and mode 1's
    passed every other check (``others``, the names of those that failed): within 2x of a final value
    that misses its goal is no pass."""

    mode2: Settling = Settling()
    mode1: Settling = Settling()
    goal: float = math.inf
    others: tuple[str, ...] = ()

    @property
    def settled(self) -> Settled:
        return Settled(self.mode2.time, self.mode2.final, self.mode1.final, self.goal)

    @property
    def worse(self) -> bool:
        """Mode 2 settles above mode 1 (no convergence: "never worse than mode 1" fails)."""
        return self.settled.worse

    def failures(self) -> list[str]:
        """Why mode 2's convergence fails (``Settled.failures``, then the other failed checks); none for a pass."""
        return [*self.settled.failures(), *self.others]

    @property
    def passed(self) -> bool:
        return not self.failures()

    def verdict(self) -> str:
        return "pass" if self.passed else "FAIL"


def settling(run: Outcome, mode1: Outcome, change: float = CHANGE) -> Settling:
    """:class:`Settling` of ``run`` from its time series after the change at ``change`` (s), a final
    value below the goal table's ``CONVERGENCE_FLOOR`` of ``mode1``'s residual counting as that;
    unmeasured without a series."""
    if run.series is None:
        return Settling()
    t, p_c = series(run.series, "time [s]", "plant.p_c [Pa]")
    return Settling(*settling_time(t, p_c, change, CONVERGENCE_FLOOR * mode1.value))


def judged(run: Outcome, count: int) -> Outcome:
    """``run`` with the residuals of the last ``count`` 1-s windows of its series (``windows``), which
    table 2 judges; the run itself without a series."""
    if run.series is None:
        return run
    t, p_c = series(run.series, "time [s]", "plant.p_c [Pa]")
    return replace(run, windows=tuple(float(x) for x in window_residuals(t, p_c, count, WINDOW)))


def residual_before(run: Outcome, change: float) -> float:
    """A run's residual p-p (Pa) over the :data:`WINDOW` before ``change`` (s), as its checks measure
    the last one (``w2_cancellation.final_residual``); NaN without a series."""
    if run.series is None:
        return math.nan
    t, p_c = series(run.series, "time [s]", "plant.p_c [Pa]")
    before = t <= change
    return final_residual(t[before], p_c[before], WINDOW)


@dataclass(frozen=True)
class Step:
    """Table 3's figures of one change of one plant: mode 2 as it ships over mode 1 on the same w2
    scenario with the change, over its last second (``final``, table 1's goal) and over the second
    before the change (``before``: whether mode 2 had adapted), and both runs' convergence from the
    change (its verdict needs ``final`` to pass)."""

    final: Ratio
    before: float
    convergence: Convergence


def step(final: Ratio, change: float) -> Step:
    """:class:`Step` of the runs of ``final`` (mode 2 over mode 1) with their change at ``change`` (s)."""
    run, mode1 = final.run, final.reference
    return Step(final, residual_before(run, change) / residual_before(mode1, change),
                Convergence(settling(run, mode1, change), settling(mode1, mode1, change), final.goal,
                            tuple(final.failed_checks())))


@dataclass(frozen=True)
class Ratio:
    """A figure of the table: a run over its reference against a goal."""

    run: Outcome
    reference: Outcome
    goal: float
    check: str  # the name of the run's first check (its bound is the goal)

    @property
    def ratio(self) -> float:
        return self.run.value / self.reference.value

    def failed_checks(self) -> list[str]:
        """The checks other than the goal's that failed, of the run and of its reference."""
        return [c for c in self.run.failed if c != self.check] + [f"reference: {c}" for c in self.reference.failed]

    @property
    def passed(self) -> bool:
        """The ratio is within its goal, and both runs passed every other check."""
        return self.ratio <= self.goal and not self.failed_checks()

    @property
    def mean_ratio(self) -> float:
        """The mean of the run's judged residuals over its reference's (:attr:`Outcome.residuals`)."""
        return float(np.mean(self.run.residuals) / np.mean(self.reference.residuals))

    @property
    def worse(self) -> bool:
        """The run is above its reference, mode 1 (``w2_cancellation.above_mode1``, ``Settled``'s rule), on
        their judged residuals (:attr:`Outcome.residuals`: table 2's windows, else the last second)."""
        return above_mode1(self.run.residuals, self.reference.residuals)

    def verdict(self) -> str:
        return "pass" if self.passed else "FAIL"


@dataclass(frozen=True)
class PlantResult:
    """Both tables' figures of one hidden plant: table 1's mode 2 as ``design --plant`` ships it
    (``mode2``, the prediction's choice applied), as designed without the choice (``raw``), and
    the ratio the prediction gave for the latter at the w2 scenario's speed (``predicted``) and for
    the candidate that ships (``predicted_shipped``, :func:`shipped_prediction`)."""

    seed: int
    tracking: Ratio
    mode2: Ratio
    paper: dict[str, Ratio]
    raw: Ratio
    choice: Mode2Choice
    predicted: float
    predicted_shipped: float
    convergence: Convergence = Convergence()
    steps: Mapping[str, Step] = field(default_factory=dict)  # table 3's, by the change's label

    def changed(self) -> str:
        """What the prediction's choice did to table 1's mode 2: better, worse or same (within 0.5 %)."""
        shipped, raw = self.mode2.ratio, self.raw.ratio
        return "better" if shipped < raw * (1 - CHOICE_TOLERANCE) else "worse" if shipped > raw * (1 + CHOICE_TOLERANCE) else "same"


@dataclass(frozen=True)
class PaperResult:
    """Table 2's figures of one hidden plant alone (``--table2``): :attr:`PlantResult.paper`."""

    seed: int
    paper: dict[str, Ratio]


@dataclass(frozen=True)
class Failed:
    """A hidden plant whose flow stopped: a run failed or reported an error."""

    seed: int
    error: str


Row = PlantResult | PaperResult | Failed


def _table(data: dict[str, Any], key: str) -> dict[str, Any]:
    """``data[key]``, a table the template must have."""
    if not isinstance(data.get(key), dict):
        raise ValueError(f"the template has no [{key}] table")
    return data[key]


def _set(table: dict[str, Any], key: str, value: Any, where: str) -> None:
    """Set (or, for ``None``, remove) ``key`` of ``table``; a template without it is an error."""
    if key not in table:
        raise ValueError(f"the template has no {key!r} in {where}")
    if value is None:
        del table[key]
    else:
        table[key] = value


def scenario_text(template: str, *, name: str, description: str, seed: int, mode: int, design: str | None,
                  mode2_design: str | None, check: str, bound: str, parameters: Mapping[str, str | float] | None = None,
                  duration: float | None = None, window: float = WINDOW,
                  inputs: Mapping[str, Mapping[str, Any]] | None = None) -> str:
    """A shipped end-to-end scenario pointed at hidden plant ``seed`` (and its noise seed), with
    ``design`` (a file beside it, or the shipped default for ``None``), ``mode``, the mode-2
    design and ``[controller.parameters]``, the ``[inputs]`` tables ``inputs`` in place of the
    template's; its first check named ``check`` with the bound
    ``bound`` and, given a ``duration``, its window the last ``window`` seconds. The template's
    description (about its own plant) gives way to ``description``; its comments are not kept."""
    data = tomllib.loads(template)
    _set(data, "name", name, "the scenario")
    _set(data, "description", description, "the scenario")
    plant, controller = _table(data, "plant"), _table(data, "controller")
    _set(plant, "noise_seed", seed, "[plant]")
    _set(plant, "hidden_plant", seed, "[plant]")
    _set(controller, "mode", mode, "[controller]")
    _set(controller, "design", design, "[controller]")
    if "mode2_design" in controller or mode2_design is not None:
        controller["mode2_design"] = mode2_design
        if mode2_design is None:
            del controller["mode2_design"]
    checks = data.get("checks")
    if not checks:
        raise ValueError("the template has no [[checks]]")
    _set(checks[0], "name", check, "its first check")
    _set(checks[0], "max", bound, "its first check")
    if duration is not None:
        _set(data, "duration", f"{duration:g} s", "the scenario")
        checks[0]["t_start"], checks[0]["t_end"] = f"{duration - window:g} s", f"{duration:g} s"
    for signal, profile in (inputs or {}).items():
        _set(_table(data, "inputs"), signal, dict(profile), "[inputs]")
    if parameters:
        if "parameters" in controller:
            raise ValueError("the template already has [controller.parameters]")
        controller["parameters"] = dict(parameters)
    return tomli_w.dumps(data)


def cli(args: Sequence[str], log: Path) -> None:
    """``smartbrake ARGS`` in-process, its output appended to ``log``; a non-zero exit raises."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        code = cli_main(list(args))
    with log.open("a") as f:
        f.write(f"$ smartbrake {' '.join(args)}\n{out.getvalue()}")
    if code != 0:
        last = out.getvalue().strip().splitlines()[-1:] or [""]
        raise RuntimeError(f"smartbrake {args[0]} failed (exit {code}): {last[0]} (see {log})")


def run_scenario(path: Path, check: str, log: Path) -> Outcome:
    """``smartbrake run`` a scenario: its check ``check``'s value and the checks that failed. A run
    that fails a check exits 1 and is still a measurement; one that reports an error is not."""
    out = path.with_suffix("")
    shutil.rmtree(out, ignore_errors=True)  # a summary left from an earlier call is not this run's
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer), contextlib.redirect_stderr(buffer):
        code = cli_main(["run", str(path), "-o", str(out)])
    with log.open("a") as f:
        f.write(f"$ smartbrake run {path} -o {out}\n{buffer.getvalue()}")
    summary, data = run_summary(out)
    if code not in (0, 1) or not data or data.get("error"):
        raise RuntimeError(f"{path.name}: the run failed (exit {code}): {data.get('error') or 'no summary'} (see {log})")
    return outcome(summary, data, check)


def kept_outcome(path: Path, check: str) -> Outcome:
    """The outcome of the run of scenario ``path`` an earlier call kept (``--mode2-only``)."""
    summary, data = run_summary(path.with_suffix(""))
    if not data or data.get("error"):
        raise RuntimeError(f"{path.with_suffix('')}: no kept run (run without --mode2-only first)")
    return outcome(summary, data, check)


def run_summary(out: Path) -> tuple[Path, dict[str, Any]]:
    """The ``summary.json`` of the run in ``out`` and its data (empty when there is none)."""
    summaries = sorted(out.glob("*/summary.json"))
    return (summaries[0], json.loads(summaries[0].read_text())) if summaries else (out, {})


def outcome(summary: Path, data: Mapping[str, Any], check: str) -> Outcome:
    """A run's :class:`Outcome` from its summary: the value of ``check``, the failed checks, the
    valve's share at its limits in that check's window, the held step's p-p."""
    found = [c for c in data["checks"] if c["name"] == check]
    if len(found) != 1:
        raise RuntimeError(f"{summary}: no single check {check!r}")
    window = (float(found[0]["window"][0]), float(found[0]["window"][1]))
    held = [float(c["value"]) for c in data["checks"] if c["name"] == LIMIT_CYCLE]
    timeseries = summary.with_name("timeseries.csv")
    return Outcome(float(found[0]["value"]), tuple(c["name"] for c in data["checks"] if not c["passed"]),
                   valve_at_limits(timeseries, data["design"]["inputs"], window), held[0] if held else math.nan,
                   timeseries)


def series(timeseries: Path, *columns: str) -> tuple[np.ndarray, ...]:
    """The named columns (``name [unit]``, as the recorder writes them) of a run's ``timeseries.csv``."""
    with timeseries.open() as f:
        header = next(csv.reader(f))
    return tuple(np.loadtxt(timeseries, delimiter=",", skiprows=1, unpack=True, ndmin=2,
                            usecols=[header.index(c) for c in columns]))


def valve_at_limits(timeseries: Path, design: Mapping[str, float], window: tuple[float, float]) -> float:
    """The share of ``window`` (s) the run's valve command sits at the design's limits
    (``u_v_min``, ``u_v_max``, within 1 mV): where it does, the cancellation has no headroom."""
    t, u = series(timeseries, "time [s]", "controller.u_v [V]")
    mask = metrics.window_mask(t, *window)
    at = metrics.saturation_time(t[mask], u[mask], float(design["u_v_min"]), float(design["u_v_max"]), tolerance=1e-3)
    return at / (window[1] - window[0])


def kpa(bound: float) -> str:
    return f"{bound / 1e3:.6g} kPa"


def progress(seed: int, what: str) -> None:
    print(f"plant {seed}: {what}", file=sys.stderr, flush=True)


def measure(seed: int, work: Path, log: Path, stem: str, setup: Setup, check: str, bound: str) -> Outcome:
    """Run ``setup`` against hidden plant ``seed`` as ``work/stem.toml`` with ``check``'s bound (the CLI's
    log into ``log``)."""
    path = work / f"{stem}.toml"
    path.write_text(scenario_text(
        setup.template.read_text(), name=stem.replace("_", "-"), seed=seed,
        description=f"rig_to_design.py: {stem} against hidden plant {seed}, from {setup.template.name}",
        mode=setup.mode, design=setup.design, mode2_design=setup.mode2_design, parameters=setup.parameters,
        duration=setup.duration, inputs=setup.inputs, check=check, bound=bound))
    return run_scenario(path, check, log)


def checked(goal: float, quantity: str) -> str:
    return f"{quantity} within {goal:g}x the reference's"


def within(seed: int, work: Path, log: Path, goal: float, reference: Outcome, stem: str, setup: Setup,
           quantity: str) -> Ratio:
    """:func:`measure`'s run against ``goal`` times ``reference``'s value, as a :class:`Ratio`."""
    check = checked(goal, quantity)
    return Ratio(measure(seed, work, log, stem, setup, check, kpa(goal * reference.value)), reference, goal, check)


def paper_flow(seed: int, plan: Plan, work: Path, log: Path) -> dict[str, Ratio]:
    """Table 2's runs of hidden plant ``seed``: the paper's shipped design, mode 1 and mode 2 per variant
    (:data:`PAPER_VARIANTS`), no fit needed."""
    progress(seed, "the paper's design, mode 1 and mode 2 " + " and ".join(PAPER_VARIANTS) + " ...")
    paper = Setup(W2_TEMPLATE, mode=1, design=None, duration=plan.paper_duration)
    paper1 = judged(measure(seed, work, log, "mode1_paper", paper, RESIDUAL, LOOSE_BOUND), plan.paper_judged)
    out = {}
    for variant, settings in PAPER_VARIANTS.items():
        x = within(seed, work, log, PAPER_GOAL, paper1, f"mode2_paper_{variant.replace(' ', '_')}",
                   replace(paper, mode=2, parameters={**settings, **plan.mode2_set}), RESIDUAL)
        out[variant] = replace(x, run=judged(x.run, plan.paper_judged))
    return out


def table2_flow(seed: int, plan: Plan) -> PaperResult:
    """``--table2``: table 2's runs of hidden plant ``seed`` alone (files in ``plan.folder/flow_SEED``)."""
    work = plan.folder / f"flow_{seed}"
    work.mkdir(parents=True, exist_ok=True)
    log = work / "cli.log"
    log.write_text("")
    papers = paper_flow(seed, plan, work, log)
    progress(seed, "done (paper's design " + ", ".join(f"{v} {r.ratio:.3f}" for v, r in papers.items()) + ")")
    return PaperResult(seed, papers)


def plant_flow(seed: int, plan: Plan) -> PlantResult:
    """Identify, design and run both tables' scenarios for hidden plant ``seed`` (files in
    ``plan.folder``); with ``plan.mode2_only`` only the w2 scenarios, on the kept fit and designs."""
    work = plan.folder / f"flow_{seed}"
    log = work / "cli.log"
    if plan.mode2_only:
        for kept in (work / "fit.toml", work / "fit.json"):
            if not kept.is_file():
                raise RuntimeError(f"{kept}: not kept (run without --mode2-only first)")
    else:
        progress(seed, "excitation run (reused when kept) ...")
        csv = emulator_run(seed, plan.folder)
        work.mkdir(parents=True, exist_ok=True)
        log.write_text("")
        progress(seed, "identify, design for the fit and for the true plant ...")
        cli(["identify", str(csv), "-o", str(work / "fit.toml"), "--plot", str(work / "fit.png")], log)
        (work / "truth.toml").write_text(parameter_set_text(hidden_plant(seed)))
        # the true plant's design is the tracking reference only: its mode 2 is not run
        cli(["design", "--plant", str(work / "truth.toml"), "-o", str(work / "truth.json"), "--no-predict"], log)
    # the fit's design, with the prediction's mode 2 (made anew with --mode2-only too: the choice
    # depends on the canceller); the design without the choice beside it, for the comparison
    progress(seed, "design for the fit, with the prediction of mode 2 ...")
    cli(["design", "--plant", str(work / "fit.toml"), "-o", str(work / "fit.json")], log)
    designed = json.loads((work / "fit.json").read_text())
    choice = Mode2Choice.from_dict(designed.pop("mode2"))
    (work / "fit_raw.json").write_text(json.dumps(designed, indent=1))

    def run(stem: str, setup: Setup, check: str, bound: str) -> Outcome:
        return measure(seed, work, log, stem, setup, check, bound)

    def against(goal: float, reference: Outcome, stem: str, setup: Setup, quantity: str) -> Ratio:
        return within(seed, work, log, goal, reference, stem, setup, quantity)

    if plan.mode2_only:
        progress(seed, "the kept tracking runs ...")
        check = checked(TRACKING_GOAL, TRACKING_RMS)
        fit_rms = Ratio(kept_outcome(work / "tracking_fit.toml", check),
                        kept_outcome(work / "tracking_truth.toml", TRACKING_RMS), TRACKING_GOAL, check)
    else:
        progress(seed, "tracking scenario, the true plant's design and the fit's ...")
        tracking = Setup(TRACKING_TEMPLATE, mode=1, design="truth.json")
        true_rms = run("tracking_truth", tracking, TRACKING_RMS, LOOSE_BOUND)
        fit_rms = against(TRACKING_GOAL, true_rms, "tracking_fit", replace(tracking, design="fit.json"), TRACKING_RMS)
    progress(seed, f"w2 scenario with the fit's design, mode 1 and mode 2 ({plan.duration:g} s) ...")
    w2 = Setup(W2_TEMPLATE, mode=1, design="fit.json", duration=plan.w2_duration)
    mode1 = run("mode1_fit", w2, RESIDUAL, LOOSE_BOUND)
    raw = against(MODE2_GOAL, mode1, "mode2_fit_raw", replace(w2, mode=2, design="fit_raw.json", mode2_design="fit.toml",
                                                             parameters=plan.mode2_set), RESIDUAL)
    first, *_ = choice.predicted  # the first candidate: the loop-aware design as it is
    # the shipped mode 2 runs only where the choice changes it; else it is the same run
    mode2 = raw if choice.candidate == first and not choice.parameters else against(
        MODE2_GOAL, mode1, "mode2_fit", replace(w2, mode=2, mode2_design="fit.toml", parameters=plan.mode2_set), RESIDUAL)
    papers = paper_flow(seed, plan, work, log)
    progress(seed, f"table 3: a speed and a reference step at {plan.step_at:g} s, mode 1 and mode 2 as shipped ...")
    steps = {}
    for change in changes(plan.point.rpm, plan.point.p_ref, plan.step_at):
        stepped = replace(w2, duration=plan.step_at + CONVERGENCE_RUN, inputs=change.inputs)
        reference = run(f"mode1_fit_{change.stem}", stepped, RESIDUAL, LOOSE_BOUND)
        steps[change.label] = step(against(MODE2_GOAL, reference, f"mode2_fit_{change.stem}",
                                          replace(stepped, mode=2, mode2_design="fit.toml", parameters=plan.mode2_set),
                                          RESIDUAL), plan.step_at)
    point = f"{plan.point.rpm:g} rpm"
    convergence = Convergence(settling(mode2.run, mode1), settling(mode1, mode1), mode2.goal,
                              tuple(mode2.failed_checks()))
    result = PlantResult(seed, fit_rms, mode2, papers, raw, choice, choice.predicted[first].get(point, math.nan),
                         shipped_prediction(choice, point), convergence, steps)
    progress(seed, f"done (tracking {result.tracking.ratio:.3f}, mode 2 {result.mode2.ratio:.3f} shipping "
                   f"{choice.candidate}, {raw.ratio:.3f} as designed, predicted {result.predicted:.3f}, converged in "
                   f"{convergence.mode2.time:.2f} s (mode 1 {convergence.mode1.time:.2f} s); paper's design "
                   + ", ".join(f"{v} {r.ratio:.3f}" for v, r in papers.items()) + "; after "
                   + ", ".join(f"the {c}: {x.final.ratio:.3f} in {x.convergence.mode2.time:.2f} s"
                               for c, x in steps.items()) + ")")
    return result


def shipped_prediction(choice: Mode2Choice, point: str) -> float:
    """The ratio the prediction gave at ``point`` (``"400 rpm"``) for the candidate the choice ships;
    1 where it ships mode 1 (mode 1 over itself)."""
    return 1.0 if choice.as_mode_1 else choice.predicted[choice.candidate].get(point, math.nan)


def _flow(job: tuple[int, Plan]) -> Row:
    """One plant's flow; a plant whose flow fails is a row saying why, and the others go on."""
    seed, plan = job
    try:
        return table2_flow(seed, plan) if plan.table2 else plant_flow(seed, plan)
    except (Exception, SystemExit) as e:  # identification.emulator_run exits with its message
        progress(seed, f"failed: {e}")
        return Failed(seed, str(e).splitlines()[0] if str(e) else type(e).__name__)


def results(seeds: Sequence[int], plan: Plan, jobs: int) -> Iterator[Row]:
    """Every plant's row, in the order of ``seeds`` (``jobs`` worker processes)."""
    jobs_list = [(seed, plan) for seed in seeds]
    if jobs == 1:
        yield from map(_flow, jobs_list)
        return
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        yield from pool.map(_flow, jobs_list)


def voltage_header() -> str:
    return (f"{'plant':>5} | {'u_v needed (V)':>14} {'peak rising/falling (V)':>23} {'':15} | {'bound (kPa)':>11} "
            f"{'bound / mode 1, fit design / paper design':>41}")


def voltage_row(r: Row, v: Voltage) -> str:
    cells = (f"{r.seed:5d} | {v.needed.low:6.2f}-{v.needed.high:<7.2f} {v.rising:11.2f}/{v.falling:<11.2f} "
             f"{v.needed.label:<15} | {v.floor / 1e3:11.2f}")
    if isinstance(r, Failed) or v.floor == 0.0:
        return cells
    paper = next(iter(r.paper.values())).reference
    return f"{cells} {v.floor / r.mode2.reference.value:20.3f} / {v.floor / paper.value:<18.3f}"


def flow_header(short: bool = False) -> str:
    """Table 1's header; ``short``: the w2 runs are shorter than :data:`CONVERGENCE_DURATION` (a mark)."""
    return (f"{'plant':>5} | {'tracking RMS fit / true (kPa)':>29} {'ratio':>6} {'goal':>5} {'':4} "
            f"{'held p-p fit/true (kPa)':>23} | "
            f"{'w2 p-p mode 2 / mode 1 (kPa)':>29} {'ratio':>6} {'goal':>5} {'':4} {'at limits 2/1':>13} "
            f"{'valve':<15} | {'as designed':>11} {'predicted':>9} {'ships':<11} {'pred. ships':>11} {'choice':<6} | "
            f"{'converged 2/1 (s)' + '*' * short:>17} {'':4} | other failed checks")


def flow_row(r: Row, v: Voltage) -> str:
    if isinstance(r, Failed):
        return f"{r.seed:5d} | the flow failed: {r.error}"
    t, m = r.tracking, r.mode2
    why = "; ".join([*(f"tracking: {x}" for x in t.failed_checks()), *(f"mode 2: {x}" for x in m.failed_checks())])
    return (f"{r.seed:5d} | {t.run.value / 1e3:13.2f} / {t.reference.value / 1e3:13.2f} {t.ratio:6.3f} {t.goal:5g} "
            f"{t.verdict():4} {t.run.held / 1e3:11.1f}/{t.reference.held / 1e3:<11.1f} | "
            f"{m.run.value / 1e3:13.2f} / {m.reference.value / 1e3:13.2f} {m.ratio:6.3f} "
            f"{m.goal:5g} {m.verdict():4} {limits(m.run, m.reference):>13} {v.needed.label:<15} | "
            f"{r.raw.ratio:11.3f} {r.predicted:9.3f} {r.choice.candidate:<11} {r.predicted_shipped:11.3f} "
            f"{r.changed():<6} | {convergence_cell(r.convergence)} | {why}")


def convergence_cell(c: Convergence) -> str:
    """Mode 2's and mode 1's settling times and mode 2's verdict (why, where it settles above mode 1
    or to a final residual that misses its goal)."""
    if math.isnan(c.mode2.time):
        return f"{'not measured':>17} {'':4}"
    why = "; ".join(c.settled.final_failures())  # the other failed checks: the row's last column
    return f"{c.mode2.time:8.2f}/{c.mode1.time:<8.2f} {c.verdict():4}" + (f" ({why})" if why else "")


def convergence_lines(label: str, rows: Sequence[Row], voltages: Mapping[int, Voltage],
                      convergence: Callable[[PlantResult], Convergence]) -> list[str]:
    """A convergence's summary (``convergence`` of a plant's result) over every plant, then over the
    reachable and the voltage-limited ones apart, with mode 1's on the same runs."""
    def line(label: str, some: Sequence[Row]) -> str:
        done = [(r.seed, convergence(r)) for r in some if isinstance(r, PlantResult)]
        slow = max(done, key=lambda sc: sc[1].mode2.time, default=None)
        worst = "no plant measured" if slow is None else f"slowest {slow[1].mode2.time:.2f} s (plant {slow[0]})"
        within = sum(c.passed for _, c in done)
        mode1 = sum(c.mode1.time <= CONVERGENCE_GOAL for _, c in done)
        return f"  {label}: {worst}, {within}/{len(some)} within {CONVERGENCE_GOAL:g} s (mode 1 on the same runs: {mode1})"

    lines = [line(label, rows)]
    for kind in ("reachable", "voltage-limited"):
        some = [r for r in rows if voltages[r.seed].needed.label == kind]
        lines.append(line(f"  of which the {len(some)} {kind}", some))
    return lines


def convergence_summaries(rows: Sequence[Row], voltages: Mapping[int, Voltage], plan: Plan) -> list[str]:
    """Table 1's convergence summary (:func:`convergence_lines`); a note where the runs are too short
    for a final value."""
    lines = convergence_lines(f"mode 2 convergence after the scenario's start at {CHANGE:g} s (residual within 2x its "
                              "final value, sliding windows, w2_cancellation.settling_time)", rows, voltages,
                              lambda r: r.convergence)
    if plan.duration < CONVERGENCE_DURATION:
        lines.append(f"  (*) the final value is the last {WINDOW:g} s of {plan.duration:g} s, where some plants' residual "
                     f"still falls: --mode2-duration {CONVERGENCE_DURATION:g} for one that is final")
    return lines


def step_header(labels: Sequence[str]) -> str:
    cells = "".join(f" | {label + ': before':>28} {'final 2 / 1 (kPa)':>19} {'ratio':>6} {'converged 2/1 (s)':>17} "
                    f"{'':4}" for label in labels)
    return f"{'plant':>5} {'valve':<15}{cells} | why not, other failed checks"


def step_row(r: Row, v: Voltage, labels: Sequence[str]) -> str:
    if isinstance(r, Failed):
        return f"{r.seed:5d} the flow failed: {r.error}"
    cells, why = "", []
    for label in labels:
        x = r.steps.get(label)
        if x is None:
            cells += f" | {'not measured':>28}"
            continue
        c = x.convergence
        cells += (f" | {x.before:28.3f} {x.final.run.value / 1e3:9.2f}/{x.final.reference.value / 1e3:<9.2f} "
                  f"{x.final.ratio:6.3f} {c.mode2.time:8.2f}/{c.mode1.time:<8.2f} {c.verdict():4}")
        why += [f"{label.split()[0]}: {reason}" for reason in c.failures()]
    return f"{r.seed:5d} {v.needed.label:<15}{cells} | {'; '.join(why)}"


def step_table(rows: Sequence[Row], voltages: Mapping[int, Voltage], plan: Plan) -> list[str]:
    """Table 3: each plant's mode 2 as it ships (the fit's design) and mode 1 after a speed and a
    reference step at ``plan.step_at`` s, once mode 2 has adapted; its summary lines per change."""
    labels = [c.label for c in changes(plan.point.rpm, plan.point.p_ref)]
    lines = [f"table 3: convergence after a change at {plan.step_at:g} s, once mode 2 has adapted, in the w2 scenario "
             f"with the fit's design as design --plant ships it, mode 1 on the same runs (goal: the residual within "
             f"2x its final value within {CONVERGENCE_GOAL:g} s of the change, w2_cancellation.settling_time; runs "
             f"of {plan.step_at + CONVERGENCE_RUN:g} s, the final value their last {WINDOW:g} s). 'before': mode 2 / mode 1 "
             f"over the {WINDOW:g} s before the change. A pass needs the residual settled within "
             f"{CONVERGENCE_GOAL:g} s AND its final value within table 1's goal ({MODE2_GOAL:g} x mode 1, every other "
             f"check passed), not above mode 1:",
             step_header(labels), *(step_row(r, voltages[r.seed], labels) for r in rows)]
    for label in labels:
        lines += convergence_lines(f"mode 2 after the {label}", rows, voltages,
                                   lambda r, label=label: r.steps[label].convergence if label in r.steps else Convergence())
    return lines


def limits(*runs: Outcome) -> str:
    """The runs' share of the window at the valve's limits, in %."""
    return "/".join(f"{100 * r.at_limits:.0f}%" for r in runs)


def summary(label: str, ratios: Iterable[tuple[int, Ratio]], plants: int, goal: float) -> str:
    """``label: worst RATIO (plant SEED), K/N pass (goal <= G)``, over ``plants`` (those whose flow
    failed count as not passing)."""
    rows = list(ratios)
    passing = sum(r.passed for _, r in rows)
    worst = "no plant measured"
    if rows:
        seed, ratio = max(rows, key=lambda sr: sr[1].ratio)
        worst = f"worst {ratio.ratio:.3f} (plant {seed})"
    return f"  {label}: {worst}, {passing}/{plants} pass (goal <= {goal:g})"


def mode2_summaries(label: str, rows: Sequence[Row], ratio: Callable[[Any], Ratio],
                    voltages: Mapping[int, Voltage], goal: float, judge: str = f"beyond {NEVER_WORSE:g} x") -> list[str]:
    """The mode-2 summary over every plant, then over the reachable and the voltage-limited ones apart;
    ``judge`` says what "above mode 1" (:attr:`Ratio.worse`) is."""
    above = [str(r.seed) for r in rows if not isinstance(r, Failed) and ratio(r).worse]
    lines = [summary(label, ((r.seed, ratio(r)) for r in rows if not isinstance(r, Failed)), len(rows), goal)
             + f", above mode 1 ({judge}): {', '.join(above) or 'none'}"]
    for kind in ("reachable", "voltage-limited"):
        some = [r for r in rows if voltages[r.seed].needed.label == kind]
        lines.append(summary(f"  of which the {len(some)} {kind}", ((r.seed, ratio(r)) for r in some
                                                                    if not isinstance(r, Failed)), len(some), goal))
    return lines


def choice_summary(done: Sequence[PlantResult], plan: Plan) -> list[str]:
    """How the prediction did against the truth, and what its choice did to table 1's mode 2."""
    if not done:
        return []
    error = max(done, key=lambda r: abs(r.predicted - r.raw.ratio))
    shipped_error = max(done, key=lambda r: abs(r.predicted_shipped - r.mode2.ratio))
    counts = {kind: [r.seed for r in done if r.changed() == kind] for kind in ("better", "worse", "same")}
    as_mode_1 = [r.seed for r in done if r.choice.as_mode_1]
    return [f"  mode 2 as designed (the loop-aware design, no choice) against design --plant's prediction on the fit "
            f"(the median over its noise seeds, {plan.point.rpm:g} rpm, last {predict.WINDOW:g} s of {predict.DURATION:g} s): "
            f"worst |predicted - measured| "
            f"{abs(error.predicted - error.raw.ratio):.3f} (plant {error.seed}); measured > 1 on "
            f"{', '.join(str(r.seed) for r in done if r.raw.ratio > 1) or 'none'}, predicted > 1 on "
            f"{', '.join(str(r.seed) for r in done if r.predicted > 1) or 'none'}",
            f"  mode 2 as shipped against the prediction for what ships (\"pred. ships\"): worst |predicted - measured| "
            f"{abs(shipped_error.predicted_shipped - shipped_error.mode2.ratio):.3f} (plant {shipped_error.seed})",
            f"  the prediction's choice: ships mode 1 on {', '.join(map(str, as_mode_1)) or 'none'}; table 1's mode 2 "
            + ", ".join(f"{kind} on {len(seeds)}" + (f" ({', '.join(map(str, seeds))})" if seeds and kind != "same" else "")
                        for kind, seeds in counts.items())]


def paper_header() -> str:
    cells = "".join(f" | {f'mode 2 {v} (kPa)':>22} {'ratio':>6} {'mean':>6} {'':5} {'at limits':>9}" for v in PAPER_VARIANTS)
    return (f"{'plant':>5} {'mode 1 (kPa)':>13} {'mode 1 judged: mean, min-max, 2 s.e.':>36} {'at limits':>9} "
            f"{'valve':<15}{cells} | other failed checks")


def paper_verdict(x: Ratio) -> str:
    """A cell of table 2: WORSE where mode 2 is above mode 1 over the judged seconds (:attr:`Ratio.worse`, which
    fails the exit code in either column), else its verdict against the goal (the last second's ratio)."""
    return "WORSE" if x.worse else x.verdict()


def spread(run: Outcome) -> str:
    """A run's judged residuals (:attr:`Outcome.residuals`, kPa): their mean, their smallest and largest, and
    :data:`~w2_cancellation.SPREAD_ERRORS` standard errors of the mean (``above_mode1``'s margin)."""
    mean, error = mean_error(run.residuals)
    return (f"{mean / 1e3:9.1f} {min(run.residuals) / 1e3:9.1f}-{max(run.residuals) / 1e3:<9.1f} "
            f"{SPREAD_ERRORS * error / 1e3:6.1f}")


def paper_row(r: Row, v: Voltage) -> str:
    if isinstance(r, Failed):
        return f"{r.seed:5d} the flow failed: {r.error}"
    reference = next(iter(r.paper.values())).reference  # PlantResult or PaperResult
    cells = "".join(f" | {x.run.value / 1e3:22.2f} {x.ratio:6.3f} {x.mean_ratio:6.3f} {paper_verdict(x):5} "
                    f"{limits(x.run):>9}" for x in r.paper.values())
    why = "; ".join(f"{v}: {x}" for v, ratio in r.paper.items() for x in ratio.failed_checks())
    return (f"{r.seed:5d} {reference.value / 1e3:13.2f} {spread(reference):>36} {limits(reference):>9} "
            f"{v.needed.label:<15}{cells} | {why}")


def passed(rows: Sequence[Row]) -> bool:
    """The benchmark's verdict: every plant's flow ran, and every row of table 1, the default
    column of table 2 and every change table 3 measured pass, and no column of table 2 is above
    mode 1 over its judged seconds (:attr:`Ratio.worse`); with ``--table2`` (:class:`PaperResult` rows)
    table 2's alone."""
    def table2(r: PlantResult | PaperResult) -> bool:
        return r.paper[DEFAULT].passed and not any(x.worse for x in r.paper.values())

    def whole(r: PlantResult) -> bool:
        return (table2(r) and r.tracking.passed and r.mode2.passed
                and all(s.convergence.passed for s in r.steps.values()))

    return all((isinstance(r, PaperResult) and table2(r)) or (isinstance(r, PlantResult) and whole(r)) for r in rows)


def paper_table(rows: Sequence[Row], voltages: Mapping[int, Voltage], plan: Plan) -> list[str]:
    """Table 2: the paper's shipped design against each plant, with its summary lines."""
    at = f"{plan.point.p_ref:g} MPa, w2 {PLANT_STARTS['w2_amplitude'] / 1e6:g} MPa, {plan.point.rpm:g} rpm"
    n = plan.paper_judged
    judge = f"mean of the last {n * WINDOW:g} s beyond {NEVER_WORSE:g} x and {SPREAD_ERRORS:g} s.e."
    return [f"the paper's shipped design against each hidden plant (not designed for it): residual p-p mode 2 / mode 1 "
            f"({at}, last {WINDOW:g} s of {plan.paper_duration:g} s; "
            + "; ".join(f"{v}: " + (", ".join(f"{k} = {x}" for k, x in settings.items()) or "mode 2's defaults")
                        for v, settings in PAPER_VARIANTS.items()) + "). "
            f"'mean': mode 2's mean {WINDOW:g}-s residual over the judged seconds, the last {n * WINDOW:g} s "
            f"(the {n} windows of {WINDOW:g} s that end the run), over mode 1's; WORSE (fails the exit code): that mean "
            f"above {NEVER_WORSE:g} x mode 1's and above it by more than {SPREAD_ERRORS:g} standard errors of mode 1's "
            f"mean (its own second-to-second spread; w2_cancellation.above_mode1), else the last second's ratio "
            f"against the goal:",
            paper_header(), *(paper_row(r, voltages[r.seed]) for r in rows),
            *(line for v in PAPER_VARIANTS
              for line in mode2_summaries(f"mode 2 {v} / mode 1", rows, lambda r, v=v: r.paper[v], voltages, PAPER_GOAL,
                                          judge))]


def report(rows: Sequence[Row], voltages: Mapping[int, Voltage], plan: Plan) -> str:
    """The valve's table and the three goal tables with their summary lines; table 2 alone with ``--table2``."""
    lines = paper_table(rows, voltages, plan) if plan.table2 else full_report(rows, voltages, plan)
    if plan.mode2_set:  # --set: what every mode-2 run had on top
        lines.insert(0, "every mode-2 run with " + ", ".join(f"{k} = {x}" for k, x in plan.mode2_set.items()))
    return "\n".join(lines)


def full_report(rows: Sequence[Row], voltages: Mapping[int, Voltage], plan: Plan) -> list[str]:
    """:func:`report`'s tables of a whole run."""
    n = len(rows)
    done = [r for r in rows if isinstance(r, PlantResult)]
    at = f"{plan.point.p_ref:g} MPa, w2 {PLANT_STARTS['w2_amplitude'] / 1e6:g} MPa, {plan.point.rpm:g} rpm"
    limited = [r.seed for r in rows if not voltages[r.seed].needed.reachable]
    beyond = [r.seed for r in done if voltages[r.seed].floor > MODE2_GOAL * r.mode2.reference.value]
    lines = [f"the valve at the w2 scenario's operating point ({at}) on each TRUE plant: the u_v exact cancellation "
             f"needs (its mean linearisation; the peak on the rising and the falling valve model alone), within the "
             f"valve's range or not, and where not, the smallest residual p-p any u_v in range gives (LP, mean "
             f"linearisation) over mode 1's of tables 1 and 2:",
             voltage_header(), *(voltage_row(r, voltages[r.seed]) for r in rows),
             f"  {n - len(limited)}/{n} reachable; voltage-limited: {', '.join(map(str, limited)) or 'none'}; of "
             f"which the bound is above table 1's goal ({MODE2_GOAL:g} x mode 1): {', '.join(map(str, beyond)) or 'none'}",
             "",
             f"end to end over {n} hidden plant{'s' * (n != 1)} (lock-step emulator, the rig's sensor noise): identify -> "
             f"design --plant -> the tracking and w2 scenarios ({at}, last {WINDOW:g} s of {plan.duration:g} s)",
             flow_header(plan.duration < CONVERGENCE_DURATION), *(flow_row(r, voltages[r.seed]) for r in rows),
             summary("tracking fit design / true design", ((r.seed, r.tracking) for r in done), n, TRACKING_GOAL),
             *mode2_summaries("mode 2 / mode 1 with the fit's design", rows, lambda r: r.mode2, voltages, MODE2_GOAL),
             f"  both goals: {sum(r.tracking.passed and r.mode2.passed for r in done)}/{n} plants",
             *convergence_summaries(rows, voltages, plan),
             *choice_summary(done, plan),
             "",
             *paper_table(rows, voltages, plan),
             "",
             *step_table(rows, voltages, plan)]
    return lines


ABOVE, MISSES, TIMED = "above mode 1", "misses its goal", "timed"  # the kinds of :func:`plotted_time`'s points


def plotted_time(c: Convergence) -> tuple[str, float]:
    """Mode 2's convergence as the figure draws it, under the goal table's rule (``Settled``): its kind
    and its time (s). ``ABOVE`` where it settles above mode 1, whose time from the change is no
    convergence (NaN: the figure marks it at the panel's top instead); ``MISSES`` where its final
    residual misses its goal, its time drawn hollow (within 2x of that final from the start is a 0-s
    time, not a convergence); ``TIMED`` otherwise, its time."""
    if c.worse:
        return ABOVE, math.nan
    return (MISSES if c.settled.final_failures() else TIMED), c.mode2.time


def convergence_points(done: Sequence[PlantResult]) -> dict[str, list[tuple[str, float]]]:
    """The figure's convergence panel per series, table 1's mode 2 as shipped then table 3's per
    change (in the order of the rows' changes): per row its :func:`plotted_time` (a row without that
    change: not measured)."""
    modes2 = {"mode 2 as shipped": [r.convergence for r in done]}
    for label in dict.fromkeys(c for r in done for c in r.steps):  # table 3's
        modes2[f"mode 2 after the {label} (table 3)"] = [r.steps[label].convergence if label in r.steps
                                                         else Convergence() for r in done]
    return {label: [plotted_time(c) for c in cs] for label, cs in modes2.items()}


def plot(rows: Sequence[Row], voltages: Mapping[int, Voltage], path: Path) -> Path:
    """The tables' ratios per plant against their goals (PNG): the tracking and mode-2 ratios of
    the flow, and the paper's design's mode 2 (default and per tick); the voltage-limited plants
    shaded, with the voltage they need and the valve's bound; and table 1's and 3's convergence times
    (mode 2 as shipped and mode 1) against their goal, a mode 2 that settles above mode 1 marked at the
    panel's top ("above mode 1", :func:`plotted_time`), not drawn as a time, and one whose final
    residual misses its goal drawn hollow at its time ("final misses its goal": not a convergence)."""
    import matplotlib  # heavy: only for the figure

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [r for r in rows if isinstance(r, PlantResult)]
    seeds, failed = [r.seed for r in done], [r.seed for r in rows if isinstance(r, Failed)]
    limited = [r.seed for r in rows if not voltages[r.seed].needed.reachable]
    # per panel: its title, goal, series, and for the mode-2 panels (log scale) the valve's bound per plant
    panels: list[tuple[str, float, dict[str, list[float]], list[float] | None]] = [
        ("tracking RMS, fit's design / true plant's", TRACKING_GOAL, {"fit's design": [r.tracking.ratio for r in done]},
         None),
        ("w2 residual p-p, mode 2 / mode 1, fit's design", MODE2_GOAL, {"fit's design": [r.mode2.ratio for r in done]},
         [voltages[s].floor / r.mode2.reference.value for s, r in zip(seeds, done)]),
        ("w2 residual p-p, mode 2 / mode 1, the paper's design", PAPER_GOAL,
         {f"mode 2 {v}": [r.paper[v].ratio for r in done] for v in PAPER_VARIANTS},
         [voltages[s].floor / r.paper[DEFAULT].reference.value for s, r in zip(seeds, done)]),
    ]
    fig, axes = plt.subplots(len(panels) + 1, 1, figsize=(12, 11.5), sharex=True)
    for ax in axes:
        for k, seed in enumerate(limited):
            ax.axvspan(seed - 0.4, seed + 0.4, color="0.85", lw=0,
                       label="voltage-limited (exact cancellation needs > 10 V)" if k == 0 else None)
    for i, (ax, (title, goal, series, floors)) in enumerate(zip(axes, panels)):
        for k, (label, values) in enumerate(series.items()):  # the second series hollow: both stay visible
            ax.plot(seeds, values, "os"[k], label=label, markersize=7 if k else 6, markerfacecolor="none" if k else None)
        bounded = [(s, f) for s, f in zip(seeds, floors or []) if f > 0]
        if bounded:
            ax.plot(*zip(*bounded), "_", color="black", markersize=14, mew=2, label="the valve's bound (LP)")
        low = 0.0 if floors is None else 1e-3
        if failed:
            ax.plot(failed, [low] * len(failed), "x", color="black", label="the flow failed")
        ax.axhline(goal, color="tab:red", linestyle="--", label=f"goal <= {goal:g}")
        ax.set_title(title, fontsize=10)
        ax.set_ylabel("ratio (1)" + ("" if floors is None else ", log scale"))
        top = 1.15 * max([goal, *(v for values in series.values() for v in values)])
        if floors is None:
            ax.set_ylim(0.0, top)
        else:  # mode 2's ratios span decades: the goal and the small ratios stay readable
            ax.set_yscale("log")
            ax.set_ylim(low, 2 * top)
        if i == 1:  # the voltage exact cancellation needs, at the bottom of the mode-2 panel
            for seed in limited:
                ax.annotate(f"{voltages[seed].needed.high:.1f} V", (seed, 1.5 * low), ha="center", fontsize=7)
    ax = axes[-1]
    # a mode 2 that settles above mode 1 has no convergence time (its "0 s" is within 2x of a final
    # value worse than mode 1's): no point among the times, a mark at the panel's top instead; one whose
    # final misses its goal keeps its time, hollow (its "0 s" is within 2x of a final that fails)
    points = convergence_points(done)
    times = [t for ps in points.values() for _, t in ps] + [r.convergence.mode1.time for r in done]
    top = 1.15 * max([CONVERGENCE_GOAL, *(x for x in times if math.isfinite(x))])
    above_label = "settles above mode 1: no convergence time (marker of its series)"
    misses_label = "final misses its goal: time not meaningful (hollow, marker of its series)"
    for k, (marker, color, (label, ps)) in enumerate(zip("o^v", ("C0", "C2", "C4"), points.items())):
        ax.plot(seeds, [t if kind == TIMED else math.nan for kind, t in ps], marker, color=color, label=label)
        if k == 0:
            ax.plot(seeds, [r.convergence.mode1.time for r in done], "s", color="C1", markersize=7, markerfacecolor="none",
                    label="mode 1")
        misses = [(s, t) for s, (kind, t) in zip(seeds, ps) if kind == MISSES and math.isfinite(t)]
        if misses:
            ax.plot(*zip(*misses), marker, color=color, markersize=8, markerfacecolor="none", mew=1.5, label=misses_label)
            misses_label = None  # once in the legend
        above = [s + 0.2 * (k - 1) for s, (kind, _) in zip(seeds, ps) if kind == ABOVE]
        if above:
            ax.plot(above, [top] * len(above), marker, color=color, markersize=8, markerfacecolor="none", mew=1.5,
                    label=above_label)
            above_label = None  # once in the legend
        for x in above:
            ax.annotate("above\nmode 1", (x, top), xytext=(0, -6), textcoords="offset points", ha="center", va="top",
                        fontsize=6)
    ax.axhline(CONVERGENCE_GOAL, color="tab:red", linestyle="--", label=f"goal <= {CONVERGENCE_GOAL:g} s")
    ax.set_title("w2 scenario, fit's design: time until the residual p-p stays within 2x its final value (from the "
                 "start; table 3: from a change)", fontsize=10)
    ax.set_ylabel("convergence (s)")
    ax.set_ylim(-0.05 * top, 1.08 * top)  # the points at 0 s (the hollow ones among them) drawn whole
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel("hidden plant (seed)")
    axes[-1].set_xticks([r.seed for r in rows])
    fig.suptitle("From the rig to its controller: the end-to-end goals over the hidden plants (lock-step emulator)",
                 fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    p = Parser(prog="rig_to_design.py", description=__doc__.splitlines()[0])
    p.add_argument("--plants", type=WholeNumber("a number of plants", 1), default=20, help="hidden plants 1..N (default 20)")
    p.add_argument("--logs", type=Path, default=None, metavar="DIR",
                   help="keep the runs in DIR, and reuse the excitation runs already there (default: a temporary folder)")
    p.add_argument("--jobs", type=WholeNumber("a number of processes", 1), default=1,
                   help="worker processes, one plant each at a time (default 1)")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG", help="also draw the ratios per plant into PNG")
    p.add_argument("--only", default=None, metavar="N,N,...",
                   help="only these of the hidden plants 1..N of --plants, comma-separated (default: all of them)")
    p.add_argument("--table2", action="store_true",
                   help="run and print table 2 alone (the paper's design: no fit, no kept runs needed)")
    p.add_argument("--mode2-only", action="store_true",
                   help="re-run only the w2 scenarios, on the fits, designs and tracking runs kept in --logs DIR")
    duration = Quantity(units.DURATION, positive=True)
    p.add_argument("--mode2-duration", type=duration, default=None, metavar="T",
                   help=duration.help("table 1's w2 runs (table 2's: the longer of it and 6 s)", "the template's 3 s"))
    p.add_argument("--step-at", type=duration, default=STEP_AT, metavar="T",
                   help=duration.help("the time of table 3's speed and reference steps", f"{STEP_AT:g} s"))
    p.add_argument("--set", action="append", default=[], metavar="controller.NAME=VALUE",
                   help="a controller parameter of every mode-2 run, typed as smartbrake's --set, e.g. "
                        "controller.w2_afc=1 (the AFC; repeatable)")
    a = p.parse_args(argv)
    if a.logs is not None and a.logs.exists() and not a.logs.is_dir():
        raise InputError(f"--logs {a.logs}: not a folder")
    if a.mode2_only and (a.logs is None or not a.logs.is_dir()):
        raise InputError("--mode2-only needs --logs DIR, the folder of an earlier run" +
                         (f" ({a.logs} is none)" if a.logs is not None else ""))
    if a.mode2_duration is not None and a.mode2_duration <= WINDOW:
        raise InputError(f"--mode2-duration {a.mode2_duration:g} s: must be longer than the residual's {WINDOW:g} s window")
    if a.step_at < WINDOW:
        raise InputError(f"--step-at {a.step_at:g} s: must be at least the residual's {WINDOW:g} s window (the one before it)")
    if a.only is not None:
        try:
            a.only = sorted({int(n) for n in a.only.split(",")})
        except ValueError:
            raise InputError(f"--only {a.only}: not a comma-separated list of whole numbers") from None
        if not all(1 <= n <= a.plants for n in a.only):
            raise InputError(f"--only {','.join(map(str, a.only))}: each plant must be within 1..{a.plants} (--plants)")
    if a.plot is not None and a.table2:
        raise InputError("--plot: the figure is of tables 1 and 3, which --table2 does not run")
    if a.plot is not None and a.plot.suffix.lower() != ".png":
        raise InputError(f"--plot {a.plot}: the figure is a .png file")
    a.set = controller_settings(a.set, fmu_cache.fmu(fmu_cache.CONTROLLER)) if a.set else {}
    return a


def main(argv: Sequence[str] | None = None) -> int:
    try:
        a = parse(argv)
    except InputError as e:
        print(f"rig_to_design.py: {e}", file=sys.stderr)
        return 2
    seeds = a.only or list(range(1, a.plants + 1))
    with TempFolder("rig_to_design") as tmp:
        folder = (a.logs or tmp).resolve()
        folder.mkdir(parents=True, exist_ok=True)
        plan = Plan(folder, operating_point(W2_TEMPLATE), a.mode2_only, a.mode2_duration, a.set, a.step_at, a.table2)
        print("the valve at the operating point of each true plant ...", file=sys.stderr, flush=True)
        point = replace(plan.point, duration=plan.duration)
        voltages = {seed: plant_voltage(hidden_plant(seed), point.rpm, point.p_ref, point.duration, WINDOW)
                    for seed in seeds}
        rows = list(results(seeds, plan, min(a.jobs, a.plants)))
    print(report(rows, voltages, plan), flush=True)
    if a.plot is not None:
        print(f"figure: {plot(rows, voltages, a.plot)}")
    return 0 if passed(rows) else 1


if __name__ == "__main__":
    sys.exit(main())
