"""The rig-fit parameter set reproduces the rig's step responses (paper III.A)."""

from __future__ import annotations

import numpy as np
import pytest

from fmu_harness import MPa, Instance, cs_run
from smartbrake.errors import InputError
from smartbrake.fmu_src.parameter_sets import load_parameter_set, parameter_set_names


SETTLE = 1.0  # s: a u_v set before initialisation acts one dead time after the start


def _step(fmu, params, u0, u1):
    """At rest under u0 (settled for SETTLE), the step to u1 at 0.1 s; time from the settled point.
    Without the pressure bounds, so an undershoot below 0 MPa would show."""
    p0 = 0.35 * MPa * (u0 - 7.0)
    with Instance(fmu, "CS") as inst:
        inst.initialize(**{"pressure_bounds": False, **params}, u_v=u0, p_c_start=p0, p_o_start=p0)
        r = cs_run(inst, SETTLE + 0.8, 1e-3, ["p_c", "p_o"], [(SETTLE + 0.1, {"u_v": u1})])
    keep = r["time"] >= SETTLE - 1e-9
    r = {name: values[keep] for name, values in r.items()}
    r["time"] = r["time"] - SETTLE
    return r


def _rise_time(t, y, y0, y1):
    z = (y - y0) / (y1 - y0)
    return float(np.interp(0.9, z[: np.argmax(z >= 0.9) + 1], t[: np.argmax(z >= 0.9) + 1])
                 - np.interp(0.1, z[: np.argmax(z >= 0.1) + 1], t[: np.argmax(z >= 0.1) + 1]))


def test_loader_returns_typed_values():
    s = load_parameter_set("rig-fit")
    assert "description" not in s
    assert s["valve_order"] == 2 and isinstance(s["valve_order"], int)
    assert s["dead_time_asymmetric"] is True
    assert 0.01 <= s["dead_time"] <= 0.02 and 0.01 <= s["dead_time_fall"] <= 0.02
    assert "rig-fit" in parameter_set_names()


def test_unknown_set_names_itself():
    with pytest.raises(InputError, match="no-such-set"):
        load_parameter_set("no-such-set")


def test_rig_fit_rising_9v_step(plant_fmu):
    r = _step(plant_fmu, load_parameter_set("rig-fit"), 7.0, 9.0)
    t, p_o = r["time"], r["p_o"]
    overshoot = (p_o.max() - 0.7 * MPa) / MPa
    rise = _rise_time(t, p_o, 0.0, 0.7 * MPa)
    assert overshoot == pytest.approx(0.04, abs=0.01)
    assert rise == pytest.approx(0.05, abs=0.01)
    # the dead time: nothing moves for 20 ms
    assert np.all(p_o[(t >= 0.1) & (t < 0.12 - 1e-9)] == 0.0)
    # settles (2 %) within the paper's 0.2-0.3 s after the command
    outside = t[np.abs(p_o / (0.7 * MPa) - 1) > 0.02]
    assert 0.2 <= outside[-1] - 0.1 <= 0.3
    # the paper's first-order model has no overshoot: the set is what adds it
    plain = _step(plant_fmu, {}, 7.0, 9.0)
    assert plain["p_o"].max() <= 0.7 * MPa * (1 + 1e-9)


@pytest.mark.parametrize("u0", [8.0, 9.0, 10.0])
def test_rig_fit_falling_steps_do_not_overshoot(plant_fmu, u0):
    r = _step(plant_fmu, load_parameter_set("rig-fit"), u0, 7.0)
    t = r["time"]
    for name in ("p_o", "p_c"):
        assert r[name].min() >= -1e-6 * MPa, name  # never below the final 0 MPa
        assert np.all(np.diff(r[name][t >= 0.1]) <= 1e-3), name  # monotone fall
    # the shorter falling dead time: p_o moves after 10 ms already
    assert r["p_o"][np.searchsorted(t, 0.1125)] < 0.35 * MPa * (u0 - 7.0) * (1 - 1e-4)
    outside = t[np.abs(r["p_o"]) > 0.02 * 0.35 * MPa * (u0 - 7.0)]
    assert outside[-1] - 0.1 == pytest.approx(0.2, abs=0.05)


def test_second_order_valve_without_the_fall_damping_would_undershoot(plant_fmu):
    """valve_zeta_fall is what removes the undershoot (so the falling test can fail)."""
    s = {**load_parameter_set("rig-fit"), "valve_zeta_fall": load_parameter_set("rig-fit")["valve_zeta"]}
    r = _step(plant_fmu, s, 9.0, 7.0)
    assert r["p_o"].min() < -0.02 * MPa
