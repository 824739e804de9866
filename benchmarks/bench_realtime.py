"""Benchmark: the real-time HIL loop's timing beside bare loops measured in the same run.

Three loops at the same period (default 1 ms), back to back:

* ``busy``: a bare busy-wait on CLOCK_MONOTONIC against the absolute schedule (the best
  wake-up this host can do, at the price of a whole core; under SCHED_FIFO the kernel's
  real-time throttling, 50 ms per second by default, stops it);
* ``nanosleep``: a bare absolute ``clock_nanosleep`` loop (what sleeping costs);

The bare loops get the same scheduling (SCHED_FIFO, mlockall where permitted) and the
same rule for missed slots (skip them) as the pacer.
* ``hil``: the closed loop (controller FMU + RigSlot) against the emulator in this
  process, paced by :class:`~smartbrake.hil.realtime.RealTimePacer`.

Printed: missed slots, overruns, lateness p50/p99/max per loop, and the HIL loop's
figures as ratios to the bare loops. This VM stalls for milliseconds a few times a
second, so only the ratios mean anything; nothing is asserted.

Run: ``.venv/bin/python benchmarks/bench_realtime.py [--duration 3] [--step 1e-3]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.hil.realtime import RealTimePacer, percentiles, sleep_until
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot


def bare(n: int, step_ns: int, busy: bool) -> dict[str, float]:
    """Lateness of a bare loop under the pacer's scheduling (SCHED_FIFO, mlockall where permitted).

    Same schedule rule as the pacer: a wake-up a period or more late misses those slots
    and the schedule moves on (no burst).
    """
    measures = RealTimePacer()
    measures.start(step_ns)  # only for SCHED_FIFO and mlockall; its schedule is not used
    late = np.empty(n, dtype=np.int64)
    t0 = time.monotonic_ns() + step_ns
    missed = skipped = overruns = 0
    try:
        for k in range(n):
            deadline = t0 + (k + skipped) * step_ns
            now = time.monotonic_ns()
            overruns += now > deadline
            if now - deadline >= step_ns:
                m = (now - deadline) // step_ns
                missed += m
                skipped += m
                deadline += m * step_ns
            if not busy and deadline > now:
                sleep_until(deadline)
            while (now := time.monotonic_ns()) < deadline:
                pass
            late[k] = now - deadline
    finally:
        measures.stop()
    out = {"missed": missed, "overruns": overruns}
    out.update(percentiles(late, "lateness", 1e-9))
    return out


def hil(duration: float, step: float, plant: Path, controller: Path) -> tuple[dict[str, float], list[str]]:
    signals = {"p_ref": lambda t: np.where(t > 0.2, 0.4e6, 0.0), "shaft_speed": lambda t: 0 * t,
               "u_v_open_loop": lambda t: 0 * t + U_ZERO}
    with open_rig(RigOptions(transport="virtual", plant_fmu=plant), step) as rig:
        closed_loop(rig.slot, controller_fmu_slot(controller), step).run(duration, signals, pacer=rig.pacer)
        h = rig.health()
        assert rig.pacer is not None
        notes = list(rig.pacer.notes)
    out = {"missed": h["missed_periods"], "overruns": h["overruns"]}
    out.update({k: h[k] for k in ("lateness_p50", "lateness_p99", "lateness_max", "lateness_mean",
                                  "loop_delay_p50", "loop_delay_p99", "loop_delay_max")})
    return out, notes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=3.0)
    p.add_argument("--step", type=float, default=1e-3)
    p.add_argument("--plant-fmu", type=Path, default=Path("build/fmu/HydraulicBrake.fmu"))
    p.add_argument("--controller-fmu", type=Path, default=Path("build/fmu/BrakeController.fmu"))
    args = p.parse_args()
    n, step_ns = round(args.duration / args.step), round(args.step * 1e9)
    rows = {"busy": bare(n, step_ns, busy=True), "nanosleep": bare(n, step_ns, busy=False)}
    rows["hil"], notes = hil(args.duration, args.step, args.plant_fmu, args.controller_fmu)
    print(f"{n} periods of {args.step * 1e3:g} ms per loop; HIL pacer: {', '.join(notes)}")
    print(f"{'loop':<10} {'missed':>7} {'overruns':>9} {'p50 [us]':>10} {'p99 [us]':>10} {'max [us]':>10}")
    for name, r in rows.items():
        print(f"{name:<10} {r['missed']:>7} {r['overruns']:>9} {r['lateness_p50'] * 1e6:>10.1f} "
              f"{r['lateness_p99'] * 1e6:>10.1f} {r['lateness_max'] * 1e6:>10.1f}")
    h = rows["hil"]
    print(f"hil loop delay: p50 {h['loop_delay_p50'] * 1e3:.3f} ms  p99 {h['loop_delay_p99'] * 1e3:.3f} ms  "
          f"max {h['loop_delay_max'] * 1e3:.3f} ms")
    for ref in ("busy", "nanosleep"):
        r = rows[ref]
        ratio = lambda key, r=r: h[key] / r[key] if r[key] > 0 else float("inf")  # noqa: E731
        print(f"hil / {ref:<9}: lateness p50 x{ratio('lateness_p50'):.2f}  p99 x{ratio('lateness_p99'):.2f}  "
              f"max x{ratio('lateness_max'):.2f}  missed {h['missed']} vs {r['missed']}")


if __name__ == "__main__":
    main()
