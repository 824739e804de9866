"""HydraulicBrake's Co-Simulation step against truths computed another way.

* The exact path (first-order valve): valve staircases with the dead time on and off the
  communication grid, the brake-disc disturbance w2 with pad modulation, the shaft speed
  changing every step. Truth: the paper's equations integrated by scipy's DOP853 at
  rtol 1e-13 (w2 in its product form, the dead time as exact switching instants), and the
  matrix-exponential step response. The brief's bound is 1e-9 MPa.
* The RK4 path (second-order valve): rising steps against expm of the 4-state system.
* The physical pressure bounds (issue 11 defect 7): the defect's case u_v = 7 V, 10 rad/s,
  against a hybrid DOP853 solution that holds p_c at the tank pressure while it would fall.
* The initial condition: a u_v set before initialisation acts one dead time after the start.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from fmpy.fmi1 import FMICallException

from fmu_harness import MPa, Instance, Linear, cs_run

H = 1e-3  # s, communication step
K_PC, K_PO, K_DC, U_ZERO = 40.0, 70.0, 0.35e6, 7.0  # the paper's set (III.D)


def _w2(theta: np.ndarray | float, a: float, n: float, phi: float, mod: float, pad: float):
    return a * (1 + mod * np.sin(theta - pad)) * np.sin(n * theta + phi)


def _truth(times: np.ndarray, commands: list[tuple[float, float]], speeds: np.ndarray, dead: float,
           w2: dict[str, float], floor: float | None = None) -> np.ndarray:
    """[p_c, p_o] at the communication points ``times`` by DOP853 on the paper's equations.

    ``commands``: (time set, u_v); each acts ``dead`` later. ``speeds[k]``: the shaft speed held
    over step k. With ``floor``, p_c is held there while its rate points below it (hybrid)."""
    acts = sorted((t + dead, max(min(u, 10.0), 0.0) - U_ZERO) for t, u in commands)

    def u_at(t: float) -> float:
        u = 0.0
        for ta, ua in acts:
            if ta <= t:
                u = max(ua, 0.0)
        return u

    def rhs(t, y, u, held):
        p_c, p_o, theta = y
        dp_c = 0.0 if held else K_PC * (p_o + _w2(theta, **w2) - p_c)
        dp_o = K_PO * (K_DC * u - p_o) + K_PC * (p_c - p_o)
        return [dp_c, dp_o, omega]

    y = np.array([0.0, 0.0, 0.0])
    out = [y[:2].copy()]
    held = False
    for k in range(len(times) - 1):
        omega = float(speeds[k])
        t0, t1 = times[k], times[k + 1]
        cuts = sorted({t0, t1, *(ta for ta, _ in acts if t0 < ta < t1)})
        for a, b in itertools.pairwise(cuts):
            u = u_at(0.5 * (a + b))
            t = a
            while t < b:
                events = []
                if floor is not None and not held:
                    def hit(t, y, u, held):
                        return y[0] - floor
                    hit.terminal, hit.direction = True, -1
                    events = [hit]
                elif floor is not None and held:
                    def release(t, y, u, held):
                        return y[1] + _w2(y[2], **w2) - y[0]
                    release.terminal, release.direction = True, 1
                    events = [release]
                sol = scipy.integrate.solve_ivp(rhs, (t, b), y, method="DOP853", rtol=1e-13, atol=1e-9,
                                                args=(u, held), events=events or None)
                y = sol.y[:, -1].copy()
                if sol.status == 1:  # an event: switch between free and held
                    held = not held
                    if held:
                        y[0] = floor
                    t = sol.t[-1]
                else:
                    t = b
        out.append(y[:2].copy())
    return np.array(out)


def _run(plant_fmu, t_end: float, commands: list[tuple[float, float]], speeds: np.ndarray | None = None,
         **params) -> dict[str, np.ndarray]:
    n = round(t_end / H)
    speeds = np.zeros(n) if speeds is None else speeds
    schedule = [(t, {"u_v": u}) for t, u in commands]
    schedule += [(k * H, {"shaft_speed": float(speeds[k])}) for k in range(n)]
    with Instance(plant_fmu, "CS") as inst:
        inst.initialize(**params)
        return cs_run(inst, t_end, H, ["p_c", "p_o", "w2", "u_eff"], schedule)


STAIRCASE = [(0.05, 9.0), (0.3, 8.0), (0.55, 10.0), (0.8, 7.5), (1.1, 6.0), (1.3, 9.5)]
W2 = {"a": 1.5e5, "n": 1.0, "phi": 0.0, "mod": 0.0, "pad": 0.0}
W2_MOD = {"a": 1.5e5, "n": 2.5, "phi": 0.4, "mod": 0.5, "pad": 0.7}


def _w2_params(w2: dict[str, float]) -> dict[str, float]:
    return {"w2_amplitude": w2["a"], "w2_order": w2["n"], "w2_phase": w2["phi"], "w2_modulation": w2["mod"],
            "w2_pad_angle": w2["pad"]}


@pytest.mark.parametrize("dead", [0.02, 0.0125])  # on the grid (a 1-ulp breakpoint), and mid-step
@pytest.mark.parametrize("w2, speed", [(W2, 0.0), (W2, 400 * 2 * math.pi / 60), (W2_MOD, 300 * 2 * math.pi / 60),
                                       (W2_MOD, "ramp")])
def test_exact_step_matches_the_paper_equations(plant_fmu, dead, w2, speed):
    t_end = 1.5
    n = round(t_end / H)
    speeds = np.linspace(0.0, 42.0, n) if speed == "ramp" else np.full(n, float(speed))
    r = _run(plant_fmu, t_end, STAIRCASE, speeds, dead_time=dead, pressure_bounds=False, **_w2_params(w2))
    ref = _truth(r["time"], STAIRCASE, speeds, dead, w2)
    err = max(np.max(np.abs(r["p_c"] - ref[:, 0])), np.max(np.abs(r["p_o"] - ref[:, 1]))) / MPa
    print(f"\nexact CS, dead time {dead} s, speed {speed}: max |p - truth| = {err:.2e} MPa")
    assert err <= 1e-9


@pytest.mark.parametrize("u1", [8.0, 9.0, 10.0])
def test_exact_step_matches_the_matrix_exponential(plant_fmu, u1):
    r = _run(plant_fmu, 0.6, [(0.1, u1)])
    ref = Linear().step_response(r["time"], 0.0, u1 - U_ZERO, 0.1, 0.02)
    err = max(np.max(np.abs(r["p_c"] - ref[:, 0])), np.max(np.abs(r["p_o"] - ref[:, 1]))) / MPa
    print(f"\nstep 7 -> {u1} V: max |p - expm| = {err:.2e} MPa")
    assert err <= 1e-9


def test_rk4_path_second_order_valve_matches_the_matrix_exponential(plant_fmu):
    """valve_order = 2 stays on RK4; on a rising step it is linear in [p_c, p_o, vp, vr]."""
    omega, zeta, u1, t_step, dead = 44.37, 0.3876, 9.0, 0.1, 0.02
    r = _run(plant_fmu, 0.8, [(t_step, u1)], valve_order=2, valve_omega=omega, valve_zeta=zeta)
    A = np.array([[-K_PC, K_PC, 0, 0], [K_PC, -K_PC - K_PO, K_PO, 0], [0, 0, 0, 1],
                  [0, 0, -omega ** 2, -2 * zeta * omega]])
    M = np.zeros((5, 5))
    M[:4, :4] = A
    M[3, 4] = omega ** 2 * K_DC * (u1 - U_ZERO)
    ref = np.zeros((len(r["time"]), 2))
    for i, t in enumerate(r["time"]):
        if t > t_step + dead:
            ref[i] = (scipy.linalg.expm(M * (t - t_step - dead)) @ np.array([0, 0, 0, 0, 1.0]))[:2]
    err = max(np.max(np.abs(r["p_c"] - ref[:, 0])), np.max(np.abs(r["p_o"] - ref[:, 1]))) / MPa
    print(f"\nRK4 path, second-order valve: max |p - expm| = {err:.2e} MPa")
    assert err <= 1e-8


# ---------------------------------------------------------------- physical pressure bounds

def test_the_defect_case_leaves_physics_only_without_bounds(plant_fmu):
    """u_v = 7 V and 10 rad/s: the unbounded linear model sends p_c to about -0.21 MPa
    (issue 11, defect 7); with the bounds (the default) no pressure is below the tank's."""
    params = {"u_v": 7.0, "shaft_speed": 10.0}
    t_end = 3.0
    free = _run(plant_fmu, t_end, [], np.full(3000, 10.0), pressure_bounds=False, **params)
    bounded = _run(plant_fmu, t_end, [], np.full(3000, 10.0), **params)
    assert free["p_c"].min() / MPa == pytest.approx(-0.21, abs=0.01)
    assert bounded["p_c"].min() >= 0.0 and bounded["p_o"].min() >= 0.0
    assert np.any(bounded["p_c"] > 0.01 * MPa)  # ... and the disturbance still moves it up


