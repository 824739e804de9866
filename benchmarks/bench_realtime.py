"""Benchmark: the real-time HIL loop's timing beside bare loops measured in the same run.

Three loops at the same period (default 1 ms), back to back:

* ``busy``: a bare busy-wait on CLOCK_MONOTONIC against the absolute schedule (the best
  wake-up this host can do, at the price of a whole core; under SCHED_FIFO the kernel's
  real-time throttling, 50 ms per second by default, stops it);
* ``nanosleep``: a bare absolute ``clock_nanosleep`` loop (what sleeping costs);

The bare loops get the same scheduling (SCHED_FIFO, mlockall where permitted) and the
same rule for missed slots (skip them) as the pacer.
* ``hil``: the closed loop (controller FMU + RigSlot) against the emulator in this
  process, paced by :class:`~smartbrake.hil.realtime.RealTimePacer`; the emulator answers
  each command as it arrives and the rig slot waits (blocking) for that answer;
* ``hil-poll``: the same with the rig slot only polling (``answer_wait=0``: the answer is
  read in the next period);
* ``hil-sched``: the emulator on its own 1-ms clock (``answer="schedule"``, the path
  before: a command waits a random phase of the emulator's period for its answer).

The loop delay (command sent -> its answer sent, from the frames' timestamps) and the data
age the controller acts on (now -> the send time of the command its feedback answers) are
printed per HIL loop.

Printed: missed slots, overruns, lateness p50/p99/max per loop, and the HIL loop's
figures as ratios to the bare loops, with the two goals of the HIL period: missed slots
of the HIL loop / the bare ``clock_nanosleep`` loop's (goal <= 1.2) and the HIL loop
delay p50 (goal <= 0.15 ms); garbage collections during the HIL run (the pacer pauses
the collector: 0 expected).

Then the per-period CPU cost of the master's side of a HIL period, part by part, measured
in the same process with ``perf_counter_ns`` (best of 5 batches: what a part costs when
nothing preempts it) and ``thread_time_ns`` (CPU time of all batches): encode (frame
layout + ``can.Message``), decode (layout + range check + dataclass), E2E CRC (the CRCs
of one protect and one check), E2E state (protect and check whole, the same logic before
and after), controller (the controller FMU's set_inputs/do_step/get_outputs), record (a
recorder row and the rig slot's sample buffers). "before" is cantools' generic
``Message.encode``/``decode`` per frame and the CRC over a concatenated copy, the path
the codec had; "after" is the compiled layout and the table CRC without copies. With the
in-process emulator the rig side adds one more encode, decode and E2E pair per period.

Last, the emulator's CPU per answered command in this process, part by part (thread CPU
time, mean over ``--calls`` commands): the plant stepped to the arrival, the command
decoded and applied, the feedback encoded and sent; with the master's encode and send it
is what a loop delay costs before any scheduling (the rest is the hand-off between the
two threads, which share one interpreter lock). Python's floor: these ~50-80 us of
interpreted work per round trip; what would go below it is the period's work in C (the
master's C loop with the controller FMU, the emulator's step and codec in the same
library) with python-can's bus I/O left at the edge.

This VM is shared and stalls for milliseconds a few times a second: read the ratios and
the CPU figures, not the wall-clock ones; nothing is asserted. The HIL run's abort bounds
and the emulator's watchdog are relaxed (``--max-feedback-age``, ``--max-loop-delay``,
``--watchdog``) so a stall is measured, not aborted on.

Run: ``.venv/bin/python benchmarks/bench_realtime.py [--duration 3] [--step 1e-3]``.
"""

from __future__ import annotations

import gc
import itertools
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import can
import numpy as np

from smartbrake.arguments import Parser, Quantity, WholeNumber
from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import U_ZERO
from smartbrake.hil.codec import Codec, load_database, read_e2e_config
from smartbrake.hil.bus import open_bus
from smartbrake.hil.emulator import Answer, RigEmulator
from smartbrake.hil.e2e import E2EChecker, E2EConfig, E2EProtector, compute_crc, crc8h2f
from smartbrake.hil.layout import FrameLayout
from smartbrake.hil.messages import RigFeedback, ValveCommand
from smartbrake.hil.realtime import OverrunPolicy, RealTimePacer, Samples, percentiles, sleep_until
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot
from smartbrake.master.recorder import Recorder
from smartbrake.units import DURATION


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


