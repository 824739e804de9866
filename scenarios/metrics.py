"""Performance metrics: pure numpy functions over sampled signals.

Every function takes the samples of one time window (times ``t`` in s, strictly
increasing, and the signal values at those times) and returns a float. Averages are
time averages by the trapezoidal rule, so they do not depend on the sampling being
uniform (HIL results have jitter); for a periodic signal sampled over whole periods
the trapezoidal rule is exact.

Definitions
-----------
error
    ``e = y - r`` (for tracking: ``p_c - p_ref``).
rms
    ``sqrt(1/T * integral e^2 dt)`` over the window (T its length).
max absolute error
    ``max |e|`` over the samples.
steady-state error
    ``1/T * integral e dt``: the mean error, signed.
overshoot
    For a step from ``initial`` to ``final``: the largest excursion of ``y`` beyond
    ``final`` in the direction of the step, ``max(s * (y - final))`` with
    ``s = sign(final - initial)``; 0 if ``y`` never passes ``final``. In percent:
    ``100 * overshoot / |final - initial|``.
settling time
    Time after the step at which ``|y - final|`` enters the band
    ``tolerance * |final - initial|`` (default 2 %) and stays in it until the end of
    the window; the crossing is linearly interpolated between samples. 0 if the
    signal is in the band from the step on; ``inf`` if it is outside at the end.
peak-to-peak residual
    ``max(d) - min(d)`` of the signal after removing its mean (``detrend="mean"``)
    or its least-squares straight line (``detrend="linear"``).
amplitude at a frequency
    Single-bin DFT: ``|2/T * integral (y - mean) exp(-i 2 pi f t) dt|`` over the
    largest whole number of periods ``1/f`` that fits in the window, computed as a
    trapezoid-weighted least-squares fit of offset, cosine and sine at ``f`` (the
    same over whole periods, and exact for a pure sine even when the last period
    ends between samples). A pure sine of amplitude A gives A.
saturation time
    Total time the signal sits at a limit: the sum of the sample intervals
    ``[t_i, t_{i+1})`` whose starting sample is within ``tolerance`` of ``lower`` or
    ``upper`` (the valve voltage is held between samples).
counter increase
    ``y[-1] - y[0]`` of a cumulative counter.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

__all__ = [
    "window_mask",
    "time_mean",
    "rms",
    "rms_error",
    "max_abs_error",
    "steady_state_error",
    "overshoot",
    "overshoot_percent",
    "settling_time",
    "detrended",
    "peak_to_peak",
    "amplitude_at_frequency",
    "saturation_time",
    "counter_increase",
]

#: Slack (s) when selecting samples at the window ends, for accumulated float error.
TIME_SLACK = 1e-9


def _arrays(*signals: np.ndarray) -> list[np.ndarray]:
    arrays = [np.asarray(signal, dtype=np.float64) for signal in signals]
    if any(array.ndim != 1 for array in arrays):
        raise ValueError("signals must be one-dimensional")
    if len({array.size for array in arrays}) > 1:
        raise ValueError("signals must have the same length")
    if arrays[0].size == 0:
        raise ValueError("the window holds no samples")
    return arrays


def window_mask(t: np.ndarray, t_start: float, t_end: float) -> np.ndarray:
    """Boolean mask of the samples with ``t_start <= t <= t_end`` (with 1 ns slack).

    Parameters
    ----------
    t : numpy.ndarray
        Sample times (s).
    t_start, t_end : float
        Window limits (s).

    Returns
    -------
    numpy.ndarray of bool
    """
    t = np.asarray(t, dtype=np.float64)
    return (t >= t_start - TIME_SLACK) & (t <= t_end + TIME_SLACK)


def time_mean(t: np.ndarray, y: np.ndarray) -> float:
    """Time average of ``y`` by the trapezoidal rule; the sample itself if there is one.

    Parameters
    ----------
    t : numpy.ndarray
        Strictly increasing times (s).
    y : numpy.ndarray
        Values at ``t``.

    Returns
    -------
    float
    """
    t, y = _arrays(t, y)
    if t.size == 1:
        return float(y[0])
    return float(np.trapezoid(y, t) / (t[-1] - t[0]))


def rms(t: np.ndarray, y: np.ndarray) -> float:
    """Root mean square of ``y`` over time: ``sqrt(time_mean(y**2))``.

    A sine of amplitude A over whole periods gives ``A / sqrt(2)``.
    """
    t, y = _arrays(t, y)
    return math.sqrt(time_mean(t, y * y))


def rms_error(t: np.ndarray, y: np.ndarray, r: np.ndarray) -> float:
    """RMS of the tracking error ``y - r`` over time.

    Parameters
    ----------
    t : numpy.ndarray
        Times (s).
    y, r : numpy.ndarray
        Signal and reference at ``t``.

    Returns
    -------
    float
        In the unit of ``y``.
    """
    t, y, r = _arrays(t, y, r)
    return rms(t, y - r)


def max_abs_error(y: np.ndarray, r: np.ndarray) -> float:
    """Largest ``|y - r|`` over the samples."""
    y, r = _arrays(y, r)
    return float(np.max(np.abs(y - r)))


def steady_state_error(t: np.ndarray, y: np.ndarray, r: np.ndarray) -> float:
    """Mean (signed) error ``y - r`` over time."""
    t, y, r = _arrays(t, y, r)
    return time_mean(t, y - r)


def _step_size(initial: float, final: float) -> float:
    step = float(final) - float(initial)
    if step == 0.0:
        raise ValueError("the step size is zero (initial == final): overshoot and settling are undefined")
    return step


def overshoot(y: np.ndarray, initial: float, final: float) -> float:
    """Peak excursion of ``y`` beyond ``final`` in the direction of the step.

    Parameters
    ----------
    y : numpy.ndarray
        The response, from the step on.
    initial, final : float
        Value before the step, and the value it steps to.

    Returns
    -------
    float
        ``max(0, max(sign(final - initial) * (y - final)))``, in the unit of ``y``.

    Raises
    ------
    ValueError
        If ``initial == final``.
    """
    (y,) = _arrays(y)
    direction = math.copysign(1.0, _step_size(initial, final))
    return max(0.0, float(np.max(direction * (y - final))))


def overshoot_percent(y: np.ndarray, initial: float, final: float) -> float:
    """:func:`overshoot` in percent of the step size ``|final - initial|``."""
    return 100.0 * overshoot(y, initial, final) / abs(_step_size(initial, final))


def settling_time(
    t: np.ndarray,
    y: np.ndarray,
    t_step: float,
    initial: float,
    final: float,
    tolerance: float = 0.02,
) -> float:
    """Time after ``t_step`` from which ``y`` stays within ``tolerance`` of the step size.

    Parameters
    ----------
    t : numpy.ndarray
        Times (s) up to the end of the window.
    y : numpy.ndarray
        The response at ``t``.
    t_step : float
        Time of the step (s); samples before it are ignored.
    initial, final : float
        Value before the step, and the value it steps to.
    tolerance : float, optional
        Half-width of the band around ``final``, as a fraction of ``|final - initial|``.

    Returns
    -------
    float
        Seconds after ``t_step``; 0 if in the band from the step on, ``inf`` if outside
        the band at the last sample. The entry into the band is interpolated linearly
        between the last sample outside and the first inside.

    Raises
    ------
    ValueError
        If ``initial == final`` or no sample is at or after ``t_step``.
    """
    t, y = _arrays(t, y)
    band = tolerance * abs(_step_size(initial, final))
    after = t >= t_step - TIME_SLACK
    if not after.any():
        raise ValueError("no samples at or after the step time")
    t, distance = t[after], np.abs(y[after] - final)
    outside = np.flatnonzero(distance > band)
    if outside.size == 0:
        return 0.0
    last = int(outside[-1])
    if last == t.size - 1:
        return math.inf
    d_out, d_in = distance[last], distance[last + 1]
    fraction = (d_out - band) / (d_out - d_in)
    crossing = t[last] + fraction * (t[last + 1] - t[last])
    return float(crossing - t_step)


def detrended(t: np.ndarray, y: np.ndarray, detrend: Literal["mean", "linear"] = "linear") -> np.ndarray:
    """``y`` minus its time mean, or minus its least-squares straight line in ``t``."""
    t, y = _arrays(t, y)
    if detrend == "mean":
        return y - time_mean(t, y)
    if detrend == "linear":
        if t.size < 2:
            return y - y
        centred = t - t.mean()
        slope, intercept = np.polyfit(centred, y, 1)
        return y - (slope * centred + intercept)
    raise ValueError(f"detrend must be 'mean' or 'linear', not {detrend!r}")


def peak_to_peak(t: np.ndarray, y: np.ndarray, detrend: Literal["mean", "linear"] = "linear") -> float:
    """Peak-to-peak of the residual oscillation: ``max - min`` of :func:`detrended`."""
    residual = detrended(t, y, detrend)
    return float(residual.max() - residual.min())


def amplitude_at_frequency(t: np.ndarray, y: np.ndarray, frequency: float) -> float:
    """Amplitude of the component of ``y`` at ``frequency`` (single-bin DFT).

    Parameters
    ----------
    t : numpy.ndarray
        Strictly increasing times (s).
    y : numpy.ndarray
        Values at ``t``.
    frequency : float
        Frequency (Hz), > 0.

    Returns
    -------
    float
        ``sqrt(a**2 + b**2)`` of the fit ``y ~ c + a cos(w t) + b sin(w t)``,
        ``w = 2 pi frequency``, over the samples of the largest whole number of periods
        that fits in the window (all samples if less than one period fits), weighted
        by the trapezoidal rule. Over whole periods the basis is orthogonal, so this
        is the single-bin DFT ``|2/T * integral (y - mean) exp(-i w t) dt|``; unlike
        a plain DFT it stays exact for a pure sine when the window end falls between
        samples.

    Raises
    ------
    ValueError
        If ``frequency`` is not positive and finite, or there are fewer than 3 samples.
    """
    t, y = _arrays(t, y)
    if not (math.isfinite(frequency) and frequency > 0):
        raise ValueError(f"the frequency must be positive (got {frequency:g} Hz)")
    periods = math.floor((t[-1] - t[0]) * frequency + 1e-9)
    if periods >= 1:
        keep = t <= t[0] + periods / frequency + TIME_SLACK
        t, y = t[keep], y[keep]
    if t.size < 3:
        raise ValueError("need at least three samples")
    weights = np.zeros_like(t)
    intervals = np.diff(t)
    weights[:-1] += intervals / 2
    weights[1:] += intervals / 2
    phase = 2.0 * math.pi * frequency * (t - t[0])
    basis = np.column_stack([np.ones_like(t), np.cos(phase), np.sin(phase)])
    root = np.sqrt(weights)[:, None]
    coefficients, *_ = np.linalg.lstsq(basis * root, y * root[:, 0], rcond=None)
    return float(math.hypot(coefficients[1], coefficients[2]))


def saturation_time(
    t: np.ndarray,
    u: np.ndarray,
    lower: float = 0.0,
    upper: float = 10.0,
    tolerance: float = 1e-6,
) -> float:
    """Total time ``u`` sits at ``lower`` or ``upper`` (within ``tolerance``).

    Parameters
    ----------
    t : numpy.ndarray
        Strictly increasing times (s).
    u : numpy.ndarray
        The actuator signal (valve voltage, V), held constant between samples.
    lower, upper : float, optional
        The limits (default 0 V and 10 V).
    tolerance : float, optional
        How close to a limit counts as at it.

    Returns
    -------
    float
        Sum of ``t[i+1] - t[i]`` over the samples ``i`` at a limit (the last sample
        closes the window and adds nothing).
    """
    t, u = _arrays(t, u)
    at_limit = (u <= lower + tolerance) | (u >= upper - tolerance)
    return float(np.sum(np.diff(t)[at_limit[:-1]]))


def counter_increase(y: np.ndarray) -> float:
    """How much a cumulative counter grew over the window: ``y[-1] - y[0]``."""
    (y,) = _arrays(y)
    return float(y[-1] - y[0])


def longest_hold(sent: np.ndarray) -> float:
    """The longest time a command was in force, s, from the send times of a run's commands
    (``plant.command_sent``, one per row): the longest gap between successive sends. A NaN
    is a send that failed, after which the command before stayed in force: its gap spans it.

    Raises
    ------
    ValueError
        Fewer than two send times (a log without them: the fit could not hold each command
        for its real time), or send times that go back (not the times they were sent at).
    """
    (sent,) = _arrays(sent)
    times = sent[np.isfinite(sent)]
    if times.size < 2:
        raise ValueError("fewer than two send times in the window: the log does not say how long each command was held")
    gaps = np.diff(times)
    if np.any(gaps < 0):
        raise ValueError("the send times go back: not the times the commands were sent at")
    return float(np.max(gaps))