def test_bounded_pressures_match_a_hybrid_solution(plant_fmu):
    t_end = 2.0
    speeds = np.full(int(t_end / H), 10.0)
    commands = [(0.5, 8.0), (1.2, 7.0)]
    r = _run(plant_fmu, t_end, commands, speeds)
    ref = _truth(r["time"], commands, speeds, 0.02, W2, floor=0.0)
    err = max(np.max(np.abs(r["p_c"] - ref[:, 0])), np.max(np.abs(r["p_o"] - ref[:, 1]))) / MPa
    print(f"\nbounds: max |p - hybrid truth| = {err:.2e} MPa")
    assert r["p_c"].min() >= 0.0
    assert np.sum(r["p_c"] == 0.0) > 100  # the bound did act
    assert err <= 1e-6


def test_a_cavitation_limit_lets_the_caliper_below_the_tank(plant_fmu):
    floor = -0.05 * MPa
    r = _run(plant_fmu, 3.0, [], np.full(3000, 10.0), p_c_min=floor)
    assert r["p_c"].min() == pytest.approx(floor, abs=1e-9 * MPa)
    assert r["p_o"].min() >= 0.0


def test_bounds_that_never_act_leave_the_linear_model_bit_for_bit(plant_fmu):
    """Pressures that stay positive: the bounded model is the paper's linear one exactly."""
    speeds = np.full(1500, 400 * 2 * math.pi / 60)
    params = dict(p_c_start=0.35 * MPa, p_o_start=0.35 * MPa, **_w2_params(W2))
    bounded = _run(plant_fmu, 1.5, STAIRCASE[:3], speeds, **params)
    free = _run(plant_fmu, 1.5, STAIRCASE[:3], speeds, pressure_bounds=False, **params)
    assert bounded["p_c"].min() > 0.0
    np.testing.assert_array_equal(bounded["p_c"], free["p_c"])
    np.testing.assert_array_equal(bounded["p_o"], free["p_o"])


