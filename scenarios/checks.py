"""The metrics a ``[[checks]]`` entry can name, and the evaluation of a check on a result.

A check is one metric of one signal over a time window, with a lower and/or upper
bound. :data:`METRICS` says, per metric name, which signal it reads by default, whether
it compares with a reference, what unit its value has (so the bound's unit can be
checked at load time), and which optional check keys it uses.

:func:`evaluate_check` runs a validated check (:class:`~.schema.Check`) on a result:
a numpy structured array with a ``time`` column and ``<slot>.<variable>`` columns
(see :mod:`.signals`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Final, Literal

import numpy as np

from smartbrake.errors import InputError
from smartbrake.units import COUNT, DURATION, PERCENT, Dimension

from . import metrics
from .signals import TIME, resolve_signal, signal_dimension

if TYPE_CHECKING:
    from .schema import Check

__all__ = ["MetricSpec", "METRICS", "CheckResult", "evaluate_check", "bound_dimension", "NO_REFERENCE"]

#: ``reference = "none"``: step metrics take initial and final values from the signal.
NO_REFERENCE: Final = "none"
#: Fraction of the window at its end whose mean is the final value without a reference.
FINAL_FRACTION: Final = 0.1

ValueKind = Literal["signal", "time", "percent", "count"]
ReferenceUse = Literal["error", "step", "none"]


@dataclass(frozen=True)
class MetricSpec:
    """What a metric needs and gives.

    Parameters
    ----------
    description : str
        One line for docs and reports.
    default_signal : str
        Signal (column or alias) read when the check names none.
    reference : {"error", "step", "none"}
        ``"error"``: compares the signal with ``reference`` (default ``p_ref``);
        ``"step"``: takes the step's initial and final values from ``reference``
        unless the check gives them; ``"none"``: reads the signal only.
    value : {"signal", "time", "percent", "count"}
        Unit of the metric's value: the signal's own, seconds, percent, or a count.
    options : frozenset of str
        Optional check keys the metric uses (others are rejected).
    """

    description: str
    default_signal: str
    reference: ReferenceUse
    value: ValueKind
    options: frozenset[str] = frozenset()


_STEP = frozenset({"initial", "final"})

#: Every metric a check may name.
METRICS: Final = MappingProxyType(
    {
        "rms_error": MetricSpec("RMS of signal - reference over time", "p_c", "error", "signal"),
        "max_abs_error": MetricSpec("largest |signal - reference|", "p_c", "error", "signal"),
        "steady_state_error": MetricSpec("mean signed signal - reference", "p_c", "error", "signal"),
        "overshoot": MetricSpec("peak beyond the final value of a step", "p_c", "step", "signal", _STEP),
        "overshoot_percent": MetricSpec("overshoot in % of the step size", "p_c", "step", "percent", _STEP),
        "settling_time": MetricSpec(
            "time after the step to stay within tolerance (2 %) of the step size",
            "p_c",
            "step",
            "time",
            _STEP | {"tolerance"},
        ),
        "peak_to_peak": MetricSpec(
            "peak-to-peak of the signal minus its mean or linear trend", "p_c", "none", "signal", frozenset({"detrend"})
        ),
        "shaft_order_amplitude": MetricSpec(
            "amplitude at order x the mean shaft frequency (single-bin DFT)",
            "p_c",
            "none",
            "signal",
            frozenset({"order"}),
        ),
        "saturation_time": MetricSpec(
            "total time at the limits lower/upper (default 0 V, 10 V)",
            "u_v",
            "none",
            "time",
            frozenset({"lower", "upper"}),
        ),
        "max_value": MetricSpec("largest value of the signal", "p_c", "none", "signal"),
        "min_value": MetricSpec("smallest value of the signal", "p_c", "none", "signal"),
        "mean_value": MetricSpec("time mean of the signal", "p_c", "none", "signal"),
        "counter_increase": MetricSpec("growth of a cumulative counter", "plant.overruns", "none", "count"),
        "overruns": MetricSpec("real-time overruns in the window (HIL)", "plant.overruns", "none", "count"),
        "max_feedback_age": MetricSpec("oldest feedback used (HIL)", "plant.feedback_age", "none", "time"),
        "max_loop_delay": MetricSpec("longest loop delay (HIL)", "plant.loop_delay", "none", "time"),
        "max_command_hold": MetricSpec(
            "longest time a valve command was in force, from the send times (HIL)", "plant.command_sent", "none", "time"
        ),
    }
)

_MAXIMA = {"max_value", "max_feedback_age"}
_COUNTERS = {"counter_increase", "overruns"}


def bound_dimension(metric: str, signal: str) -> Dimension:
    """Dimension of ``metric``'s value (and so of its bounds) on ``signal``.

    Raises
    ------
    KeyError, InputError
        For an unknown metric or signal.
    """
    kind = METRICS[metric].value
    if kind == "time":
        return DURATION
    if kind == "percent":
        return PERCENT
    if kind == "count":
        return COUNT
    return signal_dimension(signal)


@dataclass(frozen=True)
class CheckResult:
    """The outcome of one check.

    Parameters
    ----------
    name : str
        The check's name.
    metric : str
        The metric's name.
    value : float
        The metric's value (SI, or percent / count); NaN if it could not be computed.
    bound : tuple of (float or None, float or None)
        ``(min, max)``; None where the check sets no bound.
    passed : bool
        Whether ``value`` is finite-or-infinite-but-comparable and within the bounds
        (inclusive); False for NaN.
    unit : str
        Unit of ``value`` and ``bound`` ("Pa", "s", "%", "-").
    signal : str
        Column the metric read.
    window : tuple of float
        ``(t_start, t_end)`` actually used (s).
    message : str
        Why the value is NaN, or ``""``.
    """

    name: str
    metric: str
    value: float
    bound: tuple[float | None, float | None]
    passed: bool
    unit: str
    signal: str = ""
    window: tuple[float, float] = (0.0, 0.0)
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (``inf``/NaN values become strings)."""
        data = asdict(self)
        if not math.isfinite(self.value):
            data["value"] = str(self.value)
        return data


