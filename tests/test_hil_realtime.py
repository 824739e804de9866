"""Real-time mode: the pacer, a short paced run, faults counted, abort, a killed run's logs.

Nothing here asserts timing quality (this VM stalls for milliseconds): only counts,
bounds that hold whatever the scheduling (a frame held back 20 ms arrives at least
20 ms late), and that the statistics exist and are consistent.
"""

from __future__ import annotations

import csv
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_emulator_answer import FakeClock

from smartbrake.errors import DeadlineError, FeedbackAgeError, RunAborted
from smartbrake.hil.canlog import read_log, valve_commands
from smartbrake.hil.faults import FaultKind, FaultSpec
from smartbrake.hil.identify_log import read_log as read_plant_log
from smartbrake.hil.make_dbc import DBC_PATH
from smartbrake.hil.realtime import OverrunPolicy, RealTimePacer
from smartbrake.hil.rig_slot import OUTPUT_NAMES, UNITS
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot

STEP = 1e-3
SIGNALS = {
    "p_ref": lambda t: np.where(t >= 0.05, 0.4e6, 0.0),
    "shaft_speed": lambda t: np.full_like(t, 20.94),
    "u_v_open_loop": lambda t: np.full_like(t, 7.0),
}


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


# ------------------------------------------------------------------ the pacer alone
def test_pacer_never_returns_early_and_sleeps_most_of_the_period() -> None:
    pacer = RealTimePacer(priority=None, lock_memory=False)
    step = 1_000_000
    pacer.start(step)
    cpu0, wall0 = time.process_time(), time.monotonic()
    for k in range(200):
        pacer.wait(k)
        assert time.monotonic_ns() >= pacer.deadline_ns(k)
    cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
    pacer.stop()
    stats = pacer.statistics()
    assert stats.wakeups == 200 and len(stats.lateness) == 200
    assert min(stats.lateness) >= 0
    assert wall >= 0.199 - 0.001  # 200 periods of an absolute schedule (step 0 one period after start)
    assert cpu < 0.5 * wall  # no busy-wait of whole periods
    summary = pacer.summary()
    assert summary["lateness_p50"] <= summary["lateness_p99"] <= summary["lateness_max"]
    assert pacer.notes == ["SCHED_OTHER (not requested)"]


def fake_pacer(policy: OverrunPolicy | None = None) -> tuple[RealTimePacer, FakeClock]:
    """A pacer on a clock that only moves when told (a step's work: ``clock.now +=``) or by the pacer's sleep.

    The pacer's counting is judged on it, not on the machine's: on the real clock a stall between ``start``
    and ``wait(0)`` makes step 0 late too, and the counts then depend on the scheduler.
    """
    clock = FakeClock()
    return RealTimePacer(policy, priority=None, lock_memory=False, busy_tail=0.0, clock=clock,
                         sleep=lambda t: setattr(clock, "now", max(clock.now, t))), clock


def test_pacer_counts_overruns_and_skips_missed_periods() -> None:
    pacer, clock = fake_pacer()
    pacer.start(1_000_000)  # step 0 due at 1 ms
    pacer.wait(0)
    clock.now += 3_500_000  # a step that takes 3.5 periods: step 1 (due at 2 ms) is called at 4.5 ms
    pacer.wait(1)
    pacer.wait(2)
    pacer.stop()
    stats = pacer.statistics()
    assert (stats.overruns, stats.missed_periods, stats.wakeups) == (1, 2, 3)
    # the two whole periods missed are skipped: step 1 starts at once (4.5 ms, 0.5 ms past its moved deadline)
    # and step 2 on the moved schedule, one period after step 1's deadline (no burst to catch up)
    assert list(np.asarray(stats.lateness)) == [0, 500_000, 0] and clock.now == 5_000_000
    assert pacer.deadline_ns(2) - pacer.deadline_ns(1) == 1_000_000


def test_pacer_policy_aborts_after_consecutive_overruns() -> None:
    pacer, clock = fake_pacer(OverrunPolicy(max_consecutive_overruns=2))
    pacer.start(1_000_000)
    pacer.wait(0)
    with pytest.raises(DeadlineError, match="2 consecutive overruns") as info:
        for k in range(1, 5):
            clock.now += 2_500_000
            pacer.wait(k)
    pacer.stop()
    # the error says what happened as fields: two overruns in a row, the last at step 2, called at 6 ms: 2 ms
    # past its deadline of 4 ms (step 1's skipped period moved it), not past the 6 ms its own skip moves it to
    assert (info.value.overruns, info.value.step) == (2, 2) and info.value.late == pytest.approx(0.002)
    assert "(2.000 ms late)" in str(info.value)


