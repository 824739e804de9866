"""Tests of the controller design, each against an independent computation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from smartbrake.controller.design import (
    DEFAULT_ESTIMATOR_POLES,
    Design,
    default_design_path,
    design,
    design_grid,
    interpolate_grid,
    load_default_design,
)
from smartbrake.controller.reference import ControllerReference
from smartbrake.controller.estimator import pole_distance
from smartbrake.controller.filter import SosFilter
from smartbrake.controller.model import augmented_model
from smartbrake.errors import InputError

# The paper's constants, written out here rather than taken from the code under test.
K_PC, K_PO, K_DC, TS = 40.0, 70.0, 0.35, 1e-3
RPM = 2.0 * math.pi / 60.0


def paper_A_a(omega0: float) -> np.ndarray:
    """A_a exactly as printed in section III.F at the paper's constants."""
    return np.array(
        [
            [-40.0, 40.0, 0.0, 40.0, 0.0],
            [40.0, -110.0, 24.5, 0.0, 0.0],  # -k_pc - k_po = -110, k_po k_dc = 24.5
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, -(omega0**2), 0.0],
        ]
    )


PAPER_B_a = np.array([0.0, 24.5, 0.0, 0.0, 0.0])


def expm_zoh(A: np.ndarray, B: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH by the exponential of [[A, B], [0, 0]] Ts; B may have several columns."""
    B = B.reshape(A.shape[0], -1)
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = scipy.linalg.expm(M * Ts)
    return E[:n, :n], E[:n, n:]


def true_plant(Ts: float = TS) -> tuple[np.ndarray, np.ndarray]:
    """Discrete 2-state plant with inputs [u, w1, w2], from eqs. (1)-(2) directly."""
    A = np.array([[-K_PC, K_PC], [K_PC, -K_PC - K_PO]])
    B = np.array([[0.0, 0.0, K_PC], [K_PO * K_DC, K_PO * K_DC, 0.0]])
    return expm_zoh(A, B, Ts)


@pytest.fixture(scope="module")
def default() -> Design:
    return design()


# --- augmented model --------------------------------------------------------------------


@pytest.mark.parametrize("rpm", [0.0, 200.0, 400.0, 1000.0])
def test_augmented_matrices_match_the_paper(rpm: float) -> None:
    A, B, C = augmented_model(K_PC, K_PO, K_DC, rpm * RPM)
    np.testing.assert_array_equal(A, paper_A_a(rpm * RPM))
    np.testing.assert_array_equal(B, PAPER_B_a)
    np.testing.assert_array_equal(C, np.eye(2, 5))


@pytest.mark.parametrize("rpm", [0.0, 200.0, 400.0, 1000.0])
@pytest.mark.parametrize("Ts", [1e-3, 5e-3])
def test_phi_gamma_are_the_matrix_exponential(rpm: float, Ts: float) -> None:
    d = design(design_speed=rpm * RPM, Ts=Ts)
    Phi, Gamma = expm_zoh(paper_A_a(rpm * RPM), PAPER_B_a, Ts)
    np.testing.assert_allclose(d.Phi, Phi, rtol=0, atol=1e-13)
    np.testing.assert_allclose(d.Gamma, Gamma[:, 0], rtol=0, atol=1e-13)
    np.testing.assert_array_equal(d.H, np.eye(2, 5))


@pytest.mark.parametrize("rpm", [0.0, 200.0, 1000.0])
def test_phi_disturbance_block_is_the_sampled_oscillator(rpm: float) -> None:
    w, T = rpm * RPM, TS
    d = design(design_speed=rpm * RPM)
    c, s = math.cos(w * T), math.sin(w * T)
    sinc = T if w == 0.0 else s / w
    expected = np.array([[1.0, 0.0, 0.0], [0.0, c, sinc], [0.0, -w * s, c]])
    np.testing.assert_allclose(d.Phi[2:, 2:], expected, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(d.Phi[2:, :2], 0.0)


def test_w2_order_scales_the_disturbance_frequency() -> None:
    a = design(design_speed=200 * RPM, w2_order=2.0)
    b = design(design_speed=400 * RPM)
    np.testing.assert_allclose(a.Phi, b.Phi, rtol=0, atol=1e-14)


# --- estimator --------------------------------------------------------------------------

OTHER_POLES = (0.9 + 0.1j, 0.9 - 0.1j, 0.5 + 0.2j, 0.5 - 0.2j, 0.3)
REPEATED_POLES = (0.8673 + 0.05554j, 0.8673 - 0.05554j, 0.6, 0.6, 0.5)


@pytest.mark.parametrize("rpm", [0.0, 200.0, 400.0, 1000.0])
@pytest.mark.parametrize("poles", [DEFAULT_ESTIMATOR_POLES, OTHER_POLES, REPEATED_POLES], ids=["default", "two-pairs", "repeated"])
def test_error_dynamics_have_the_requested_poles(rpm: float, poles: tuple[complex, ...]) -> None:
    d = design(design_speed=rpm * RPM, estimator_poles=poles)
    assert d.L_c.shape == (5, 2) and d.L_c.dtype == np.float64
    # Error dynamics of eqs. (7)-(8) written from scratch: e[k] = (I - L_c H) Phi e[k-1].
    E = (np.eye(5) - d.L_c @ np.eye(2, 5)) @ d.Phi
    tol = 1e-9 if len(set(poles)) == len(poles) else 1e-6  # a double pole is ill-conditioned
    assert pole_distance(np.linalg.eigvals(E), np.array(poles)) < tol


def test_estimator_error_decays_at_standstill(default: Design) -> None:
    """Observability at omega0 = 0: the estimator recovers every state of a free run."""
    Phi, H = default.Phi, default.H
    O = np.vstack([H @ np.linalg.matrix_power(Phi, i) for i in range(5)])
    assert np.linalg.matrix_rank(O / np.linalg.norm(O, axis=0)) == 5
    x = np.array([0.2, 0.1, 0.3, -0.05, 0.4])  # w2 ramping at 0.4 MPa/s
    x_hat = np.zeros(5)
    for _ in range(300):
        x = Phi @ x
        x_bar = Phi @ x_hat
        x_hat = x_bar + default.L_c @ (H @ x - H @ x_bar)
    np.testing.assert_allclose(x_hat, x, rtol=0, atol=1e-12)


def test_speed_where_the_sampled_oscillator_aliases_is_refused() -> None:
    # omega0 Ts = 2 pi: w2 completes a whole period per sample and cannot be told apart.
    with pytest.raises(InputError, match="not observable"):
        design(design_speed=2.0 * math.pi / TS)
    # omega0 Ts = pi is still observable: the plant's inter-sample response separates
    # w2 from dw2/dt on the two outputs.
    d = design(design_speed=math.pi / TS)
    assert pole_distance(np.linalg.eigvals(d.Phi - d.L_c @ d.H @ d.Phi), np.array(DEFAULT_ESTIMATOR_POLES)) < 1e-6


def test_p_c_alone_would_not_be_enough_at_standstill(default: Design) -> None:
    """Why the estimator needs the p_o sensor: from p_c only, w1 and w2 merge at 0 rpm."""
    Phi, h = default.Phi, default.H[:1]
    O = np.vstack([h @ np.linalg.matrix_power(Phi, i) for i in range(5)])
    assert np.linalg.matrix_rank(O / np.linalg.norm(O, axis=0), tol=1e-10) < 5


@pytest.mark.parametrize(
    "poles, message",
    [
        ((0.5, 0.4, 0.3, 0.2), "exactly 5"),
        ((1.0, 0.4, 0.3, 0.2, 0.1), "unit circle"),
        ((0.5 + 0.1j, 0.4, 0.3, 0.2, 0.1), "conjugate"),
        ((0.5, 0.5, 0.5, 0.2, 0.1), "repeated"),
    ],
)
def test_bad_poles_are_refused(poles: tuple[complex, ...], message: str) -> None:
    with pytest.raises(InputError, match=message):
        design(estimator_poles=poles)


@pytest.mark.parametrize("name, value", [("k_pc", -1.0), ("k_dc", 0.0), ("Ts", float("nan")), ("design_speed", -1.0), ("R", 0.0)])
def test_bad_scalar_inputs_are_refused(name: str, value: float) -> None:
    with pytest.raises(InputError, match=name):
        design(**{name: value})


# --- LQR and reference gain -------------------------------------------------------------


def test_K_solves_the_discrete_riccati_equation(default: Design) -> None:
    Phi, Gamma = expm_zoh(np.array([[-K_PC, K_PC], [K_PC, -K_PC - K_PO]]), np.array([0.0, K_PO * K_DC]), TS)
    Q, R = np.diag([5.0, 1.0]), np.array([[0.1]])
    P = scipy.linalg.solve_discrete_are(Phi, Gamma, Q, R)
    S = R + Gamma.T @ P @ Gamma
    K = np.linalg.solve(S, Gamma.T @ P @ Phi).reshape(2)
    np.testing.assert_allclose(default.K, K, rtol=1e-10, atol=0)
    residual = Phi.T @ P @ Phi - P - Phi.T @ P @ Gamma @ np.linalg.solve(S, Gamma.T @ P @ Phi) + Q
    assert np.abs(residual).max() < 1e-9 * np.abs(P).max()
    assert np.all(np.abs(np.linalg.eigvals(Phi - np.outer(Gamma, default.K))) < 1.0)


@pytest.mark.parametrize("r", [0.5, 2.0])
def test_N_bar_gives_unit_dc_gain(default: Design, r: float) -> None:
    F, G = true_plant()
    Phi, Gamma = F, G[:, 0]
    x = np.zeros(2)
    for _ in range(3000):
        x = Phi @ x + Gamma * (-default.K @ x + default.N_bar * r)
    assert x[0] == pytest.approx(r, abs=1e-10)


# --- filter -----------------------------------------------------------------------------


def test_filter_is_a_3_hz_4th_order_butterworth(default: Design) -> None:
    sos = default.filter_sos
    assert sos.shape == (2, 6)
    f = np.array([0.0, 1.0, 3.0, 10.0, 12.0, 24.0, 120.0])
    _, h = scipy.signal.sosfreqz(sos, worN=f, fs=1.0 / TS)
    gain = np.abs(h)
    assert gain[0] == pytest.approx(1.0, abs=1e-12)
    assert 20 * np.log10(gain[2]) == pytest.approx(-3.0103, abs=1e-3)
    # Exact magnitude of a bilinear-transformed (pre-warped) 4th-order Butterworth.
    ratio = np.tan(np.pi * f * TS) / np.tan(np.pi * 3.0 * TS)
    np.testing.assert_allclose(gain, 1.0 / np.sqrt(1.0 + ratio**8), rtol=1e-6, atol=1e-12)
    # 4th order: about -24 dB per octave well above the cutoff.
    assert 20 * np.log10(gain[5] / gain[4]) == pytest.approx(-24.08, abs=0.3)


def test_sos_filter_matches_scipy_sosfilt(default: Design) -> None:
    x = np.random.default_rng(1).normal(size=2000)
    f = SosFilter(default.filter_sos)
    y = np.array([f.step(v) for v in x])
    np.testing.assert_allclose(y, scipy.signal.sosfilt(default.filter_sos, x), rtol=0, atol=1e-15)


# --- reference tick ---------------------------------------------------------------------


def run_closed_loop(
    ctrl: ControllerReference,
    r_of_tick: list[float],
    w1: float,
    plant_delay_ticks: int = 0,
) -> dict[str, np.ndarray]:
    """The reference controller on the true discretized plant (ZOH, constant w1, w2 = 0)."""
    F, G = true_plant()
    x = np.zeros(2)
    queue = [0.0] * plant_delay_ticks
    log: dict[str, list[float]] = {"p_c": [], "u_v": [], "w1_hat": [], "w1_filtered": [], "u_applied": []}
    for r in r_of_tick:
        u_v = ctrl.tick(r, x[0], x[1])
        log["p_c"].append(x[0])
        log["u_v"].append(u_v)
        log["w1_hat"].append(ctrl.w1_hat)
        log["w1_filtered"].append(ctrl.w1_filtered)
        log["u_applied"].append(ctrl.u_applied)
        queue.append(u_v - 7.0)
        u = queue.pop(0)
        x = F @ x + G @ np.array([u, w1, 0.0])
    return {k: np.array(v) for k, v in log.items()}


STEP_AT = 500  # ticks of r = 0 before the 0.5 MPa step


@pytest.mark.parametrize("w1", [0.0, 0.3, -0.5])
def test_reference_tracks_a_step_and_rejects_constant_w1(default: Design, w1: float) -> None:
    ctrl = ControllerReference(default)
    n = 6000
    log = run_closed_loop(ctrl, [0.0] * STEP_AT + [0.5] * (n - STEP_AT), w1)
    assert np.all((log["u_v"] >= 7.0) & (log["u_v"] <= 10.0))
    assert log["u_v"][STEP_AT] == 10.0  # the step saturates the valve at first
    # w1 is estimated even while the valve sits at its 7 V floor (w1 > 0, r = 0).
    assert log["w1_hat"][STEP_AT - 1] == pytest.approx(w1, abs=1e-6)
    assert log["p_c"][-1] == pytest.approx(0.5, abs=1e-9)
    assert log["w1_hat"][-1] == pytest.approx(w1, abs=1e-9)
    assert log["w1_filtered"][-1] == pytest.approx(w1, abs=1e-9)
    # Steady state: p_o = p_c, k_dc (u + w1) = p_o, so u = 0.5 / k_dc - w1.
    assert log["u_applied"][-1] == pytest.approx(0.5 / K_DC - w1, abs=1e-8)
    # The w1 low-pass in the tick is the filter of the design applied to w1_hat.
    np.testing.assert_allclose(log["w1_filtered"], scipy.signal.sosfilt(default.filter_sos, log["w1_hat"]), rtol=0, atol=1e-13)


def test_tick_implements_equations_7_and_8(default: Design) -> None:
    """Replay a closed-loop run with numpy matrix algebra from the documented law."""
    rng = np.random.default_rng(7)
    ctrl = ControllerReference(default)
    x_hat, u_prev, w1f = np.zeros(5), 0.0, SosFilter(default.filter_sos)
    for _ in range(400):
        r, p_c, p_o = rng.uniform(0.0, 1.5), rng.uniform(0.0, 1.5), rng.uniform(0.0, 1.5)
        u_v = ctrl.tick(r, p_c, p_o)
        x_bar = default.Phi @ x_hat + default.Gamma * u_prev
        x_hat = x_bar + default.L_c @ (np.array([p_c, p_o]) - default.H @ x_bar)
        u = -default.K @ x_hat[:2] + default.N_bar * r - w1f.step(x_hat[2])
        expected = min(max(u + 7.0, 7.0), 10.0)
        u_prev = expected - 7.0
        np.testing.assert_allclose(ctrl.x_hat, x_hat, rtol=1e-12, atol=1e-12)
        assert u_v == pytest.approx(expected, rel=0, abs=1e-10)


def test_delayed_estimator_input_uses_u_from_D_plus_1_ticks_ago(default: Design) -> None:
    ctrl = ControllerReference(default, delay_estimator_input=True, dead_time=0.02)
    D = ctrl.delay_ticks
    assert D == 20
    rng = np.random.default_rng(3)
    applied, x_hats = [], [np.zeros(5)]
    for k in range(200):
        ctrl.tick(rng.uniform(0, 1), rng.uniform(0, 1), rng.uniform(0, 1))
        u_est = applied[k - 1 - D] if k - 1 - D >= 0 else 0.0
        np.testing.assert_allclose(ctrl.x_bar, default.Phi @ x_hats[-1] + default.Gamma * u_est, rtol=0, atol=1e-12)
        applied.append(ctrl.u_applied)
        x_hats.append(ctrl.x_hat)
    assert len(set(applied)) > 10  # the inputs really varied


def test_zero_dead_time_delay_is_the_undelayed_estimator(default: Design) -> None:
    a = ControllerReference(default)
    b = ControllerReference(default, delay_estimator_input=True, dead_time=0.0)
    for k in range(300):
        y = (0.5, 0.01 * k, 0.02 * k)
        assert a.tick(*y) == b.tick(*y)
    np.testing.assert_array_equal(a.x_hat, b.x_hat)


def test_delayed_estimator_estimates_w1_on_a_plant_with_dead_time(default: Design) -> None:
    """With the plant's 20 ms dead time modelled, the w1 estimate is unbiased."""
    ctrl = ControllerReference(default, delay_estimator_input=True)
    log = run_closed_loop(ctrl, [0.0] * 200 + [0.5] * 7800, 0.3, plant_delay_ticks=20)
    assert log["w1_hat"][-1] == pytest.approx(0.3, abs=1e-6)
    assert log["p_c"][-1] == pytest.approx(0.5, abs=1e-6)


def test_reset_restarts_from_zero(default: Design) -> None:
    ctrl = ControllerReference(default, delay_estimator_input=True)
    first = [ctrl.tick(0.5, 0.1 * k, 0.05 * k) for k in range(50)]
    ctrl.reset()
    assert ctrl.ticks == 0 and not ctrl.x_hat.any()
    assert [ctrl.tick(0.5, 0.1 * k, 0.05 * k) for k in range(50)] == first


# --- design file ------------------------------------------------------------------------

CONTRACT_KEYS = {"format", "inputs", "units", "Phi", "Gamma", "H", "L_c", "K", "N_bar", "filter_sos"}
INPUT_KEYS = {
    "k_pc", "k_po", "k_dc", "Ts", "design_speed", "w2_order", "estimator_poles", "Q", "R",
    "filter_order", "filter_cutoff_hz", "u_zero", "u_v_min", "u_v_max",
}  # fmt: skip


def assert_designs_equal(a: Design, b: Design, atol: float, rtol: float = 0.0) -> None:
    assert a.inputs == b.inputs
    for key in ("Phi", "Gamma", "H", "L_c", "K", "filter_sos"):
        np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=rtol, atol=atol, err_msg=key)
    assert a.N_bar == pytest.approx(b.N_bar, rel=rtol, abs=atol)


