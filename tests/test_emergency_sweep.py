"""The smart brake's uncertainty sweep: the points, the perturbation, and a run on Dask."""

from __future__ import annotations

import pytest

from smartbrake.scenarios import emergency, emergency_sweep

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")


def test_points_are_the_centre_and_every_corner():
    points = emergency_sweep.sweep_points()
    assert len(points) == 1 + 2 ** 3 and points[0] == {"friction": 0.0, "stiffness": 0.0, "rotor_inertia": 0.0}
    assert {tuple(p.values()) for p in points[1:]} == {(f, k, j) for f in (-0.3, 0.3) for k in (-0.2, 0.2)
                                                      for j in (-0.1, 0.1)}


def test_interior_points_are_inside_the_box_and_reproducible():
    points = emergency_sweep.interior_points(20, seed=3)
    assert points == emergency_sweep.interior_points(20, seed=3) != emergency_sweep.interior_points(20, seed=4)
    for name, spread, _, _ in emergency_sweep.AXES:
        values = [p[name] for p in points]
        assert max(abs(v) for v in values) <= spread and max(values) - min(values) > spread  # spread over the box


def test_perturbed_scales_the_right_parameters_only():
    nominal = emergency.turbines()["nrel-5mw"]
    t = emergency_sweep.perturbed(nominal, {"friction": 0.3, "stiffness": -0.2, "rotor_inertia": 0.1})
    assert t.brake["friction_coefficient"] == pytest.approx(0.4 * 1.3)
    assert t.drivetrain["lss_stiffness"] == pytest.approx(867637000.0 * 0.8)
    assert t.drivetrain["rotor_inertia"] == pytest.approx(38759236.0 * 1.1)
    assert t.drivetrain["hss_inertia"] == nominal.drivetrain["hss_inertia"]
    assert t.torque_gain == pytest.approx(1.3 * nominal.torque_gain)


def test_sweep_on_dask_equals_the_runs_in_process(fmu_build):
    """Two points on a one-worker local cluster: the same figures as running them here."""
    fmus = {k: fmu_build(k) for k in ("Drivetrain", "HydraulicBrake", "BrakeController", "BrakeSupervisor")}
    points = [{"friction": 0.3, "stiffness": 0.2, "rotor_inertia": -0.1}, {"friction": -0.3, "stiffness": -0.2,
                                                                            "rotor_inertia": 0.1}]
    results = emergency_sweep.run_sweep(fmus, workers=1, points=points)
    assert [r.deviations for r in results] == points
    here = emergency_sweep.run_point(fmus, "nrel-5mw", points[1])
    assert results[1].metrics == here.metrics
    # more friction stops sooner; the design is the nominal one at both points
    assert results[0].metrics["full"].stopping_time < results[1].metrics["full"].stopping_time
    held = emergency_sweep.goals_held(results)
    assert len(held) == 3
    # the nominal design holds the goals at two of the corners where the square-root landing alone did not
    assert all(ok for _, ok in held), held


def test_without_the_shaped_last_half_period_the_residual_goal_fails(fmu_build):
    """shaper_ratio 1 (no step down): the disc sticks with the shaft twisted by the landing
    torque, and the ringing after standstill is far above 25 % of the soft brake's."""
    fmus = {k: fmu_build(k) for k in ("Drivetrain", "HydraulicBrake", "BrakeController", "BrakeSupervisor")}
    nominal = emergency.turbines()["nrel-5mw"]
    turbine = emergency_sweep.perturbed(nominal, {"friction": -0.3, "stiffness": 0.2, "rotor_inertia": 0.1})
    soft = emergency.metrics(emergency.run(fmus, turbine, "soft", nominal), turbine)
    shaped = emergency.metrics(emergency.run(fmus, turbine, "smart", nominal), turbine)
    unshaped = emergency.metrics(emergency.run(fmus, turbine, "smart", nominal, {"shaper_ratio": 1.0}), turbine)
    assert shaped.residual_over_nominal <= 0.25 * soft.residual_over_nominal
    assert unshaped.residual_over_nominal > 0.5 * soft.residual_over_nominal