def test_start_below_a_bound_is_refused(plant_fmu):
    with Instance(plant_fmu, "CS") as inst:
        inst.fmu.setupExperiment(startTime=0.0)
        inst.set(p_c_start=-1e4)
        inst.fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            inst.fmu.exitInitializationMode()
        assert any("p_c_start" in e and "below its bound" in e for e in inst.log.errors())


# ---------------------------------------------------------------- the initial condition

@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_a_command_set_before_initialisation_acts_one_dead_time_after_the_start(plant_fmu, kind):
    """The history before the start is the valve's zero: u_v = 9 V set before initialisation
    is a step at the start that acts 20 ms later."""
    from fmpy import simulate_fmu

    t_end = 0.5
    if kind == "CS":
        r = _run(plant_fmu, t_end, [], u_v=9.0)
        assert np.all(r["u_eff"][r["time"] < 0.02 - 1e-9] == 0.0)
        assert np.all(r["u_eff"][r["time"] >= 0.02] == 2.0)
    else:
        r = simulate_fmu(str(plant_fmu), fmi_type="ModelExchange", stop_time=t_end, output_interval=H,
                         start_values={"u_v": 9.0}, output=["p_c", "p_o"], relative_tolerance=1e-10)
    ref = Linear().step_response(r["time"], 0.0, 2.0, 0.0, 0.02)
    err = max(np.max(np.abs(r["p_c"] - ref[:, 0])), np.max(np.abs(r["p_o"] - ref[:, 1]))) / MPa
    assert err <= (1e-9 if kind == "CS" else 1e-5)
