"""How long ``smartbrake design --plant FIT.toml`` takes, before and after its speed-up, and where the time goes now.

Each run is the same command in a fresh subprocess (imports and all, as a user meets it), on the
path as shipped (*after*) and on the path before (*before*: the design's BLAS with OpenBLAS's own
number of threads, :data:`smartbrake.controller.blas.BLAS_THREADS` = None, and the prediction's rig
emulator on its own thread, :data:`smartbrake.scenarios.predict.TRANSPORT` = ``"virtual"``; both
make the mode-2 schedule once and keep EmulatorPeriodEnd's payloads), in turns, ``--runs`` times
each. Printed: the median wall time and CPU time (user + system of the subprocess and its workers)
of each path, the ratios before / the others (the baseline is measured in the same run, on the same
machine under the same load), whether the design files and printouts are byte for byte the same on
every path and run, then a cProfile of one more run on the shipped path: the top entries by cumulative time (the
project's own functions) and by own time.

    .venv/bin/python benchmarks/design_speed.py [--plant rig-fit] [--runs 1] [--no-predict] [--top 15]

``--plant`` takes what ``design --plant`` takes (default the shipped rig-fit set; a fit from
``smartbrake identify`` such as ``DIR/flow_3/fit.toml`` kept by ``rig_to_design.py --logs DIR``). Figures, not assertions: a
loaded machine moves them, the ratio less so. The gain is largest on a loaded machine, where
OpenBLAS's waiting threads cost the most.

Tried and not kept: the prediction's 18 runs in worker processes forked from the design's (as many as
cores, the schedules and the rig layer made before the fork for the workers to inherit; the same
prediction). On this 2-core machine under load (load average 5-7 from other work) it cost CPU and
gained no wall time: rig-fit, the median of 2 runs, 25.6 s wall and 13.5 s CPU against 22.7 s and
11.9 s with the runs in one process (before: 32.0 s, 14.5 s); a core is only there to use when the
machine is otherwise idle.
"""

from __future__ import annotations

import difflib
import io
import pstats
import re
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from smartbrake.arguments import Parser, WholeNumber
from smartbrake.errors import InputError
from smartbrake.tempdirs import TempFolder

#: The subprocess: the path's switches, then ``smartbrake design`` (profiled into argv[2] when given).
CHILD = """
import sys
import smartbrake.controller.blas as blas
import smartbrake.scenarios.predict as predict
if sys.argv[1] == "before":
    blas.BLAS_THREADS = None
    predict.TRANSPORT = "virtual"
from smartbrake.cli import main
args = ["design", *sys.argv[3:]]
if sys.argv[2]:
    import cProfile
    profile = cProfile.Profile()
    code = profile.runcall(main, args)
    profile.dump_stats(sys.argv[2])
else:
    code = main(args)
sys.exit(code)
"""
PATHS = ("before", "after")


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run(path: str, design_args: list[str], output: Path, profile: Path | None = None) -> tuple[float, float, str]:
    """One ``design`` on ``path``: wall time, CPU time (s) and what it printed (the output's name replaced)."""
    cpu, started = _children_cpu(), time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", CHILD, path, str(profile or ""), *design_args, "-o", str(output)],
                          capture_output=True, text=True)
    wall, cpu = time.perf_counter() - started, _children_cpu() - cpu
    if proc.returncode != 0:
        raise SystemExit(f"design on the {path} path exited {proc.returncode}:\n{proc.stdout}{proc.stderr}")
    return wall, cpu, (proc.stdout + proc.stderr).replace(str(output), "OUT")


def top_entries(profile: Path, top: int) -> str:
    """The profile's top entries: the project's functions by cumulative time, then all by own time."""
    out = io.StringIO()
    stats = pstats.Stats(str(profile), stream=out)
    stats.sort_stats("cumulative").print_stats(r"smartbrake/(controller|scenarios|hil|master)/", top)
    stats.sort_stats("tottime").print_stats(top)
    lines = [line for line in out.getvalue().splitlines()
             if line.strip() and not line.startswith(("   Ordered", "   List")) and not re.match(r"\w{3} \w{3} +\d", line)]
    return "\n".join(re.sub(r"\S*/(smartbrake|site-packages)/", r"\1/", line) for line in lines)


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="design_speed.py", description=__doc__.splitlines()[0])
    p.add_argument("--plant", default="rig-fit", help="the plant parameter set (default rig-fit)")
    p.add_argument("--runs", type=WholeNumber("a count", 1), default=1, help="runs of each path (default 1)")
    p.add_argument("--no-predict", action="store_true", help="time the design without its prediction")
    p.add_argument("--top", type=WholeNumber("a count", 1), default=15, help="profile entries shown (default 15)")
    try:
        a = p.parse_args(argv)
    except InputError as e:
        print(f"design_speed.py: {e}", file=sys.stderr)
        return 2
    design_args = ["--plant", a.plant, *(["--no-predict"] if a.no_predict else [])]
    times: dict[str, list[tuple[float, float]]] = {path: [] for path in PATHS}
    outputs: dict[str, set[tuple[bytes, str]]] = {path: set() for path in PATHS}
    with TempFolder("design_speed") as folder:
        for k in range(a.runs):
            for path in PATHS:
                output = folder / f"{path}-{k}.json"
                wall, cpu, printed = run(path, design_args, output)
                times[path].append((wall, cpu))
                outputs[path].add((output.read_bytes(), printed))
                print(f"  run {k + 1} {path:<6}: {wall:6.2f} s wall, {cpu:6.2f} s CPU", file=sys.stderr, flush=True)
        profile = folder / "after.prof"
        run("profile", design_args, folder / "profiled.json", profile)
        profiled = top_entries(profile, a.top)
    wall = {path: statistics.median(w for w, _ in times[path]) for path in PATHS}
    cpu = {path: statistics.median(c for _, c in times[path]) for path in PATHS}
    same = len(set().union(*outputs.values())) == 1
    print(f"smartbrake design {' '.join(design_args)}: median of {a.runs} run(s) each, fresh processes")
    print(f"  {'path':<8} {'wall (s)':>9} {'CPU (s)':>9}")
    for path in PATHS:
        print(f"  {path:<8} {wall[path]:9.2f} {cpu[path]:9.2f}")
    print(f"  before / after: {wall['before'] / wall['after']:.2f} x wall, {cpu['before'] / cpu['after']:.2f} x CPU")
    print(f"  design file and printout byte for byte the same on every path and run: {'yes' if same else 'NO'}")
    if not same:  # what differs, for a look
        (first, first_printed), *others = sorted(set().union(*outputs.values()))
        for data, printed in others:
            print("\n".join(difflib.unified_diff(first_printed.splitlines(), printed.splitlines(), lineterm="", n=0)))
            print("  (the design files differ too)" if data != first else "  (the design files are the same)")
    print(f"\nwhere the time goes now (cProfile of one more run on the shipped path, {time.strftime('%H:%M')}):")
    print(profiled)
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