def test_design_file_round_trip_is_exact(tmp_path, default: Design) -> None:
    d = design(design_speed=300 * RPM, estimator_poles=OTHER_POLES, Q=[[2.0, 0.5], [0.5, 1.0]], R=0.3)
    path = tmp_path / "d.json"
    d.to_json(path)
    assert_designs_equal(Design.from_json(path), d, atol=0.0)
    data = json.loads(path.read_text())
    assert set(data) == CONTRACT_KEYS and set(data["inputs"]) == INPUT_KEYS
    assert data["format"] == "smartbrake-design/1"
    assert data["units"] == {"pressure": "MPa", "voltage": "V", "time": "s"}
    assert np.array(data["Phi"]).shape == (5, 5) and np.array(data["L_c"]).shape == (5, 2)
    assert data["inputs"]["estimator_poles"][0] == [0.9, 0.1]
    assert data["inputs"]["Q"] == [[2.0, 0.5], [0.5, 1.0]]


def test_shipped_default_design_equals_a_fresh_design(default: Design) -> None:
    assert default_design_path().is_file()
    # The same inputs through the same design code; what differs is LAPACK's rounding in the pole
    # placement and the Riccati solution (5e-11 relative seen between two machines), far below
    # what any change of an input or of the design would make.
    assert_designs_equal(load_default_design(), default, atol=1e-12, rtol=1e-8)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.pop("L_c"), "L_c"),
        (lambda d: d.update(Phi=[[1.0, 0.0]]), "Phi"),
        (lambda d: d.update(format="other/1"), "format"),
        (lambda d: d.update(N_bar="x"), "N_bar"),
    ],
)
def test_bad_design_files_name_the_key(tmp_path, default: Design, edit, message: str) -> None:
    data = default.to_dict()
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(InputError, match=message):
        Design.from_json(path)