def test_pacer_applies_and_restores_the_realtime_measures() -> None:
    import os

    before = os.sched_getscheduler(0)
    pacer = RealTimePacer(priority=5)
    pacer.start(1_000_000)
    applied = os.sched_getscheduler(0)
    pacer.stop()
    assert os.sched_getscheduler(0) == before
    assert pacer.notes[0] in ("SCHED_FIFO 5",) or pacer.notes[0].startswith("SCHED_OTHER (SCHED_FIFO refused")
    if pacer.notes[0] == "SCHED_FIFO 5":
        assert applied == os.SCHED_FIFO
    assert pacer.notes[1] == "mlockall" or pacer.notes[1].startswith("memory not locked")


# ------------------------------------------------------------------ paced runs
#: Bounds for real-time runs on a shared VM, where stalls of 100 ms happen (and far longer on a
#: loaded 2-core machine): tests of counting and timing keep them off the abort path, so no
#: stall can decide their verdict (tests of the bounds set their own).
VM_BOUND = 2.0  # s
VM_POLICY = OverrunPolicy(max_feedback_age=VM_BOUND, max_loop_delay=VM_BOUND)


def run_realtime(fmus, tmp_path: Path, duration: float, answer_wait: float | None = None, **options):
    plant, controller = fmus
    options = {"overrun_policy": VM_POLICY, "watchdog": VM_BOUND, **options}
    opts = RigOptions(transport="virtual", plant_fmu=plant, can_log=tmp_path / "can.blf", **options)
    with open_rig(opts, STEP) as rig:
        emulator = rig.emulator
        assert rig.pacer is not None
        rig.slot.answer_wait = answer_wait  # None: the default, 30 % of the period
        aborted = None
        try:
            result = closed_loop(rig.slot, controller_fmu_slot(controller), STEP).run(
                duration, SIGNALS, pacer=rig.pacer, stream=tmp_path / "run.csv")
        except RunAborted as exc:
            aborted, result = exc, exc.result
        return result, rig.health(), emulator, aborted


def test_realtime_run_counts_and_statistics(fmus, tmp_path: Path) -> None:
    result, health, emulator, aborted = run_realtime(fmus, tmp_path, 0.4)
    n = 400
    assert aborted is None and len(result.data) == n + 1
    assert health["wakeups"] == n
    assert health["commands_sent"] >= n + 3  # every step, the safe ones at stop (and those before the run)
    for key in ("lateness_p50", "lateness_p99", "lateness_max", "loop_delay_p50", "loop_delay_p99",
                "loop_delay_max", "feedback_age_max"):
        assert np.isfinite(health[key]) and health[key] >= 0, key
    assert health["lateness_p50"] <= health["lateness_p99"] <= health["lateness_max"]
    assert health["overruns"] == result["plant.overruns"][-1]
    assert health["missed_periods"] >= 0 and health["crc_errors"] == 0 and health["range_errors"] == 0
    # outputs sane: finite, the pressure was raised by the controller, w2 not measurable
    for name in OUTPUT_NAMES:
        column = result[f"plant.{name}"]
        assert result.units[f"plant.{name}"] == UNITS[name]
        assert name == "w2" or np.all(np.isfinite(column[1:])), name
    assert np.all(np.isnan(result["plant.w2"]))
    assert 0.05e6 < np.max(result["plant.p_c"]) < 25e6
    delay = result["plant.loop_delay"][1:]
    assert np.all(delay > 0)  # a command's echo never arrives before it was sent
    assert emulator.counts.commands_valid >= n
    rows = (tmp_path / "run.csv").read_text().splitlines()
    assert len(rows) == n + 2 and "plant.loop_delay [s]" in rows[0]


def test_realtime_dropped_feedback_frames_are_all_counted(fmus, tmp_path: Path) -> None:
    fault = FaultSpec(FaultKind.DROP, 0.3, time=0.05, duration=0.15, target="RigFeedback")
    result, health, emulator, aborted = run_realtime(fmus, tmp_path, 0.3, faults=(fault,))
    dropped = emulator.counts.dropped["RigFeedback"]
    # how many frames fall into the window is the scheduler's business (a stall skips periods):
    # some are dropped (the seeded draws drop the second one), and each one is seen
    assert aborted is None and dropped >= 1
    assert health["lost_frames"] == dropped  # every dropped frame seen as a counter gap
    assert health["counter_errors"] >= 1 and result["plant.counter_errors"][-1] == health["counter_errors"]


