"""Fuzz our FMUs: 10^5 random FMI call sequences (seeded) through the ASan+UBSan build.

    .venv/bin/python benchmarks/fuzz_fmu.py [FMU] [--count 100000] [--seed 0] [--chunk 20000]

The FMU defaults to build/fmu-sanitize/HydraulicBrake.fmu (built if missing). Sequences
come from tests/fmu_fuzz.py, the driver the CI fuzz test uses too; they run in chunks in
subprocesses with the sanitizer runtime preloaded. A crashed chunk is bisected down to
the crashing sequence, which is printed; the run then goes on after it. Prints the count
and the number of problems; the exit code is 1 if there were any.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "tests"))

from fmu_harness import TESTS, run_python, sanitizer_reports  # noqa: E402


def run_chunk(fmu: Path, seed: int, start: int, stop: int, max_len: int):
    proc = run_python([str(TESTS / "fmu_fuzz.py"), "run", str(fmu), "--seed", str(seed), "--start", str(start),
                       "--count", str(stop), "--max-len", str(max_len)], sanitized=True, timeout=3600)
    reports = sanitizer_reports(proc.stderr)
    summary = json.loads(proc.stdout.strip().splitlines()[-1]) if proc.returncode == 0 and proc.stdout else None
    return proc, reports, summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("fmu", nargs="?", type=Path, default=REPO / "build" / "fmu-sanitize" / "HydraulicBrake.fmu")
    p.add_argument("--count", type=int, default=100_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--chunk", type=int, default=20_000)
    p.add_argument("--max-len", type=int, default=40)
    a = p.parse_args(argv)
    if not a.fmu.is_file():
        from smartbrake.fmu_src.build import build

        a.fmu = build(a.fmu.stem, a.fmu.parent, sanitize=True).path
    t0 = time.monotonic()
    problems: list[str] = []
    driver_errors = 0
    pending = [(k, min(k + a.chunk, a.count)) for k in range(0, a.count, a.chunk)]
    while pending:
        start, stop = pending.pop(0)
        proc, reports, summary = run_chunk(a.fmu, a.seed, start, stop, a.max_len)
        if summary is not None and not reports:
            driver_errors += summary["n_driver_errors"]
            for e in summary["driver_errors"]:
                problems.append(f"driver error in sequence {e['sequence']}: {e['error']}")
            continue
        if stop - start == 1:
            problems.append(f"sequence {start} (seed {a.seed}): exit code {proc.returncode}\n"
                            + "\n".join(reports or proc.stderr.splitlines()[-20:]))
            print(problems[-1], file=sys.stderr)
            continue
        mid = (start + stop) // 2  # bisect the crashing chunk
        pending[:0] = [(start, mid), (mid, stop)]
    dt = time.monotonic() - t0
    print(f"{a.fmu.name}: {a.count} sequences in {dt:.0f} s, {len(problems)} problems"
          f" ({driver_errors} driver errors)")
    for pr in problems[:20]:
        print(pr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