# --- speed grid -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grid() -> dict[str, np.ndarray]:
    return design_grid()


def test_default_grid_is_0_to_1000_rpm_every_10(grid: dict[str, np.ndarray]) -> None:
    np.testing.assert_allclose(grid["speeds_rad_s"] / RPM, np.arange(0, 1001, 10), rtol=0, atol=1e-9)
    assert grid["Phi"].shape == (101, 5, 5) and grid["Gamma"].shape == (101, 5) and grid["L_c"].shape == (101, 5, 2)


@pytest.mark.parametrize("index", [0, 20, 40, 100])
def test_grid_points_equal_designs_at_those_speeds(grid: dict[str, np.ndarray], index: int) -> None:
    d = design(design_speed=float(grid["speeds_rad_s"][index]))
    np.testing.assert_allclose(grid["Phi"][index], d.Phi, rtol=0, atol=1e-14)
    np.testing.assert_allclose(grid["Gamma"][index], d.Gamma, rtol=0, atol=1e-14)
    np.testing.assert_allclose(grid["L_c"][index], d.L_c, rtol=0, atol=1e-9)


def test_interpolated_estimator_keeps_its_poles_between_grid_points(grid: dict[str, np.ndarray]) -> None:
    """At every mid-grid speed, interpolated (Phi, L_c) place the poles within 1e-3.

    Measured: 6e-8 with interpolated Phi; 2.4e-6 when the interpolated L_c runs against
    the exact Phi of that speed. A per-speed robust placement (gains jumping by ~230
    between grid points) would fail this by orders of magnitude.
    """
    s = grid["speeds_rad_s"]
    requested = np.array(DEFAULT_ESTIMATOR_POLES)
    worst_interp = worst_exact = 0.0
    for mid in (s[:-1] + s[1:]) / 2:
        Phi, _, L_c = interpolate_grid(grid, float(mid))
        worst_interp = max(worst_interp, pole_distance(np.linalg.eigvals(Phi - L_c @ np.eye(2, 5) @ Phi), requested))
        exact = design(design_speed=float(mid)).Phi
        worst_exact = max(worst_exact, pole_distance(np.linalg.eigvals(exact - L_c @ np.eye(2, 5) @ exact), requested))
    assert worst_interp < 1e-3
    assert worst_exact < 1e-3