def test_realtime_delayed_frames_raise_the_measured_loop_delay(fmus, tmp_path: Path) -> None:
    fault = FaultSpec(FaultKind.DELAY, 0.02, time=0.05, duration=0.1, target="RigFeedback")
    _, health, emulator, _ = run_realtime(fmus, tmp_path, 0.3, faults=(fault,))
    assert emulator.counts.delayed["RigFeedback"] >= 1  # how many: the scheduler's business (stalls skip periods)
    assert health["loop_delay_max"] >= 0.02  # held back 20 ms: at least 20 ms from command to echo
    assert health["stale_answers"] == 0 and health["wrong_sequence"] == 0  # nothing reordered when it ended


def test_realtime_blf_and_csv_give_identify_the_same_rows(fmus, tmp_path: Path) -> None:
    """``smartbrake identify`` of a real-time run: its ``run.blf`` (the frames, through the DBC) and
    its ``run.csv`` (the feedback the master used, with the echo it carried) put each answer on the
    row of the command it echoes, answers held back past the next command, dropped and corrupted
    ones among them: both records are of one run, so the rows agree whatever its timing was. (Against
    the emulator's ``--answer schedule`` a command can be answered twice, when no new one reached its
    tick: the BLF's row holds the first answer, the CSV's the one the master used; that mode is not
    compared here.)"""
    faults = (FaultSpec(FaultKind.DELAY, 0.005, time=0.05, duration=0.05, target="RigFeedback"),
              FaultSpec(FaultKind.DROP, 0.5, time=0.15, duration=0.03, target="RigFeedback"),
              FaultSpec(FaultKind.CRC, 0.5, time=0.2, duration=0.03, target="RigFeedback"))
    # the master waits up to 3 ms for each answer: every answer that comes by then is taken in at its own step
    # (with the default 0.3 ms, how many are is the machine's timing, and the check below that most were would
    # be too), while the 5-ms delay still holds its answers past the next command
    _, _, _, aborted = run_realtime(fmus, tmp_path, 0.3, answer_wait=0.003, answer="command", faults=faults)
    assert aborted is None
    from_csv = read_plant_log(tmp_path / "run.csv")
    from_blf = read_plant_log(tmp_path / "can.blf", DBC_PATH)
    assert from_csv.feedback_shift == from_blf.feedback_shift == 0  # real time: sampled on arrival (the default)
    # the CSV's first row is the link's start, before the first command: its row k + 1 is the BLF's row k
    n = len(from_blf.t)
    assert n >= 290 and len(from_csv.t) >= n + 1  # rows after the last answer are cut: a few at most
    assert np.array_equal(from_blf.u_v, from_csv.u_v[1:n + 1])  # both as the rig received it (DBC-quantized)
    # both hold when each command went out (the fit holds each until the next): the CSV on the
    # monotonic clock, which never goes back, the BLF at each frame's time
    assert from_csv.sent is not None and from_blf.sent is not None and len(from_blf.sent) == n
    assert np.all(np.diff(from_csv.sent) >= 0)
    # an answer the master took in (the CSV's echoes) is on the same row in both; a command whose
    # answer came only after the master had moved on holds the row before's in the CSV, while the
    # BLF, which holds every frame, has that late answer: how many there are is the machine's timing
    with (tmp_path / "run.csv").open() as f:
        table = list(csv.reader(f))
    echoes = next(np.array(values, dtype=float) for name, *values in zip(*table, strict=True)
                  if name.startswith("plant.echo_step "))
    answered = np.isin(np.arange(n), echoes[np.isfinite(echoes)].astype(np.int64))
    assert answered.mean() >= 0.5  # most commands' answers were taken in: the comparison has substance
    for blf, csv_ in ((from_blf.p_c, from_csv.p_c), (from_blf.p_o, from_csv.p_o)):
        assert np.array_equal(blf[answered], csv_[1:n + 1][answered])
        held = np.nonzero(~answered[1:])[0] + 1  # rows whose command the master saw no answer to
        assert np.array_equal(csv_[1:n + 1][held], csv_[1:n + 1][held - 1])


def test_realtime_delay_aborts_on_data_age_and_commands_safe(fmus, tmp_path: Path) -> None:
    # the default bounds (10 / 5 periods, rig watchdog 10 ms) are below a VM stall: any stall ends
    # such a run, before the fault or by the watchdog, so the verdict would be the machine's. Held
    # back 1 s against bounds of 0.5 s (far above a stall), only the fault can trip them
    assert OverrunPolicy().bounds(STEP, 0.01) == (pytest.approx(0.01), pytest.approx(0.005))  # the defaults
    fault = FaultSpec(FaultKind.DELAY, 1.0, time=0.05, target="RigFeedback")
    policy = OverrunPolicy(max_feedback_age=0.5, max_loop_delay=0.5)
    _, health, _, aborted = run_realtime(fmus, tmp_path, 3.0, faults=(fault,), overrun_policy=policy)
    # held 1 s: the data in use gets older than the bound before the first late answer arrives
    assert aborted is not None and isinstance(aborted.__cause__, FeedbackAgeError), aborted
    cause = aborted.__cause__
    assert cause.what == "feedback" and cause.age > cause.limit == pytest.approx(0.5)
    assert cause.time >= fault.time  # after the fault's start (steps are counted, stalls skip some)
    assert health["feedback_age_limit"] == pytest.approx(0.5) and health["loop_delay_limit"] == pytest.approx(0.5)
    commands = valve_commands(tmp_path / "can.blf")
    assert not commands[-1]["Enable"]


