"""Why the paper's design on the rig-fit plant ends where it does from cold, per w2 phase.

``w2_phases.py``'s cold start at 0.7 MPa, 400 rpm (the goal table's row at phase 0) ends at 0.25 x mode 1
at most phases and falls back to mode 1 at two. Per phase this prints, lock-step, no noise, with the
identification's windows and the level monitor's replayed through the Python twin (which ticks as the FMU):

- the final p-p over mode 1's (the last 1 s of ``--duration``) and what the last second is made of
  (``w2_residual_parts``: the 1x and 2x amplitudes, the rest's p-p and the mean's offset from the reference,
  kPa; mode 1's beside them);
- the search: *stalled* (``x`` held, the failed steps :data:`ID_FAILS` used up, since when, and whether
  every window there is valve-limited) or *searching* (the time of its last move of ``x``), its last
  window, and how many valve-limited windows measured below the best unlimited point's ``|E|`` of their
  time (windows that help but count as failed steps);
- the guard: its trip (:class:`GuardTrip`) and time, the level windows before it (kPa RMS) and mode 1's
  level the monitor measured against mode 1's own settled level (the mode-1 run's last 1 s)::

    .venv/bin/python benchmarks/w2_phase_why.py [--fmu-dir DIR] [--phases A,B,...] [--duration S] [--p-ref P] [--windows]

~20 s a phase at 6 s. Exit code 0 (2 for a bad ``--phases``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import w2_cancellation as bench
from smartbrake.arguments import Parser
from smartbrake.controller.cancellation import ID_FAILS, GuardTrip
from smartbrake.controller.reference_mode2 import LoopIdentifier, Mode2Reference
from smartbrake.errors import InputError
from smartbrake.fmu_src.controller_defaults import default_mode2_design
from smartbrake.scenarios import metrics
from w2_phases import PHASES
from w2_residual_parts import parts

MPA = 1e6
#: a search whose x has not moved over this many windows, its failed steps (ID_FAILS) used up, is stalled
STALL_WINDOWS = 4
RECORD = ("w2_fallback",)


@dataclass(frozen=True)
class Point:
    """One window of the fundamental's identification: its end (s), ``x``, ``|E|``, valve-limited, the
    ``x`` it set, the failed steps and the best ``|E|`` after it, and ``|kappa|`` after it (the secant's)."""

    t: float
    x: complex
    mag: float
    limited: bool
    after: complex
    fails: int
    best: float
    kappa: float = math.nan


def verdict(points: Sequence[Point]) -> str:
    """*stalled since T* (``x`` held over the last :data:`STALL_WINDOWS` windows, the failed steps used up;
    *every window limited* if so) or *searching, last move at T*."""
    if not points:
        return "no window"
    moves = [p.t for p in points if p.after != p.x]
    held = points[-STALL_WINDOWS:]
    if len(held) == STALL_WINDOWS and all(p.after == p.x for p in held) and held[-1].fails >= ID_FAILS:
        since = max((t for t in moves), default=points[0].t)
        tail = [p for p in points if p.t > since]
        return f"stalled since {since:.2f} s" + (", every window there limited" if all(p.limited for p in tail) else "")
    return f"searching, last move at {moves[-1]:.2f} s" if moves else "no move"


def replay(r: dict[str, np.ndarray]) -> tuple[list[Point], list[tuple[float, float, float]]]:
    """The run's identification windows and the level monitor's windows through the twin: (end, the last
    window's level, mode 1's measured level; kPa RMS) whenever one of the two changed."""
    ref = Mode2Reference(default_mode2_design())
    ident, point, monitor = ref.ident[0], LoopIdentifier.point, ref._level_monitor
    points: list[Point] = []
    levels: list[tuple[float, float, float]] = []
    now = [0.0]

    def logged(E, prior, e_ok, e_max, limited, fundamental, ctr, rad, x):  # type: ignore[no-untyped-def]
        x0 = complex(x[0], x[1])
        point(ident, E, prior, e_ok, e_max, limited, fundamental, ctr, rad, x)
        points.append(Point(now[0], x0, abs(complex(*E)), bool(limited), complex(x[0], x[1]), ident.fails, ident.best,
                            abs(complex(*ident.kap))))

    def level(e: float, omega: float, rr: float, sg: float) -> GuardTrip:
        before = (ref.lv_last, ref.lv_ref)
        why = monitor(e, omega, rr, sg)
        if ref.lv_last != before[0] or ref.lv_ref != before[1]:
            levels.append((now[0], math.sqrt(max(ref.lv_last, 0.0)) * 1e3, math.sqrt(max(ref.lv_ref, 0.0)) * 1e3))
        return why

    ident.point = logged  # type: ignore[method-assign]
    ref._level_monitor = level  # type: ignore[method-assign]
    for k in range(r["time"].size):
        now[0] = float(r["time"][k])
        ref.tick(r["input.p_ref"][k] / MPA, r["plant.p_c"][k] / MPA, r["plant.p_o"][k] / MPA, r["input.shaft_speed"][k], 0.0)
    return points, levels


def why(fmu_dir: Path, phase: float, duration: float, p_ref: float, windows: bool = False) -> list[str]:
    """The lines of one phase (``windows``: each window's point too)."""
    plant = {**bench.rig_fit_parameters(), "w2_phase": phase}
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=400.0, p_ref=p_ref, duration=duration)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=400.0, p_ref=p_ref, duration=duration, record=RECORD)
    omega = 400.0 * 2.0 * math.pi / 60.0
    one, two = parts(r1["time"], r1["plant.p_c"], r1["input.p_ref"], omega, 1.0, 1.0)[-1], \
        parts(r2["time"], r2["plant.p_c"], r2["input.p_ref"], omega, 1.0, 1.0)[-1]
    points, levels = replay({c: r2[c] for c in r2.columns})
    out = [f"w2 phase {phase:.2f} rad: final {bench.residual(r2) / bench.residual(r1):.3f} x mode 1; the last 1 s "
           f"1x {two.first / 1e3:.1f}, 2x {two.second / 1e3:.1f}, rest p-p {two.rest / 1e3:.1f}, mean - ref "
           f"{two.mean_offset / 1e3:.1f} kPa (mode 1's 1x {one.first / 1e3:.1f}, 2x {one.second / 1e3:.1f}, mean - ref "
           f"{one.mean_offset / 1e3:.1f})"]
    if points:
        p, best_unlimited, helpful = points[-1], math.inf, 0
        for q in points:
            helpful += q.limited and q.mag < best_unlimited < math.inf
            best_unlimited = q.mag if not q.limited and q.mag < best_unlimited else best_unlimited
        state = verdict(points) if not np.any(r2["controller.w2_fallback"]) else "cut by the guard (below)"
        out.append(f"  search: {state}; last window at {p.t:.2f} s x {p.x:.3f} |E| {p.mag:.3f} limited "
                   f"{int(p.limited)} fails {p.fails} best {p.best:.3f}; limited windows below the best unlimited "
                   f"|E| then: {helpful} of {sum(q.limited for q in points)} limited, {len(points)} windows")
    for q, before in zip(points if windows else [], [None, *points]):
        dx = abs(q.x - before.x) if before is not None else math.nan
        out.append(f"  window {q.t:6.2f} s x {q.x.real:+.4f}{q.x.imag:+.4f}j |dx| {dx:.4f} |E| {q.mag:.3f} limited "
                   f"{int(q.limited)} |kappa| {q.kappa:.3f} fails {q.fails} best {q.best:.3f}")
    fb = r2["controller.w2_fallback"]
    trip = np.nonzero(fb)[0]
    t = r1["time"]
    m = metrics.window_mask(t, t[-1] - 1.0, t[-1])
    e1 = metrics.detrended(t[m], r1["plant.p_c"][m] - r1["input.p_ref"][m])
    if trip.size:
        at = float(r2["time"][trip[0]])
        seen = [(v, m1) for s, v, m1 in levels if s <= at + 1e-9]
        shown = [v for i, (v, _) in enumerate(seen) if i == 0 or v != seen[i - 1][0]][-6:]
        out.append(f"  guard: {GuardTrip(int(fb[trip[0]])).name} at {at:.3f} s; level windows before it "
                   f"{' '.join(f'{v:.1f}' for v in shown)} kPa RMS, mode 1's measured "
                   f"{seen[-1][1] if seen else math.nan:.1f}, mode 1's settled {float(np.sqrt(np.mean(e1 ** 2))) / 1e3:.1f}")
    else:
        out.append("  guard: no trip")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="w2_phase_why.py", description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, default=None, help="a folder with the FMUs (default: the FMU cache's)")
    p.add_argument("--phases", default=",".join(f"{v:.4f}" for v in PHASES), help="w2 phases (rad, comma-separated)")
    p.add_argument("--duration", type=float, default=bench.CHANGE_AT + bench.CONVERGENCE_RUN, help="s (default 6)")
    p.add_argument("--p-ref", type=float, default=bench.P_REF, help="the constant reference (MPa, default 0.7)")
    p.add_argument("--windows", action="store_true", help="also each window: x, |dx| from the one before, |E|, "
                   "valve-limited, |kappa| after its secant (the prior's until one), failed steps, best |E|")
    try:
        a = p.parse_args(argv)
        fmu_dir = a.fmu_dir if a.fmu_dir is not None else bench.current_fmu_dir()
        phases = bench.phase_list("--phases", a.phases)
    except InputError as e:
        print(f"w2_phase_why.py: {e}", file=sys.stderr)
        return 2
    print(f"the paper's design on the rig-fit plant, mode 2 as default, cold at {a.p_ref:g} MPa, 400 rpm, {a.duration:g} s")
    for phase in phases:
        print("\n".join(why(fmu_dir, phase, a.duration, a.p_ref, a.windows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
