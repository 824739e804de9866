"""Mode 2 after a speed step once adapted, against a cold start, both timed from the search's start.

The goal table's rig-fit speed-step row (``w2_cancellation.py --adaptive``: the paper's design on the
rig-fit plant, the default mode 2, 200 -> 400 rpm at 3 s) ends at 0.287 x mode 1 over 2-3 s after the
step (0.418 before model.c's ``id_carry``), its cold start at 400 rpm at 0.337 over 2-3 s and 0.111 over
5-6 s. The speed doubles, more than ``ID_MOVED``: the identification restarts with ``c``
carried to the new frequency, its phase scaled (controller.cancellation, 8): this prints both runs' residual p-p over mode 1's
(the last 1 s of a 6-s mode-1 run at 400 rpm) in 1-s windows from the start of the search at 400 rpm
(0 s for the cold start, the step for the other), lock-step, no noise (~20 s)::

    .venv/bin/python benchmarks/w2_readapt.py [--fmu-dir DIR] [--windows] [--periods] [--ring] [--drift] [--p-ref-step] [--phases A,B,...]
    .venv/bin/python benchmarks/w2_readapt.py --cold-p-ref P [--phases A,B,...]

``--windows`` also prints the step run's window points (``c``, ``|E|``, valve-limited, failed steps,
...) through the Python twin, as ``w2_replay_windows.py`` does for a rig log; ``--periods`` the residual
phasor per w2 period over the 3 s after the step (what a window at one ``c`` measures, period by period:
``w2_replay_windows.period_points``); ``--ring`` mode 1's own loop on this plant without w2 after a
reference step 0.7 -> 0.5 MPa at 400 rpm, the largest ``|p_c - r|`` per 0.25 s (its decay is what a
window after a move of ``c`` measures of the move; docs/mode2-record.md, 8, *What limits both rig-fit rows*); ``--p-ref-step``: the step
run is the goal table's other convergence row instead, the reference 0.7 -> 0.5 MPa at 400 rpm; ``--drift`` each
window's ``|E|`` after the step and ``|E - E'|``, ``E'`` the same mean half the settle gap earlier
(``w2_replay_windows.window_drift``: the loop's ring still in the window; docs/mode2-record.md, 8, *Windows that see their own ring*).
``--cold-p-ref P`` prints only cold starts at the constant reference P (MPa) at 400 rpm, each over mode 1
at P with the same w2 phase (``--phases``, rad, the plant's ``w2_phase``; default 0), per 1-s window: the
level the reference step's search would reach at its new operating point from cold. ``--phases`` runs every
table at each of those phases (the plant's w2 at the start; ``benchmarks/w2_phases.py`` summarises the goal
table's rig-fit rows over them).

Exit code 0; 2 for a bad ``--phases`` (one line).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import w2_cancellation as bench
from smartbrake.arguments import Parser
from smartbrake.errors import InputError
from smartbrake.fmu_src.controller_defaults import default_mode2_design
from smartbrake.master.recorder import Result
from smartbrake.scenarios import metrics
from w2_replay_windows import period_points, window_drift, window_points

STEP_AT = 3.0
#: 1-s windows from the search's start at 400 rpm
WINDOWS = 6


#: --ring: the reference step's time (s) and the spacing of its peaks (s)
RING_AT, RING_STEP = 2.0, 0.25


def ring(fmu_dir: Path) -> list[float]:
    """Mode 1 on the rig-fit plant without w2 at 400 rpm, the reference 0.7 -> 0.5 MPa at :data:`RING_AT`:
    the largest ``|p_c - r|`` (kPa) per :data:`RING_STEP` from the step on, over 2 s."""
    r = bench.simulate(fmu_dir, 1, bench.rig_fit_parameters(), rpm=400.0, duration=RING_AT + 2.0, w2_amplitude=0.0,
                       p_ref=lambda t: np.where(t < RING_AT, 0.7, 0.5))
    t, e = r["time"], (r["plant.p_c"] - r["input.p_ref"]) / 1e3
    return [float(np.max(np.abs(e[(t >= a) & (t < a + RING_STEP)])))
            for a in np.arange(RING_AT, RING_AT + 2.0 - 1e-9, RING_STEP)]


def cold_at(fmu_dir: Path, p_ref: float, phase: float = 0.0) -> list[float]:
    """A cold start of mode 2 at the constant reference ``p_ref`` (MPa), 400 rpm, the plant's w2 phase
    ``phase`` (rad): its p-p over mode 1's at the same operating point and phase (the last 1 s of a 6-s run),
    per 1-s window from the start."""
    plant = {**bench.rig_fit_parameters(), "w2_phase": phase}
    res1 = bench.residual(bench.simulate(fmu_dir, 1, plant, rpm=400.0, p_ref=p_ref, duration=6.0))
    run = bench.simulate(fmu_dir, 2, plant, rpm=400.0, p_ref=p_ref, duration=float(WINDOWS))
    t = run["time"]
    return [metrics.peak_to_peak(t[m], run["plant.p_c"][m]) / res1
            for m in (metrics.window_mask(t, float(s), float(s) + 1.0) for s in range(WINDOWS))]


def table(fmu_dir: Path, windows: list[str] | None = None, periods: list[str] | None = None,
          p_ref_step: bool = False, drift: list[str] | None = None, phase: float = 0.0) -> list[tuple[float, float]]:
    """(cold start, after the step) p-p over mode 1's, per 1-s window from the search's start; the
    step run's window points appended to ``windows`` and its period points to ``periods`` if given;
    ``p_ref_step``: the step is the reference's 0.7 -> 0.5 MPa at 400 rpm instead (the goal table's other
    convergence row); ``phase``: the plant's w2 phase (rad)."""
    plant = {**bench.rig_fit_parameters(), "w2_phase": phase}
    res1 = bench.residual(bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=6.0))
    cold = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=float(WINDOWS))
    change = ({"rpm": 400.0, "p_ref": lambda t: np.where(t < STEP_AT, 0.7, 0.5)} if p_ref_step else
              {"rpm": lambda t: np.where(t < STEP_AT, 200.0, 400.0)})
    step = bench.simulate(fmu_dir, 2, plant, duration=STEP_AT + WINDOWS, **change)
    if windows is not None:
        diff, lines = window_points(default_mode2_design(), {c: step[c] for c in step.columns}, "input.shaft_speed", None)
        windows.extend([f"max |u_v twin - FMU| {diff:.1e} V; the step run's window points:", *lines])
    if periods is not None:
        periods.extend(["the step run's residual phasor per w2 period after the step:",
                        *period_points(default_mode2_design(), {c: step[c] for c in step.columns}, "input.shaft_speed",
                                       STEP_AT, STEP_AT + 3.0)])

    if drift is not None:
        drift.extend(["the step run's windows after the step, |E| and how far it moved over half the settle gap:",
                      *window_drift(default_mode2_design(), {c: step[c] for c in step.columns}, "input.shaft_speed",
                                    STEP_AT, STEP_AT + 3.0)])

    def pp(r: Result, start: float) -> float:
        t = r["time"]
        m = metrics.window_mask(t, start, start + 1.0)
        return metrics.peak_to_peak(t[m], r["plant.p_c"][m]) / res1

    return [(pp(cold, float(s)), pp(step, STEP_AT + s)) for s in range(WINDOWS)]


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="w2_readapt.py", description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, default=None, help="a folder with the FMUs (default: the FMU cache's)")
    p.add_argument("--windows", action="store_true", help="also the step run's window points (the Python twin)")
    p.add_argument("--periods", action="store_true", help="also the step run's residual phasor per w2 period")
    p.add_argument("--ring", action="store_true", help="also mode 1's own loop after a reference step, no w2")
    p.add_argument("--drift", action="store_true", help="also the step run's windows' |E - E'| (E' half the settle gap earlier)")
    p.add_argument("--p-ref-step", action="store_true", help="the step run: the reference 0.7 -> 0.5 MPa at 400 rpm")
    p.add_argument("--cold-p-ref", type=float, default=None, metavar="P",
                   help="only cold starts at the constant reference P (MPa), 400 rpm, over mode 1 there")
    p.add_argument("--phases", default="0", help="the plant's w2 phases (rad, comma-separated), a table each")
    try:
        a = p.parse_args(argv)
        fmu_dir = a.fmu_dir if a.fmu_dir is not None else bench.current_fmu_dir()
        phases = bench.phase_list("--phases", a.phases)
    except InputError as e:
        print(f"w2_readapt.py: {e}", file=sys.stderr)
        return 2
    if a.cold_p_ref is not None:
        print(f"the paper's design on the rig-fit plant, mode 2 as default, cold at {a.cold_p_ref:g} MPa, 400 rpm; "
              "p-p / mode 1's there per 1-s window")
        for phase in phases:
            cells = " ".join(f"{v:.3f}" for v in cold_at(fmu_dir, a.cold_p_ref, phase))
            print(f"  w2 phase {phase:g} rad: {cells}")
        return 0
    windows: list[str] | None = [] if a.windows else None
    periods: list[str] | None = [] if a.periods else None
    drift: list[str] | None = [] if a.drift else None
    print("the paper's design on the rig-fit plant, mode 2 as default; p-p / mode 1 from the search's start at 400 rpm")
    name = "p_ref 0.7 -> 0.5 MPa" if a.p_ref_step else "200 -> 400 rpm"
    for phase in phases:
        if len(phases) > 1:
            print(f" w2 phase {phase:g} rad:")
        for s, (c, st) in enumerate(table(fmu_dir, windows, periods, a.p_ref_step, drift, phase)):
            print(f"  {s}-{s + 1} s: cold start {c:.3f}, after the {name} step {st:.3f}")
    for lines in (windows, periods, drift):
        if lines is not None:
            print("\n".join(lines))
    if a.ring:
        peaks = " ".join(f"{v:.1f}" for v in ring(fmu_dir))
        print(f"mode 1, no w2, 400 rpm, p_ref 0.7 -> 0.5 MPa: max |p_c - r| per {RING_STEP:g} s from the step (kPa): {peaks}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
