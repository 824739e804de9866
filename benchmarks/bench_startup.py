"""Start-up time of the command line, the scenario package and the pytest plugin (issue 12).

Each figure is the median of several runs, each in a fresh subprocess (so nothing is
cached in the interpreter; the OS file cache is warm after the first run, which is what a
user meets from the second call on): the wall time, and the CPU time (user + system) of
the subprocess, which does not grow when other work shares the machine. The bare
interpreter start (``python -c pass``) is measured in the same run, as the baseline the
figures include.

    python benchmarks/bench_startup.py [--runs N]

Bounds (issue 12): ``smartbrake --help`` <= 0.3 s, ``smartbrake validate FILE`` <= 1.0 s,
``import smartbrake.scenarios`` <= 0.5 s, and the pytest plugin adds <= 0.2 s to a
one-test run. The script prints every figure with its bound; it never fails on a slow
machine (figures, not assertions).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "scenarios" / "example.toml"


def _smartbrake() -> list[str]:
    """The installed console script next to this interpreter, else ``python -m smartbrake``."""
    script = Path(sys.executable).with_name("smartbrake")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "smartbrake"]


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(cmd: Sequence[str], runs: int, cwd: Path | None = None) -> tuple[float, float]:
    """Median wall time and median CPU time [s] of ``runs`` runs of ``cmd`` (each must exit 0)."""
    walls, cpus = [], []
    for _ in range(runs):
        cpu, started = _children_cpu(), time.perf_counter()
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
        walls.append(time.perf_counter() - started)
        cpus.append(_children_cpu() - cpu)
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stdout}{proc.stderr}")
    return statistics.median(walls), statistics.median(cpus)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="runs per figure (default 7); the median is printed")
    args = parser.parse_args(argv)
    n = args.runs
    py = sys.executable
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        one = Path(tmp) / "test_one.py"
        one.write_text("def test_one() -> None:\n    assert 1 + 1 == 2\n")
        pytest_cmd = [py, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(one)]
        timed(pytest_cmd, 1, Path(tmp))  # warm the file cache
        bare = timed([py, "-c", "pass"], n)
        figures = [
            ("smartbrake --help", timed([*_smartbrake(), "--help"], n), 0.3),
            (f"smartbrake validate {EXAMPLE.name}", timed([*_smartbrake(), "validate", str(EXAMPLE)], n), 1.0),
            ("import smartbrake.scenarios", timed([py, "-c", "import smartbrake.scenarios"], n), 0.5),
            ("import smartbrake.scenarios.load (the schema)", timed([py, "-c", "import smartbrake.scenarios.load"], n), None),
            ("pytest, one test, with the plugin", timed(pytest_cmd, n, Path(tmp)), None),
            ("pytest, one test, -p no:smartbrake_scenarios", timed([*pytest_cmd, "-p", "no:smartbrake_scenarios"], n, Path(tmp)),
             None),
        ]
    print(f"start-up, median of {n} runs in subprocesses ({py})")
    print(f"  {'':<48} {'wall':>8} {'CPU':>8}  bound")
    print(f"  {'python -c pass (baseline)':<48} {bare[0]:7.3f}s {bare[1]:7.3f}s")
    for name, (wall, cpu), bound in figures:
        print(f"  {name:<48} {wall:7.3f}s {cpu:7.3f}s  {_verdict(wall, cpu, bound)}")
    (wall_with, cpu_with), (wall_without, cpu_without) = figures[-2][1], figures[-1][1]
    print(f"  {'the plugin adds':<48} {wall_with - wall_without:7.3f}s {cpu_with - cpu_without:7.3f}s  "
          f"{_verdict(wall_with - wall_without, cpu_with - cpu_without, 0.2)}")
    return 0


def _verdict(wall: float, cpu: float, bound: float | None) -> str:
    if bound is None:
        return ""
    return f"{bound:g} s: wall {'within' if wall <= bound else 'OVER'}, CPU {'within' if cpu <= bound else 'OVER'}"


if __name__ == "__main__":
    sys.exit(main())
