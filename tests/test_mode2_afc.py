"""Mode 2's adaptive feed-forward on the fundamental (``w2_afc = 1``, controller.cancellation, 8): the
C FMU against the Python reference tick for tick in closed loops, the cancelling phasor it converges
to against the loop's steady state in phasors, and no windup at the valve's limit."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.controller.cancellation import LoopPlant, Mode2Design, loop_afc_response, loop_residual
from smartbrake.controller.design import RPM_TO_RAD_S
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.fmu_src.controller_defaults import default_mode2_design

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench

MPA = 1e6
#: the AFC with the identification's windows watching it, and with per-tick steps alone (the design's G_1)
WINDOWS = {"adapt_id_dwell": 0.15, "adapt_id_e_ok": 0.01, "adapt_harmonics": 1, "w2_afc": 1}
PER_TICK = {"adapt_id_dwell": 0.0, "adapt_harmonics": 1, "w2_afc": 1}
RECORD = ("w2_afc_re", "w2_afc_im", "w2_correction_re", "w2_correction_im", "w2_fallback")


def _u1(r) -> np.ndarray:
    return r["controller.w2_afc_re"] + 1j * r["controller.w2_afc_im"]


def _assert_ticks_as_the_reference(m2: Mode2Design, r) -> Mode2Reference:
    """The Python reference ticked through the run's recorded inputs has the FMU's U_1 and u_v on
    every tick (row k of the record holds the outputs of the reference's tick k - 1)."""
    ref = Mode2Reference(m2)
    u1, u_v = [], []
    for p_ref, p_c, p_o, w in zip(r["input.p_ref"], r["plant.p_c"], r["plant.p_o"], r["input.shaft_speed"], strict=True):
        u_v.append(ref.tick(p_ref / MPA, p_c / MPA, p_o / MPA, w))
        u1.append(ref.afc)
    assert np.max(np.abs(_u1(r)[1:] - np.array(u1)[:-1])) < 1e-9
    assert np.max(np.abs(r["controller.u_v"][1:] - np.array(u_v)[:-1])) < 1e-9
    return ref


@pytest.mark.parametrize("afc", [1, 2], ids=["estimated-w2-phase", "integrated-w2-frequency"])
def test_the_afc_ticks_as_the_python_reference_on_the_rig_fit_plant(fmu_dir: Path, afc: int) -> None:
    # the paper's design on the rig-fit plant at 400 rpm (where the model-based c is far off), the
    # windows watching, and a speed move to 300 rpm at 2 s (the warm start scales U_1 by the model's
    # cancelling phasor's change); U_1 relative to the estimated w2's phase, or to the integrated w2 frequency
    settings = {**WINDOWS, "w2_afc": afc}
    m2 = default_mode2_design().with_adaptation(**settings)
    r = bench.simulate(fmu_dir, 2, bench.rig_fit_parameters(), rpm=lambda t: np.where(t < 2.0, 400.0, 300.0),
                       duration=3.0, controller=settings, record=RECORD)
    _assert_ticks_as_the_reference(m2, r)
    u1 = _u1(r)
    assert np.abs(u1).max() > 0.5  # the AFC acted (measured 1.75 V)
    assert np.all(r["controller.w2_correction_re"] == 0.0) and np.all(r["controller.w2_correction_im"] == 0.0)
    i = np.searchsorted(r["time"], 2.0)
    assert abs(u1[i + 1] - u1[i - 1]) > 0.1  # the warm start turned U_1 at the move (measured 0.42 V)


def test_the_afc_converges_to_the_phasor_that_cancels_mode_1s_residual(fmu_dir: Path) -> None:
    # the paper's design on its own plant at 200 rpm (a schedule point), per-tick steps with the
    # design's G_1 (the nominal closed loop's response): U_1 converges to -E0 |q| / G_1, with mode 1's
    # residual phasor E0 and the loop's response G_1 from the loop's steady state in phasors
    # (loop_residual at c = 0 and loop_afc_response, solved with the estimator and the tracking
    # filter), |q| the w2 amplitude 0.15 MPa
    m2 = default_mode2_design().with_adaptation(**PER_TICK)
    r = bench.simulate(fmu_dir, 2, {}, rpm=200.0, duration=4.0, controller=PER_TICK, record=RECORD)
    r1 = bench.simulate(fmu_dir, 1, {}, rpm=200.0, duration=4.0)
    i = int(np.argmin(np.abs(m2.omega - 200.0 * RPM_TO_RAD_S)))
    assert m2.omega[i] == pytest.approx(200.0 * RPM_TO_RAD_S)
    args = (m2.base, m2.delay_ticks, m2.track_sigma, float(m2.omega[i]), m2.Phi_w2[i], m2.L_c[i])
    E0 = loop_residual(*args, m2.Pi_po[i], m2.L[i], LoopPlant(), 0j)
    G1 = loop_afc_response(*args, LoopPlant())
    u_star = -E0 * (bench.W2_AMPLITUDE / MPA) / G1
    # (measured 2.1 %: the loop's estimate of w2 is 1.6 % below the plant's; the design's G_1 is 15 % off
    # this G_1, which the Newton steps' fixed point does not depend on)
    assert abs(_u1(r)[-1] - u_star) < 0.04 * abs(u_star)
    assert bench.residual(r) < 0.01 * bench.residual(r1)  # (measured 0.0011)
    _assert_ticks_as_the_reference(m2, r)


@pytest.mark.parametrize("afc", [1, 2], ids=["estimated-w2-phase", "integrated-w2-frequency"])
def test_at_the_valve_limit_the_afc_does_not_wind_up(fmu_dir: Path, afc: int) -> None:
    # the k_pc, k_po, k_dc x 0.7 corner at 400 rpm: mode 1 alone sits at 10 V on 40-50 % of the ticks,
    # and cancelling needs 10.95 V (w2_cancellation.py's voltage check). The AFC's headroom on the total
    # command keeps U_1 from growing: it stays at mode 1 (without the rule U_1 grew, the valve clipped it,
    # and the mean pressure sagged to 0.57-0.66 MPa)
    corner = {"k_pc": bench.K_PC * 0.7, "k_po": bench.K_PO * 0.7, "k_dc": bench.K_DC * 0.7}
    r = bench.simulate(fmu_dir, 2, corner, rpm=400.0, duration=4.0, controller={**PER_TICK, "w2_afc": afc},
                       record=RECORD)
    r1 = bench.simulate(fmu_dir, 1, corner, rpm=400.0, duration=4.0)
    t, a = r["time"], np.abs(_u1(r))
    assert np.mean(r1["controller.u_v"][t >= 3.0] >= 9.999) > 0.3  # mode 1 at the valve's limit
    assert a.max() < 0.01  # (measured 1.6 mV)
    assert a[t >= 3.0].max() <= a[(t >= 2.0) & (t < 3.0)].max()  # and not growing
    assert bench.residual(r) == pytest.approx(bench.residual(r1), rel=0.01)  # (measured 1.0000)
    assert abs(bench.mean_pressure(r) - bench.mean_pressure(r1)) < 1e3  # Pa (measured 33 Pa)
