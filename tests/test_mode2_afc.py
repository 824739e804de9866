"""Mode 2's adaptive feed-forward on the fundamental (``w2_afc = 1``, controller.cancellation, 8): the
C FMU against the Python reference tick for tick in closed loops, the cancelling phasor it converges
to against the loop's steady state in phasors, no windup at the valve's limit, and the level monitor's
watch on a per-tick AFC whose level stays above mode 1's (7)."""

from __future__ import annotations

import contextlib
import io
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.cli import main as cli_main
from smartbrake.controller.cancellation import (GuardTrip, LoopPlant, Mode2Design, design_mode2, loop_afc_response,
                                                loop_residual)
from smartbrake.controller.design import RPM_TO_RAD_S, Design
from smartbrake.controller.plant_file import loop_plant
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.fmu_src.controller_defaults import default_mode2_design, design_parameters, named_mode2_design
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_text
from smartbrake.scenarios import metrics
from smartbrake.hil.hidden_plant import hidden_plant

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import w2_cancellation as bench
from mode2_replay import MPA, assert_ticks_as, replayed

#: the AFC with the identification's windows watching it, and with per-tick steps alone (the design's G_1)
WINDOWS = {"adapt_id_dwell": 0.15, "adapt_id_e_ok": 0.01, "adapt_harmonics": 1, "w2_afc": 1}
PER_TICK = {"adapt_id_dwell": 0.0, "adapt_harmonics": 1, "w2_afc": 1}
RECORD = ("w2_afc_re", "w2_afc_im", "w2_correction_re", "w2_correction_im", "w2_fallback", "w2_level_mode1")


def _u1(r) -> np.ndarray:
    return r["controller.w2_afc_re"] + 1j * r["controller.w2_afc_im"]


def _assert_ticks_as_the_reference(m2: Mode2Design, r) -> Mode2Reference:
    """The Python reference ticked through the run's recorded inputs has the FMU's U_1 and u_v on every tick."""
    replay = replayed(m2, r)
    assert_ticks_as(r, "w2_afc", replay.u1, replay.u_v)
    return replay.ref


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


def test_a_per_tick_afc_whose_level_jumps_and_stays_above_mode_1s_falls_back(fmu_dir: Path) -> None:
    # hidden plant 11 (hil.hidden_plant, its true parameters, no noise) with the paper's design at 400 rpm,
    # w2_afc = 2 by per-tick steps with the design's far-off G_1: the level jumps within 0.5 s to about
    # 2.7 x mode 1's RMS and stays (never three rises to twice the lowest, so the growth rule does not
    # measure mode 1). With the guard off the residual is 1.70 x mode 1's (measured, last 1 s of 4 s);
    # LEVEL_AFC_FLAT windows none LEVEL_STEP below the lowest measure mode 1's level with the AFC off, the
    # AFC's is above it, and the guard falls back (at 1.89 s): mode 2 then ends at mode 1's (measured 0.997)
    settings = {**PER_TICK, "w2_afc": 2}
    plant = hidden_plant(11)
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=4.0)
    r = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=4.0, controller=settings, record=RECORD)
    off = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=4.0, controller={**settings, "guard_fade_out": 0.0})
    assert bench.residual(off) > 1.4 * bench.residual(r1)  # what the watch is for
    assert bench.residual(r) <= 1.03 * bench.residual(r1)
    fb = r["controller.w2_fallback"]
    assert fb[-1] == GuardTrip.LEVEL and np.all(np.isin(fb, (GuardTrip.NONE, GuardTrip.LEVEL)))
    # the level it compared with is mode 1's: the RMS of p_c - p_ref about a straight line, against an
    # independent mode-1 run's over its last second: lower (measured 61 against 97 kPa: mode 1's residual
    # still builds up, as on plant 13 in test_mode2_identification), which trips sooner, not later
    t = r1["time"]
    m = t >= 3.0
    e = r1["plant.p_c"][m] - r1["input.p_ref"][m]
    rms1 = np.sqrt(np.mean((e - np.polyval(np.polyfit(t[m], e, 1), t[m])) ** 2))
    assert 0.5 * rms1 < r["controller.w2_level_mode1"][-1] < rms1
    m2 = default_mode2_design().with_adaptation(**settings)
    assert _assert_ticks_as_the_reference(m2, r).fallback == GuardTrip.LEVEL


