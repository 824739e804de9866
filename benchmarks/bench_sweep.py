"""Sweep throughput on Dask: the shipped 200-run Monte Carlo sweep on 1 and 2 local workers.

Usage: ``.venv/bin/python benchmarks/bench_sweep.py [SCENARIO] [--workers 1 2]``

Prints, per worker count, the runs per second of the sweep itself (from the first task
submitted to the last result) and the wall time including the cluster's start-up, and
checks that every worker count gives the same table.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    from smartbrake.fmu_src.build import build
    from smartbrake.scenarios import load_scenario
    from smartbrake.scenarios.sweep import run_sweep, sweep_runs

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "sweep_plant_tolerance.toml")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    n = len(sweep_runs(scenario))
    with tempfile.TemporaryDirectory() as tmp:
        fmus = {name: build(name, Path(tmp)).path for name in ("HydraulicBrake", "BrakeController")}
        print(f"{scenario.name}: {n} runs of {scenario.duration:g} s at {scenario.communication_step * 1e3:g} ms")
        print(f"{'workers':>7} {'runs/s':>8} {'sweep [s]':>10} {'with start-up [s]':>18}")
        tables = []
        for workers in args.workers:
            started = time.perf_counter()
            table = run_sweep(scenario, None, workers=workers, fmus=fmus, plots=False)
            total = time.perf_counter() - started
            tables.append(table.rows)
            print(f"{workers:>7} {n / table.elapsed:>8.1f} {table.elapsed:>10.2f} {total:>18.2f}")
    same = all(rows == tables[0] for rows in tables)
    print(f"same table on every worker count: {same}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
