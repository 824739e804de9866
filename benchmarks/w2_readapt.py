"""Mode 2 after a speed step once adapted, against a cold start, both timed from the search's start.

The goal table's rig-fit speed-step row (``w2_cancellation.py --adaptive``: the paper's design on the
rig-fit plant, the default mode 2, 200 -> 400 rpm at 3 s) ends at 0.287 x mode 1 over 2-3 s after the
step (0.418 before model.c's ``id_carry``), its cold start at 400 rpm at 0.337 over 2-3 s and 0.111 over
5-6 s. The speed doubles, more than ``ID_MOVED``: the identification restarts with ``c``
carried to the new frequency, its phase scaled (cancellation docstring, 8): this prints both runs' residual p-p over mode 1's
(the last 1 s of a 6-s mode-1 run at 400 rpm) in 1-s windows from the start of the search at 400 rpm
(0 s for the cold start, the step for the other), lock-step, no noise (~20 s)::

    .venv/bin/python benchmarks/w2_readapt.py [--fmu-dir DIR] [--windows]

``--windows`` also prints the step run's window points (``c``, ``|E|``, valve-limited, failed steps,
...) through the Python twin, as ``w2_replay_windows.py`` does for a rig log.

Exit code 0.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

import w2_cancellation as bench
from smartbrake.fmu_src.controller_defaults import default_mode2_design
from smartbrake.master.recorder import Result
from smartbrake.scenarios import metrics
from w2_replay_windows import window_points

STEP_AT = 3.0
#: 1-s windows from the search's start at 400 rpm
WINDOWS = 6


def table(fmu_dir: Path, windows: list[str] | None = None) -> list[tuple[float, float]]:
    """(cold start, after the step) p-p over mode 1's, per 1-s window from the search's start; the
    step run's window points appended to ``windows`` if given."""
    plant = bench.rig_fit_parameters()
    res1 = bench.residual(bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=6.0))
    cold = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=float(WINDOWS))
    step = bench.simulate(fmu_dir, 2, plant, rpm=lambda t: np.where(t < STEP_AT, 200.0, 400.0),
                          duration=STEP_AT + WINDOWS)
    if windows is not None:
        diff, lines = window_points(default_mode2_design(), {c: step[c] for c in step.columns}, "input.shaft_speed", None)
        windows.extend([f"max |u_v twin - FMU| {diff:.1e} V; the step run's window points:", *lines])

    def pp(r: Result, start: float) -> float:
        t = r["time"]
        m = metrics.window_mask(t, start, start + 1.0)
        return metrics.peak_to_peak(t[m], r["plant.p_c"][m]) / res1

    return [(pp(cold, float(s)), pp(step, STEP_AT + s)) for s in range(WINDOWS)]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="w2_readapt.py", description=__doc__.splitlines()[0])
    p.add_argument("--fmu-dir", type=Path, default=None, help="a folder with the FMUs (default: the FMU cache's)")
    p.add_argument("--windows", action="store_true", help="also the step run's window points (the Python twin)")
    a = p.parse_args(argv)
    fmu_dir = a.fmu_dir if a.fmu_dir is not None else bench.current_fmu_dir()
    windows: list[str] | None = [] if a.windows else None
    print("the paper's design on the rig-fit plant, mode 2 as default; p-p / mode 1 from the search's start at 400 rpm")
    for s, (c, st) in enumerate(table(fmu_dir, windows)):
        print(f"  {s}-{s + 1} s: cold start {c:.3f}, after the 200 -> 400 rpm step {st:.3f}")
    if windows is not None:
        print("\n".join(windows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