def hil(duration: float, step: float, plant: Path, controller: Path, policy: OverrunPolicy, watchdog: float,
        answer: Answer = "command", answer_wait: float | None = None) -> tuple[dict[str, float], list[str]]:
    signals = {"p_ref": lambda t: np.where(t > 0.2, 0.4e6, 0.0), "shaft_speed": lambda t: 0 * t,
               "u_v_open_loop": lambda t: 0 * t + U_ZERO}
    options = RigOptions(transport="virtual", plant_fmu=plant, overrun_policy=policy, watchdog=watchdog, answer=answer)
    with open_rig(options, step) as rig:
        rig.slot.answer_wait = answer_wait
        master = closed_loop(rig.slot, controller_fmu_slot(controller), step)
        collections = sum(g["collections"] for g in gc.get_stats())
        master.run(duration, signals, pacer=rig.pacer)
        collections = sum(g["collections"] for g in gc.get_stats()) - collections
        h = rig.health()
        assert rig.pacer is not None
        notes = list(rig.pacer.notes)
    out = {"missed": h["missed_periods"], "overruns": h["overruns"], "collections": collections}
    out.update({k: h[k] for k in ("lateness_p50", "lateness_p99", "lateness_max", "lateness_mean",
                                  "loop_delay_p50", "loop_delay_p99", "loop_delay_max", "feedback_age_p50",
                                  "feedback_age_p99", "stale_steps")})
    return out, notes


def cost(fn: Callable[[int], object], n: int) -> tuple[float, float]:
    """``(best wall ns per call over 5 batches, CPU ns per call over all)`` of ``fn(i)``."""
    best = float("inf")
    cpu0 = time.thread_time_ns()
    for _ in range(5):
        t0 = time.perf_counter_ns()
        for i in range(n):
            fn(i)
        best = min(best, (time.perf_counter_ns() - t0) / n)
    return best, (time.thread_time_ns() - cpu0) / (5 * n)


def breakdown(controller: Path, step_ns: int, n: int) -> dict[str, tuple[tuple[float, float], tuple[float, float]]]:
    """Per-period cost of each part of the master's HIL period, before (cantools) and after (compiled)."""
    db = load_database()
    vc, fb = db.get_message_by_name("ValveCommand"), db.get_message_by_name("RigFeedback")
    vc_layout, fb_layout = FrameLayout(vc, ValveCommand.SIGNALS), FrameLayout(fb, RigFeedback.SIGNALS)
    vc_config, fb_config = read_e2e_config(vc, 10.0, db), read_e2e_config(fb, 10.0, db)
    protector, checker = E2EProtector(vc_config), E2EChecker(fb_config, fb.length)
    feedback = [bytes(f) for f in _feedback_frames(fb_layout, fb_config, n)]
    header = {"Crc": 0, "AliveCounter": 0}

    def encode_after(i: int) -> object:
        data = vc_layout.encode(ValveCommand(7.5, True, i & 0xFF).to_values())
        return can.Message(arbitration_id=vc_layout.frame_id, is_extended_id=False, data=data, dlc=vc_layout.length)

    def encode_before(i: int) -> object:
        values = dict(zip(ValveCommand.SIGNALS, ValveCommand(7.5, True, i & 0xFF).to_values(), strict=True))
        data = bytearray(vc.encode(values | header, scaling=True, padding=False, strict=True))
        return can.Message(arbitration_id=vc.frame_id, is_extended_id=False, data=data, dlc=vc.length)

    payload = vc_layout.encode((7.5, 1, 0))

    def crc_after(i: int) -> object:  # the CRCs of one protect and one check
        compute_crc(payload, i & 0xF, vc_config)
        data = feedback[i]
        return data[0] == compute_crc(data, data[1] & 0xF, fb_config)

    def crc_before(i: int) -> object:  # the same over a concatenated copy, as the codec had it
        crc8h2f(bytes(payload[1:]) + bytes((vc_config.data_id_list[i & 0xF],)))
        data = feedback[i]
        return data[0] == crc8h2f(bytes(data[1:]) + bytes((fb_config.data_id_list[data[1] & 0xF],)))

    def e2e_state(i: int) -> object:  # protect and check whole: counter, CRC, classification, counts
        protector.protect(payload)
        return checker.check(feedback[i], i)

    def decode_after(i: int) -> object:
        values = fb_layout.decode(feedback[i])
        return None if fb_layout.out_of_range(values) else RigFeedback.from_values(values)

    def decode_before(i: int) -> object:
        d = fb.decode(feedback[i], decode_choices=False, scaling=True)
        bad = [s.name for s in fb.signals if (s.minimum is not None and d[s.name] < s.minimum)
               or (s.maximum is not None and d[s.name] > s.maximum)]
        return None if bad else RigFeedback.from_values([d[name] for name in RigFeedback.SIGNALS])

    slot = controller_fmu_slot(controller)
    slot.start(0, step_ns, {})
    inputs = np.array([0.4e6, 0.3e6, 0.2e6, 0.0, U_ZERO])
    steps = itertools.count()  # the FMU's time goes on over the batches

    def control(i: int) -> object:
        slot.set_inputs(inputs)
        slot.do_step(next(steps) * step_ns, step_ns)
        return slot.get_outputs()

    columns = [f"c{j}" for j in range(36)]  # time, 3 signals, 7 controller and 21 rig outputs, margin
    recorder = Recorder(columns, dict.fromkeys(columns, "1"), 5 * n + 1)
    row, ages, delays = np.zeros(len(columns)), Samples(), Samples()

    def record(i: int) -> object:
        recorder.record(row)
        ages.append(1e-3)
        delays.append(5e-4)
        return None

    try:
        parts = {"encode": (cost(encode_before, n), cost(encode_after, n)),
                 "E2E CRC": (cost(crc_before, n), cost(crc_after, n)),
                 "decode": (cost(decode_before, n), cost(decode_after, n))}
        e2e_cost = cost(e2e_state, n)
        control_cost = cost(control, n)
        record_cost = cost(record, n)
    finally:
        slot.stop()
    parts["E2E state"] = (e2e_cost, e2e_cost)  # the same logic before and after (only its CRC changed)
    parts["controller"] = (control_cost, control_cost)
    parts["record"] = (record_cost, record_cost)
    return parts


