"""The AFC on the integrated w2 frequency (``w2_afc = 2``) from cold (controller.cancellation, 8,
*From cold*): its per-tick steps start within the start's hold, at a boosted rate, so the
fundamental is cancelled sooner after the start."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import smartbrake.scenarios
from smartbrake.controller.cancellation import design_mode2
from smartbrake.controller.design import RPM_TO_RAD_S, Design
from smartbrake.controller.plant_file import loop_plant
from smartbrake.fmu_src.controller_defaults import design_parameters, named_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set
from smartbrake.hil.hidden_plant import hidden_plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench
from mode2_replay import assert_ticks_as, replayed

IDENTIFIED = Path(smartbrake.scenarios.__file__).parent / "identified"
RPM = 400.0


def fundamental(r, start: float, end: float) -> float:
    """The amplitude (Pa) of p_c at the w2 frequency over ``[start, end)`` s, least squares together
    with a line."""
    t = r["time"]
    m = (t >= start) & (t < end)
    tm = t[m]
    omega = RPM * RPM_TO_RAD_S
    x = np.column_stack([np.ones_like(tm), tm - tm.mean(), np.cos(omega * tm), np.sin(omega * tm)])
    beta, *_ = np.linalg.lstsq(x, r["plant.p_c"][m], rcond=None)
    return float(np.hypot(beta[2], beta[3]))


def test_the_afc_cancels_the_fundamental_sooner_from_cold(fmu_dir: Path) -> None:
    # hidden plant 7 (its true parameters, no noise) with the design `design --plant` made for its
    # fit (the one the end-to-end test ships) and the AFC, 400 rpm, p_ref 0.7 MPa from the start:
    # mode 1's residual at the w2 frequency is the truth each window is compared with. Over 0.7-1.0 s
    # the AFC's fundamental is 0.31 x mode 1's (main: 0.67 x, its steps waiting 0.44 s for the start's
    # hold at the base rate), over 0.9-1.2 s 0.15 x (main 0.46 x), and the level it ends at is no worse
    # (the last 1 s of 3 s: 0.016 x mode 1's peak to peak, main 0.040). The FMU ticks as the reference.
    design = Design.from_json(IDENTIFIED / "hidden_plant_7_design.json")
    fit = str(IDENTIFIED / "hidden_plant_7_fit.toml")
    mode1 = design_parameters(design)
    controller = {**mode1, **named_mode2_design(fit, base=design), "mode": 2, "w2_afc": 2}
    plant = hidden_plant(7)
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=RPM, duration=3.0, controller=mode1)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=RPM, duration=3.0, controller=controller,
                        record=("w2_afc_re", "w2_afc_im"))
    assert fundamental(r2, 0.7, 1.0) < 0.45 * fundamental(r1, 0.7, 1.0)
    assert fundamental(r2, 0.9, 1.2) < 0.25 * fundamental(r1, 0.9, 1.2)
    assert bench.residual(r2) < 0.03 * bench.residual(r1)
    m2 = design_mode2(design, loop_plant=loop_plant(load_parameter_set(fit))).with_adaptation(w2_afc=2)
    replay = replayed(m2, r2)
    assert_ticks_as(r2, "w2_afc", replay.u1, replay.u_v)
