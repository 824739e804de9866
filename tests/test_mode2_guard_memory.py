"""The guard's memory (controller.cancellation, 7; issue 15, never worse than mode 1 after a change): re-armed
by a move of the reference after a saturation trip of the per-tick steps, the guard cuts the cancellation
as soon as the same fixed kappa drives ``c`` (the AFC's ``U_1``) the same way again; the C FMU against the
Python reference tick for tick."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.controller.cancellation import GuardTrip
from smartbrake.fmu_src.controller_defaults import default_mode2_design

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench
from mode2_replay import assert_ticks_as, replayed

#: the goal table's per-tick rows (the design's kappa, no identification), the paper's design
PER_TICK = {"adapt_id_dwell": 0.0, "adapt_harmonics": 1}
RECORD = ("w2_correction_re", "w2_correction_im", "w2_afc_re", "w2_afc_im", "w2_fallback", "w2_guard")
#: the goal table's reference step 0.7 -> 0.5 MPa at CHANGE_AT, 400 rpm
STEP = bench.CONVERGENCE_CHANGES[next(k for k in bench.CONVERGENCE_CHANGES if k.startswith("p_ref"))]
DURATION = bench.CHANGE_AT + bench.CONVERGENCE_RUN


@pytest.fixture(scope="module")
def mode1(fmu_dir: Path) -> float:
    """Mode 1's residual (Pa peak to peak, last 1 s) on the rig-fit plant after the reference step."""
    r1 = bench.simulate(fmu_dir, 1, bench.rig_fit_parameters(), duration=DURATION, **STEP)
    return bench.final_residual(r1["time"], r1["plant.p_c"])


@pytest.mark.parametrize("afc", [0, 2], ids=["model-based-c", "afc"])
def test_a_reference_step_does_not_re_engage_what_already_failed(fmu_dir: Path, mode1: float, afc: int) -> None:
    # the paper's design on the rig-fit plant (its kappa ~160 degrees off there), per tick: the saturation trip
    # fires at 1.1-1.2 s (the model-based c: the growth trip at 0.64 s, the second 0.39 s after the step), the
    # reference step at 3 s re-arms it, and the same kappa drives c (U_1) the same way
    # again. Before, the second trip came 1.19 (the AFC: 1.39) s after the step, and its fade and mode 1's lightly damped
    # loop left the last 1 s of 3 at 1.027 (the AFC: 1.195) x mode 1. Now the guard cuts once c - 1 (U_1) is a
    # quarter of the way along its value at the first trip: within 0.6 s of the step, 0.998 x mode 1 (both); with
    # mode 1's own estimator once faded out (controller.cancellation, 7, *Faded out*) 1.0001: mode 1's loop, not above it
    settings = {**PER_TICK, "w2_afc": afc}
    r = bench.simulate(fmu_dir, 2, bench.rig_fit_parameters(), duration=DURATION, controller=settings,
                       record=RECORD, **STEP)
    replay = replayed(default_mode2_design().with_adaptation(**settings), r)
    assert_ticks_as(r, "w2_afc" if afc else "w2_correction", replay.u1 if afc else replay.c, replay.u_v)
    t, fb = r["time"], r["controller.w2_fallback"]
    change = bench.CHANGE_AT
    why = GuardTrip.SATURATED if afc else GuardTrip.GROWTH  # c's steps grow the residual: cut before saturation trips
    assert np.all(fb[(t > 2.0) & (t < change)] == why)  # the first trip held mode 1
    after = t > change + 0.01
    assert np.any(fb[after] == GuardTrip.NONE)  # the step re-armed the guard ...
    second = t[after][np.argmax(fb[after] != GuardTrip.NONE)]
    assert change < second < change + 0.6  # ... and it cut again soon (measured 0.51 and 0.53 s; before 1.19 and 1.39 s)
    assert np.all(fb[t > second] == why)
    assert not bench.above_mode1(bench.final_residual(t, r["plant.p_c"]), mode1)


def test_after_a_speed_step_the_per_tick_afc_is_judged_against_the_residual_before_it(fmu_dir: Path) -> None:
    # the same plant and design, the per-tick AFC (w2_afc = 2) settled at 200 rpm (the monitor's |P| / Q 0.13),
    # a speed step to 400 rpm at 3 s: U_1 carried from 200 rpm leaves the residual above mode 1's from the step
    # on, the valve saturates, and |P| / Q climbs to guard_e_max only 1.72 s later; the trip and its fade then
    # left the last 1 s of 3 at 1.083 x mode 1. Now, after a move from a settled point, the saturation trip's
    # bound is GUARD_MOVE_E times that |P| / Q before the move and cuts at once: 0.996 x mode 1
    settings = {**PER_TICK, "w2_afc": 2}
    speed = bench.CONVERGENCE_CHANGES[next(k for k in bench.CONVERGENCE_CHANGES if k.startswith("speed"))]
    r1 = bench.simulate(fmu_dir, 1, bench.rig_fit_parameters(), duration=DURATION, **speed)
    r = bench.simulate(fmu_dir, 2, bench.rig_fit_parameters(), duration=DURATION, controller=settings,
                       record=RECORD, **speed)
    replay = replayed(default_mode2_design().with_adaptation(**settings), r)
    assert_ticks_as(r, "w2_afc", replay.u1, replay.u_v)
    t, fb = r["time"], r["controller.w2_fallback"]
    assert np.all(fb[t < bench.CHANGE_AT] == GuardTrip.NONE)  # nothing tripped before the step
    trip = t[np.argmax(fb != GuardTrip.NONE)]
    assert bench.CHANGE_AT < trip < bench.CHANGE_AT + 0.9  # (measured 0.69 s; before 1.72 s)
    assert r["controller.w2_guard"][np.searchsorted(t, trip) + 1] == 0.0  # cut at once, no fade
    assert bench.final_residual(t, r["plant.p_c"]) <= bench.final_residual(r1["time"], r1["plant.p_c"])
