"""HydraulicBrake.brake_torque as the calipers' friction torque of p_c, by hand."""

from __future__ import annotations

import pytest

from fmu_harness import Instance, cs_run


@pytest.mark.parametrize("calipers, mu, area, radius", [(1, 0.4, 1.1083e-3, 0.15), (4, 0.35, 8.0e-3, 0.5)])
def test_brake_torque_is_calipers_times_two_faces_mu_area_radius_p_c(plant_fmu, calipers, mu, area, radius):
    with Instance(plant_fmu, "CS") as inst:
        inst.initialize(calipers=calipers, friction_coefficient=mu, piston_area=area, effective_radius=radius)
        r = cs_run(inst, 0.5, 1e-3, ["p_c", "brake_torque", "torque_gain"], [(0.0, {"u_v": 9.0})])
        vr = inst.vrs
        d = inst.fmu.getDirectionalDerivative([vr["brake_torque"][0]], [vr["p_c"][0]], [1.0])[0]
    gain = calipers * 2 * mu * area * radius
    assert r["p_c"][-1] > 0.5e6
    assert r["brake_torque"][-1] == pytest.approx(gain * r["p_c"][-1], rel=1e-12)
    assert r["torque_gain"][-1] == pytest.approx(gain, rel=1e-12)
    assert d == pytest.approx(gain, rel=1e-12)


def test_the_rig_default_maps_0p15_mpa_to_20_nm(plant_fmu):
    """The paper: +-0.15 MPa of caliper pressure disturbance is +-20 N m of shaft torque."""
    with Instance(plant_fmu, "CS") as inst:
        inst.initialize()
        assert inst.get("torque_gain")[0] * 0.15e6 == pytest.approx(20.0, rel=5e-3)  # 1.33e-4 N m/Pa, as before
