"""Sweep throughput on Dask, a 1000-run Monte Carlo as a whole process, and one run's memory.

Usage: ``.venv/bin/python benchmarks/bench_sweep.py [SCENARIO] [--workers 1 2] [--samples 1000]``

Prints, in one run:

- per worker count, the runs per second of the sweep itself (from the first task submitted
  to the last result) and with the cluster's start-up; the workers' CPU seconds for the
  runs and the runs per CPU second of a worker; whether every worker count gives the same
  table; runs/s per core against the bare stepping cost (the scenario's steps at the
  master's C-loop cost per step, measured here);
- the scaling from the first to the last worker count: by wall clock (>= 1.8x on an idle
  machine for 1 -> 2) and, for a loaded machine, by CPU time (the workers' total CPU for the
  same runs: 1.0 means no work is added by spreading them);
- a Monte Carlo of ``--samples`` runs of the scenario stretched to 10 s, run as
  ``smartbrake sweep`` in a child process on 2 workers: the whole process tree's wall and
  CPU time, per process (read from /proc while it runs: the Dask workers are not children
  that a wait could account for). The machine is shared: read the CPU time and the ratios;
- the peak RSS of one ``smartbrake run`` of the scenario (the nominal run, no sweep).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from distributed import Client

from smartbrake.fmu_src.build import build
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.sweep import _warm_up, local_cluster, run_sweep, sweep_runs

ROOT = Path(__file__).resolve().parents[1]
SMARTBRAKE = Path(sys.executable).with_name("smartbrake")


_TICK = os.sysconf("SC_CLK_TCK")


def _session_cpu(session: int, seen: dict[int, tuple[float, str]]) -> None:
    """Add every process of ``session`` to ``seen``: pid -> (CPU s so far, its command line)."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            if int(fields[3]) != session:
                continue
            cpu = (int(fields[11]) + int(fields[12])) / _TICK  # utime + stime
            command = seen[int(entry)][1] if int(entry) in seen else \
                Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError, IndexError):
            continue  # it ended meanwhile
        seen[int(entry)] = (cpu, command)


def _process_tree(argv: list[str]) -> tuple[float, dict[int, tuple[float, str]], int]:
    """(wall s, pid -> (CPU s, command) of every process of the command's tree, exit code).

    The command runs in a session of its own, whose processes are read from /proc every
    20 ms (a process's last 20 ms can be missed)."""
    started = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    seen: dict[int, tuple[float, str]] = {}
    while proc.poll() is None:
        _session_cpu(proc.pid, seen)
        time.sleep(0.02)
    wall = time.perf_counter() - started
    stderr = proc.stderr.read().decode() if proc.stderr is not None else ""
    if proc.returncode not in (0, 1):
        print(stderr, file=sys.stderr)
    return wall, seen, proc.returncode


def _role(command: str) -> str:
    if "forkserver" in command:
        return "forked (Dask worker or fork server)"
    if "resource_tracker" in command:
        return "resource tracker"
    return "smartbrake sweep (client, scheduler)"


def _workers_cpu(client: Any) -> float:
    """The CPU seconds every worker of ``client`` has used so far, summed."""
    return float(sum(client.run(time.process_time).values()))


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
        print(f"{'workers':>7} {'runs/s':>8} {'with start-up':>14} {'worker CPU [s]':>15} {'runs/CPU s':>11} "
              f"{'runs/s/core vs bare':>20}")
        tables, rates, cpus = [], [], []
        for workers in args.workers:
            started = time.perf_counter()
            with local_cluster(workers) as cluster, Client(cluster) as client:
                client.run(_warm_up)  # the imports, so that the CPU below is the runs'
                before = _workers_cpu(client)
                table = run_sweep(scenario, None, client=client, fmus=fmus, plots=False)
                cpu = _workers_cpu(client) - before
            total = time.perf_counter() - started
            tables.append(table.rows)
            rate = n / table.elapsed
            rates.append(rate)
            cpus.append(cpu)
            print(f"{workers:>7} {rate:>8.1f} {n / total:>14.1f} {cpu:>15.2f} {n / cpu:>11.1f} "
                  f"{rate / workers * bare_run:>19.3f}x")
        same = all(rows == tables[0] for rows in tables)
        print(f"same table on every worker count: {same}")
        print("(runs/s/core vs bare: the share of a core's time that is the closed loop's bare stepping; "
              "runs/CPU s: runs per CPU second of a worker, the measure that load does not halve)")
        if len(args.workers) >= 2:
            a, b = args.workers[0], args.workers[-1]
            print(f"scaling {a} -> {b} workers: {rates[-1] / rates[0]:.2f}x by wall clock (>= 1.8x on an idle "
                  f"machine); by CPU time the runs cost {cpus[-1] / cpus[0]:.2f}x the workers' CPU, so on {b} idle "
                  f"cores (CPU the only limit) the runs would go {b / a * cpus[0] / cpus[-1]:.2f}x as fast")

        if args.samples > 0:
            text = args.scenario.read_text(encoding="utf-8")
            text = re.sub(r'(?m)^duration = .*$', 'duration = "10 s"', text, count=1)
            text = re.sub(r"(?m)^samples = .*$", f"samples = {args.samples}", text, count=1)
            mc = Path(tmp) / "monte_carlo_10s.toml"
            mc.write_text(text, encoding="utf-8")
            wall, tree, rc = _process_tree([str(SMARTBRAKE), "sweep", str(mc), "--workers", "2", "--fmu-dir",
                                            str(Path(tmp) / "fmu"), "-o", str(Path(tmp) / "mc")])
            cpu = sum(c for c, _ in tree.values())
            steps = args.samples * 10_000
            print(f"\nMonte Carlo, {args.samples} runs of 10 s on 2 workers, whole `smartbrake sweep` process: "
                  f"{wall:.1f} s wall, {cpu:.1f} s CPU (all its processes), exit {rc}; "
                  f"{steps:.3g} closed-loop steps, {steps * per_step:.1f} s of them at the C loop's cost")
            roles: dict[str, list[float]] = {}
            for c, command in tree.values():
                roles.setdefault(_role(command), []).append(c)
            for role, values in sorted(roles.items()):
                print(f"  {role}: {len(values)} process(es), CPU s " + ", ".join(f"{v:.2f}" for v in sorted(values)))

        rss = peak_rss_mb([str(SMARTBRAKE), "run", str(args.scenario), "--fmu-dir", str(Path(tmp) / "fmu"),
                           "-o", str(Path(tmp) / "one")])
        print(f"\npeak RSS of one `smartbrake run {args.scenario.name}`: {rss:.0f} MB")
    return 0 if same and math.isfinite(per_step) else 1


if __name__ == "__main__":
    sys.exit(main())
