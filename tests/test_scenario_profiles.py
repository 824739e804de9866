"""Every profile kind against a hand-written formula."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.signal
from pydantic import TypeAdapter, ValidationError

from smartbrake.scenarios.profiles import PressureProfile, SpeedProfile, VoltageProfile

PRESSURE_PROFILE = TypeAdapter(PressureProfile)
VOLTAGE_PROFILE = TypeAdapter(VoltageProfile)
SPEED_PROFILE = TypeAdapter(SpeedProfile)
RPM = 2 * math.pi / 60


def test_constant() -> None:
    profile = SPEED_PROFILE.validate_python({"kind": "constant", "value": "400 rpm"})
    assert profile.evaluate(np.array([0.0, 1.0, 7.5])) == pytest.approx([400 * RPM] * 3)


def test_steps_are_a_zero_order_hold_with_the_new_value_at_the_step_time() -> None:
    profile = PRESSURE_PROFILE.validate_python(
        {"kind": "steps", "initial": "0.1 MPa", "steps": [["0.5 s", "0.2 MPa"], [1.5, 4e5]]}
    )
    t = np.array([0.0, 0.4999, 0.5, 1.0, 1.4999, 1.5, 10.0])
    assert profile.evaluate(t) == pytest.approx([1e5, 1e5, 2e5, 2e5, 2e5, 4e5, 4e5])


def test_steps_default_initial_is_zero() -> None:
    profile = VOLTAGE_PROFILE.validate_python({"kind": "steps", "steps": [[1, "8 V"]]})
    assert profile.evaluate(np.array([0.0, 1.0])) == pytest.approx([0.0, 8.0])


def test_ramp_holds_before_and_after() -> None:
    profile = PRESSURE_PROFILE.validate_python(
        {"kind": "ramp", "t_start": 1, "t_end": "3 s", "initial": 0, "final": "1 MPa"}
    )
    t = np.array([0.0, 1.0, 1.5, 2.0, 3.0, 4.0])
    assert profile.evaluate(t) == pytest.approx([0, 0, 0.25e6, 0.5e6, 1e6, 1e6])


def test_piecewise_linear() -> None:
    profile = PRESSURE_PROFILE.validate_python(
        {"kind": "piecewise_linear", "points": [[1, 0], [2, 1e5], [4, -1e5]]}
    )
    t = np.array([0.0, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0])
    assert profile.evaluate(t) == pytest.approx([0, 0, 0.5e5, 1e5, 0, -1e5, -1e5], abs=1e-9)


def test_sine() -> None:
    profile = PRESSURE_PROFILE.validate_python(
        {"kind": "sine", "offset": "0.5 MPa", "amplitude": "0.1 MPa", "frequency": "2 Hz", "phase": "90 deg"}
    )
    t = np.linspace(0, 1, 9)
    assert profile.evaluate(t) == pytest.approx(0.5e6 + 0.1e6 * np.cos(4 * math.pi * t))


def test_chirp_is_a_linear_sweep_with_the_documented_phase_outside_the_window_offset() -> None:
    f0, f1, t0, t1, phase = 1.0, 9.0, 0.5, 2.5, -math.pi / 2
    profile = PRESSURE_PROFILE.validate_python(
        {"kind": "chirp", "offset": 3e5, "amplitude": 1e5, "f0": f0, "f1": f1, "t0": t0, "t1": t1, "phase": "-90 deg"}
    )
    t = np.linspace(0, 3, 3001)
    tau = t - t0
    theta = 2 * math.pi * (f0 * tau + (f1 - f0) * tau**2 / (2 * (t1 - t0)))
    expected = np.where((t >= t0) & (t <= t1), 3e5 + 1e5 * np.cos(theta + phase), 3e5)
    assert profile.evaluate(t) == pytest.approx(expected, abs=1e-6)
    # and the same as scipy's linear chirp, a second implementation
    inside = (t >= t0) & (t <= t1)
    scipy_chirp = scipy.signal.chirp(tau[inside], f0, t1 - t0, f1, method="linear", phi=math.degrees(phase))
    assert profile.evaluate(t)[inside] == pytest.approx(3e5 + 1e5 * scipy_chirp, abs=1e-6)
    # instantaneous frequency f0 -> f1: d(theta)/dt / 2 pi at the two ends
    assert (theta[1001] - theta[1000]) / (2 * math.pi * 1e-3) == pytest.approx(f0 + (f1 - f0) * 0.5005 / 2, rel=1e-6)


def write_csv(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_csv_interpolates_linearly_and_holds_at_the_ends(tmp_path: Path) -> None:
    write_csv(tmp_path / "p.csv", "time,p_ref\n# comment\n0.5, 0.2\n1.5, 0.6\n2.0, 0.6\n")
    profile = PRESSURE_PROFILE.validate_python(
        {"kind": "csv", "path": "p.csv", "value_unit": "MPa"}, context={"base_dir": tmp_path}
    )
    t = np.array([0.0, 0.5, 1.0, 1.5, 3.0])
    assert profile.evaluate(t) == pytest.approx([0.2e6, 0.2e6, 0.4e6, 0.6e6, 0.6e6])


def test_csv_time_unit(tmp_path: Path) -> None:
    write_csv(tmp_path / "u.csv", "0, 7\n500, 9\n")
    profile = VOLTAGE_PROFILE.validate_python(
        {"kind": "csv", "path": "u.csv", "time_unit": "ms"}, context={"base_dir": tmp_path}
    )
    assert profile.evaluate(np.array([0.25, 1.0])) == pytest.approx([8.0, 9.0])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("0, 1\n0, 2\n", "strictly increasing"),
        ("0, 1, 2\n", "expected 2 columns"),
        ("t, v\n0, x\n", "not a number"),
        ("t, v\n", "no data rows"),
    ],
)
def test_bad_csv_files(tmp_path: Path, text: str, message: str) -> None:
    write_csv(tmp_path / "bad.csv", text)
    with pytest.raises(ValidationError, match=message):
        PRESSURE_PROFILE.validate_python({"kind": "csv", "path": "bad.csv"}, context={"base_dir": tmp_path})


def test_csv_value_unit_of_the_wrong_dimension(tmp_path: Path) -> None:
    write_csv(tmp_path / "p.csv", "0, 1\n")
    with pytest.raises(ValidationError, match="not a pressure"):
        PRESSURE_PROFILE.validate_python(
            {"kind": "csv", "path": "p.csv", "value_unit": "V"}, context={"base_dir": tmp_path}
        )


@pytest.mark.parametrize(
    "profile",
    [
        {"kind": "steps", "steps": [[1, 0], [1, 1]]},
        {"kind": "ramp", "t_start": 2, "t_end": 1, "initial": 0, "final": 1},
        {"kind": "chirp", "amplitude": 1, "f0": 1, "f1": 2, "t0": 3, "t1": 1},
        {"kind": "sine", "amplitude": 1, "frequency": 0},
        {"kind": "steps", "steps": [[-1, 0]]},
    ],
)
def test_impossible_profiles_are_rejected(profile: dict[str, object]) -> None:
    with pytest.raises(ValidationError):
        PRESSURE_PROFILE.validate_python(profile)


def test_extremes_bound_the_evaluated_profile() -> None:
    profiles = [
        {"kind": "steps", "initial": 1, "steps": [[1, 5], [2, -3]]},
        {"kind": "sine", "offset": 2, "amplitude": -4, "frequency": 3},
        {"kind": "chirp", "offset": 2, "amplitude": 4, "f0": 1, "f1": 30, "t1": 5},
        {"kind": "piecewise_linear", "points": [[0, 1], [1, 9], [2, 0]]},
    ]
    t = np.linspace(0, 6, 60001)
    for raw in profiles:
        profile = VOLTAGE_PROFILE.validate_python(raw)
        values = [value for _, value in profile.extremes()]
        evaluated = profile.evaluate(t)
        assert min(values) - 1e-9 <= evaluated.min() and evaluated.max() <= max(values) + 1e-9
