"""Mode 2 of BrakeController (w2 cancellation): design, C against the Python reference, and
the issue's goals on the simulated closed loop (benchmarks/w2_cancellation.py computes the
same numbers and prints the whole table)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from smartbrake.controller.cancellation import (
    SCHED_N,
    LoopPlant,
    design_mode2,
    discretize_with_oscillator,
    oscillator,
    regulator_equations,
    valve_plant_matrices,
)
from smartbrake.controller.design import design, load_default_design, rpm_to_rad_s
from smartbrake.controller.reference_mode2 import Mode2Reference
from smartbrake.errors import InputError
from smartbrake.fmu_src.controller_defaults import (
    default_mode2_design,
    design_parameters,
    named_mode2_design,
    rig_fit_mode2_design,
)
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO
from smartbrake.master.closed_loop import controller_fmu_slot
import itertools

MPA = 1e6
ROOT = Path(__file__).resolve().parents[1]


def _bench():
    spec = importlib.util.spec_from_file_location("w2_cancellation", ROOT / "benchmarks" / "w2_cancellation.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["w2_cancellation"] = module
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


bench = _bench()


# ---------------------------------------------------------------- design


@pytest.mark.parametrize("rpm", [0.0, 200.0, 400.0, 1000.0])
def test_regulator_equations_hold_and_cancel_w2_in_p_c(rpm: float) -> None:
    omega = rpm_to_rad_s(rpm)
    A, B_u, B_w2 = valve_plant_matrices(40.0, 70.0, 0.35, None)
    Phi_p, Gamma_p, Gamma_w = discretize_with_oscillator(A, B_u, B_w2, omega, 1e-3)
    S = oscillator(omega, 1e-3)
    Pi, L = regulator_equations(Phi_p, Gamma_p, Gamma_w, S)
    np.testing.assert_allclose(Pi @ S, Phi_p @ Pi + np.outer(Gamma_p, L) + Gamma_w, atol=1e-12)
    assert np.all(Pi[0] == 0.0)
    # independent check: simulate the plant on the steady state; p_c stays exactly 0
    w = np.array([0.15, 0.0])
    x = Pi @ w
    for _ in range(200):
        x = Phi_p @ x + Gamma_p * (L @ w) + Gamma_w @ w
        w = S @ w
        assert abs(x[0]) < 1e-12


def test_oscillator_matches_the_augmented_model() -> None:
    d = design(design_speed=rpm_to_rad_s(300.0))
    np.testing.assert_allclose(oscillator(rpm_to_rad_s(300.0), 1e-3), d.Phi[3:5, 3:5], rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(oscillator(0.0, 0.02), [[1.0, 0.02], [0.0, 1.0]])


def test_the_schedule_is_the_design_at_each_point() -> None:
    m2 = default_mode2_design()
    assert m2.omega.shape == (SCHED_N,) and m2.omega[0] == 0.0
    for i in (0, 10, 50):
        d = design(design_speed=float(m2.omega[i]))
        np.testing.assert_allclose(m2.L_c[i], d.L_c, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m2.Phi_w2[i], d.Phi[0:2, 3:5], rtol=1e-12, atol=1e-15)


def test_the_fmu_start_values_are_the_default_schedule(fmu_dir: Path) -> None:
    import fmpy

    md = fmpy.read_model_description(str(fmu_dir / "BrakeController.fmu"))
    starts = {v.name: float(v.start) for v in md.modelVariables
              if v.start is not None and v.causality == "parameter" and v.type == "Real"}
    expected = design_parameters(load_default_design())
    for name in ("sched_omega[51]", "sched_L[20,2]", "sched_L_c[7,3,1]", "sched_kappa_inv[33,1]", "adapt_gain",
                 "track_sigma"):
        assert starts[name] == expected[name]


# ---------------------------------------------------------------- C against the reference


def _inputs(n: int) -> np.ndarray:
    """Reference steps, a speed ramp through 0 and back, noise and both valve limits."""
    rng = np.random.default_rng(7)
    t = np.arange(n) * 1e-3
    p_ref = np.where(t < 1.2, 0.7, np.where(t < 1.6, 0.98, 0.5))
    speed = np.interp(t, [0, 0.3, 1.5, 2.2, 3.0], [0.0, 0.0, 50.0, -30.0, 80.0])
    p_c = 0.6 + 0.15 * np.sin(np.cumsum(np.abs(speed)) * 1e-3) + 0.01 * rng.standard_normal(n)
    p_o = p_c - 0.1 * np.sin(4.0 * t) + 0.01 * rng.standard_normal(n)
    return np.column_stack([p_ref, p_c, p_o, speed])


#: The per-tick adaptation (the design's kappa, no harmonic): the guard's saturation trip is its own.
PER_TICK = {"adapt_id_dwell": 0.0, "adapt_harmonics": 1}


@pytest.mark.parametrize("variant", ["default", "rig-fit design"])
def test_mode2_ticks_equal_the_python_reference(fmu_dir: Path, variant: str) -> None:
    # default: the default schedule, per tick, with monitors 4x as fast, so the guard's saturation
    # trip (after GUARD_SETTLE time constants) comes within these 3 s. These inputs are no plant and never
    # settle, so the hold after a change (ADAPT_HOLD) keeps c still there; the rig-fit variant
    # adapts with guard_rearm 10 (the hold in a closed loop:
    # test_closed_loop_ticks_equal_the_python_reference)
    m2 = default_mode2_design().with_adaptation(guard_sigma=4.0, **PER_TICK) if variant == "default" else \
        rig_fit_mode2_design().with_adaptation(adapt_gain=0.01, track_sigma=15.0, guard_rearm=10.0, **PER_TICK)
    params = {"mode": 2, **({"guard_sigma": 4.0, **PER_TICK} if variant == "default" else {
        k: v for k, v in design_parameters(m2.base, m2).items() if k.startswith(("sched_", "adapt_", "track_", "guard_"))})}
    x = _inputs(3000)
    slot = controller_fmu_slot(fmu_dir / "BrakeController.fmu")
    slot.start(0, 1_000_000, params)
    rows, extra = [], []
    try:
        for k, (r, pc, po, sp) in enumerate(x):
            slot.set_inputs([r * MPA, pc * MPA, po * MPA, sp, 7.0])
            slot.do_step(k * 1_000_000, 1_000_000)
            rows.append(slot.get_outputs().copy())
            extra.append(slot.get(["w2_correction_re", "w2_correction_im", "u_ff", "w2_guard"]))
    finally:
        slot.stop()
    out, extra = np.array(rows), np.array(extra)
    ref = Mode2Reference(m2)
    expected, expected_extra = [], []
    for r, pc, po, sp in x:
        u_v = ref.tick(r, pc, po, sp)
        expected.append([u_v, *(ref.x_hat * [MPA, MPA, 1, MPA, MPA])])
        expected_extra.append([ref.a, ref.b, ref.u_ff, ref.guard])
    expected = np.array(expected)
    # equal but for the rounding of the Pa <-> MPa conversion at the FMU boundary
    np.testing.assert_allclose(out[:, 0], expected[:, 0], rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(out[:, [1, 2, 3, 5, 6]], expected[:, 1:], rtol=1e-9, atol=1e-5)
    np.testing.assert_allclose(extra, expected_extra, rtol=1e-9, atol=1e-9)
    # the inputs reached both limits, the adaptation moved, the cancellation acted and the
    # guard faded it (these inputs are no plant: the residual does not follow c)
    assert out[:, 0].max() == 10.0 and out[:, 0].min() == 7.0
    if variant != "default":
        assert np.abs(extra[:, 0] + 1j * extra[:, 1] - 1.0).max() > 1e-3
    assert np.abs(extra[:, 2]).max() > 0.1
    assert extra[:, 3].min() < 0.9 and extra[:, 3].max() == 1.0


# ---------------------------------------------------------------- the table


TABLE = bench.table_cases()


@pytest.mark.parametrize("case", [c for c in TABLE if c.group != "rig-fit"], ids=lambda c: f"{c.name}@{c.rpm:.0f}")
def test_the_residual_oscillation_meets_the_goal(fmu_dir: Path, case) -> None:
    r1, _, ratio = bench.ratio(fmu_dir, case.plant, case.rpm, case.controller)
    assert r1 > 1e5  # mode 1 leaves the w2 oscillation (about 0.25 MPa peak to peak)
    assert ratio <= bench.GOALS[case.group], f"{case.name} at {case.rpm} rpm: ratio {ratio:.3f}"


@pytest.mark.parametrize("case", [c for c in TABLE if c.group == "rig-fit"], ids=lambda c: f"{c.name}@{c.rpm:.0f}")
def test_rig_fit_plant_with_the_rig_fit_design(fmu_dir: Path, case) -> None:
    # Goal "aim <= 0.2": measured 0.185 at 200 rpm (the rest is the second harmonic of the
    # asymmetric valve), 0.115 at 400 rpm
    r = bench.simulate(fmu_dir, 2, case.plant, rpm=case.rpm, controller=case.controller)
    assert np.all(np.isfinite(r["plant.p_c"]))
    assert np.all((r["controller.u_v"] >= 7.0) & (r["controller.u_v"] <= 10.0))
    r1 = bench.residual(bench.simulate(fmu_dir, 1, case.plant, rpm=case.rpm))
    assert bench.residual(r) / r1 <= 0.2


@pytest.fixture(scope="module")
def mismatched(fmu_dir: Path) -> list[dict]:
    return bench.mismatched(fmu_dir)


def test_the_guard_keeps_a_mismatched_design_no_worse_than_mode_1(mismatched) -> None:
    # measured: guard off 0.180 / 1.205 (paper design on the rig-fit plant, 200 / 400 rpm) and
    # 0.006 / 2.195 (rig-fit design on the paper's plant); guard on 0.180 / 0.999, 0.006 / 1.000
    for row in mismatched:
        assert row["on"] <= 1.005, row
    # where the design still cancels, the guard leaves it alone; where it cannot, it acts
    worse = [row for row in mismatched if row["off"] > 1.05]
    assert len(worse) >= 2
    for row in mismatched:
        if row["off"] < 0.5:
            assert row["on"] <= row["off"] + 0.01, row


def test_the_guard_fades_out_and_back_in(fmu_dir: Path) -> None:
    from smartbrake.fmu_src.parameter_sets import load_parameter_set

    # the paper design on the rig-fit plant: faded out at 400 rpm, back in after the speed
    # drops to 200 rpm (re-armed by the change of frequency), where it cancels again
    def speed(t):
        return np.interp(t, [0.0, 3.0, 4.0, 8.0], [400.0, 400.0, 200.0, 200.0])

    plant = dict(load_parameter_set("rig-fit"))
    r1 = bench.simulate(fmu_dir, 1, plant, rpm=speed, duration=8.0)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=speed, duration=8.0)
    t = r2["time"]
    # the guard trips once its monitors have settled (GUARD_SETTLE: 1.1 s here), is faded out
    # at 1.6 s and the loop has settled to mode 1's residual by 2.5 s (1.005 x)
    m400, m200 = (t >= 2.5) & (t < 3.0), t >= 7.0
    p2p = bench.metrics.peak_to_peak
    assert p2p(t[m400], r2["plant.p_c"][m400]) <= 1.005 * p2p(t[m400], r1["plant.p_c"][m400])
    assert p2p(t[m200], r2["plant.p_c"][m200]) <= 0.3 * p2p(t[m200], r1["plant.p_c"][m200])


def test_loop_aware_design_on_the_papers_plant_is_the_plain_design() -> None:
    plain = default_mode2_design()
    aware = design_mode2(load_default_design(), loop_plant=LoopPlant())
    # the same cancellation (c* = 1); kappa differs, since the estimator sees the undelayed
    # input but for its cancelling part: the loop's kappa is within 25 % and 15 degrees
    for name in ("Pi_po", "L"):
        np.testing.assert_allclose(getattr(aware, name), getattr(plain, name), rtol=1e-9, atol=1e-12)
    k_plain = plain.kappa_inv[1:, 0] + 1j * plain.kappa_inv[1:, 1]
    k_aware = aware.kappa_inv[1:, 0] + 1j * aware.kappa_inv[1:, 1]
    q = k_plain / k_aware
    assert np.all(np.abs(np.abs(q) - 1.0) < 0.25) and np.all(np.abs(np.angle(q)) < np.radians(15.0))


@pytest.mark.parametrize("rpm", [0.0, 200.0, 400.0])
def test_the_8_corners_stay_stable_and_track_no_worse(fmu_dir: Path, rpm: float) -> None:
    for row in bench.corners(fmu_dir, rpm):
        assert row["finite"], row["plant"]
        # mode 2 never tracks worse than mode 1 (0.5 % for numerical noise); at 0 rpm it is
        # mode 1 (the estimator sees the undelayed input as long as nothing is cancelled)
        assert row["rms2"] <= 1.005 * row["rms1"], (row["plant"], row["rms2"] / row["rms1"])
        if rpm == 0.0:
            assert row["rms2"] == pytest.approx(row["rms1"], rel=1e-6)
        if rpm > 0.0 and row["plant"]["k_dc"] > 0.35e6:  # (at k_dc -30 % the last step saturates)
            assert row["res2"] < row["res1"], row["plant"]


def test_named_mode2_designs() -> None:
    paper = named_mode2_design("paper")
    assert paper == named_mode2_design()
    assert paper == {k: v for k, v in design_parameters(load_default_design()).items()
                     if k.startswith(("sched_", "adapt_", "track_", "guard_"))}
    rig = named_mode2_design("rig-fit")
    assert rig.keys() == paper.keys() and rig["sched_L[20,1]"] == rig_fit_mode2_design().L[19, 0]
    assert rig["sched_L[20,1]"] != paper["sched_L[20,1]"]
    with pytest.raises(InputError, match="'rig_fit'"):
        named_mode2_design("rig_fit")


def test_saturation_degrades_gracefully(fmu_dir: Path) -> None:
    rows = {row["p_ref"]: row for row in bench.saturation(fmu_dir)}
    assert all(row["finite"] for row in rows.values())
    assert rows[0.7]["cancelled"] > 0.99
    # headroom below the cancelling amplitude: the sine is shrunk, not clipped
    assert rows[0.9]["cancelled"] > 0.5 and rows[0.9]["saturated_fraction"] == 0.0
    assert abs(rows[0.9]["mean_error"]) < 0.02e6
    # less and less is cancelled, never worse than mode 1 in peak to peak
    cancelled = [rows[p]["cancelled"] for p in sorted(rows)]
    assert all(a >= b - 0.02 for a, b in itertools.pairwise(cancelled))
    assert all(row["res2"] <= row["res1"] for row in rows.values())


def test_no_windup_while_the_valve_limits_the_cancellation(fmu_dir: Path) -> None:
    # the k_dc x 0.7 corner at 200 rpm: at 0.7 MPa exact cancellation needs about 10.8 V, above
    # the valve's 10 V (benchmark --adaptive, voltage_check), so the cancelling sine is shrunk
    # to the headroom and the adaptation of c is frozen: c holds, and the guard keeps the
    # shrunk cancellation, which is better than mode 1. At 0.35 MPa the valve has the headroom
    # and c adapts from where it held to the exact cancellation.
    plant = {"k_pc": K_PC * 0.7, "k_po": K_PO * 0.7, "k_dc": K_DC * 0.7}

    def ref(t):
        return np.where(t < 3.0, 0.7, 0.35)

    r1 = bench.simulate(fmu_dir, 1, plant, rpm=200.0, p_ref=ref, duration=7.0)
    r2 = bench.simulate(fmu_dir, 2, plant, rpm=200.0, p_ref=ref, duration=7.0,
                        record=("w2_correction_re", "w2_correction_im", "w2_guard"))
    t = r2["time"]
    c = r2["controller.w2_correction_re"] + 1j * r2["controller.w2_correction_im"]
    held = (t >= 1.0) & (t < 3.0)
    assert np.max(np.abs(c[held] - c[held][0])) < 1e-9
    assert np.min(r2["controller.w2_guard"][held]) == 1.0
    p2p = bench.metrics.peak_to_peak
    m = (t >= 2.0) & (t < 3.0)
    assert p2p(t[m], r2["plant.p_c"][m]) < 0.9 * p2p(t[m], r1["plant.p_c"][m])
    m = t >= 6.0
    assert p2p(t[m], r2["plant.p_c"][m]) < 0.05 * p2p(t[m], r1["plant.p_c"][m])
    assert abs(c[-1] - c[held][0]) > 0.3  # (measured |c| 1.49: the valve gain alone would be 1 / 0.7)


def test_a_speed_ramp_from_standstill(fmu_dir: Path) -> None:
    r1 = bench.simulate(fmu_dir, 1, {}, rpm=bench.ramp_speed, duration=5.0)
    r2 = bench.simulate(fmu_dir, 2, {}, rpm=bench.ramp_speed, duration=5.0)
    assert np.all(np.isfinite(r2["plant.p_c"]))
    t = r2["time"]
    for lo, hi in ((1.5, 2.5), (2.5, 3.5), (4.0, 5.0)):  # 100-400 rpm while ramping, then constant
        m = (t >= lo) & (t <= hi)
        p2 = bench.metrics.peak_to_peak(t[m], r2["plant.p_c"][m])
        p1 = bench.metrics.peak_to_peak(t[m], r1["plant.p_c"][m])
        assert p2 < 0.2 * p1, (lo, hi, p2 / p1)
    # at standstill mode 2 is mode 1 with the delayed estimator input: the same start
    m = t < 0.5
    assert np.max(np.abs(r2["plant.p_c"][m] - r1["plant.p_c"][m])) < 0.05e6


def test_closed_loop_ticks_equal_the_python_reference(fmu_dir: Path) -> None:
    # the FMU in a real closed loop (the rig-fit plant, the paper's design with the identification
    # and the 2x harmonic, a speed step and a reference step), then its recorded inputs through
    # the Python reference: the same commands and c tick for tick; c held while the tracking
    # filter re-locked after the speed step, and moved
    m2 = default_mode2_design().with_adaptation(adapt_id_dwell=0.3, adapt_harmonics=2)
    ctrl = {"adapt_id_dwell": 0.3, "adapt_harmonics": 2}

    def rpm(t):
        return np.where(t < 1.5, 200.0, 400.0)

    def ref(t):
        return np.where(t < 2.5, 0.7, 0.6)

    r = bench.simulate(fmu_dir, 2, bench.rig_fit_parameters(), rpm=rpm, p_ref=ref, duration=4.0, controller=ctrl,
                       record=("w2_correction_re", "w2_correction_im", "w2_guard", "w2_kappa_ratio_re"))
    reference = Mode2Reference(m2)
    u_v, c = [], []
    for p_ref, p_c, p_o, speed in zip(r["input.p_ref"], r["plant.p_c"], r["plant.p_o"], r["input.shaft_speed"],
                                      strict=True):
        u_v.append(reference.tick(p_ref / MPA, p_c / MPA, p_o / MPA, speed))
        c.append(reference.correction)
    # a row holds the inputs at its time and the controller's outputs of the tick before
    np.testing.assert_allclose(u_v[:-1], r["controller.u_v"][1:], rtol=1e-10, atol=1e-9)
    fmu_c = r["controller.w2_correction_re"] + 1j * r["controller.w2_correction_im"]
    np.testing.assert_allclose(c[:-1], fmu_c[1:], rtol=1e-9, atol=1e-9)
    t = r["time"]
    # carried to 400 rpm at the step (model.c id_carry), then held while the tracking filter re-locks
    assert np.ptp(fmu_c[(t > 1.5) & (t < 1.6)]) == 0.0
    assert np.abs(fmu_c - 1.0).max() > 0.1