def test_a_per_tick_afc_that_brings_its_level_down_is_not_cut(fmu_dir: Path) -> None:
    # the rig-fit design on the rig-fit plant at 400 rpm, w2_afc = 2 by per-tick steps: its level stays
    # near mode 1's for four windows (130, 147, 142, 120 kPa RMS at 0.7-1.1 s), then falls window by window
    # to below LEVEL_FLOOR; the watch never measures mode 1 there, and the AFC ends at 0.132 x mode 1
    settings = {**bench.rig_fit_controller(), **PER_TICK, "w2_afc": 2}
    r1 = bench.simulate(fmu_dir, 1, bench.rig_fit_parameters(), rpm=400.0, duration=4.0)
    r = bench.simulate(fmu_dir, 2, bench.rig_fit_parameters(), rpm=400.0, duration=4.0, controller=settings,
                       record=RECORD)
    assert np.all(r["controller.w2_fallback"] == GuardTrip.NONE)
    assert np.all(r["controller.w2_level_mode1"] == 0.0)  # mode 1's level never measured
    assert bench.residual(r) < 0.2 * bench.residual(r1)


def test_on_a_voltage_limited_plant_the_afcs_level_holds_once_reached(fmu_dir: Path, tmp_path: Path) -> None:
    # hidden plant 19 (its true parameters, no noise) with the design `design --plant` makes for it, at
    # 400 rpm: cancelling needs more than the valve's 10 V (its LP bound over mode 1 is 0.43), so the AFC
    # (w2_afc = 2, the windows watching) rides the valve's rail, out of its headroom, and its per-tick
    # windows' |E| stops falling: the windows take over. Their fall-back (best point) was mode 1, U_1 = 0,
    # where a window the valve limited sent them: U_1 fell to 0 after 2.5 s and the residual went 0.302 ->
    # 0.885 -> 0.530 x mode 1 over the seconds 2-3, 3-4 and 5-6 (on the noisy rig emulator the fit's design
    # went 0.325 -> 0.538 over 3 -> 6 s). Now the fall-back is U_1 at the per-tick steps' lowest window
    # (below their first): U_1 stays near it, and the residual holds
    plant = hidden_plant(19)
    (tmp_path / "plant.toml").write_text(parameter_set_text(plant))
    with contextlib.redirect_stdout(io.StringIO()):
        assert cli_main(["design", "--plant", str(tmp_path / "plant.toml"), "-o", str(tmp_path / "design.json"),
                         "--no-predict"]) == 0
    d = Design.from_json(tmp_path / "design.json")
    settings = {**design_parameters(d), **named_mode2_design(str(tmp_path / "plant.toml"), base=d), "w2_afc": 2}
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=400.0, duration=3.0, controller=design_parameters(d))
    r = bench.simulate(fmu_dir, 2, plant, rpm=400.0, duration=6.0, controller=settings, record=RECORD)
    t, u1 = r["time"], _u1(r)

    def ratio(start: float) -> float:  # mode 2's residual over [start, start + 1 s] / mode 1's over its last second
        m = metrics.window_mask(t, start, start + 1.0)
        return metrics.peak_to_peak(t[m], r["plant.p_c"][m]) / bench.residual(r1)

    assert np.mean(r["controller.u_v"][t >= 2.0] >= 9.999) > 0.1  # on the rail (measured 0.26)
    assert np.abs(u1[t >= 2.5]).min() > 0.5  # no fall to mode 1 (measured 0.635 V; before, 0)
    assert ratio(5.0) < 1.05 * ratio(2.0) and ratio(5.0) < 0.35  # (measured 0.284 against 0.302)
    assert np.all(r["controller.w2_fallback"] == GuardTrip.NONE)
    m2 = design_mode2(d, loop_plant=loop_plant(load_parameter_set(str(tmp_path / "plant.toml"))))
    _assert_ticks_as_the_reference(m2.with_adaptation(w2_afc=2), r)
