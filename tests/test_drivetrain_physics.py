"""Drivetrain against independent truth: the analytic two-mass torsional frequency, the
energy balance, and stick/slip computed by hand (Coulomb friction on a free disc).

Nothing here reuses the FMU's C code: every reference is a closed-form expression of the
parameters in the variable table."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_harness import Instance, cs_run

NREL = dict(rotor_inertia=38759236.0, hss_inertia=534.116, gear_ratio=97.0, lss_stiffness=867637000.0,
            lss_damping=6215000.0)
RATED_ROTOR = 12.1 * 2 * math.pi / 60  # rad/s
RATED_GEN_TORQUE = 43093.55  # N.m, NREL 5-MW rated generator torque (ServoDyn / DISCON)
OUT = ["rotor_angle", "rotor_speed", "disc_angle", "disc_speed", "lss_torque", "shaft_twist",
       "disc_energy", "damping_energy", "friction_torque", "slip_state", "disc_temperature", "disc_power"]


@pytest.fixture(scope="module")
def drivetrain_fmu(fmu_build):
    return fmu_build("Drivetrain")


def _crossing_times(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Upward zero crossings of y, linearly interpolated."""
    k = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    return t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])


@pytest.mark.parametrize("damping", [0.0, NREL["lss_damping"]])
def test_free_torsional_frequency_is_the_two_mass_formula(drivetrain_fmu, damping):
    """A twisted shaft let go with no torque on it rings at
    omega_d = sqrt(k / J_eq - (c / (2 J_eq))^2), J_eq = J_r J_g N^2 / (J_r + J_g N^2)."""
    p = dict(NREL, lss_damping=damping)
    j_r, j_g = p["rotor_inertia"], p["hss_inertia"] * p["gear_ratio"] ** 2
    j_eq = j_r * j_g / (j_r + j_g)
    omega_d = math.sqrt(p["lss_stiffness"] / j_eq - (damping / (2 * j_eq)) ** 2)
    with Instance(drivetrain_fmu, "CS") as inst:
        # twisted by the quasi-static torque of a 4 MN.m aero torque, then released
        inst.initialize(**p, aero_torque=4.0e6)
        inst.set(aero_torque=0.0)
        r = cs_run(inst, 3.0, 1e-3, ["lss_torque", "slip_state"])
    assert np.all(r["slip_state"] == 1)  # the disc spins freely throughout
    # the twist rate's mean part decays with c; the shaft torque oscillates about zero
    crossings = _crossing_times(r["time"], r["lss_torque"])
    period = np.mean(np.diff(crossings))
    assert 2 * math.pi / period == pytest.approx(omega_d, rel=2e-5)
    assert omega_d / (2 * math.pi) == pytest.approx(2.22, abs=0.01)  # the NREL 5-MW drivetrain mode, Hz


def test_stuck_disc_makes_the_rotor_ring_clamped(drivetrain_fmu):
    """With the disc held by static friction the rotor rings on the shaft alone:
    omega = sqrt(k / J_r) (no damping), far below the free-free mode."""
    p = dict(NREL, lss_damping=0.0, rotor_speed_start=0.0)
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**p, brake_torque=1e6)  # a disc at rest under a brake that holds it
        inst.set(aero_torque=2.0e6)
        r = cs_run(inst, 4.0, 1e-3, ["lss_torque", "slip_state", "disc_speed"])
    assert np.all(r["slip_state"] == 0) and np.all(r["disc_speed"] == 0.0)
    period = np.mean(np.diff(_crossing_times(r["time"], r["lss_torque"] - 2.0e6)))
    assert 2 * math.pi / period == pytest.approx(math.sqrt(p["lss_stiffness"] / p["rotor_inertia"]), rel=2e-5)
    # a step of aero torque on a clamped undamped shaft peaks at twice the step
    assert np.max(r["lss_torque"]) == pytest.approx(4.0e6, rel=1e-4)


def _kinetic_and_spring(p: dict, r: dict[str, np.ndarray]) -> np.ndarray:
    return (0.5 * p["rotor_inertia"] * r["rotor_speed"] ** 2 + 0.5 * p["hss_inertia"] * r["disc_speed"] ** 2
            + 0.5 * p["lss_stiffness"] * r["shaft_twist"] ** 2)


def test_energy_balance_through_a_full_stop(drivetrain_fmu):
    """From rated speed, no aero or generator torque, the full NREL brake: the drop in kinetic
    and spring energy equals the disc's friction energy plus the damper's loss, to 1e-10 of
    the initial energy (the exact step: 2e-13), through the stop, the stick and the ringing
    afterwards."""
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**NREL, rotor_speed_start=RATED_ROTOR, start_in_equilibrium=False, brake_torque=28116.2)
        r = cs_run(inst, 30.0, 1e-2, OUT)
    stored = _kinetic_and_spring(NREL, r)
    e0 = stored[0]
    balance = stored + r["disc_energy"] + r["damping_energy"] - e0
    assert np.max(np.abs(balance)) <= 1e-10 * e0
    assert r["slip_state"][-1] == 0  # it stopped and sticks
    assert r["disc_energy"][-1] > 0.95 * e0  # most of it went into the disc
    assert r["damping_energy"][-1] > 0.0


