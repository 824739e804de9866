"""The guard's growth trip (controller.cancellation, 7, *A kappa the wrong way, seen early*; issue 15, never worse
than mode 1): the per-tick steps of ``c`` with the design's kappa on a plant where it points the wrong way grow
the residual they should shrink, and the guard cuts them as soon as that growth shows, not at the saturation
trip; a right-way search is let be. The C FMU against the Python reference tick for tick."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from smartbrake.controller.cancellation import GuardTrip
from smartbrake.fmu_src.controller_defaults import default_mode2_design, rig_fit_mode2_design
from smartbrake.hil.hidden_plant import hidden_plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench
from mode2_replay import assert_ticks_as, replayed

RECORD = ("w2_correction_re", "w2_correction_im", "w2_fallback", "w2_guard")


def test_a_wrong_way_kappa_is_cut_before_it_pushes_the_loop_far(fmu_dir: Path) -> None:
    # rig_to_design.py's table 2, per tick, hidden plant 3 (no noise here): the paper design's kappa is ~162 degrees
    # off, the steps walk c from 1 to 0.72-0.48j while the monitor's |P| / Q grows 0.42 -> 0.97, and the saturation
    # trip (GUARD_SETTLE after the start) came at 1.27 s with its 0.5-s fade: mode 1's slow loop there was still
    # 368 against 320 kPa peak to peak at 3-4 s, the last 3 s 1.054 x mode 1 (above it). The growth trip cuts at
    # 0.71 s and the last 3 s (1.004 x) are within mode 1's own spread
    plant, run = hidden_plant(3), {"rpm": 400.0, "duration": 6.0}
    r1 = bench.simulate(fmu_dir, 1, plant, **run)
    r2 = bench.simulate(fmu_dir, 2, plant, controller=bench.PER_TICK, record=RECORD, **run)
    t, fb = r2["time"], r2["controller.w2_fallback"]
    first = int(np.argmax(fb > 0))
    assert fb[first] == GuardTrip.GROWTH and t[first] < 0.8
    assert np.all(r2["controller.w2_guard"][first + 1:] == 0.0)  # cut at once, held (no move)
    one, two = bench.window_residuals(r1["time"], r1["plant.p_c"], 6), bench.window_residuals(t, r2["plant.p_c"], 6)
    assert not bench.above_mode1(two[-3:], one[-3:])
    head = {k: r2[k][: first + 200] for k in r2.columns}  # the trip and 0.2 s after it, tick for tick
    replay = replayed(default_mode2_design().with_adaptation(**bench.PER_TICK), head)
    assert_ticks_as(head, "w2_correction", replay.c, replay.u_v)


def test_a_right_way_search_that_saturates_is_let_be(fmu_dir: Path) -> None:
    # the goal table's rig-fit design on the rig-fit plant at 400 rpm per tick: the valve saturates and the search's
    # |P| / Q moves both ways on the way down to 0.096 x mode 1; no growth trip, and the FMU as the twin
    run = {"rpm": 400.0, "duration": 2.0}
    ctrl = {**bench.rig_fit_controller(), **bench.PER_TICK}
    r2 = bench.simulate(fmu_dir, 2, bench.rig_fit_parameters(), controller=ctrl, record=RECORD, **run)
    assert np.all(r2["controller.w2_fallback"] != GuardTrip.GROWTH)
    replay = replayed(rig_fit_mode2_design().with_adaptation(**bench.PER_TICK), r2)
    assert_ticks_as(r2, "w2_correction", replay.c, replay.u_v)
