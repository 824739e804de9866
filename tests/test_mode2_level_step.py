"""The guard's level monitor and a failed identification step (issue 15, controller.cancellation, 7): rises
of the level across a failed step's step back are growth only if the windows after the step back stay up."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from smartbrake.controller.cancellation import LEVEL_RISES, GuardTrip, LevelState
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.fmu_src.controller_defaults import default_mode2_design

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench
from mode2_replay import assert_ticks_as, replayed

RECORD = ("w2_correction_re", "w2_correction_im", "w2_fallback", "w2_level_mode1")


def test_a_failed_steps_own_rise_that_its_step_back_brings_down_is_no_growth(fmu_dir: Path) -> None:
    # the goal table's rig-fit reference step (0.7 -> 0.5 MPa at 3 s, 400 rpm, the paper's design, mode 2's
    # defaults) with the plant's w2 at phase 5.25 rad, no noise. The identification's step to c 0.446+1.901j
    # at 4.75 s fails and steps halfway back at 5.0 s; the level windows rise 25.4 -> 36.8 -> 48.9 -> 66.6 kPa
    # RMS across it. Main read that as growth, measured mode 1's level while it still built up (94.8 kPa against
    # 178 measured settled at the cold start) and tripped the guard at 5.6 s: the last 1 s 1.066 x mode 1. Now
    # the window after the step back (28.9 kPa, below twice the 25.4 before the rises) says the rises were the
    # step's own: no second measurement of mode 1, no trip, and the search goes on (0.477). The FMU ticks as
    # the Python twin through it.
    kw = bench.CONVERGENCE_CHANGES[next(k for k in bench.CONVERGENCE_CHANGES if k.startswith("p_ref"))]
    plant = {**bench.convergence_plants()["rig-fit"][0], "w2_phase": 5.25}
    run = {"duration": bench.CHANGE_AT + bench.CONVERGENCE_RUN, **kw}
    r1 = bench.simulate(fmu_dir, 1, plant, **run)
    r2 = bench.simulate(fmu_dir, 2, plant, controller={}, record=RECORD, **run)
    replay = replayed(default_mode2_design(), r2)
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)
    t, level1 = r2["time"], r2["controller.w2_level_mode1"]
    assert np.all(r2["controller.w2_fallback"][t > bench.CHANGE_AT] == GuardTrip.NONE)
    assert np.all(level1[t > bench.CHANGE_AT] == level1[np.searchsorted(t, bench.CHANGE_AT)])  # measured once, at the start
    assert bench.final_residual(t, r2["plant.p_c"]) <= 0.7 * bench.final_residual(r1["time"], r1["plant.p_c"])


OMEGA, R_REF = 41.9, 0.5  # rad/s (400 rpm's w2), MPa


def _monitor(levels: list[float], back_in: int | None) -> tuple[list[LevelState], list[int]]:
    """The Python twin's level monitor fed a sine at w2 per window, of RMS ``levels[k]`` (MPa) in window k (about
    its straight line an RMS of A / sqrt(2) over whole periods), the identification's step back from a failed,
    valve-limited step flagged during window ``back_in``: the monitor's state and rises in a row after each."""
    ref = Mode2Reference(default_mode2_design())
    ref.hold_t = math.inf  # the operating point settled
    ref._u_v_raw = 0.5 * (ref._u_v_min + ref._u_v_max)  # the valve command off its limits
    states, rises, j = [], [], 0
    for k, rms in enumerate(levels):
        if k == back_in:
            ref.lv_back = True
        last = ref.lv_last
        while ref.lv_last == last and ref.lv_state != LevelState.MEASURE:
            ref._level_monitor(math.sqrt(2.0) * rms * math.sin(OMEGA * ref._Ts * j), OMEGA, R_REF, 1.0)
            j += 1
        states.append(ref.lv_state)
        rises.append(ref.lv_worse)
    return states, rises


def test_the_window_after_a_limited_step_back_tells_its_rises_from_growth() -> None:
    # phase 5.25's windows (kPa RMS): 25.4 -> 36.8 -> 48.9 -> 66.6, the step back during the 48.9 one. Without the
    # step back the third rise measures mode 1's level at once (main, and a failed step the valve did not limit:
    # plant 17 on the rig emulator, 29.0 -> 42.3 -> 51.2 -> 59.5). With it the window after judges: back at 28.9,
    # below twice the 25.4 before the rises, they are forgotten; up at 70 they grow, measured one window later
    rises = [0.0254, 0.0368, 0.0489, 0.0666]
    states, count = _monitor(rises, None)
    assert states[-1] == LevelState.MEASURE and count[-1] == LEVEL_RISES
    states, count = _monitor([*rises, 0.0289], 2)
    assert states == [LevelState.WATCH] * 5 and count[-1] == 0
    states, count = _monitor([*rises, 0.070], 2)
    assert states == [LevelState.WATCH] * 4 + [LevelState.MEASURE]
    # a growth above LEVEL_GROW^2 (RMS) of its start is no step's: at once (plant 17, no noise: 21 -> 153 kPa)
    states, _ = _monitor([0.021, 0.0337, 0.0884, 0.1532], 2)
    assert states[-1] == LevelState.MEASURE


def test_rises_two_windows_after_the_last_limited_step_back_are_still_judged_by_the_window_after() -> None:
    # w2_phases.py's cold start at 0.7 MPa, phases 3.93 / 4.71 rad (kPa RMS): 24.0 -> 41.7 -> 55.2 -> 62.6 / 44.4 ->
    # 59.2 -> 85.7 -> 100.1, the second halfway step back towards mode 1 (both valve-limited) during the first rise,
    # the third rise two windows after it. LEVEL_BACK 2 measured mode 1's level at once (110 / 168 kPa, 2.19 s:
    # LEVEL, the run 1.000 x mode 1); the window after, 29.2 / 58.0 (the guard-off run's), below twice the level
    # before the rises, says they were the steps' own
    for before, after in (([0.0240, 0.0417, 0.0552, 0.0626], 0.0292), ([0.0444, 0.0592, 0.0857, 0.1001], 0.0580)):
        states, count = _monitor([*before, after], 1)
        assert states == [LevelState.WATCH] * 5 and count[-1] == 0
        states, _ = _monitor([*before, 2.5 * before[0]], 1)  # up there: it grows, measured one window later
        assert states == [LevelState.WATCH] * 4 + [LevelState.MEASURE]


def test_the_cold_start_at_w2_phase_3_93_keeps_its_cancellation(fmu_dir: Path) -> None:
    # w2_phases.py's cold start, 0.7 MPa, 400 rpm, the paper's design, mode 2's defaults, w2 at 3.93 rad, no
    # noise: the halfway steps back towards mode 1 at 1.19 / 1.44 s (valve-limited) raise the level windows
    # 24.0 -> 62.6 kPa RMS by 1.74 s; main tripped LEVEL at 2.19 s. Now the window after (29.2) forgets them:
    # no measurement of mode 1, no trip, and the FMU ticks as the twin through it
    plant = {**bench.rig_fit_parameters(), "w2_phase": 3.93}
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=400.0, p_ref=bench.P_REF, duration=2.6, controller={}, record=RECORD)
    replay = replayed(default_mode2_design(), r2)
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)
    assert np.all(r2["controller.w2_fallback"] == GuardTrip.NONE)
    assert np.all(r2["controller.w2_level_mode1"] == 0.0)  # mode 1's level never measured
