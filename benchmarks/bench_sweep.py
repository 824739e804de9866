"""Sweep throughput on Dask, a 1000-run Monte Carlo as a whole process, and one run's memory.

Usage: ``.venv/bin/python benchmarks/bench_sweep.py [SCENARIO] [--workers 1 2] [--samples 1000]``

Prints, in one run:

- per worker count, the runs per second of the sweep itself (from the first task submitted
  to the last result), the wall time including the cluster's start-up, and whether every
  worker count gives the same table; and runs/s per worker against the bare stepping cost
  (the scenario's steps at the master's C-loop cost per step, measured here);
- a Monte Carlo of ``--samples`` runs of the scenario stretched to 10 s, run as
  ``smartbrake sweep`` in a child process on 2 workers: the whole process's wall and CPU time
  (the machine is shared: the CPU time and the ratios are what to read);
- the peak RSS of one ``smartbrake run`` of the scenario (the nominal run, no sweep).
"""

from __future__ import annotations

import argparse
import math
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from smartbrake.fmu_src.build import build
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.sweep import run_sweep, sweep_runs

ROOT = Path(__file__).resolve().parents[1]
SMARTBRAKE = Path(sys.executable).with_name("smartbrake")


def _child(argv: list[str]) -> tuple[float, float, int]:
    """(wall s, CPU s of the child and its children, exit code) of one command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True)
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode not in (0, 1):
        print(proc.stderr, file=sys.stderr)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return wall, cpu, proc.returncode


def peak_rss_mb(argv: list[str]) -> float:
    """Peak RSS in MB of one command, read from a fresh interpreter that waits only for it."""
    code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], capture_output=True); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, check=True).stdout
    return int(out.split()[-1]) / 1024  # ru_maxrss is in KiB on Linux


def stepping_cost(fmus: dict[str, Path], steps: int) -> float:
    """CPU seconds per closed-loop step of the master's C loop (at 40 rad/s, mode 1)."""
    m = closed_loop(plant_fmu_slot(fmus["HydraulicBrake"]), controller_fmu_slot(fmus["BrakeController"]), 1e-3)
    signals = {"p_ref": np.full(steps + 1, 0.5e6), "shaft_speed": np.full(steps + 1, 40.0),
               "u_v_open_loop": np.full(steps + 1, 7.0)}
    marks: list[tuple[int, float]] = []
    m.run(steps * 1e-3, signals, {"controller": {"mode": 1}},
          progress=lambda k, _: marks.append((k, time.process_time())))
    (k0, a), (k1, b) = marks[0], marks[-1]
    return (b - a) / (k1 - k0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "sweep_plant_tolerance.toml")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--samples", type=int, default=1000, help="runs of the 10-s Monte Carlo (0: skip it)")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    n = len(sweep_runs(scenario))
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        fmus = {name: build(name, Path(tmp) / "fmu").path for name in ("HydraulicBrake", "BrakeController")}
        per_step = stepping_cost(fmus, 10_000)
        bare_run = per_step * scenario.steps()
        print(f"{scenario.name}: {n} runs of {scenario.duration:g} s at {scenario.communication_step * 1e3:g} ms; "
              f"the master's C loop steps a run in {bare_run * 1e3:.1f} ms of CPU ({per_step * 1e9:.0f} ns/step)")
        print(f"{'workers':>7} {'runs/s':>8} {'runs/s/worker':>14} {'vs bare stepping':>17} {'sweep [s]':>10} "
              f"{'with start-up [s]':>18}")
        tables = []
        for workers in args.workers:
            started = time.perf_counter()
            table = run_sweep(scenario, None, workers=workers, fmus=fmus, plots=False)
            total = time.perf_counter() - started
            tables.append(table.rows)
            rate = n / table.elapsed
            print(f"{workers:>7} {rate:>8.1f} {rate / workers:>14.1f} {rate / workers * bare_run:>16.3f}x "
                  f"{table.elapsed:>10.2f} {total:>18.2f}")
        same = all(rows == tables[0] for rows in tables)
        print(f"same table on every worker count: {same}")
        if len(args.workers) >= 2 and tables:
            print("(vs bare stepping: the share of a worker's time that is the closed loop's stepping)")

        if args.samples > 0:
            text = args.scenario.read_text(encoding="utf-8")
            text = re.sub(r'(?m)^duration = .*$', 'duration = "10 s"', text, count=1)
            text = re.sub(r"(?m)^samples = .*$", f"samples = {args.samples}", text, count=1)
            mc = Path(tmp) / "monte_carlo_10s.toml"
            mc.write_text(text, encoding="utf-8")
            wall, cpu, rc = _child([str(SMARTBRAKE), "sweep", str(mc), "--workers", "2", "--fmu-dir",
                                    str(Path(tmp) / "fmu"), "-o", str(Path(tmp) / "mc")])
            steps = args.samples * 10_000
            print(f"\nMonte Carlo, {args.samples} runs of 10 s on 2 workers, whole `smartbrake sweep` process: "
                  f"{wall:.1f} s wall, {cpu:.1f} s CPU (all processes), exit {rc}; "
                  f"{steps:.3g} closed-loop steps, {steps * per_step:.1f} s of them at the C loop's cost")

        rss = peak_rss_mb([str(SMARTBRAKE), "run", str(args.scenario), "--fmu-dir", str(Path(tmp) / "fmu"),
                           "-o", str(Path(tmp) / "one")])
        print(f"\npeak RSS of one `smartbrake run {args.scenario.name}`: {rss:.0f} MB")
    return 0 if same and math.isfinite(per_step) else 1


if __name__ == "__main__":
    sys.exit(main())
