"""The alignment rule of ``smartbrake identify`` for rig logs (:mod:`smartbrake.hil.identify_align`).

Nothing here depends on the machine's timing: the logs are scripted, or written by the
real-time emulator on a fake clock (the pattern of ``tests/test_emulator_answer.py``).
The truth is the construction of each log, or a second simulation of the plant FMU.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import can
import numpy as np
import pytest
from test_emulator_answer import MS, FakeClock, ScriptedBus
from test_identify import blf_of

from smartbrake.cli import main
from smartbrake.errors import InputError
from smartbrake.hil.codec import Codec
from smartbrake.hil.emulator import Answer, RigEmulator
from smartbrake.hil.identify import PlantModel
from smartbrake.hil.identify_align import by_command
from smartbrake.hil.identify_log import read_log
from smartbrake.hil.make_dbc import DBC_PATH
from smartbrake.hil.messages import MasterHeartbeat, NodeState, RigMessage, RigSetpoint, ValveCommand
from smartbrake.master.slot import ParameterValue

HEADER = ("time [s],controller.u_v [V],input.shaft_speed [rad/s],plant.p_c [Pa],plant.p_o [Pa],"
          "plant.loop_delay [s],plant.echo_step [1]")


def test_each_feedback_goes_on_the_row_of_the_command_it_echoes() -> None:
    """First echo per row wins, an unanswered row holds the row before's, rows before the
    first answer keep their own values, rows after the last answer are cut."""
    echo = np.array([-1, 1, 1, 3, 2, 4, 4, 5])  # feedback 4 (echo 2) is reordered: row 2 gets it all the same
    p = 10.0 * np.arange(len(echo))
    own = np.full(8, -1.0)
    p_c, p_o, rows = by_command(8, echo, p, 2 * p, own, own)
    assert rows == 6
    assert list(p_c) == [-1.0, 10.0, 40.0, 30.0, 50.0, 70.0] and list(p_o) == [-1.0, 20.0, 80.0, 60.0, 100.0, 140.0]
    p_c, _, rows = by_command(4, np.array([0, 2]), np.array([1.0, 3.0]), np.array([1.0, 3.0]), own, own)
    assert rows == 3 and list(p_c) == [1.0, 1.0, 3.0]  # row 1: no answer, row 0's held


def write_rig_csv(path: Path, delays: np.ndarray, late: np.ndarray) -> Path:
    """A real-time rig CSV of ``len(delays)`` rows: row r + 1 holds the command of step r; its
    feedback answers step r (or r - 1 where ``late``: the answer came after the master's wait)
    and holds p_c = 1 kPa x the step it echoes."""
    rows = [HEADER]
    for r, (delay, is_late) in enumerate(zip(delays, late, strict=True)):
        echo = -1 if r == 0 else r - 1 - int(is_late)
        rows.append(f"{r * 1e-3:.3f},8.0,0.0,{1e3 * max(echo, 0)},{2e3 * max(echo, 0)},{delay:.6g},{echo}")
    path.write_text("\n".join(rows) + "\n")
    return path


@pytest.mark.parametrize("delay", [0.0, 0.15e-3, 0.3e-3, 0.58e-3, 0.5e-3, 3e-3])
def test_a_realtime_csv_is_accepted_and_aligned_by_its_echoes_whatever_its_loop_delays(
        tmp_path: Path, delay: float) -> None:
    rng = np.random.default_rng(round(delay * 1e6))
    n = 300
    delays = delay + rng.uniform(-1, 1, n) * min(delay, 0.1e-3)
    late = rng.random(n) < 0.3  # a rig on its own clock: some answers miss the master's wait
    late[:2] = False
    path = write_rig_csv(tmp_path / "timeseries.csv", delays, late)
    last_echo = n - 2 - int(late[-1])  # the newest step answered: rows after its command's are cut
    logged = {r - 1 - int(late[r]) for r in range(1, n)}  # a step whose answer no row holds: the one before's
    held = [max(e for e in logged if e <= r) for r in range(last_echo + 1)]
    for sampled, shift in ((None, 0), ("on-arrival", 0), ("after-period", 1)):
        log = read_log(path, sampled=sampled)
        assert log.feedback_shift == shift
        assert len(log.t) == last_echo + 2
        # row r + 1 (the command of step r) holds the answer to step r, whichever row it was logged in
        assert list(log.p_c[1:]) == [1e3 * e for e in held] and list(log.p_o[1:]) == [2e3 * e for e in held]
        assert sum(e == r for r, e in enumerate(held)) == len(logged)


def test_a_lockstep_csv_is_after_period_and_a_statement_against_it_is_one_line_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    n = 300
    path = write_rig_csv(tmp_path / "timeseries.csv", np.full(n, 1e-3), np.zeros(n, dtype=bool))
    assert read_log(path).feedback_shift == 1 and read_log(path, sampled="after-period").feedback_shift == 1
    assert main(["identify", str(path), "--sampled", "on-arrival", "-o", str(tmp_path / "fit.toml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lock-step run's log" in err[0] and "after-period" in err[0]
    simulated = tmp_path / "sim.csv"
    simulated.write_text("time [s],controller.u_v [V],input.shaft_speed [rad/s],plant.p_c [Pa],plant.p_o [Pa]\n"
                         + "".join(f"{k * 1e-3:.3f},8,0,0,0\n" for k in range(n)))
    with pytest.raises(InputError, match="simulated run's log"):
        read_log(simulated, sampled="after-period")


def emulator_blf(plant: Path, path: Path, arrivals: Sequence[int], volts: Sequence[float],
                 plant_parameters: Mapping[str, ParameterValue] | None = None, noise_seed: int | None = None,
                 watchdog: float = 1.0, answer: Answer = "command", sent: Sequence[int] | None = None) -> Path:
    """The CAN log of a real-time run against the emulator answering on arrival (or on its
    own 1-ms schedule, from fake time 0), on a fake clock: command k (``volts[k]``) arrives at
    ``arrivals[k]`` ns, every frame is logged at its fake-clock time, the emulator's as it sent
    them. ``watchdog``: the emulator's, s. ``sent``: when the master sent each command, ns, the
    BLF's frame time (default: when it arrived; later arrivals: a rig that takes them late)."""
    master, clock = Codec(), FakeClock()
    commands = [(t, master.encode(ValveCommand(float(v), True, k % 256)))
                for k, (t, v) in enumerate(zip(arrivals, volts, strict=True))]
    # a set point every 10 commands and a heartbeat every 100, each just before its command, as the master sends them
    setpoints = [(t, master.encode(RigSetpoint(0.0, True))) for t, _ in commands[::10]]
    heartbeats = [(t, master.encode(MasterHeartbeat(NodeState.RUNNING, 0.0))) for t, _ in commands[::100]]
    bus = ScriptedBus(clock, sorted(heartbeats + setpoints + commands, key=lambda entry: entry[0]))
    end = commands[-1][0] + MS // 2
    rig = RigEmulator(plant, bus, watchdog=watchdog, clock=clock, should_stop=lambda: clock.now > end,
                      plant_parameters=plant_parameters, noise_seed=noise_seed, answer=answer,
                      sleep=lambda t: setattr(clock, "now", max(clock.now, t)))
    assert rig.run() == "stopped"
    frames: list[tuple[float, int, RigMessage | can.Message, bool]] = [
        (t, 0, msg, False) for t, msg in heartbeats + setpoints]
    frames += [(t, 1, msg, False) for t, (_, msg) in zip(sent or arrivals, commands, strict=True)]
    frames += [(t, 2, msg, True) for t, msg in bus.sent]
    frames.sort(key=lambda f: (f[0], f[1]))
    return blf_of(path, [(msg, rx) for _, _, msg, rx in frames], [t / 1e9 for t, _, _, _ in frames])


def staircase(rng: np.random.Generator, n: int, every: int) -> np.ndarray:
    """``n`` valve voltages (V), a random level in 7.2-10 V every ``every`` commands."""
    return np.repeat(rng.uniform(7.2, 10.0, n // every + 1), every)[:n]


def test_answer_on_arrival_is_the_plant_at_the_commands_own_row(fmu_build, tmp_path: Path) -> None:
    """The emulator's default real-time mode samples each command's answer at its arrival:
    with ``on-arrival`` the BLF's rows match a simulation of the same inputs sample for
    sample (the DBC's 25 Pa), and the other statement is a whole period off."""
    plant = fmu_build("HydraulicBrake")
    n = 400
    arrivals = [k * MS + 150_000 for k in range(n)]  # 0.15 ms after each period's start
    log = read_log(emulator_blf(plant, tmp_path / "can.blf", arrivals, staircase(np.random.default_rng(5), n, 20)),
                   DBC_PATH, "on-arrival")
    assert log.feedback_shift == 0 and len(log.t) == n
    model = PlantModel(log, plant)
    try:
        p_c, p_o = model.feedback({}, n)
    finally:
        model.close()
    np.testing.assert_allclose(log.p_c, p_c, rtol=0, atol=12.5 + 1e-6)
    np.testing.assert_allclose(log.p_o, p_o, rtol=0, atol=12.5 + 1e-6)
    assert np.max(np.abs(log.p_c[:-1] - p_c[1:])) > 100 * 12.5  # a period later (after-period): far off


def test_answer_after_period_is_the_plant_a_period_after_each_send(fmu_build, tmp_path: Path) -> None:
    """The emulator on its own schedule (``--answer schedule``, on a fake clock: no real timing)
    takes each command at its next tick, steps a period with it and then answers. A master
    that sends 0.3 ms before a tick, and now and then stalls for whole periods: with
    ``after-period`` the BLF's rows match a simulation on the send times sample for sample
    (to half the DBC's 25 Pa: 12.48 Pa; the 0.3 ms to the tick is the same for every
    command, so it is no part of the time axis), and ``on-arrival``, or each command held
    one period, is more than 40 kPa off."""
    plant = fmu_build("HydraulicBrake")
    n, rng = 400, np.random.default_rng(6)
    skips = np.cumsum(np.where(rng.random(n) < 1 / 40, rng.integers(1, 6, n), 0))  # whole periods missed
    arrivals = [int((k + skip + 1) * MS - 300_000) for k, skip in enumerate(skips)]
    assert skips[-1] >= 5  # the log's send times are not one period apart
    blf = emulator_blf(plant, tmp_path / "can.blf", arrivals, staircase(rng, n, 20), answer="schedule")
    model_errors = {}
    for sampled in ("after-period", "on-arrival"):
        log = read_log(blf, DBC_PATH, sampled)
        assert log.sent is not None and len(log.t) >= n - 2  # the last commands' answers may come after the end
        rows = len(log.t) - log.feedback_shift  # the rows whose feedback the log holds a period of input for
        for rule, ruled in (("sent", log), ("period", replace(log, sent=None))):
            model = PlantModel(ruled, plant)
            try:
                p_c, p_o = model.feedback({}, rows)
            finally:
                model.close()
            model_errors[sampled, rule] = max(np.max(np.abs(log.p_c[:rows] - p_c)), np.max(np.abs(log.p_o[:rows] - p_o)))
    assert model_errors["after-period", "sent"] <= 12.5 + 1.0, model_errors  # half the DBC's 25 Pa, plus rounding
    assert min(e for key, e in model_errors.items() if key != ("after-period", "sent")) > 100 * 12.5, model_errors
