"""Fuzz our FMUs: 10^5 random FMI call sequences (seeded) through the ASan+UBSan build.

    .venv/bin/python benchmarks/fuzz_fmu.py [FMU] [--count 100000] [--seed 0]

The FMU defaults to build/fmu-sanitize/HydraulicBrake.fmu (built if missing). Sequences
come from tests/fmu_fuzz.py, the driver the CI fuzz test uses too; they run in
a subprocess with the sanitizer runtime preloaded. A crash or a hang (a sequence longer
than fmu_fuzz.SEQUENCE_TIMEOUT) is reported with the sequence's number; the run then goes on
after it in a new subprocess. Prints the count
and the number of problems; the exit code is 1 if there were any.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

from fmu_harness import TESTS, run_python, sanitizer_reports  # noqa: E402

from smartbrake.arguments import Parser, WholeNumber  # noqa: E402
from smartbrake.errors import InputError  # noqa: E402


def run_from(fmu: Path, seed: int, start: int, count: int, max_len: int):
    proc = run_python([str(TESTS / "fmu_fuzz.py"), "run", str(fmu), "--seed", str(seed), "--start", str(start),
                       "--count", str(count), "--max-len", str(max_len)], sanitized=True, timeout=None)
    reports = sanitizer_reports(proc.stderr)
    summary = json.loads(proc.stdout.strip().splitlines()[-1]) if proc.returncode == 0 and proc.stdout else None
    return proc, reports, summary


def last_sequence(stderr: str) -> int:
    marks = [line for line in stderr.splitlines() if line.startswith("#seq ")]
    return int(marks[-1].split()[1]) if marks else -1


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="fuzz_fmu.py", description=__doc__.splitlines()[0])
    p.add_argument("fmu", nargs="?", type=Path, default=REPO / "build" / "fmu-sanitize" / "HydraulicBrake.fmu")
    p.add_argument("--count", type=WholeNumber("a number of sequences", 1), default=100_000)
    p.add_argument("--seed", type=WholeNumber("a seed", 0), default=0)
    p.add_argument("--max-len", type=WholeNumber("a number of calls", 1), default=40)
    try:
        a = p.parse_args(argv)
    except InputError as e:
        print(f"fuzz_fmu.py: {e}", file=sys.stderr)
        return 2
    if not a.fmu.is_file():
        from smartbrake.fmu_src.build import build

        a.fmu = build(a.fmu.stem, a.fmu.parent, sanitize=True).path
    t0 = time.monotonic()
    problems: list[str] = []
    driver_errors = 0
    start = 0
    while start < a.count:
        proc, reports, summary = run_from(a.fmu, a.seed, start, a.count, a.max_len)
        if summary is not None and not reports:
            driver_errors += summary["n_driver_errors"]
            problems += [f"driver error in sequence {e['sequence']}: {e['error']}" for e in summary["driver_errors"]]
            break
        k = last_sequence(proc.stderr)
        hang = "Timeout" in proc.stderr
        problems.append(f"sequence {k} (seed {a.seed}): {'hang' if hang else 'crash'}, exit code {proc.returncode}\n"
                        + "\n".join(reports[:5] or proc.stderr.splitlines()[-15:]))
        print(problems[-1], file=sys.stderr)
        start = max(k, start) + 1  # go on after the culprit
    dt = time.monotonic() - t0
    print(f"{a.fmu.name}: {a.count} sequences in {dt:.0f} s, {len(problems)} problems"
          f" ({driver_errors} driver errors)")
    for pr in problems[:20]:
        print(pr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
