"""Killed in real time: the rig, the master, a scenario run. The other side ends safe, the record reads back.

Each test runs real processes in real time over loopback socketcand:

* ``kill -9`` of the rig (a standalone ``smartbrake rig``): the master aborts on the data
  age of its feedback, commands the safe state, exits 2 with one line, and its CAN log
  holds no enabled command later than its bound after the last frame it received; a send
  that failed is an error frame, never a sent frame;
* ``kill -9`` of the master (``smartbrake hil`` against that rig): the rig's watchdog
  trips, an observer on the bus sees RigStatus SAFE with the WATCHDOG bit, and the trip
  latches;
* ``kill -9`` of ``smartbrake run --target rig --real-time``: ``timeseries.csv`` (pandas),
  ``can.blf`` and a ``summary.json`` that says ``running`` read back;
* SIGTERM of the same: safe state first, then ``summary.json`` with verdict ``interrupted``, exit 130.

A shared VM stalls for up to ~100 ms (far longer on a loaded 2-core machine): bounds and
watchdogs here are 1-2 s, so no stall ends a run before its kill, and no assertion is on
wall-clock latency: they check the order of events in the records, and bounds derived
from the records themselves; waits only bound a hang (60 s).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from itertools import pairwise
from pathlib import Path

import can
import pandas as pd
import pytest

from smartbrake.hil.bus import open_bus
from smartbrake.hil.canlog import read_log
from smartbrake.hil.codec import Codec, decode_numbers, load_database
from smartbrake.hil.messages import MasterHeartbeat, NodeState, RigSetpoint, ValveCommand

VM_BOUND = 2.0  # s: feedback bounds and watchdogs of runs that must not end before their kill
HANG = 60.0  # s: how long a wait for an event lasts before the test calls it a hang


@pytest.fixture(scope="module")
def fmus(fmu_build) -> tuple[Path, Path]:
    return fmu_build("HydraulicBrake"), fmu_build("BrakeController")


def start_rig(plant: Path, watchdog: float) -> tuple[subprocess.Popen[str], int]:
    """A standalone ``smartbrake rig`` (not tied to its parent) and its socketcand port."""
    proc = subprocess.Popen([sys.executable, "-m", "smartbrake", "rig", "--port", "0", "--plant-fmu", str(plant),
                             "--watchdog", str(watchdog)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    deadline = time.monotonic() + START
    while time.monotonic() < deadline:
        if select.select([proc.stdout], [], [], 0.1)[0]:
            line = proc.stdout.readline()
            if line.startswith("listening "):
                return proc, int(line.rsplit(":", 1)[1])
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
    proc.kill()
    raise AssertionError("smartbrake rig did not listen")


def start_master(fmus: tuple[Path, Path], out: Path, port: int, *extra: str) -> subprocess.Popen[str]:
    _, controller = fmus
    return subprocess.Popen([sys.executable, "-m", "smartbrake", "hil", "--interface", "socketcand", "--channel", "can0",
                             "--bus-kwargs", "host=127.0.0.1", "--bus-kwargs", f"port={port}", "--duration", "30",
                             "-o", str(out), "--controller-fmu", str(controller), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


#: s: the start-up of two Python processes and the first rows took over 60 s on a loaded 2-core machine.
START = 600.0


def wait_rows(csv: Path, rows: int, *procs: subprocess.Popen[str], timeout: float = START) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if csv.exists() and len(csv.read_text().splitlines()) > rows:
            return
        for p in procs:
            assert p.poll() is None, p.communicate()[1] if p.stderr else p.returncode
        time.sleep(0.05)
    raise AssertionError(f"{csv} did not reach {rows} rows")


def valve_frames(path: Path) -> list[tuple[float, bool, dict[str, float]]]:
    """Every ValveCommand the master logged: (time, is_error_frame, signals); an error frame is a failed send
    (BLF keeps no direction for error frames; the master logs one for each send that failed)."""
    message = load_database().get_message_by_name("ValveCommand")
    return [(m.timestamp, m.is_error_frame, decode_numbers(message, bytes(m.data)))
            for m in read_log(path) if m.arbitration_id == message.frame_id and (m.is_error_frame or not m.is_rx)]


def end(proc: subprocess.Popen[str]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=HANG)


def test_kill_9_of_the_rig_the_master_aborts_into_the_safe_state(fmus, tmp_path: Path) -> None:
    plant, _ = fmus
    age = 1.0
    rig, port = start_rig(plant, watchdog=VM_BOUND)
    master = start_master(fmus, tmp_path, port, "--max-feedback-age", str(age), "--max-loop-delay", str(age))
    try:
        wait_rows(tmp_path / "run.csv", 500, rig, master)
        rig.send_signal(signal.SIGKILL)
        _, err = master.communicate(timeout=HANG)
    finally:
        end(master)
        end(rig)
    assert master.returncode == 2, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and lines[-1].startswith("smartbrake hil: run aborted")
    # The dead rig is noticed by whichever comes first: its data going stale, the sends failing (so
    # many in all, or two of one frame, whose E2E counter the rig would then refuse), or (socketcand)
    # the connection reset on receive.
    assert any(reason in lines[-1] for reason in ("ms old", "sends to the rig failed", "sends failed in a row",
                                                   "receiving from the rig failed")), lines[-1]
    health = json.loads((tmp_path / "health.json").read_text())
    assert health["verdict"] == "aborted" and health["rows"] >= 500
    frames = valve_frames(tmp_path / "can.blf")
    sent = [(t, c) for t, error, c in frames if not error]
    last_enabled = max(t for t, c in sent if c["Enable"])
    # the master stopped commanding within its data-age bound of the last frame the rig sent it:
    # each step judges the data age after its send, so an enabled command is at most one step
    # (the longest gap between commands in the log, whatever the scheduler made it) past the bound
    received = max(m.timestamp for m in read_log(tmp_path / "can.blf") if m.is_rx and not m.is_error_frame)
    times = [t for t, _, _ in frames if t <= last_enabled]
    longest_step = max(b - a for a, b in pairwise(times))
    assert last_enabled - received <= age + longest_step + 0.01  # 10 ms: BLF wall clock vs monotonic ages
    # ...and ended with the safe command (sent, or tried: an error frame, never logged as sent)
    t_last, _error_last, c_last = frames[-1]
    assert not c_last["Enable"] and c_last["ValveVoltage"] == pytest.approx(7.0)
    assert t_last >= last_enabled
    errors = [c for _, error, c in frames if error]
    assert health["send_errors"] == len(errors) + sum(1 for m in read_log(tmp_path / "can.blf")
                                                      if m.is_error_frame and m.arbitration_id != 0x100)


def rig_status(bus: can.BusABC, timeout: float) -> dict[str, float] | None:
    message = load_database().get_message_by_name("RigStatus")
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = bus.recv(timeout=0.05)
        if m is not None and m.arbitration_id == message.frame_id:
            return decode_numbers(message, bytes(m.data))
    return None


def answers(bus: can.BusABC, count: int, timeout: float) -> bool:
    """Whether ``count`` RigFeedback frames came within ``timeout`` (the rig answers every ValveCommand frame with one)."""
    frame_id = load_database().get_message_by_name("RigFeedback").frame_id
    deadline = time.monotonic() + timeout
    while count and time.monotonic() < deadline:
        m = bus.recv(timeout=0.05)
        count -= m is not None and m.arbitration_id == frame_id
    return count == 0


def test_kill_9_of_the_master_the_rig_goes_safe_by_itself_and_latches(fmus, tmp_path: Path) -> None:
    plant, _ = fmus
    watchdog = 1.0
    rig, port = start_rig(plant, watchdog=watchdog)
    master = start_master(fmus, tmp_path, port, "--max-feedback-age", str(VM_BOUND), "--max-loop-delay", str(VM_BOUND))
    observer = open_bus("socketcand", "can0", host="127.0.0.1", port=port)  # our client: no handshake race
    try:
        wait_rows(tmp_path / "run.csv", 500, rig, master)
        deadline = time.monotonic() + HANG  # the observer's buffer holds statuses from before the run: read on
        while (status := rig_status(observer, HANG)) is not None and status["RigState"] != 2 \
                and time.monotonic() < deadline:
            pass
        assert status is not None and status["RigState"] == 2 and status["FaultWatchdog"] == 0  # RUNNING
        while observer.recv(timeout=0.0) is not None:  # drain: what follows is after the kill
            pass
        master.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        safe = False
        while not safe and time.monotonic() - killed < HANG:
            status = rig_status(observer, 0.1)
            safe = status is not None and status["RigState"] == 3
        assert safe and status is not None, "the rig never went safe after its master died"
        # by the timeout of its heartbeat or set point (max(10 cycle times, the watchdog) = 1 s, and their last
        # frames came before its last command; how soon is the scheduler's business)
        assert status["FaultTimeout"] == 1
        # latched: an enabled command alone does not re-enable the valve (an enable-off one must come first). Fresh
        # set points and heartbeats first (two each: the rig's E2E check resynchronises on the first of a new
        # sender): while either timed out, the rig stays SAFE latch or no latch, and the check would pass for that
        message = load_database().get_message_by_name("ValveCommand")
        codec = Codec()

        def fresh_setpoint_and_heartbeat() -> None:
            for _ in range(2):
                observer.send(codec.encode(RigSetpoint(0.0, True)))
                observer.send(codec.encode(MasterHeartbeat(NodeState.READY, 0.0)))

        fresh_setpoint_and_heartbeat()
        for k in range(5):
            observer.send(codec.encode(ValveCommand(9.0, True, k)))
            time.sleep(0.005)
        # the status judged is one the rig sent after it took all five (their five answers came first): the next
        # status alone may have left before they landed, and then it says SAFE whatever the latch does
        assert answers(observer, 5, HANG), "the rig did not answer the five commands"
        later = rig_status(observer, HANG)
        assert later is not None and later["RigState"] == 3 and later["FaultTimeout"] == 1
        # the explicit re-enable: one command with Enable 0, then enabled ones -> RUNNING again (so the enabled
        # commands above were taken, and the latch alone kept the rig safe)
        fresh_setpoint_and_heartbeat()
        observer.send(codec.encode(ValveCommand(7.0, False, 5)))
        running = None
        k, since = 6, time.monotonic()
        while running is None and time.monotonic() - since < HANG:
            observer.send(codec.encode(ValveCommand(7.0, True, k % 256)))
            k += 1
            status = rig_status(observer, 0.005)
            # a RigStatus reports a trip since the one before it once, also when a re-enable came between: the
            # killed master's heartbeat can time out just before our frames land, so the first RUNNING status may
            # carry its FaultTimeout; the rig runs clean once a RUNNING status carries no fault bit
            if status is not None and status["RigState"] == 2 and status["FaultWatchdog"] == 0 \
                    and status["FaultTimeout"] == 0:
                running = status
        assert running is not None, "the rig never ran clean again after the explicit re-enable"
        assert message.frame_id == 0x100
        # left again, the rig goes SAFE again; the next master's link start (fresh heartbeats and set points,
        # then Enable-0 commands) re-enables it, and that master runs
        safe, since = False, time.monotonic()
        while not safe and time.monotonic() - since < HANG:
            status = rig_status(observer, 0.1)
            safe = status is not None and status["RigState"] == 3 and status["FaultTimeout"] == 1
        assert safe, "the rig did not go safe again once left"
        second = start_master(fmus, tmp_path / "second", port, "--max-feedback-age", str(VM_BOUND),
                              "--max-loop-delay", str(VM_BOUND))
        try:
            wait_rows(tmp_path / "second" / "run.csv", 100, rig, second)
        finally:
            end(second)
    finally:
        observer.shutdown()
        end(master)
        end(rig)


SCENARIO = """
name = "killed"
duration = "30 s"
[plant]
kind = "rig"
emulator = true
real_time = true
transport = "socketcand"
max_feedback_age = "2 s"
max_loop_delay = "2 s"
watchdog = "2 s"
[controller]
mode = 1
[inputs.p_ref]
kind = "constant"
value = "0.3 MPa"
[[checks]]
metric = "max_value"
max = "1 MPa"
"""


def start_run(fmus: tuple[Path, Path], tmp_path: Path) -> tuple[subprocess.Popen[str], Path]:
    scenario = tmp_path / "killed.toml"
    scenario.write_text(SCENARIO)
    fmu_dir = fmus[0].parent
    fmu_dir2 = fmus[1].parent
    fmu_all = tmp_path / "fmu"
    fmu_all.mkdir()
    for f in (fmu_dir / "HydraulicBrake.fmu", fmu_dir2 / "BrakeController.fmu"):
        os.symlink(f, fmu_all / f.name)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "smartbrake", "run", str(scenario), "-o", str(out),
                             "--fmu-dir", str(fmu_all), "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    return proc, out / "killed"


def test_kill_9_of_a_real_time_scenario_run_keeps_timeseries_blf_and_a_running_summary(fmus, tmp_path: Path) -> None:
    proc, folder = start_run(fmus, tmp_path)
    try:
        wait_rows(folder / "timeseries.csv", 600, proc)
        proc.send_signal(signal.SIGKILL)
        proc.communicate(timeout=HANG)
        killed = time.time()  # read once it is dead: no frame of it can be later
    finally:
        end(proc)
    data = pd.read_csv(folder / "timeseries.csv")
    assert len(data) >= 600 and next(iter(data.columns)).startswith("time")
    assert data.iloc[:, 0].is_monotonic_increasing and data.notna().iloc[:, 0].all()
    frames = read_log(folder / "can.blf")
    assert frames[-1].timestamp <= killed  # and it runs up to the kill: the command count below (flushed every 100 ms)
    sent = [m for m in frames if m.arbitration_id == 0x100 and not m.is_rx and not m.is_error_frame]
    assert len(sent) >= len(data) - 1 - 300
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["verdict"] == "running" and summary["scenario"] == "killed"  # it never finished, and says so


def test_sigterm_of_a_real_time_scenario_run_ends_safe_and_interrupted(fmus, tmp_path: Path) -> None:
    proc, folder = start_run(fmus, tmp_path)
    try:
        wait_rows(folder / "timeseries.csv", 600, proc)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=HANG)
    finally:
        end(proc)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["verdict"] == "interrupted" and "interrupted" in summary["error"]
    assert summary["rows"] >= 600 and len(pd.read_csv(folder / "timeseries.csv")) == summary["rows"]
    message = load_database().get_message_by_name("ValveCommand")
    commands = [decode_numbers(message, bytes(m.data)) for m in read_log(folder / "can.blf")
                if m.arbitration_id == message.frame_id and not m.is_rx and not m.is_error_frame]
    assert [c["Enable"] for c in commands[-3:]] == [0, 0, 0]  # the safe state was commanded before the summary