def test_realtime_silent_rig_aborts_on_feedback_age_and_commands_safe(fmus, tmp_path: Path) -> None:
    fault = FaultSpec(FaultKind.SILENT, time=0.1)
    # bounds above any VM stall (a 10-ms stall with the defaults aborts before the fault, with no
    # E2E timeout counted): the silence alone trips the data age
    policy = OverrunPolicy(max_feedback_age=1.0, max_loop_delay=VM_BOUND)
    _, health, emulator, aborted = run_realtime(fmus, tmp_path, 3.0, faults=(fault,), overrun_policy=policy)
    assert aborted is not None and isinstance(aborted.__cause__, FeedbackAgeError)
    assert health["timeouts"] >= 1  # the E2E timeout of RigFeedback was counted on the way
    commands = valve_commands(tmp_path / "can.blf")
    last_enabled = max(i for i, c in enumerate(commands) if c["Enable"])
    assert len(commands) - last_enabled - 1 >= 3
    assert all(not c["Enable"] and c["ValveVoltage"] == pytest.approx(7.0) for c in commands[last_enabled + 1:])
    # the emulator (silent, not deaf) applied the safe voltage at the end
    assert emulator.trace.u_applied[-1] == 7.0


# ------------------------------------------------------------------ nothing lost
KILLED_RUN = """
import sys
from pathlib import Path
import numpy as np
from smartbrake.hil.session import RigOptions, open_rig
from smartbrake.master.closed_loop import closed_loop, controller_fmu_slot
out = Path(sys.argv[3])
signals = {"p_ref": lambda t: np.full_like(t, 0.3e6), "shaft_speed": lambda t: 0 * t,
           "u_v_open_loop": lambda t: 0 * t + 7.0}
from smartbrake.hil.identify_blf import read_blf
from smartbrake.hil.make_dbc import DBC_PATH
from smartbrake.hil.realtime import OverrunPolicy
vm = OverrunPolicy(max_feedback_age=2.0, max_loop_delay=2.0)  # a shared VM stalls: keep the run going
with open_rig(RigOptions(transport="virtual", plant_fmu=Path(sys.argv[1]), can_log=out / "can.blf",
                         overrun_policy=vm, watchdog=2.0), 1e-3) as rig:
    closed_loop(rig.slot, controller_fmu_slot(sys.argv[2]), 1e-3).run(
        60.0, signals, pacer=rig.pacer, stream=out / "run.csv")
"""


def test_sigkilled_run_keeps_its_csv_and_blf(fmus, tmp_path: Path) -> None:
    plant, controller = fmus
    script = tmp_path / "run.py"
    script.write_text(KILLED_RUN)
    proc = subprocess.Popen([sys.executable, str(script), str(plant), str(controller), str(tmp_path)])
    csv = tmp_path / "run.csv"
    # only bounds a hang: a loaded 2-core machine took over 60 s to start a process and reach the rows (with
    # 60 s here, a slow start ended this wait, the kill came early and the row count failed)
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and (not csv.exists() or len(csv.read_text().splitlines()) < 600):
        assert proc.poll() is None, "the run ended by itself"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(60)
    killed_at = time.time()  # read once it is dead: no frame of it can be later
    rows = csv.read_text().splitlines()
    assert len(rows) >= 600 and rows[0].startswith("time")
    last = [float(x) for x in rows[-1].split(",")]
    assert len(last) == len(rows[0].split(","))  # whole rows only
    frames = read_log(tmp_path / "can.blf")
    commands = [m for m in frames if m.arbitration_id == 0x100]
    assert len(commands) >= len(rows) - 1 - 300  # both flushed every 100 ms / 100 rows
    # the log runs up to its death (the command count above), in absolute time: nothing after the kill
    assert frames[0].timestamp <= frames[-1].timestamp <= killed_at
    assert any(m.is_rx for m in frames) and any(not m.is_rx for m in frames)
    asc = tmp_path / "can.asc"
    done = subprocess.run([str(Path(sys.executable).with_name("can_logconvert")), str(tmp_path / "can.blf"),
                           str(asc)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert sum(" 100 " in line or "100x" in line or " 100  " in line for line in asc.read_text().splitlines()) > 0