def answer_cost(plant: Path, n: int) -> dict[str, float]:
    """The in-process emulator's CPU per answered command, part by part, us (its loop's own steps)."""
    channel = f"bench-answer-{time.monotonic_ns()}"
    master, codec = open_bus("virtual", channel), Codec()
    emulator = RigEmulator(plant, {"interface": "virtual", "channel": channel}, watchdog=1.0)
    emulator.open()
    frames = [codec.encode(ValveCommand(7.5 + (k % 20) * 0.1, True, k % 256)) for k in range(n)]
    parts = dict.fromkeys(("master send", "rig receive", "plant step", "decode + apply", "feedback send"), 0)
    clock = time.thread_time_ns
    try:
        emulator._t0 = time.monotonic_ns()  # the event loop's anchor, set by hand here
        for k, frame in enumerate(frames):
            t = [clock()]
            master.send(frame)
            t.append(clock())
            msg = emulator._bus.recv(0.0) if emulator._bus is not None else None
            t.append(clock())
            now = time.monotonic_ns()
            emulator._advance(now)
            t.append(clock())
            assert msg is not None and emulator._receive(msg, now)
            t.append(clock())
            emulator._answer()
            t.append(clock())
            for name, a, b in zip(parts, t, t[1:], strict=False):
                parts[name] += b - a
            while master.recv(0.0) is not None:
                pass
            if k % 50 == 0:
                time.sleep(1e-3)  # let the plant's time move on
    finally:
        emulator._close()
        master.shutdown()
    return {name: v / n / 1e3 for name, v in parts.items()}


def _feedback_frames(layout: FrameLayout, config: E2EConfig, n: int) -> list[bytearray]:
    """``n`` RigFeedback payloads with E2E headers, counters in sequence."""
    protector = E2EProtector(config)
    frames = []
    for i in range(n):
        data = layout.encode((1.0e6 + i, 2.0e5, i & 0xF, i & 0xFF))
        protector.protect(data)
        frames.append(data)
    return frames


