"""Identification from REAL-TIME emulator runs: the fit of each answer mode against the hidden truth.

For each seed and each answer mode of the real-time emulator (``answer = "command"``:
each ValveCommand answered as it arrives, sampled at its arrival; ``"schedule"``: on the
emulator's own 1-ms clock, sampled one period after), ``scenarios/identify_excitation.toml``
runs paced by the wall clock (13 s each) on the hidden plant of that seed with the rig's
sensor noise, and :func:`smartbrake.hil.identify.identify` fits its ``timeseries.csv`` and
its ``can.blf`` (through ``hil/brake_rig.dbc``), each with ``--sampled`` stated for the mode
(``on-arrival``, ``after-period``): the one alignment rule of
:mod:`smartbrake.hil.identify_align`. Each log is fitted by both rules of holding the
commands: ``sent``, each command held from its real send time to the next one's (the BLF's
frame times, the CSV's ``plant.command_sent``: :mod:`smartbrake.hil.identify_time`), and
``period``, each held exactly one period (the rule before, which a stalling master breaks).
A line per fit gives the largest relative error over the identifiable parameters (goal
3 %), the dead-time errors (goal 1 ms) and the residual RMS of p_c over the noise; the
last lines give, per rule, the fits that meet both goals and the worst errors. The
data-age and loop-delay bounds are set to 1 s, and the emulator's watchdog too, and the
excitation's checks that each command was held within its 50-ms watchdog and answered
within 5 periods are left out, so that even a stall of the shared machine longer than that
does not end a run (this measures the fit of such runs); each line gives the run's timing: the median loop delay, the longest
master lateness, the share of rows whose answer came after the master's wait, and the
share of commands held longer than 1.5 periods, and what one FMU run of the whole log costs
the fit (the best of 3, ms: on the real time axis, 10 grid steps a period, for ``sent``; on
the rows for ``period``). Timing varies from run to run: these are
measurements, never a test's verdict; the machine's load is printed at the start and end.

Measured with ``--seeds 2 3`` on the shared 2-core VM (load 6.5 at the start, 8.7 at the end;
other engineers' tests and benchmarks running), 1-1.3 % of the commands held longer than 1.5
periods: rule ``sent`` 8/8 fits within both goals (worst parameter 0.94 %, k_po; dead times
within 0.27 ms; residual 1.00-1.19x the noise); rule ``period`` 2/8 (worst 10.57 %, k_po;
dead times up to 1.43 ms off; residual up to 1.92x the noise), on the same logs. Under
``sent`` the worst errors of a run's CSV and BLF fits are within 0.33 points and 0.13 ms of
each other. With ``--seeds 1 7`` (load 7.6, then 6.2; 1.0-1.5 % of the commands held longer
than 1.5 periods) both rules met both goals, 8/8 each: ``sent`` worst 0.81 % and 0.19 ms,
residual 1.00-1.05x the noise; ``period`` worst 2.91 % and 0.52 ms, residual 1.11-1.58x.
With the default (plant 7; load 8.3, then 7.3): ``sent`` 4/4 (worst 1.31 %, k_po; 0.31 ms),
``period`` 2/4 (worst 3.53 %, valve_zeta; 0.65 ms); one FMU run of the whole log took
70.5-116.6 ms on the real time axis and 33.7-55.4 ms on the rows.

    .venv/bin/python benchmarks/identification_realtime.py               # plant 7, both modes (~8 min)
    .venv/bin/python benchmarks/identification_realtime.py --seeds 2 3   # plants 2 and 3 (~17 min)
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from identification import DEAD_TIMES, DEFAULTS, EXCITATION, RELATIVE

from smartbrake.arguments import Parser, WholeNumber
from smartbrake.cli import main as cli_main
from smartbrake.errors import InputError
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil.identify import PlantModel, identify
from smartbrake.hil.identify_log import PlantLog, read_log
from smartbrake.hil.make_dbc import DBC_PATH
from smartbrake.tempdirs import TempFolder

#: The excitation's checks that this benchmark leaves out (see :func:`realtime_run`).
LEFT_OUT = ('name = "commands held within the rig\'s watchdog"', 'name = "loop delay within 5 periods"')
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
    # the hold and loop-delay checks fail a run that a long stall of the loaded machine delays:
    # this benchmark measures the fit of such runs (a watchdog of 1 s held the commands), not
    # the link, as the bounds of 1 s above say
    head, *checks = text.replace(block, rig).split("\n[[checks]]\n")
    kept = [c for c in checks if not any(name in c for name in LEFT_OUT)]
    assert len(kept) == len(checks) - len(LEFT_OUT), f"not every check of {LEFT_OUT} in {EXCITATION}"
    path.write_text("\n[[checks]]\n".join([head, *kept]))
    out = folder / f"run_{seed}_{answer}"
    said = io.StringIO()
    with contextlib.redirect_stdout(said):
        code = cli_main(["run", str(path), "-o", str(out)])
    if code != 0:
        why = " / ".join(line.strip() for line in said.getvalue().splitlines()[-3:])
        raise SystemExit(f"the real-time excitation run of plant {seed} ({answer}) failed (exit {code}): {why}")
    return next(out.glob("*/timeseries.csv")).parent


#: The two rules the fit can hold each command by: its real send times, or one period each (the rule before).
RULES = ("sent", "period")


def main(argv: list[str] | None = None) -> int:
    p = Parser(prog="identification_realtime.py", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=WholeNumber("a seed", 0), nargs="+", default=[7], metavar="SEED", help="hidden plants (default 7)")
    try:
        a = p.parse_args(argv)
    except InputError as e:
        print(f"identification_realtime.py: {e}", file=sys.stderr)
        return 2
    seeds = a.seeds
    ok = dict.fromkeys(RULES, 0)
    worst_rel = dict.fromkeys(RULES, 0.0)
    worst_dead = dict.fromkeys(RULES, 0.0)
    total = 0
    print(f"machine load (1-min average) at the start: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores", flush=True)
    print(f"{'plant':>5} {'answer':>8} {'log':>4} {'sampled':>12} {'rule':>6} {'worst rel. error':>26} "
          f"{'dead time err (ms)':>20} {'res/noise':>9} {'loop delay':>11} {'max late':>9} {'late rows':>9} "
          f"{'held > 1.5 periods':>18} {'ms/FMU run':>10}", flush=True)
    with TempFolder("identification_rt") as tmp:
        for seed in seeds:
            truth = {**DEFAULTS, **hidden_plant(seed)}
            for answer, sampled in SAMPLED.items():
                print(f"plant {seed}, answer {answer}: a 13-s real-time run ...", file=sys.stderr, flush=True)
                try:
                    run = realtime_run(seed, answer, tmp)
                except SystemExit as exc:  # a run the loaded machine aborted: counted as a miss
                    print(f"{seed:5d} {answer:>8} {exc}", flush=True)
                    total += 2
                    continue
                csv = run / "timeseries.csv"
                delay, lateness, late_rows = timing(csv)
                for kind, log in (("csv", read_log(csv, None, sampled)),
                                  ("blf", read_log(run / "can.blf", DBC_PATH, sampled))):
                    total += 1
                    held = float(np.mean(np.diff(log.sent) > 1.5 * log.step)) if log.sent is not None else math.nan
                    for rule in RULES:
                        ruled = log if rule == "sent" else dataclasses.replace(log, sent=None)
                        fit = identify(ruled)
                        rel = {n: abs(fit.values[n] / float(truth[n]) - 1.0) for n in RELATIVE}
                        dead = {n: fit.values[n] - float(truth[n]) for n in DEAD_TIMES}
                        worst = max(rel, key=lambda n: rel[n])
                        dead_err = max(map(abs, dead.values()))
                        ok[rule] += rel[worst] <= 0.03 and dead_err <= 1e-3
                        worst_rel[rule] = max(worst_rel[rule], rel[worst])
                        worst_dead[rule] = max(worst_dead[rule], dead_err)
                        print(f"{seed:5d} {answer:>8} {kind:>4} {sampled:>12} {rule:>6} {worst:>17} "
                              f"{100 * rel[worst]:7.3f} % {1e3 * dead['dead_time']:+9.3f} "
                              f"{1e3 * dead['dead_time_fall']:+9.3f} {fit.rms['p_c'] / fit.noise['p_c']:9.2f} "
                              f"{1e3 * delay:8.3f} ms {1e3 * lateness:6.1f} ms {100 * late_rows:7.1f} % "
                              f"{100 * held:16.2f} % {1e3 * run_cost(ruled, truth):10.1f}", flush=True)
    print(f"machine load (1-min average) at the end: {os.getloadavg()[0]:.1f}")
    for rule in RULES:
        print(f"rule {rule!r}: fits within 3 % and dead times within 1 ms of the truth: {ok[rule]}/{total}; "
              f"worst parameter error {100 * worst_rel[rule]:.2f} %, worst dead-time error "
              f"{1e3 * worst_dead[rule]:.2f} ms")
    return 0 if ok["sent"] == total else 1


def run_cost(log: PlantLog, values: dict[str, float | int]) -> float:
    """Wall time of one FMU run of the whole log at ``values`` as the fit makes it, s (the best of 3,
    after one that loads the FMU)."""
    model = PlantModel(log)
    try:
        model.simulate(values)
        took = []
        for _ in range(3):
            start = time.perf_counter()
            model.simulate(values)
            took.append(time.perf_counter() - start)
    finally:
        model.close()
    return min(took)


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
