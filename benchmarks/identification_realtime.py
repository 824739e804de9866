"""Identification from REAL-TIME emulator runs: the fit of each answer mode against the hidden truth.

For each seed and each answer mode of the real-time emulator (``answer = "command"``:
each ValveCommand answered as it arrives, sampled at its arrival; ``"schedule"``: on the
emulator's own 1-ms clock, sampled one period after), ``scenarios/identify_excitation.toml``
runs paced by the wall clock (13 s each) on the hidden plant of that seed with the rig's
sensor noise, and :func:`smartbrake.hil.identify.identify` fits its ``timeseries.csv`` and
its ``can.blf`` (through ``hil/brake_rig.dbc``), each with ``--sampled`` stated for the mode
(``on-arrival``, ``after-period``): the one alignment rule of
:mod:`smartbrake.hil.identify_align`. A line per fit gives the largest relative error
over the identifiable parameters (goal 3 %) and the dead-time errors (goal 1 ms); the
last line counts the fits that meet both. The data-age and loop-delay bounds are set to
1 s, and the emulator's watchdog too, so that a stall of the shared machine does not
abort a run; each line gives the run's timing: the median loop delay, the longest
master lateness and the share of rows whose answer came after the master's wait. Timing varies from run to
run: these are measurements, never a test's verdict.

Measured on the shared 2-core VM (4 engineers' jobs running): plants 2 and 3 met both goals
in both modes from the CSV and the BLF (8/8: worst 2.87 %, k_po; dead times within 0.55 ms;
in ``schedule`` mode 97.9 % of plant 3's rows hold the answer to the command before, which
the echo puts right). Other runs of plants 1, 3 and 7 missed: k_po 3.2-10.6 % off, dead times up to 1.38 ms
off (within 1 ms in 3 of those 5 runs), residual RMS about 1.4x the noise. That part
varies from run to run with the machine's load, and the alignment does not cause it: the
fit takes the commands as held for exactly one period each, which a stalled master does
not do. The CSV and the BLF fits always agree to within 0.1 % and 0.04 ms.

    .venv/bin/python benchmarks/identification_realtime.py               # plant 7, both modes (~3 min)
    .venv/bin/python benchmarks/identification_realtime.py --seeds 1 2 3 # plants 1-3
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from pathlib import Path

import numpy as np
from identification import DEAD_TIMES, DEFAULTS, EXCITATION, RELATIVE

from smartbrake.arguments import WholeNumber
from smartbrake.cli import main as cli_main
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil.identify import identify
from smartbrake.hil.identify_log import read_log
from smartbrake.hil.make_dbc import DBC_PATH

#: What each answer mode of the emulator samples, as ``smartbrake identify --sampled`` states it.
SAMPLED = {"command": "on-arrival", "schedule": "after-period"}


def realtime_run(seed: int, answer: str, folder: Path) -> Path:
    """The real-time excitation run of ``seed`` in ``answer`` mode: its output folder."""
    text = EXCITATION.read_text()
    block = text[text.index("\n[plant]\n") + 1:text.index("\n[controller]\n") + 1]
    rig = ('[plant]\nkind = "rig"\nemulator = true\nreal_time = true\ntransport = "virtual"\n'
           f'answer = "{answer}"\nmax_feedback_age = "1 s"\nmax_loop_delay = "1 s"\nwatchdog = "1 s"\n'
           f"noise_seed = {seed}\nhidden_plant = {seed}\n\n")
    path = folder / f"excitation_{seed}_{answer}.toml"
    path.write_text(text.replace(block, rig))
    out = folder / f"run_{seed}_{answer}"
    with contextlib.redirect_stdout(io.StringIO()):
        code = cli_main(["run", str(path), "-o", str(out)])
    if code != 0:
        raise SystemExit(f"the real-time excitation run of plant {seed} ({answer}) failed (exit {code})")
    return next(out.glob("*/timeseries.csv")).parent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=WholeNumber("a seed", 0), nargs="+", default=[7], metavar="SEED", help="hidden plants (default 7)")
    a = p.parse_args(argv)
    seeds = a.seeds
    ok = total = 0
    print(f"{'plant':>5} {'answer':>8} {'log':>4} {'sampled':>12} {'worst rel. error':>26} "
          f"{'dead time err (ms)':>20} {'loop delay':>11} {'max late':>9} {'late rows':>9}", flush=True)
    with tempfile.TemporaryDirectory(prefix="identification-rt-") as tmp:
        for seed in seeds:
            truth = {**DEFAULTS, **hidden_plant(seed)}
            for answer, sampled in SAMPLED.items():
                print(f"plant {seed}, answer {answer}: a 13-s real-time run ...", file=sys.stderr, flush=True)
                try:
                    run = realtime_run(seed, answer, Path(tmp))
                except SystemExit as exc:  # a run the loaded machine aborted: counted as a miss
                    print(f"{seed:5d} {answer:>8} {exc}", flush=True)
                    total += 2
                    continue
                csv = run / "timeseries.csv"
                for kind, log in (("csv", read_log(csv, None, sampled)),
                                  ("blf", read_log(run / "can.blf", DBC_PATH, sampled))):
                    fit = identify(log)
                    rel = {n: abs(fit.values[n] / float(truth[n]) - 1.0) for n in RELATIVE}
                    dead = {n: fit.values[n] - float(truth[n]) for n in DEAD_TIMES}
                    worst = max(rel, key=lambda n: rel[n])
                    good = rel[worst] <= 0.03 and max(map(abs, dead.values())) <= 1e-3
                    ok, total = ok + good, total + 1
                    delay, lateness, late_rows = timing(csv)
                    print(f"{seed:5d} {answer:>8} {kind:>4} {sampled:>12} {worst:>17} {100 * rel[worst]:7.3f} % "
                          f"{1e3 * dead['dead_time']:+9.3f} {1e3 * dead['dead_time_fall']:+9.3f} "
                          f"{1e3 * delay:8.3f} ms {1e3 * lateness:6.1f} ms {100 * late_rows:7.1f} %", flush=True)
    print(f"real-time fits within 3 % and dead times within 1 ms of the truth: {ok}/{total}")
    return 0 if ok == total else 1


def timing(csv: Path) -> tuple[float, float, float]:
    """A run's median loop delay (s), longest master lateness (s) and share of rows whose
    feedback echoes an older command than the row's (figures only: the fit does not use them)."""
    with csv.open() as f:
        header = f.readline().strip().split(",")
    cols = [header.index(f"plant.{name}") for name in ("loop_delay [s]", "lateness [s]", "echo_step [1]")]
    delay, lateness, echo = np.loadtxt(csv, delimiter=",", skiprows=2, usecols=cols, unpack=True)
    rows = np.arange(len(echo))  # entry k: the row of the command of step k (row 0 skipped)
    return float(np.nanmedian(delay)), float(np.nanmax(lateness)), float(np.mean(echo < rows))


if __name__ == "__main__":
    sys.exit(main())