def main(argv: Sequence[str] | None = None) -> int:
    p = Parser(prog="bench_realtime.py", description=__doc__.splitlines()[0])
    time_ = Quantity(DURATION, positive=True)
    p.add_argument("--duration", type=time_, default=3.0, help=time_.help("duration of each loop", "3 s"))
    p.add_argument("--step", type=time_, default=1e-3, help=time_.help("period", "1 ms"))
    p.add_argument("--plant-fmu", type=Path, default=Path("build/fmu/HydraulicBrake.fmu"))
    p.add_argument("--controller-fmu", type=Path, default=Path("build/fmu/BrakeController.fmu"))
    p.add_argument("--max-feedback-age", type=time_, default=0.2, help=time_.help("data age bound of the HIL run", "200 ms"))
    p.add_argument("--max-loop-delay", type=time_, default=0.1, help=time_.help("loop delay bound of the HIL run", "100 ms"))
    p.add_argument("--watchdog", type=time_, default=0.2, help=time_.help("the emulator's command watchdog", "200 ms"))
    p.add_argument("--calls", type=WholeNumber("a number of calls", 1), default=2000, help="calls per batch of the cost breakdown")
    try:
        args = p.parse_args(argv)
    except InputError as e:
        print(f"bench_realtime.py: {e}", file=sys.stderr)
        return 2
    n, step_ns = round(args.duration / args.step), round(args.step * 1e9)
    rows = {"busy": bare(n, step_ns, busy=True), "nanosleep": bare(n, step_ns, busy=False)}
    policy = OverrunPolicy(max_feedback_age=args.max_feedback_age, max_loop_delay=args.max_loop_delay)
    run = (args.duration, args.step, args.plant_fmu, args.controller_fmu, policy, args.watchdog)
    rows["hil"], notes = hil(*run)
    hil_rows = {"hil": rows["hil"], "hil-poll": hil(*run, answer_wait=0.0)[0], "hil-sched": hil(*run, "schedule")[0]}
    rows.update(hil_rows)
    print(f"{n} periods of {args.step * 1e3:g} ms per loop; HIL pacer: {', '.join(notes)}")
    print(f"{'loop':<10} {'missed':>7} {'overruns':>9} {'p50 [us]':>10} {'p99 [us]':>10} {'max [us]':>10}")
    for name, r in rows.items():
        print(f"{name:<10} {r['missed']:>7} {r['overruns']:>9} {r['lateness_p50'] * 1e6:>10.1f} "
              f"{r['lateness_p99'] * 1e6:>10.1f} {r['lateness_max'] * 1e6:>10.1f}")
    for name, r in hil_rows.items():
        print(f"{name:<10} loop delay p50 {r['loop_delay_p50'] * 1e3:.3f} ms  p99 {r['loop_delay_p99'] * 1e3:.3f} ms  "
              f"max {r['loop_delay_max'] * 1e3:.3f} ms; data age p50 {r['feedback_age_p50'] * 1e3:.3f} ms  "
              f"p99 {r['feedback_age_p99'] * 1e3:.3f} ms; stale steps {r['stale_steps']}; "
              f"garbage collections {r['collections']}")
    h, sched = rows["hil"], rows["hil-sched"]
    print(f"hil / hil-sched: loop delay p50 x{h['loop_delay_p50'] / sched['loop_delay_p50']:.3f}  "
          f"data age p50 x{h['feedback_age_p50'] / sched['feedback_age_p50']:.3f}")
    for ref in ("busy", "nanosleep"):
        r = rows[ref]
        ratio = lambda key, r=r: h[key] / r[key] if r[key] > 0 else float("inf")  # noqa: E731
        print(f"hil / {ref:<9}: lateness p50 x{ratio('lateness_p50'):.2f}  p99 x{ratio('lateness_p99'):.2f}  "
              f"max x{ratio('lateness_max'):.2f}  missed {h['missed']} vs {r['missed']}")
    bare_missed = rows["nanosleep"]["missed"]
    missed_ratio = f"{h['missed'] / bare_missed:.2f}" if bare_missed else ("1.00" if not h["missed"] else "inf")
    print(f"goal ratios: missed slots hil / nanosleep = {missed_ratio} (goal <= 1.2; {h['missed']} vs {bare_missed}); "
          f"loop delay p50 = {h['loop_delay_p50'] * 1e3:.3f} ms (goal <= 0.15 ms)")
    print(f"per-period cost of the master's side, ns per period (best of 5 batches of {args.calls} / CPU time):")
    print(f"{'part':<11} {'before best':>12} {'before CPU':>11} {'after best':>11} {'after CPU':>10} {'CPU ratio':>13}")
    total = [0.0, 0.0, 0.0, 0.0]
    for part, (before, after) in breakdown(args.controller_fmu, step_ns, args.calls).items():
        total = [a + b for a, b in zip(total, (*before, *after), strict=True)]
        print(f"{part:<11} {before[0]:>12.0f} {before[1]:>11.0f} {after[0]:>11.0f} {after[1]:>10.0f} "
              f"{before[1] / after[1]:>12.2f}x")
    print(f"{'total':<11} {total[0]:>12.0f} {total[1]:>11.0f} {total[2]:>11.0f} {total[3]:>10.0f} "
          f"{total[1] / total[3]:>12.2f}x  ({total[3] / step_ns * 100:.1f} % of the period after, CPU)")
    answer = answer_cost(args.plant_fmu, args.calls)
    print("in-process emulator, CPU per answered command [us]: "
          + ", ".join(f"{name} {v:.1f}" for name, v in answer.items()) + f"; total {sum(answer.values()):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
