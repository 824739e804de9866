"""The goal table's rig-fit rows with the paper's design at several phases of the plant's w2.

``w2_cancellation.py --adaptive`` runs each row at one w2 phase (the plant's ``w2_phase`` 0). On the
rig-fit plant with the paper's design the identification's search (controller.cancellation, 8) ends where
its windows' transients send it, and those depend on the phase the start or the change meets: this prints
the final residual (the last 1 s of ``--duration``, 6 s by default) over mode 1's on the same scenario and phase, for mode 2 from cold
at 400 rpm at 0.7 and at 0.5 MPa, after the reference step 0.7 -> 0.5 MPa and after the speed step
200 -> 400 rpm (at 3 s, as the convergence rows), per phase, with the median and the count within the
issue's 0.2, and the settling time (from the change, or the start) with the count that passes both the
convergence rule's time and its final (``w2_cancellation.Settled``; the mean pressure not judged here),
and the phases above mode 1 by the judge of ``rig_to_design.py``'s table 2 (``w2_cancellation.above_mode1``
on the last :data:`JUDGED` 1-s windows: one second's ratio can be mode 1's beat), with a count over all runs;
lock-step, no noise (~10 s)::

    .venv/bin/python benchmarks/w2_phases.py [--fmu-dir DIR] [--phases A,B,...] [--duration S] [--set controller.NAME=VALUE ...]

Exit code 0 (2 for a bad ``--set`` or ``--phases``).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import w2_cancellation as bench
from smartbrake.arguments import Parser
from smartbrake.errors import InputError

#: The plant's w2 phases (rad) by default: eight, 45 degrees apart.
PHASES = tuple(float(v) for v in np.arange(8) * np.pi / 4)
#: The scenarios (``w2_cancellation.simulate``'s ``rpm`` and ``p_ref``): the cold starts at the two references
#: and the convergence rows' two changes (``w2_cancellation.CONVERGENCE_CHANGES``).
SCENARIOS: dict[str, dict[str, float | Callable[[np.ndarray], np.ndarray]]] = {
    "cold, 0.7 MPa": {"rpm": 400.0},
    "cold, 0.5 MPa": {"rpm": 400.0, "p_ref": bench.STEP_TO_P_REF},
    **bench.CONVERGENCE_CHANGES}
DURATION = bench.CHANGE_AT + bench.CONVERGENCE_RUN
#: How many 1-s windows that end a run the judge reads (the last 3 s: ``rig_to_design.py``'s table 2 reads
#: the last half of its 6 s).
JUDGED = 3


def judged(t: np.ndarray, p_c: np.ndarray, count: int = JUDGED) -> tuple[float, ...]:
    """The residuals (Pa) of the last ``count`` 1-s windows of a run's p_c (``p_c``, Pa, at ``t``, s) the judge
    reads, the earliest first (``w2_cancellation.window_residuals``)."""
    return tuple(float(x) for x in bench.window_residuals(t, p_c, count))


@dataclass(frozen=True)
class PhaseRun:
    """One scenario at one w2 phase: issue 15's convergence rule (``w2_cancellation.Settled``) and the residuals
    (Pa) of the judged windows (:func:`judged`) of mode 2's run and of mode 1's."""

    settled: bench.Settled
    mode2: tuple[float, ...]
    mode1: tuple[float, ...]

    @property
    def above(self) -> bool:
        """Mode 2 above mode 1 by issue 15's judge (``w2_cancellation.above_mode1`` on the judged windows)."""
        return bench.above_mode1(self.mode2, self.mode1)

    @property
    def mean_ratio(self) -> float:
        """The judged windows' mean residual of mode 2 over mode 1's."""
        return float(np.mean(self.mode2) / np.mean(self.mode1))


def final_ratio(fmu_dir: Path, scenario: Mapping[str, Any], phase: float,
                controller: Mapping[str, Any] | None = None, duration: float = DURATION) -> float:
    """Mode 2's final residual over mode 1's (the last 1 s of ``duration``, :data:`DURATION` s by default), the
    paper's design on the rig-fit plant with its w2 at ``phase`` (rad), in ``scenario``; ``controller``: further
    mode-2 parameters."""
    return phase_run(fmu_dir, scenario, phase, controller, duration).settled.ratio


