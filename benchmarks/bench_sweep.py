"""The 1000-run Monte Carlo as a user runs it, sweep throughput on 1 and 2 workers, and one run's memory.

Usage: ``.venv/bin/python benchmarks/bench_sweep.py [SCENARIO] [--samples 1000] [--workers 1 2] [--quick]``

The defaults measure issue #13's goal: a Monte Carlo of 1000 runs of the scenario stretched to
10 s, on 2 workers, in <= 8 s wall for the whole process, and >= 1.8x from 1 to 2 workers.
``--quick`` is 100 runs of 3 s (a check that it works, not the goal). It prints, in one run:

- the whole ``smartbrake sweep`` process, started as a user would (a child process, timed
  from outside, on 2 workers): its wall time, the CPU of every process of its tree (read from
  /proc while it runs: the workers are grandchildren that no wait accounts for), split into
  the client, the fork server and the workers, and the runs' own wall time (from the sweep's
  summary line) against the rest (start-up, results, figures);
- per worker count, the same runs in this process on a local pool: runs/s (wall, from the
  first task to the last result), the workers' CPU for them, runs per CPU second, and the
  share of that CPU that is the closed loop's bare stepping (the master's C-loop cost per
  step, measured here, times the steps);
- the scaling from the first to the last worker count, by wall clock and as projected from
  the CPU (what the same runs would do on idle cores, CPU the only limit);
- the peak RSS of one ``smartbrake run`` of the scenario.

The load average is printed beside each figure: on a shared machine read the CPU figures and
the projection; the wall-clock goals are for an idle one.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from smartbrake.arguments import Parser, Quantity, WholeNumber
from smartbrake.errors import InputError
from smartbrake.fmu_src.build import build
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot, plant_fmu_slot
from smartbrake.scenarios.load import load_scenario
from smartbrake.scenarios.sweep import run_sweep, sweep_runs
from smartbrake.scenarios.sweep_engine import local_engine
from smartbrake.tempdirs import TempFolder
from smartbrake.units import DURATION

ROOT = Path(__file__).resolve().parents[1]
SMARTBRAKE = Path(sys.executable).with_name("smartbrake")
_TICK = os.sysconf("SC_CLK_TCK")


def _processes() -> dict[int, tuple[int, int, float, str]]:
    """Every process: pid -> (parent pid, session, CPU s so far, command line)."""
    found = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            command = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError):
            continue  # it ended meanwhile
        found[int(entry)] = (int(fields[1]), int(fields[3]), (int(fields[11]) + int(fields[12])) / _TICK, command)
    return found


def _descendants_cpu(root: int) -> float:
    """CPU seconds of every living process below ``root``."""
    table = _processes()
    below, pending = set(), [root]
    while pending:
        parent = pending.pop()
        children = [pid for pid, (ppid, *_) in table.items() if ppid == parent]
        below.update(children)
        pending += children
    return sum(table[pid][2] for pid in below)


def _role(pid: int, client: int, seen: dict[int, tuple[int, int, float, str]]) -> str:
    ppid, _, _, command = seen[pid]
    if pid == client:
        return "client (smartbrake sweep)"
    if "forkserver" in command and ppid == client:
        return "fork server"
    if ppid in seen and "forkserver" in seen[ppid][3]:
        return "workers"
    return "other (resource tracker)"


def whole_process(argv: list[str]) -> tuple[float, dict[str, list[float]], str, int]:
    """(wall s, role -> CPU s of each of its processes, stdout, exit code) of one command's tree.

    The command runs in a session of its own, whose processes are read from /proc every
    20 ms (a process's last 20 ms can be missed)."""
    started = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    seen: dict[int, tuple[int, int, float, str]] = {}
    while proc.poll() is None:
        for pid, (ppid, session, cpu, command) in _processes().items():
            if session == proc.pid:  # parent and command as first seen (an orphan's parent becomes init,
                first = seen.get(pid, (ppid, session, cpu, command))  # a zombie's command line empty)
                seen[pid] = (first[0], session, max(cpu, first[2]), first[3])
        time.sleep(0.02)
    wall = time.perf_counter() - started
    stdout = proc.stdout.read().decode() if proc.stdout is not None else ""
    if proc.returncode not in (0, 1):
        print(proc.stderr.read().decode() if proc.stderr is not None else "", file=sys.stderr)
    roles: dict[str, list[float]] = {}
    for pid, (_, _, cpu, _) in seen.items():
        roles.setdefault(_role(pid, proc.pid, seen), []).append(cpu)
    return wall, roles, stdout, proc.returncode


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


def _load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def main(argv: Sequence[str] | None = None) -> int:
    parser = Parser(prog="bench_sweep.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", nargs="?", type=Path, default=ROOT / "scenarios" / "sweep_plant_tolerance.toml")
    parser.add_argument("--samples", type=WholeNumber("a number of samples", 1), default=1000, help="runs of the Monte Carlo (default 1000)")
    duration = Quantity(DURATION, positive=True)
    parser.add_argument("--duration", type=duration, default=10.0, help=duration.help("simulated time per run", "10 s"))
    parser.add_argument("--workers", type=WholeNumber("a number of workers", 1), nargs="+", default=[1, 2], help="worker counts to compare")
    parser.add_argument("--quick", action="store_true", help="100 runs of 3 s: that it works, not the goal")
    try:
        args = parser.parse_args(argv)
    except InputError as e:
        print(f"bench_sweep.py: {e}", file=sys.stderr)
        return 2
    if args.quick:
        args.samples, args.duration = 100, 3.0
    print(f"the machine is shared with other work: {_load()} at the start; the goals are for an idle machine, "
          "read the CPU figures and the projection here")
    with TempFolder("sweep") as tmp:
        text = args.scenario.read_text(encoding="utf-8")
        text = re.sub(r'(?m)^duration = .*$', f'duration = "{args.duration:g} s"', text, count=1)
        text = re.sub(r"(?m)^samples = .*$", f"samples = {args.samples}", text, count=1)
        mc = tmp / "monte_carlo.toml"
        mc.write_text(text, encoding="utf-8")
        scenario = load_scenario(mc)
        n = len(sweep_runs(scenario))
        fmus = {name: build(name, tmp / "fmu").path for name in ("HydraulicBrake", "BrakeController")}
        per_step = stepping_cost(fmus, 10_000)
        bare_run = per_step * scenario.steps()
        print(f"{scenario.name}: {n} runs of {scenario.duration:g} s at {scenario.communication_step * 1e3:g} ms, "
              f"{n * scenario.steps():.3g} closed-loop steps; the master's C loop steps a run in "
              f"{bare_run * 1e3:.2f} ms of CPU ({per_step * 1e9:.0f} ns/step)")

        wall, roles, stdout, rc = whole_process([str(SMARTBRAKE), "sweep", str(mc), "--workers", "2", "--fmu-dir",
                                                 str(tmp / "fmu"), "-o", str(tmp / "mc")])
        cpu = sum(sum(values) for values in roles.values())
        runs_wall = re.search(r" in ([0-9.]+) s \(", stdout)
        runs = float(runs_wall[1]) if runs_wall else math.nan
        print(f"\nMonte Carlo, `smartbrake sweep` on 2 workers, whole process: {wall:.2f} s wall (goal <= 8 s on an "
              f"idle machine), {cpu:.2f} s CPU in all its processes, exit {rc} ({_load()})")
        print(f"  the runs {runs:.2f} s wall, the rest (start-up, results, figures) {wall - runs:.2f} s")
        for role, values in sorted(roles.items()):
            print(f"  {role}: {len(values)} process(es), CPU s " + ", ".join(f"{v:.2f}" for v in sorted(values)))
        workers_cpu = sum(roles.get("workers", []))
        print(f"  workers {workers_cpu:.2f} s CPU = {workers_cpu / n * 1e3:.2f} ms per run, of which bare stepping "
              f"{bare_run / (workers_cpu / n):.0%}; on 2 idle cores the tree's CPU alone would take "
              f"{cpu / 2:.2f} s")

        print(f"\n{'workers':>7} {'runs/s':>8} {'worker CPU [s]':>15} {'runs/CPU s':>11} {'bare share':>11}  load")
        tables, rates, cpus = [], [], []
        for workers in args.workers:
            with local_engine(workers) as engine:
                engine.ready()
                before = _descendants_cpu(os.getpid())
                table = run_sweep(scenario, None, engine=engine, fmus=fmus, plots=False)
                spent = _descendants_cpu(os.getpid()) - before
            tables.append(table.rows)
            rates.append(n / table.elapsed)
            cpus.append(spent)
            print(f"{workers:>7} {rates[-1]:>8.1f} {spent:>15.2f} {n / spent:>11.1f} {bare_run * n / spent:>10.0%}  "
                  f"{_load()}")
        same = all(rows == tables[0] for rows in tables)
        print(f"same table on every worker count: {same}")
        if len(args.workers) >= 2:
            a, b = args.workers[0], args.workers[-1]
            print(f"scaling {a} -> {b} workers: {rates[-1] / rates[0]:.2f}x by wall clock (goal >= 1.8x on an idle "
                  f"machine; {_load()}); by CPU the runs cost {cpus[-1] / cpus[0]:.2f}x the workers' CPU on {b}, "
                  f"so on {b} idle cores they would go {b / a * cpus[0] / cpus[-1]:.2f}x as fast")

        rss = peak_rss_mb([str(SMARTBRAKE), "run", str(args.scenario), "--fmu-dir", str(tmp / "fmu"),
                           "-o", str(tmp / "one")])
        print(f"\npeak RSS of one `smartbrake run {args.scenario.name}`: {rss:.0f} MB")
    return 0 if same and rc in (0, 1) else 1


if __name__ == "__main__":
    sys.exit(main())
