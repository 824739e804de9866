"""Start-up time of the command line, the scenario package and the pytest plugin (issue 12).

Each figure is the median of several runs, each in a fresh subprocess (so nothing is
cached in the interpreter; the OS file cache is warm after the first run, which is what a
user meets from the second call on): the wall time, and the CPU time (user + system) of
the subprocess, which does not grow when other work shares the machine. The bare
interpreter start (``python -c pass``) is measured in the same run, as the baseline the
figures include. Then ``python -X importtime`` of ``smartbrake validate`` names what its
start-up time goes to: the import time per package (a module's own time, summed over the
package's modules; ``smartbrake.scenarios.schema`` counts as its own package).

    python benchmarks/bench_startup.py [--runs N] [--top N]

Bounds (issue 12): ``smartbrake --help`` <= 0.3 s, ``smartbrake validate FILE`` <= 1.0 s,
``import smartbrake.scenarios`` <= 0.5 s, and the pytest plugin adds <= 0.2 s to a
one-test run. The script prints every figure with its bound; it never fails on a slow
machine (figures, not assertions).
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from smartbrake.arguments import Parser, WholeNumber
from smartbrake.errors import InputError
from smartbrake.tempdirs import TempFolder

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
    parser = Parser(prog="bench_startup.py", description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=WholeNumber("a number of runs", 1), default=7, help="runs per figure (default 7); the median is printed")
    parser.add_argument("--top", type=WholeNumber("a number of packages", 1), default=8, help="packages listed by import time (default 8)")
    try:
        args = parser.parse_args(argv)
    except InputError as e:
        print(f"bench_startup.py: {e}", file=sys.stderr)
        return 2
    n = args.runs
    py = sys.executable
    with TempFolder("startup") as tmp:
        one = tmp / "test_one.py"
        one.write_text("def test_one() -> None:\n    assert 1 + 1 == 2\n")
        pytest_cmd = [py, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(one)]
        timed(pytest_cmd, 1, tmp)  # warm the file cache
        bare = timed([py, "-c", "pass"], n)
        figures = [
            ("smartbrake --help", timed([*_smartbrake(), "--help"], n), 0.3),
            (f"smartbrake validate {EXAMPLE.name}", timed([*_smartbrake(), "validate", str(EXAMPLE)], n), 1.0),
            ("import smartbrake.scenarios", timed([py, "-c", "import smartbrake.scenarios"], n), 0.5),
            ("import smartbrake.scenarios.load (the schema)", timed([py, "-c", "import smartbrake.scenarios.load"], n), None),
            ("pytest, one test, with the plugin", timed(pytest_cmd, n, tmp), None),
            ("pytest, one test, -p no:smartbrake_scenarios", timed([*pytest_cmd, "-p", "no:smartbrake_scenarios"], n, tmp),
             None),
            ("import pytest, then the plugin", timed([py, "-c", "import pytest, smartbrake.scenarios.pytest_plugin"], n), None),
            ("import pytest", timed([py, "-c", "import pytest"], n), None),
        ]
    print(f"start-up, median of {n} runs in subprocesses ({py})")
    print(f"  {'':<48} {'wall':>8} {'CPU':>8}  bound")
    print(f"  {'python -c pass (baseline)':<48} {bare[0]:7.3f}s {bare[1]:7.3f}s")
    for name, (wall, cpu), bound in figures:
        print(f"  {name:<48} {wall:7.3f}s {cpu:7.3f}s  {_verdict(wall, cpu, bound)}")
    # What the plugin adds: the difference of two pytest runs (noisy on a loaded machine, where a
    # pytest run's CPU time varies by more than the plugin's cost), and of its import alone.
    for label, (with_, without) in (("the plugin adds to the pytest run", (figures[-4][1], figures[-3][1])),
                                    ("the plugin's import adds", (figures[-2][1], figures[-1][1]))):
        wall, cpu = with_[0] - without[0], with_[1] - without[1]
        print(f"  {label:<48} {wall:7.3f}s {cpu:7.3f}s  {_verdict(wall, cpu, 0.2)}")
    validate = [py, "-X", "importtime", "-m", "smartbrake", "validate", str(EXAMPLE)]
    offenders = import_times(subprocess.run(validate, capture_output=True, text=True, check=True).stderr)
    total = sum(offenders.values())
    print(f"import time of smartbrake validate by package (-X importtime, wall, one run): {total:.3f} s in all")
    for package, seconds in sorted(offenders.items(), key=lambda item: -item[1])[: args.top]:
        print(f"  {package:<48} {seconds:7.3f}s {seconds / total:6.1%}")
    return 0


def import_times(report: str) -> dict[str, float]:
    """Seconds of import per package from ``-X importtime``'s report: each module's own time,
    summed over the top-level package (over the first two names for ``smartbrake.*``)."""
    totals: dict[str, float] = {}
    for line in report.splitlines():
        fields = line.removeprefix("import time:").split("|")
        if len(fields) != 3 or not fields[0].strip().isdigit():
            continue  # the header, or another line on stderr
        names = fields[2].strip().split(".")
        package = ".".join(names[:3] if names[0] == "smartbrake" else names[:1])
        totals[package] = totals.get(package, 0.0) + int(fields[0]) * 1e-6
    return totals


def _verdict(wall: float, cpu: float, bound: float | None) -> str:
    if bound is None:
        return ""
    return f"{bound:g} s: wall {'within' if wall <= bound else 'OVER'}, CPU {'within' if cpu <= bound else 'OVER'}"


if __name__ == "__main__":
    sys.exit(main())