def phase_run(fmu_dir: Path, scenario: Mapping[str, Any], phase: float,
              controller: Mapping[str, Any] | None = None, duration: float = DURATION) -> PhaseRun:
    """:func:`final_ratio`'s run under issue 15's convergence rule (``w2_cancellation.Settled``, the goal
    table's: the settling time after the change at ``CHANGE_AT``; from the start, 0, for a cold start) and
    the judged windows of both runs (:attr:`PhaseRun.above`)."""
    plant = {**bench.rig_fit_parameters(), "w2_phase": phase}
    mode1 = bench.simulate(fmu_dir, 1, plant, duration=duration, **scenario)
    one = bench.residual(mode1)
    run = bench.simulate(fmu_dir, 2, plant, duration=duration, controller=controller, **scenario)
    at = bench.CHANGE_AT if any(callable(v) for v in scenario.values()) else 0.0
    settle, final = bench.settling_time(run["time"], run["plant.p_c"], at, bench.CONVERGENCE_FLOOR * one)
    return PhaseRun(bench.Settled(settle, final, one, bench.ADAPTIVE_GOALS["paper design, rig-fit plant"]),
                    judged(run["time"], run["plant.p_c"]), judged(mode1["time"], mode1["plant.p_c"]))


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="w2_phases.py", description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, default=None, help="a folder with the FMUs (default: the FMU cache's)")
    p.add_argument("--phases", default=",".join(f"{v:.4f}" for v in PHASES), help="w2 phases (rad, comma-separated)")
    p.add_argument("--set", action="append", default=[], metavar="controller.NAME=VALUE",
                   help="a controller parameter of every mode-2 run (as w2_cancellation.py --set; repeatable)")
    p.add_argument("--duration", type=float, default=DURATION, help=f"s, every run's (default {DURATION:g})")
    try:
        a = p.parse_args(argv)
        fmu_dir = a.fmu_dir if a.fmu_dir is not None else bench.current_fmu_dir()
        settings = bench.controller_settings(a.set, fmu_dir / "BrakeController.fmu")
        phases = bench.phase_list("--phases", a.phases)
        if not a.duration >= JUDGED * bench.WINDOW:
            raise InputError(f"--duration {a.duration}: at least the judged {JUDGED} windows of {bench.WINDOW:g} s (s)")
    except InputError as e:
        print(f"w2_phases.py: {e}", file=sys.stderr)
        return 2
    print("the paper's design on the rig-fit plant, mode 2 as default" +
          "".join(f", {k} = {v}" for k, v in settings.items()) + f", {a.duration:g} s" +
          "; final p-p over mode 1's, per w2 phase (rad): " + " ".join(f"{v:.2f}" for v in phases))
    flagged = 0
    for name, scenario in SCENARIOS.items():
        runs_at = [phase_run(fmu_dir, scenario, phase, settings, a.duration) for phase in phases]
        runs = [r.settled for r in runs_at]
        ratios = [r.ratio for r in runs]
        within = sum(not r.final_failures() for r in runs)
        print(f"  {name:<22} median {float(np.median(ratios)):.3f}, within 0.2 {within}/{len(ratios)}: "
              + " ".join(f"{r:.3f}" for r in ratios))
        print(f"  {'':<22} settled (s), median {float(np.median([r.settle for r in runs])):.2f}, "
              f"a pass of both {sum(not r.failures() for r in runs)}/{len(runs)}: " + " ".join(f"{r.settle:5.2f}" for r in runs))
        above_at = [f"{phase:.2f}" for phase, r in zip(phases, runs_at, strict=True) if r.above]
        flagged += len(above_at)
        print(f"  {'':<22} the last {JUDGED} s' mean over mode 1's: " + " ".join(f"{r.mean_ratio:.3f}" for r in runs_at))
        print(f"  {'':<22} above mode 1 (w2_cancellation.above_mode1, the last {JUDGED} s) {len(above_at)}/{len(runs_at)}"
              + (": at " + " ".join(above_at) if above_at else ""))
    print(f"above mode 1 by the judge (the last {JUDGED} s): {flagged} of {len(SCENARIOS) * len(phases)} runs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
