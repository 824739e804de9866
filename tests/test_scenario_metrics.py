"""Metrics against analytic answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from smartbrake.scenarios import metrics

DT = 1e-3


def grid(duration: float, dt: float = DT, start: float = 0.0) -> np.ndarray:
    """Uniform times from ``start`` covering at least ``duration``."""
    return start + dt * np.arange(math.ceil(duration / dt - 1e-9) + 1)


@pytest.mark.parametrize("amplitude", [1.0, 0.15e6])
@pytest.mark.parametrize("frequency", [1.0, 6.25, 20.0])
def test_rms_of_a_sine_over_whole_periods_is_amplitude_over_root_two(amplitude: float, frequency: float) -> None:
    t = grid(2.0)
    r = np.full_like(t, 3.0)
    y = r + amplitude * np.sin(2 * math.pi * frequency * t + 0.3)
    assert metrics.rms_error(t, y, r) == pytest.approx(amplitude / math.sqrt(2), rel=1e-9)


def test_rms_of_a_constant_error_is_its_magnitude_even_on_an_uneven_grid() -> None:
    t = np.sort(np.random.default_rng(1).uniform(0, 1, 200))
    assert metrics.rms_error(t, np.full_like(t, 2.5), np.zeros_like(t)) == pytest.approx(2.5, rel=1e-12)


def test_max_abs_error_and_steady_state_error_of_a_crafted_error() -> None:
    t = grid(1.0)
    r = np.zeros_like(t)
    y = np.full_like(t, -0.1)
    y[500] = -4.0  # one spike
    assert metrics.max_abs_error(y, r) == 4.0
    # the spike's trapezoid weight is one sample interval out of 1 s
    assert metrics.steady_state_error(t, y, r) == pytest.approx(-0.1 - 3.9 * DT, rel=1e-12)


def test_steady_state_error_of_a_sine_over_whole_periods_is_its_offset() -> None:
    t = grid(1.0)
    y = 0.02 + np.sin(2 * math.pi * 5 * t)
    assert metrics.steady_state_error(t, y, np.zeros_like(t)) == pytest.approx(0.02, abs=1e-12)


@pytest.mark.parametrize("tau", [0.02, 0.05, 0.1])
@pytest.mark.parametrize("tolerance", [0.02, 0.05])
def test_settling_time_of_a_first_order_step_is_minus_tau_ln_tolerance(tau: float, tolerance: float) -> None:
    t_step, initial, final = 0.5, 0.2e6, 0.6e6
    t = grid(2.0, dt=1e-4)
    y = np.where(t < t_step, initial, final + (initial - final) * np.exp(-(t - t_step) / tau))
    expected = -tau * math.log(tolerance)
    assert metrics.settling_time(t, y, t_step, initial, final, tolerance) == pytest.approx(expected, rel=1e-5)


def test_settling_time_of_a_downward_step() -> None:
    tau, t = 0.05, grid(1.0, dt=1e-4)
    y = 1.0 * np.exp(-t / tau)
    assert metrics.settling_time(t, y, 0.0, 1.0, 0.0) == pytest.approx(-tau * math.log(0.02), rel=1e-5)


def test_settling_time_is_zero_inside_the_band_and_inf_outside_at_the_end() -> None:
    t = grid(1.0)
    assert metrics.settling_time(t, np.full_like(t, 1.01), 0.0, 0.0, 1.0) == 0.0
    assert metrics.settling_time(t, np.full_like(t, 0.5), 0.0, 0.0, 1.0) == math.inf


def test_settling_time_counts_the_last_entry_into_the_band() -> None:
    # in the band, out again at 0.3 s (for 10 ms), in from 0.31 s on
    t = grid(1.0)
    y = np.ones_like(t)
    y[(t > 0.3 - 1e-9) & (t < 0.31 - 1e-9)] = 1.5
    assert metrics.settling_time(t, y, 0.0, 0.0, 1.0) == pytest.approx(0.309 + DT * (0.5 - 0.02) / 0.5)


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_overshoot_of_a_second_order_step_matches_the_textbook_formula(zeta: float) -> None:
    wn, initial, final = 30.0, 0.1e6, 0.5e6
    t = grid(2.0, dt=1e-5)
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    unit_step = 1 - np.exp(-zeta * wn * t) * np.sin(wd * t + phi) / math.sqrt(1 - zeta**2)
    y = initial + (final - initial) * unit_step
    expected_fraction = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert metrics.overshoot_percent(y, initial, final) == pytest.approx(100 * expected_fraction, rel=1e-6)
    assert metrics.overshoot(y, initial, final) == pytest.approx((final - initial) * expected_fraction, rel=1e-6)


def test_overshoot_of_a_downward_step_counts_the_undershoot_below_final() -> None:
    y = np.array([1.0, 0.5, -0.1, 0.05, 0.0])
    assert metrics.overshoot(y, 1.0, 0.0) == pytest.approx(0.1)
    assert metrics.overshoot_percent(y, 1.0, 0.0) == pytest.approx(10.0)


def test_overshoot_is_zero_for_a_monotonic_response_and_a_zero_step_is_an_error() -> None:
    y = np.linspace(0, 1, 11)
    assert metrics.overshoot(y, 0.0, 1.0) == 0.0
    with pytest.raises(ValueError, match="step size is zero"):
        metrics.overshoot(y, 1.0, 1.0)


@pytest.mark.parametrize("detrend", ["mean", "linear"])
def test_peak_to_peak_of_a_sine_is_twice_its_amplitude(detrend: str) -> None:
    t = grid(1.0)  # 5 Hz: peaks fall on samples; symmetric about the window centre,
    # so the least-squares line of the cosine is flat and both detrends agree
    y = 7.0 + 0.3 * np.cos(2 * math.pi * 5 * (t - 0.5))
    assert metrics.peak_to_peak(t, y, detrend) == pytest.approx(0.6, rel=1e-9)  # type: ignore[arg-type]


def test_linear_detrend_removes_a_ramp_that_mean_removal_keeps() -> None:
    t = grid(1.0)
    y = 2.0 * t + 0.3 * np.sin(2 * math.pi * 5 * t)
    # the least-squares line of sine + ramp is not exactly the ramp: the sine has a
    # small projection on t; compute it independently
    slope_error = np.polyfit(t - t.mean(), 0.3 * np.sin(2 * math.pi * 5 * t), 1)[0]
    residual = 0.3 * np.sin(2 * math.pi * 5 * t) - slope_error * (t - t.mean())
    assert metrics.peak_to_peak(t, y, "linear") == pytest.approx(np.ptp(residual), rel=1e-9)
    assert metrics.peak_to_peak(t, y, "mean") == pytest.approx(np.ptp(y), rel=1e-12)


@pytest.mark.parametrize("frequency", [400 / 60, 2 * 400 / 60, 200 / 60, 13.7])
@pytest.mark.parametrize("duration", [0.9, 1.0, 2.05])
def test_single_bin_amplitude_of_a_pure_sine(frequency: float, duration: float) -> None:
    t = grid(duration, start=0.25)
    y = 0.15e6 * np.sin(2 * math.pi * frequency * t + 1.1) + 0.5e6
    assert metrics.amplitude_at_frequency(t, y, frequency) == pytest.approx(0.15e6, rel=1e-6)


def test_single_bin_amplitude_ignores_harmonics_over_whole_periods() -> None:
    frequency = 400 / 60
    t = grid(0.9)  # 6 periods of 0.15 s
    y = 2.0 * np.cos(2 * math.pi * frequency * t) + 5.0 * np.sin(2 * math.pi * 2 * frequency * t)
    assert metrics.amplitude_at_frequency(t, y, frequency) == pytest.approx(2.0, rel=1e-9)
    assert metrics.amplitude_at_frequency(t, y, 2 * frequency) == pytest.approx(5.0, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    amplitude=st.floats(1e-3, 1e6),
    phase=st.floats(0, 2 * math.pi),
    frequency=st.floats(1.0, 20.0),
    periods=st.floats(1.0, 12.0),
    offset=st.floats(-1e6, 1e6),
)
def test_single_bin_amplitude_property(
    amplitude: float, phase: float, frequency: float, periods: float, offset: float
) -> None:
    t = grid(periods / frequency)
    y = offset + amplitude * np.sin(2 * math.pi * frequency * t + phase)
    assert metrics.amplitude_at_frequency(t, y, frequency) == pytest.approx(amplitude, rel=1e-6, abs=1e-9 * abs(offset))


def test_single_bin_amplitude_rejects_a_zero_frequency() -> None:
    with pytest.raises(ValueError, match="positive"):
        metrics.amplitude_at_frequency(grid(1.0), np.zeros(1001), 0.0)


def test_saturation_time_of_a_crafted_valve_signal() -> None:
    t = grid(1.0)
    u = np.full_like(t, 8.0)
    u[100:200] = 10.0  # 100 samples at the top: 0.1 s
    u[500:550] = 0.0  # 50 samples at the bottom: 0.05 s
    u[700] = 9.99  # near, not at the limit
    assert metrics.saturation_time(t, u) == pytest.approx(0.15, rel=1e-12)
    assert metrics.saturation_time(t, u, lower=0.0, upper=9.9) == pytest.approx(0.151, rel=1e-12)


def test_counter_increase_and_time_mean() -> None:
    assert metrics.counter_increase(np.array([3, 3, 4, 9])) == 6
    t = np.array([0.0, 1.0, 3.0])
    assert metrics.time_mean(t, np.array([0.0, 2.0, 2.0])) == pytest.approx((1.0 + 4.0) / 3.0)


def test_window_mask_includes_both_ends_despite_round_off() -> None:
    t = np.cumsum(np.full(1000, 0.001)) - 0.001  # accumulated float error
    mask = metrics.window_mask(t, 0.3, 0.6)
    assert mask.sum() == 301


def test_single_bin_amplitude_equals_the_dft_integral_over_whole_periods_for_any_signal() -> None:
    frequency = 6.25  # 160 samples per period at 1 kHz
    t = grid(0.96)  # 6 periods
    y = np.random.default_rng(7).normal(size=t.size)
    residual = y - np.trapezoid(y, t) / 0.96
    dft = 2 / 0.96 * np.trapezoid(residual * np.exp(-2j * math.pi * frequency * t), t)
    assert metrics.amplitude_at_frequency(t, y, frequency) == pytest.approx(abs(dft), rel=1e-9)


def test_saturation_time_holds_each_sample_until_the_next_on_an_uneven_grid() -> None:
    t = np.array([0.0, 1.0, 3.0, 6.0, 10.0])
    u = np.array([10.0, 8.0, 10.0, 0.0, 10.0])  # the last sample closes the window
    assert metrics.saturation_time(t, u) == pytest.approx(1.0 + 3.0 + 4.0)