def test_energy_balance_with_fading_friction(drivetrain_fmu):
    """The same balance with a friction coefficient that falls with temperature and slip speed
    (the RK4 path of the Co-Simulation step)."""
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**NREL, rotor_speed_start=RATED_ROTOR, start_in_equilibrium=False, brake_torque=28116.2,
                        mu_temperature_coefficient=-1e-3, mu_speed_coefficient=-1e-3)
        r = cs_run(inst, 40.0, 1e-2, OUT)
    stored = _kinetic_and_spring(NREL, r)
    balance = stored + r["disc_energy"] + r["damping_energy"] - stored[0]
    assert np.max(np.abs(balance)) <= 1e-6 * stored[0]
    assert r["slip_state"][-1] == 0


# ---------------------------------------------------------------- stick/slip by hand

J_DISC = 2.0  # kg.m2
W0 = 30.0  # rad/s
T_B = 12.0  # N.m, kinetic brake torque
RATIO = 1.5  # static over kinetic
FREE_DISC = dict(rotor_inertia=1.0, hss_inertia=J_DISC, gear_ratio=1.0, lss_stiffness=0.0, lss_damping=0.0,
                 rotor_speed_start=W0, start_in_equilibrium=False, static_friction_ratio=RATIO)
T_STOP = J_DISC * W0 / T_B  # 5 s: decelerates at T_B / J
ANGLE_STOP = J_DISC * W0 ** 2 / (2 * T_B)  # 75 rad
T_PUSH_1, T_PUSH_2 = 6.0, 8.0  # generator torque 16 N.m (held: < 18) at 6 s, 20 N.m (slips back) at 8 s


def _hand_disc_speed(t: np.ndarray) -> np.ndarray:
    """Decelerate to the stop, hold 16 N.m, then slip backwards under 20 - 12 = 8 N.m."""
    w = np.where(t < T_STOP, W0 - T_B / J_DISC * t, 0.0)
    return np.where(t > T_PUSH_2, -(20.0 - T_B) / J_DISC * (t - T_PUSH_2), w)


def test_stick_slip_of_a_free_disc_in_co_simulation(drivetrain_fmu):
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**FREE_DISC, brake_torque=T_B)
        # a communication step of 0.3 s: the stop at 5 s falls inside a step
        r = cs_run(inst, 9.9, 0.3, OUT + ["stick_slip_events"],
                   [(T_PUSH_1, {"generator_torque": 16.0}), (T_PUSH_2, {"generator_torque": 20.0})])
    t = r["time"]
    push_2 = t[t >= T_PUSH_2 - 1e-12][0]  # the schedule acts at the first point at or after 8 s
    expected = np.where(t < T_STOP, W0 - T_B / J_DISC * t, 0.0)
    expected = np.where(t > push_2, -(20.0 - T_B) / J_DISC * (t - push_2), expected)
    np.testing.assert_allclose(r["disc_speed"], expected, atol=1e-10)  # the exact step: 1.2e-12
    stuck = (t > T_STOP) & (t < push_2)
    np.testing.assert_allclose(r["disc_angle"][(t > T_STOP) & (t <= push_2)], ANGLE_STOP, rtol=1e-10)
    assert np.all(r["slip_state"][stuck] == 0)
    assert np.all(r["slip_state"][t >= push_2] == -1)  # 20 N.m > 1.5 x 12 N.m breaks it loose at once
    # while stuck the pads hold the generator torque: 0 first, then -16 N.m (opposing it)
    held = r["friction_torque"][stuck]
    assert set(np.round(held, 9)) == {0.0, -16.0}
    assert r["stick_slip_events"][-1] == 2
    # all the kinetic energy went into the disc
    assert r["disc_energy"][stuck][0] == pytest.approx(0.5 * J_DISC * W0 ** 2, rel=1e-10)


def test_stick_slip_of_a_free_disc_in_model_exchange(drivetrain_fmu):
    """CVode with the FMU's event indicators: the stop is a state event, located exactly."""
    inputs = np.array([(0.0, 0.0, T_B), (T_PUSH_1, 0.0, T_B), (T_PUSH_1, 16.0, T_B), (T_PUSH_2, 16.0, T_B),
                       (T_PUSH_2, 20.0, T_B), (10.0, 20.0, T_B)],
                      dtype=[("time", float), ("generator_torque", float), ("brake_torque", float)])
    r = simulate_fmu(str(drivetrain_fmu), fmi_type="ModelExchange", stop_time=10.0, output_interval=0.05,
                     start_values=FREE_DISC, input=inputs, output=["disc_speed", "disc_angle", "slip_state"],
                     record_events=True)
    t = r["time"]
    np.testing.assert_allclose(r["disc_speed"], _hand_disc_speed(t), atol=1e-6)
    stuck = (t > T_STOP + 1e-6) & (t < T_PUSH_2)
    np.testing.assert_allclose(r["disc_angle"][stuck], ANGLE_STOP, rtol=1e-7)
    assert np.all(r["slip_state"][stuck] == 0)
    # the stop is an event of its own, at 5 s
    first_stuck = t[np.nonzero(r["slip_state"] == 0)[0][0]]
    assert first_stuck == pytest.approx(T_STOP, abs=1e-7)
