"""The real time axis of ``smartbrake identify`` (:mod:`smartbrake.hil.identify_time`).

Nothing here depends on the machine's timing: the jittered run is the real-time emulator
on a fake clock (the pattern of ``tests/test_emulator_answer.py``) fed by a scripted master
whose sends are late by a random fraction of a period and now and then stalled by
milliseconds (the periods it misses skipped, as the master's pacer does). The truth is the
hidden plant the emulator ran, and, for the grid, a second simulation on the log's rows.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_emulator_answer import MS
from test_identify import DEAD, REL
from test_identify_align import emulator_blf, staircase

from smartbrake.errors import InputError
from smartbrake.hil.hidden_plant import hidden_plant
from smartbrake.hil.identify import Fit, PlantModel, identify
from smartbrake.hil.identify_log import PlantLog, read_log
from smartbrake.hil.identify_time import SUBSTEPS, time_axis
from smartbrake.hil.make_dbc import DBC_PATH

#: The parameters a run at standstill with valve steps up and down identifies, relative goal.
STANDSTILL = ("k_pc", "k_po", "k_dc", "u_zero", "valve_omega", "valve_zeta", "valve_zeta_fall")


def test_the_axis_holds_each_command_from_its_send_to_the_next() -> None:
    """Send times (s) -> grid: a command held 3 periods, one 0.24 ms, two sent in one grid step."""
    h, q = 1e-3, 1e-3 / SUBSTEPS
    sent = np.array([0.0, 1.0e-3, 4.0e-3, 4.24e-3, 5.0e-3, 5.02e-3, 6.0e-3])
    u = np.arange(7.0)
    log = PlantLog("x", np.arange(7) * h, u, np.zeros(7), np.zeros(7), np.zeros(7), 0, sent)
    axis = time_axis(log)
    assert axis.step == pytest.approx(q)
    assert list(axis.rows) == [0, 10, 40, 42, 50, 50, 60]
    expected = [0] * 10 + [1] * 30 + [2] * 2 + [3] * 8 + [5] * 10 + [6]  # command 4 is overtaken in its grid step
    assert list(axis.u_v) == expected
    after = time_axis(dataclasses.replace(log, feedback_shift=1))  # sampled a period after each send
    assert list(after.rows) == [10, 20, 50, 52, 60, 60] and len(after.u_v) == 61
    assert time_axis(dataclasses.replace(log, sent=None)).step == h  # no send times: the rows themselves


def test_whole_period_sends_simulate_as_the_rows_do(fmu_build) -> None:
    """A real-time log whose commands went out exactly a period apart: the fine grid gives the
    rows' own simulation (within the plant's RK4 rounding), for both sampling statements."""
    plant = fmu_build("HydraulicBrake")
    n = 600
    u = np.where((np.arange(n) // 100) % 2 == 1, 9.0, 7.5)
    for shift in (0, 1):
        rows = PlantLog("x", np.arange(n) * 1e-3, u, np.zeros(n), np.zeros(n), np.zeros(n), shift)
        grid = dataclasses.replace(rows, sent=np.arange(n) * 1e-3)
        got = []
        for log in (rows, grid):
            model = PlantModel(log, plant)
            try:
                got.append(model.feedback(hidden_plant(4), n - shift))
            finally:
                model.close()
        assert np.ptp(got[0][0]) > 1e5  # the steps moved the pressures
        np.testing.assert_allclose(got[1], got[0], rtol=0, atol=1.0)  # Pa


def sends(n: int, rng: np.random.Generator) -> list[int]:
    """A stalling master's send times (ns): each 0.05-0.4 ms after its period's start, one in
    60 stalled 2-8 ms; a stall's missed periods are skipped (the next send is at the next period)."""
    out, deadline = [], 0
    for _ in range(n):
        now = deadline + round(rng.uniform(0.05, 0.4) * MS)
        if rng.random() < 1 / 60:
            now += round(rng.uniform(2.0, 8.0) * MS)
        out.append(now)
        deadline = (now // MS + 1) * MS
    return out


def misses(fit: Fit, truth: dict) -> dict[str, float]:
    """Each checked parameter's miss as a share of its goal (above 1: outside it)."""
    out = {name: abs(fit.values[name] / truth[name] - 1.0) / REL for name in STANDSTILL}
    out.update({name: abs(fit.values[name] - truth[name]) / DEAD for name in ("dead_time", "dead_time_fall")})
    return out


def test_a_stalling_masters_log_is_fitted_on_its_send_times(fmu_build, tmp_path: Path) -> None:
    """A stalling master's commands at standstill (a staircase up and down), the emulator answering
    on arrival with the hidden plant and the rig's sensor noise, each frame logged at its
    fake-clock time. Held for their real times: the fit on the send times finds the hidden plant
    within the goal (3 %, 1 ms), and the old rule (each command held one period) does not."""
    plant, seed = fmu_build("HydraulicBrake"), 2
    truth = {"u_zero": 7.0, **hidden_plant(seed)}
    rng = np.random.default_rng(seed)
    blf = emulator_blf(plant, tmp_path / "can.blf", sends(3000, rng), staircase(rng, 3000, 200), hidden_plant(seed), seed)
    log = read_log(blf, DBC_PATH, "on-arrival")
    assert log.sent is not None and log.sent[-1] > 3.1  # 3000 commands over more than 3.1 s: periods skipped
    assert np.max(np.diff(log.sent)) > 3e-3 and np.min(np.diff(log.sent)) < 0.9e-3  # held long and short
    on_times = identify(log, plant)
    assert not set(STANDSTILL) & set(on_times.unidentified)
    assert max(misses(on_times, truth).values()) < 1.0, misses(on_times, truth)
    assert on_times.rms["p_c"] == pytest.approx(on_times.noise["p_c"], rel=0.1)  # the residual is the noise
    per_period = identify(dataclasses.replace(log, sent=None), plant)
    assert max(misses(per_period, truth).values()) > 2.0, misses(per_period, truth)
    assert per_period.rms["p_c"] > 2.0 * per_period.noise["p_c"]


HEADER = ("time [s],controller.u_v [V],input.shaft_speed [rad/s],plant.p_c [Pa],plant.p_o [Pa],"
          "plant.loop_delay [s],plant.echo_step [1],plant.command_sent [s]")


def rig_csv(path: Path, sent: list[float], delay: float = 0.2e-3) -> Path:
    """A rig CSV: row r + 1 holds step r's command (r volts), its answer, and its send time."""
    rows = [HEADER] + [f"{r * 1e-3:.3f},{r},0,0,0,{delay if r else 'nan'},{r - 1},{s}" for r, s in enumerate(sent)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_a_realtime_csv_gives_the_send_times_and_a_failed_send_holds_the_command(tmp_path: Path) -> None:
    """The CSV's ``plant.command_sent``: the link's start row is a period before the first send;
    a send that failed (NaN) held the command before, its time between its neighbours'."""
    sent = ["nan", 0.0, 1.2e-3, "nan", 5.0e-3] + [5.0e-3 + 1e-3 * k for k in range(1, 200)]
    log = read_log(rig_csv(tmp_path / "timeseries.csv", sent))
    assert log.sent is not None
    np.testing.assert_allclose(log.sent[:5], [0.0, 1e-3, 2.2e-3, 4.1e-3, 6.0e-3], atol=1e-12)
    assert list(log.u_v[:5]) == pytest.approx([0.0, 1.0, 2.0, 2.0, 4.0])  # row 3's command never went out: row 2's held
    lockstep = read_log(rig_csv(tmp_path / "lockstep.csv", [1e-3 * k for k in range(205)], delay=1e-3))
    assert lockstep.feedback_shift == 1 and lockstep.sent is None  # lock-step: one period each, as before
    with pytest.raises(InputError, match="holds no send time"):
        read_log(rig_csv(tmp_path / "none.csv", ["nan"] * 205))
    with pytest.raises(InputError, match=r"span 0 s, not the 0.204 s of their periods"):
        read_log(rig_csv(tmp_path / "zeros.csv", [0.0] * 205))  # a log without real times