def _column(result: np.ndarray, name: str, check: Check) -> np.ndarray:
    column = resolve_signal(name)
    names = result.dtype.names or ()
    if column not in names:
        raise InputError(f"check {check.name!r}: the result has no column {column!r}")
    return np.asarray(result[column], dtype=np.float64)


def _step_values(check: Check, t: np.ndarray, y_all: np.ndarray, r_all: np.ndarray | None) -> tuple[float, float]:
    """Initial and final values of the step a step metric measures."""
    before = np.flatnonzero(t < check.t_start - metrics.TIME_SLACK)
    in_window = metrics.window_mask(t, check.t_start, check.t_end if check.t_end is not None else t[-1])
    last = int(np.flatnonzero(in_window)[-1])
    source = r_all if r_all is not None else y_all
    initial = check.initial
    if initial is None:
        initial = float(source[before[-1]]) if before.size else float(source[0])
    final = check.final
    if final is None:
        if r_all is not None:
            # just before t_end: a window may end where the reference steps again
            ahead = np.flatnonzero(in_window & (t < t[last] - metrics.TIME_SLACK))
            final = float(r_all[ahead[-1] if ahead.size else last])
        else:
            t_w, y_w = t[in_window], y_all[in_window]
            tail = t_w >= t_w[-1] - FINAL_FRACTION * (t_w[-1] - t_w[0])
            final = metrics.time_mean(t_w[tail], y_w[tail])
    return initial, final


def _metric_value(check: Check, result: np.ndarray, t_end: float) -> float:
    spec = METRICS[check.metric]
    t_all = np.asarray(result[TIME], dtype=np.float64)
    y_all = _column(result, check.column, check)
    mask = metrics.window_mask(t_all, check.t_start, t_end)
    if not mask.any():
        raise ValueError(f"no samples in the window [{check.t_start:g}, {t_end:g}] s")
    t, y = t_all[mask], y_all[mask]
    reference = check.reference if check.reference is not None else "p_ref"
    r_all = None if reference == NO_REFERENCE or spec.reference == "none" else _column(result, reference, check)
    name = check.metric
    if spec.reference == "error":
        assert r_all is not None
        r = r_all[mask]
        error_metrics: dict[str, Callable[[], float]] = {
            "rms_error": lambda: metrics.rms_error(t, y, r),
            "max_abs_error": lambda: metrics.max_abs_error(y, r),
            "steady_state_error": lambda: metrics.steady_state_error(t, y, r),
        }
        return error_metrics[name]()
    if spec.reference == "step":
        initial, final = _step_values(check, t_all, y_all, r_all)
        if name == "overshoot":
            return metrics.overshoot(y, initial, final)
        if name == "overshoot_percent":
            return metrics.overshoot_percent(y, initial, final)
        return metrics.settling_time(t, y, check.t_start, initial, final, check.tolerance)
    if name == "peak_to_peak":
        return metrics.peak_to_peak(t, y, check.detrend)
    if name == "shaft_order_amplitude":
        speed = _column(result, "input.shaft_speed", check)[mask]
        frequency = check.order * metrics.time_mean(t, speed) / (2.0 * math.pi)
        return metrics.amplitude_at_frequency(t, y, frequency)
    if name == "saturation_time":
        return metrics.saturation_time(t, y, check.lower, check.upper)
    if name in _MAXIMA:
        return float(np.max(y))
    if name == "max_loop_delay":  # NaN until a feedback answered a run command (row 0, the link's start)
        measured = y[~np.isnan(y)]
        if not measured.size:
            raise ValueError(f"no loop delay in the window [{check.t_start:g}, {t_end:g}] s: "
                             "no rig feedback answered a command there")
        return float(np.max(measured))
    if name == "min_value":
        return float(np.min(y))
    if name == "mean_value":
        return metrics.time_mean(t, y)
    if name in _COUNTERS:
        return metrics.counter_increase(y)
    if name == "max_command_hold":
        return metrics.longest_hold(y)
    raise AssertionError(f"metric {name!r} has no evaluation")  # METRICS and this function disagree


def evaluate_check(check: Check, result: np.ndarray) -> CheckResult:
    """Evaluate one check on a simulation result.

    Parameters
    ----------
    check : Check
        A validated check; ``t_end = None`` means the end of the result.
    result : numpy.ndarray
        Structured array with a ``time`` column and the columns the check reads.

    Returns
    -------
    CheckResult
        ``passed`` is False when the value is outside a bound or NaN (then
        ``message`` says why it could not be computed, e.g. a zero step).

    Raises
    ------
    InputError
        If the result lacks a column the check reads.
    """
    t_end = check.t_end if check.t_end is not None else float(result[TIME][-1])
    message = ""
    try:
        value = _metric_value(check, result, t_end)
    except ValueError as exc:
        if isinstance(exc, InputError):
            raise
        value, message = math.nan, str(exc)
    passed = not math.isnan(value)
    if check.min is not None:
        passed = passed and value >= check.min
    if check.max is not None:
        passed = passed and value <= check.max
    dimension = bound_dimension(check.metric, check.column)
    unit = {"percent": "%", "dimensionless": "-"}.get(dimension.si_unit, dimension.si_unit)
    return CheckResult(
        name=check.name,
        metric=check.metric,
        value=value,
        bound=(check.min, check.max),
        passed=bool(passed),
        unit=unit,
        signal=check.column,
        window=(check.t_start, t_end),
        message=message,
    )