def test_interpolate_grid_is_linear_and_clamped(grid: dict[str, np.ndarray]) -> None:
    s = grid["speeds_rad_s"]
    _, _, L_c = interpolate_grid(grid, float(0.25 * s[3] + 0.75 * s[4]))
    np.testing.assert_allclose(L_c, 0.25 * grid["L_c"][3] + 0.75 * grid["L_c"][4], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(interpolate_grid(grid, -5.0)[2], grid["L_c"][0])
    np.testing.assert_array_equal(interpolate_grid(grid, 1e6)[2], grid["L_c"][-1])


def test_L_c_varies_smoothly_with_speed(grid: dict[str, np.ndarray]) -> None:
    second_difference = np.abs(np.diff(grid["L_c"], n=2, axis=0)).max()
    assert second_difference < 1e-2 * np.abs(grid["L_c"]).max()


def test_grid_records_the_w2_frequency_of_each_point() -> None:
    speeds = np.array([0.0, 100.0, 300.0]) * RPM
    g = design_grid(speeds, w2_order=2.0)
    np.testing.assert_array_equal(g["speeds_rad_s"], speeds)
    np.testing.assert_allclose(g["omega0_rad_s"], 2.0 * speeds, rtol=1e-15)
    c = math.cos(2.0 * speeds[2] * TS)
    assert g["Phi"][2, 3, 3] == pytest.approx(c, abs=1e-14)
