"""Benchmark: the HIL fault matrix in real time against the emulated rig.

The same cases as ``tests/test_hil_fault_matrix.py`` (each fault kind from T0 to the
end, and drops of 1 % and 10 % of the frames), but paced in real time with the default
fail-safe bounds (data age max(10 periods, watchdog), loop delay 5 periods, 3 failed
sends), ``--repeat`` times each, against the built-in emulator (``socketcand``: a
``smartbrake rig`` subprocess over loopback TCP, or ``virtual``: a thread in this
process). Printed per fault:

* detection periods p50/max: the step that aborted minus the fault's first step
  (the master schedules the fault and the emulator starts it on its next period);
* periods to the safe state: from the last enabled ValveCommand to the first one with
  Enable 0 that was sent, by their CAN-log timestamps (``-`` if every safe send failed);
* the verdicts seen: ``pass`` (ridden through) or the abort's cause;
* the emulator's own stalls (subprocess) and the master's overruns, summed.

A VM stall can abort a run that should ride through, or stretch a detection: the table
shows what this machine did, nothing is asserted (the lock-step test asserts).

Run: ``.venv/bin/python benchmarks/bench_hil_faults.py [--repeat 3] [--transport socketcand]
[--max-feedback-age S --max-loop-delay S --watchdog S]`` (bounds above this host's stalls make
the detection figures those of the fault, not of the host).
"""

from __future__ import annotations

import argparse
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from smartbrake.arguments import Parser, Quantity, WholeNumber
from smartbrake.errors import InputError
from smartbrake.hil.canlog import read_log
from smartbrake.hil.codec import decode_numbers, load_database
from smartbrake.hil.faults import parse_fault
from smartbrake.hil.realtime import OverrunPolicy
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot
from smartbrake.master.master import RunAborted
from smartbrake import units
from smartbrake.tempdirs import TempFolder

#: Times on the command line, as the CLI reads them: s, or a number with a unit ('50 ms').
TIME = Quantity(units.DURATION, positive=True)
STEP = 1e-3  # s
T0 = 0.2  # s: fault start
DURATION = 0.5  # s
CASES = {"drop 1 %": "drop:0.01", "drop 10 %": "drop:0.1", "drop": "drop", "delay 5 ms": "delay:0.005",
         "crc": "crc", "counter": "counter", "silent": "silent", "range": "range", "die": "die"}
SIGNALS = {"p_ref": lambda t: np.where(t >= 0.05, 0.4e6, 0.0), "shaft_speed": lambda t: np.zeros_like(t),
           "u_v_open_loop": lambda t: np.full_like(t, 7.0)}


def periods_to_safe(blf: Path) -> float | None:
    """Periods from the last enabled ValveCommand to the first safe one that was sent (None: none was)."""
    message = load_database().get_message_by_name("ValveCommand")
    frames = [(m.timestamp, m.is_error_frame, decode_numbers(message, bytes(m.data)))
              for m in read_log(blf) if m.arbitration_id == message.frame_id and (m.is_error_frame or not m.is_rx)]
    enabled = [i for i, (_, error, c) in enumerate(frames) if not error and c["Enable"]]
    if not enabled:
        return None
    t_last = frames[enabled[-1]][0]
    safe = [t for t, error, c in frames[enabled[-1] + 1:] if not error and not c["Enable"]]
    return (safe[0] - t_last) / STEP if safe else None


def one(spec: str, args: argparse.Namespace, out: Path) -> dict[str, object]:
    policy = OverrunPolicy(max_feedback_age=args.max_feedback_age, max_loop_delay=args.max_loop_delay)
    options = RigOptions(transport=args.transport, plant_fmu=args.plant_fmu, can_log=out / "can.blf",
                         faults=(parse_fault(f"{spec}@{T0}"),), overrun_policy=policy, watchdog=args.watchdog)
    controller = args.controller_fmu
    cause = "pass"
    with open_rig(options, STEP) as rig:
        try:
            result = closed_loop(rig.slot, controller_fmu_slot(controller), STEP).run(
                DURATION, SIGNALS, pacer=rig.pacer)
        except RunAborted as exc:
            result = exc.result
            cause = type(exc.__cause__).__name__ if exc.__cause__ is not None else "RunAborted"
    health = rig.health()
    aborted = cause != "pass"
    detected = len(result.data) - 1 - round(T0 / STEP) if aborted else None
    return {"cause": cause, "detected": detected, "safe": periods_to_safe(out / "can.blf") if aborted else None,
            "overruns": int(health.get("overruns", 0)), "stalls": int(health.get("rig_stalls", 0))}


def stats(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{np.percentile(values, 50):5.1f} / {max(values):5.1f}"


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="bench_hil_faults.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--repeat", type=WholeNumber("a number of runs", 1), default=3, help="runs per fault (default 3)")
    p.add_argument("--transport", choices=("socketcand", "virtual"), default="socketcand")
    p.add_argument("--plant-fmu", type=Path, default=Path("build/fmu/HydraulicBrake.fmu"))
    p.add_argument("--controller-fmu", type=Path, default=Path("build/fmu/BrakeController.fmu"))
    p.add_argument("--max-feedback-age", type=TIME, default=None,
                   help=TIME.help("the data-age bound", "the fail-safe default"))
    p.add_argument("--max-loop-delay", type=TIME, default=None,
                   help=TIME.help("the loop-delay bound", "the fail-safe default"))
    p.add_argument("--watchdog", type=TIME, default=0.01, help=TIME.help("the emulator's watchdog", "10 ms"))
    try:
        args = p.parse_args(argv)
    except InputError as e:
        print(f"bench_hil_faults.py: {e}", file=sys.stderr)
        return 2
    age, delay = OverrunPolicy(max_feedback_age=args.max_feedback_age,
                               max_loop_delay=args.max_loop_delay).bounds(STEP, args.watchdog)
    print(f"HIL fault matrix, real time, {args.transport}, {args.repeat} runs per fault, period {STEP * 1e3:g} ms, "
          f"fault from {T0:g} s; bounds: data age {age * 1e3:g} ms, loop delay {delay * 1e3:g} ms, 3 failed sends, "
          f"rig watchdog {args.watchdog * 1e3:g} ms")
    print(f"{'fault':<11} {'detection periods p50/max':>26} {'periods to safe p50/max':>24}  "
          f"{'verdicts':<40} {'overruns':>8} {'rig stalls':>10}")
    with TempFolder("hil_faults") as tmp:
        for name, spec in CASES.items():
            runs = [one(spec, args, tmp / f"{name}-{i}") for i in range(args.repeat)]
            detected = [float(r["detected"]) for r in runs if r["detected"] is not None]  # type: ignore[arg-type]
            safe = [float(r["safe"]) for r in runs if r["safe"] is not None]  # type: ignore[arg-type]
            verdicts = ", ".join(f"{cause} x{n}" for cause, n in Counter(str(r["cause"]) for r in runs).items())
            print(f"{name:<11} {stats(detected):>26} {stats(safe):>24}  {verdicts:<40} "
                  f"{sum(int(r['overruns']) for r in runs):>8} {sum(int(r['stalls']) for r in runs):>10}")  # type: ignore[call-overload]
    return 0


if __name__ == "__main__":
    sys.exit(main())
