"""The disc disturbance w2 against its closed form, over many revolutions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmu_harness import Instance, cs_run


@pytest.mark.parametrize("order, modulation", [(1.0, 0.0), (1.05, 0.0), (0.95, 0.3), (2.5, 0.5)])
def test_w2_is_the_closed_form_over_many_revolutions(plant_fmu, order: float, modulation: float) -> None:
    """w2 = A (1 + m sin(theta - pad)) sin(n theta + phi) with theta = omega t, continuous
    across revolutions for any order (a wrapped shaft angle would jump for non-integer n)."""
    omega, amplitude, phase, pad = 400 * 2 * math.pi / 60, 1.5e5, 0.4, 0.7
    with Instance(plant_fmu, "CS") as inst:
        inst.initialize(w2_amplitude=amplitude, w2_order=order, w2_modulation=modulation,
                        w2_phase=phase, w2_pad_angle=pad, shaft_speed=omega)
        r = cs_run(inst, 3.0, 1e-3, ["w2"])  # 20 revolutions
    theta = omega * r["time"]
    expected = amplitude * (1 + modulation * np.sin(theta - pad)) * np.sin(order * theta + phase)
    np.testing.assert_allclose(r["w2"], expected, rtol=0, atol=1e-6 * amplitude)
