"""Peak memory (RSS) of one ``smartbrake run`` per shipped scenario (issue 13: <= 200 MB).

Each scenario runs in a fresh process (``smartbrake run FILE -o TMP``, the FMU cache warm),
with its plots and with ``--no-plots``; the peak RSS is ``ru_maxrss`` from ``wait4``: the
largest of the run's process and the processes it waited for (a rig scenario's ``smartbrake
rig`` subprocess, which serves the emulator over socketcand, counts as the run's). Then the same for a bare interpreter and for the imports a
run may pay for (``import numpy``, ``import control``, ``import matplotlib.pyplot``, ...),
which says where the memory goes. It prints figures and the bound; it asserts nothing.
Progress goes to stderr while it measures; each table is printed once, at the end of its part.

asammdf is the ``mf4`` extra (``--mf4``'s timeseries.mf4, not asked for here; reading MF4), installed in the test environment; python-can imports
it whenever it is installed, so a rig run there carries it (pandas, pyarrow: ~80 MB). With
``--no-asammdf`` every run is measured as a plain install has it (``asammdf`` unimportable in
the child, the same ImportError path python-can takes when it is absent).

    python benchmarks/bench_memory.py [--scenarios GLOB] [--no-asammdf] [--no-imports]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from smartbrake.arguments import Parser
from smartbrake.errors import InputError
from smartbrake.tempdirs import TempFolder

ROOT = Path(__file__).resolve().parents[1]
BOUND_MB = 200.0
#: imports a run may pay for, each measured alone in a fresh interpreter
IMPORTS = ("numpy", "smartbrake.scenarios.runner", "smartbrake.scenarios.report", "scipy.linalg", "scipy.signal",
           "control", "matplotlib.pyplot", "asammdf")


def _smartbrake(no_asammdf: bool) -> list[str]:
    if no_asammdf:
        return [sys.executable, "-c", "import sys; sys.modules['asammdf'] = None; from smartbrake.cli import main; "
                "sys.exit(main(sys.argv[1:]))"]
    script = Path(sys.executable).with_name("smartbrake")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "smartbrake"]


def peak_rss_mb(cmd: Sequence[str]) -> float:
    """The peak RSS in MB (2**20 bytes) of ``cmd`` (or its largest waited-for child) run to its end; it must
    exit 0."""
    with tempfile.TemporaryFile() as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            out.seek(0)
            raise SystemExit(f"{' '.join(cmd)} exited {proc.returncode}:\n{out.read().decode(errors='replace')}")
    return usage.ru_maxrss / 1024.0  # Linux: KiB


def main(argv: Sequence[str] | None = None) -> int:
    parser = Parser(prog="bench_memory.py", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", default="*.toml", help="glob in scenarios/ (default *.toml: every shipped one)")
    parser.add_argument("--no-asammdf", action="store_true", help="measure as installed without the mf4 extra")
    parser.add_argument("--no-imports", action="store_true", help="skip the per-import figures")
    try:
        args = parser.parse_args(argv)
    except InputError as e:
        print(f"bench_memory.py: {e}", file=sys.stderr)
        return 2
    files = sorted((ROOT / "scenarios").glob(args.scenarios))
    if not files:
        raise SystemExit(f"no scenario matches scenarios/{args.scenarios}")
    run = [*_smartbrake(args.no_asammdf), "run"]
    how = "installed without asammdf (the mf4 extra)" if args.no_asammdf else "in this environment"
    rows: list[tuple[str, float, float]] = []
    with TempFolder("memory") as tmp:
        for i, f in enumerate(files):
            print(f"[{i + 1}/{len(files)}] {f.stem}", file=sys.stderr, flush=True)
            out = tmp / str(i)
            rows.append((f.stem, peak_rss_mb([*run, str(f), "-o", str(out / "plots")]),
                         peak_rss_mb([*run, str(f), "-o", str(out / "bare"), "--no-plots"])))
    worst = max(max(plots, bare) for _, plots, bare in rows)
    print(f"peak RSS of one `smartbrake run FILE` (MB), {how}, bound {BOUND_MB:g} MB\n")
    print(f"{'scenario':<36}{'with plots':>12}{'--no-plots':>12}  within bound")
    for stem, plots, bare in rows:
        print(f"{stem:<36}{plots:>12.1f}{bare:>12.1f}  {'yes' if max(plots, bare) <= BOUND_MB else 'NO'}")
    print(f"\nworst: {worst:.1f} MB, bound {BOUND_MB:g} MB: {'met' if worst <= BOUND_MB else 'NOT met'}", flush=True)
    if not args.no_imports:
        print("measuring the imports", file=sys.stderr, flush=True)
        imports = [("(nothing)", peak_rss_mb([sys.executable, "-c", "pass"])),
                   *((module, peak_rss_mb([sys.executable, "-c", f"import {module}"])) for module in IMPORTS)]
        print(f"\n{'where it goes: a fresh interpreter that imports':<52}{'peak RSS [MB]':>14}")
        for module, mb in imports:
            print(f"{module:<52}{mb:>14.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
