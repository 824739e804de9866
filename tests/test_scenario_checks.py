"""Checks evaluated on crafted results, against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from smartbrake.errors import InputError
from smartbrake.scenarios.checks import CheckResult, evaluate_check
from smartbrake.scenarios.schema import Check
from smartbrake.scenarios.signals import COLUMNS, TIME

DT = 1e-3


def result(duration: float = 2.0, **columns: np.ndarray) -> np.ndarray:
    t = DT * np.arange(round(duration / DT) + 1)
    names = [TIME, *COLUMNS]
    array = np.zeros(t.size, dtype=[(name, np.float64) for name in names])
    array[TIME] = t
    for name, values in columns.items():
        array[name.replace("__", ".")] = values
    return array


def times(duration: float = 2.0) -> np.ndarray:
    return DT * np.arange(round(duration / DT) + 1)


def check(**fields: object) -> Check:
    return Check.model_validate({"name": "c", **fields})


def test_rms_error_passes_and_fails_on_its_bound() -> None:
    t = times()
    data = result(plant__p_c=1e5 + 2e4 * np.sin(2 * math.pi * 5 * t), input__p_ref=np.full_like(t, 1e5))
    outcome = evaluate_check(check(metric="rms_error", max="15 kPa"), data)
    assert outcome.value == pytest.approx(2e4 / math.sqrt(2), rel=1e-9)
    assert outcome.passed and outcome.unit == "Pa" and outcome.signal == "plant.p_c"
    assert outcome.bound == (None, 15e3)
    assert not evaluate_check(check(metric="rms_error", max="14 kPa"), data).passed
    assert not evaluate_check(check(metric="rms_error", min="15 kPa"), data).passed


def test_settling_time_of_a_first_order_response_to_a_reference_step() -> None:
    tau, t = 0.05, times()
    p_ref = np.where(t >= 0.5, 4e5, 2e5)
    p_c = np.where(t >= 0.5, 4e5 - 2e5 * np.exp(-(t - 0.5) / tau), 2e5)
    data = result(plant__p_c=p_c, input__p_ref=p_ref)
    outcome = evaluate_check(check(metric="settling_time", t_start=0.5, t_end=1.5, max="0.2 s"), data)
    assert outcome.value == pytest.approx(-tau * math.log(0.02), rel=1e-3)
    assert outcome.passed and outcome.unit == "s"


def test_step_window_ending_at_the_next_reference_step_uses_the_value_before_it() -> None:
    t = times()
    p_ref = np.select([t >= 1.0, t >= 0.5], [6e5, 4e5], 2e5)
    p_c = np.select([t >= 1.0, t >= 0.5], [4.4e5, 4.4e5], 2e5)  # 10 % above 4e5 until the end
    outcome = evaluate_check(check(metric="overshoot_percent", t_start=0.5, t_end=1.0, max=5), result(
        plant__p_c=p_c, input__p_ref=p_ref))
    assert outcome.value == pytest.approx(20.0)  # (4.4 - 4.0) / (4.0 - 2.0)
    assert not outcome.passed and outcome.unit == "%"


def test_step_metric_without_reference_takes_values_from_the_signal() -> None:
    t = times()
    p_c = np.where(t >= 0.5, 7e5 * (1 - np.exp(-(t - 0.5) / 0.05)), 0.0)
    outcome = evaluate_check(check(metric="overshoot", reference="none", t_start=0.5, max="10 kPa"), result(plant__p_c=p_c))
    assert outcome.value == pytest.approx(0.0, abs=1.0)
    outcome = evaluate_check(
        check(metric="settling_time", reference="none", t_start=0.5, max=1), result(plant__p_c=p_c)
    )
    assert outcome.value == pytest.approx(-0.05 * math.log(0.02), rel=1e-3)


def test_shaft_order_amplitude_reads_the_mean_shaft_speed() -> None:
    t = times()
    speed = 400 * 2 * math.pi / 60
    p_c = 5e5 + 3e4 * np.sin(2 * 2 * math.pi * (400 / 60) * t)  # order 2
    data = result(plant__p_c=p_c, input__shaft_speed=np.full_like(t, speed))
    outcome = evaluate_check(check(metric="shaft_order_amplitude", order=2, t_start=0.5, max="40 kPa"), data)
    assert outcome.value == pytest.approx(3e4, rel=1e-6) and outcome.passed


def test_shaft_order_amplitude_at_standstill_is_nan_and_fails() -> None:
    outcome = evaluate_check(check(metric="shaft_order_amplitude", max="40 kPa"), result())
    assert math.isnan(outcome.value) and not outcome.passed and "frequency" in outcome.message


def test_saturation_time_and_hil_counters() -> None:
    t = times()
    u_v = np.where((t >= 0.2 - 1e-9) & (t < 0.3 - 1e-9), 10.0, 8.0)
    data = result(controller__u_v=u_v, plant__overruns=np.floor(t * 3), plant__feedback_age=0.002 + 0.001 * (t > 1))
    assert evaluate_check(check(metric="saturation_time", max="0.2 s"), data).value == pytest.approx(0.1)
    assert evaluate_check(check(metric="overruns", max=5), data).value == 6
    assert evaluate_check(check(metric="max_feedback_age", max="5 ms"), data).value == pytest.approx(0.003)


def test_max_loop_delay_skips_the_rows_before_the_first_feedback() -> None:
    """A HIL result's row 0 is the link's start: no feedback answered a run command yet, its loop delay is NaN.
    The longest loop delay is that of the rows that have one, without a t_start; none at all fails, saying so."""
    t = times(0.01)
    delay = np.where(t < 0.5e-3, math.nan, 1.2e-3 + 0.1e-3 * (np.abs(t - 0.006) < 1e-9))
    outcome = evaluate_check(check(metric="max_loop_delay", max="5 ms"), result(0.01, plant__loop_delay=delay))
    assert outcome.value == pytest.approx(1.3e-3) and outcome.passed
    over = evaluate_check(check(metric="max_loop_delay", max="1.25 ms"), result(0.01, plant__loop_delay=delay))
    assert over.value == pytest.approx(1.3e-3) and not over.passed
    none = evaluate_check(check(metric="max_loop_delay", max="5 ms"),
                          result(0.01, plant__loop_delay=np.full_like(t, math.nan)))
    assert math.isnan(none.value) and not none.passed
    assert none.message == "no loop delay in the window [0, 0.01] s: no rig feedback answered a command there"


def test_a_missing_column_is_an_input_error() -> None:
    data = np.zeros(3, dtype=[(TIME, np.float64), ("plant.p_c", np.float64)])
    with pytest.raises(InputError, match=r"input\.p_ref"):
        evaluate_check(check(metric="rms_error", max=1), data)


def test_check_result_to_dict_is_json_ready() -> None:
    outcome = CheckResult("c", "settling_time", math.inf, (None, 0.5), False, "s")
    assert outcome.to_dict()["value"] == "inf"
