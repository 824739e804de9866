"""Drivetrain's exact Co-Simulation step against independent truth.

With a constant friction coefficient the Co-Simulation step is the exact solution of the
linear drivetrain between stick/slip events (matrix exponentials in C, events located on the
exact solution). The truth here is the same equations written again in Python, from the
model's documentation rather than its C code, integrated by scipy: ``solve_ivp`` (DOP853 at
rtol 1e-13, the stop and the break-away as terminal events) and ``scipy.linalg.expm``."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from fmu_harness import Instance, cs_run

NREL = dict(rotor_inertia=38759236.0, hss_inertia=534.116, gear_ratio=97.0, lss_stiffness=867637000.0,
            lss_damping=6215000.0, disc_heat_capacity=115000.0, disc_cooling=50.0, ambient_temperature=293.15,
            static_friction_ratio=1.2, speed_hold_gain=0.0, rotor_speed_start=1.2671090369478832)
STATES = ["rotor_angle", "rotor_speed", "disc_angle", "disc_speed", "disc_energy", "damping_energy",
          "disc_temperature"]
OUT = [*STATES, "slip_state", "lss_torque"]


@pytest.fixture(scope="module")
def drivetrain_fmu(fmu_build):
    return fmu_build("Drivetrain")


@dataclass
class Reference:
    """The drivetrain of the model's documentation (fmu_src/Drivetrain/model.c's header) with
    a constant friction coefficient, inputs held constant."""

    p: dict[str, float]
    aero: float
    gen: float
    brake: float

    def rhs(self, t: float, y: np.ndarray, slip: int) -> np.ndarray:
        p = self.p
        th_r, w_r, th_g, w_g, _, _, temp = y
        n = p["gear_ratio"]
        twist_rate = w_r - w_g / n
        t_lss = p["lss_stiffness"] * (th_r - th_g / n) + p["lss_damping"] * twist_rate
        t_f = slip * self.brake
        power = t_f * w_g
        dw_r = (self.aero + p["speed_hold_gain"] * (p["rotor_speed_start"] - w_r) - t_lss) / p["rotor_inertia"]
        dw_g = (t_lss / n - self.gen - t_f) / p["hss_inertia"] if slip else 0.0
        d_temp = (power - p["disc_cooling"] * (temp - p["ambient_temperature"])) / p["disc_heat_capacity"]
        return np.array([w_r, dw_r, w_g, dw_g, power, p["lss_damping"] * twist_rate ** 2, d_temp])

    def hold(self, y: np.ndarray) -> float:
        n = self.p["gear_ratio"]
        t_lss = self.p["lss_stiffness"] * (y[0] - y[2] / n) + self.p["lss_damping"] * (y[1] - y[3] / n)
        return t_lss / n - self.gen

    def settle(self, y: np.ndarray, slip: int) -> int:
        if slip == 0 or slip * y[3] <= 0:
            y[3] = 0.0
            hold = self.hold(y)
            return 0 if abs(hold) <= self.p["static_friction_ratio"] * self.brake else int(np.sign(hold))
        return slip

    def run(self, y: np.ndarray, slip: int, times: np.ndarray) -> tuple[np.ndarray, int, list[float]]:
        """The states at ``times`` (from y at times[0]), the last friction state, the event times."""
        events: list[float] = []
        t, y, t1 = float(times[0]), y.copy(), float(times[-1])
        out = [y]
        while t1 - t > 1e-15 * max(1.0, t1):
            def stop(_t: float, yy: np.ndarray, s: int) -> float:
                return s * yy[3]

            def loose(_t: float, yy: np.ndarray, _s: int) -> float:
                return self.p["static_friction_ratio"] * self.brake - abs(self.hold(yy))

            ev = stop if slip else loose
            ev.terminal = True  # type: ignore[attr-defined]
            ev.direction = -1  # type: ignore[attr-defined]
            sol = solve_ivp(self.rhs, (t, t1), y, method="DOP853", rtol=1e-13, atol=1e-14, args=(slip,),
                            events=ev, dense_output=True)
            t_end = float(sol.t[-1])
            inside = times[(times > t) & (times <= t_end)]
            out += [sol.sol(tk) for tk in inside[:-1]]
            y = sol.y[:, -1].copy()
            if len(inside) and inside[-1] == t_end:
                out.append(y.copy())
            elif len(inside):
                out.append(sol.sol(inside[-1]))
            t = t_end
            if sol.status == 1:
                events.append(t)
                slip = self.settle(y, slip)
                if len(inside) and inside[-1] == t_end:
                    out[-1] = y.copy()
        return np.array(out), slip, events


def _fmu_states(inst: Instance) -> np.ndarray:
    return np.array(inst.get(*STATES))


def test_an_emergency_stop_equals_dop853_with_events(drivetrain_fmu):
    """NREL 5-MW from rated speed and torque: grid loss and the full brake at once. The disc
    stops, sticks and the shaft rings against it; the exact step follows DOP853 through all
    of it, and the stop lands where DOP853's event does."""
    rated_gen = 43093.55  # N.m
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**NREL, aero_torque=rated_gen * 97.0, generator_torque=rated_gen)
        y0 = _fmu_states(inst)
        inst.set(aero_torque=0.0, generator_torque=0.0, brake_torque=28116.2)
        r = cs_run(inst, 30.0, 1e-2, OUT)
    ref = Reference(NREL, 0.0, 0.0, 28116.2)
    truth_a, slip, events = ref.run(y0, 1, r["time"])
    assert len(events) == 1 and slip == 0 and r["slip_state"][-1] == 0  # stopped and stuck
    stop = events[0]
    assert 20.0 < stop < 29.0
    got = np.column_stack([r[s] for s in STATES])
    scale = np.max(np.abs(truth_a), axis=0)
    err = np.max(np.abs(got - truth_a), axis=0) / scale
    print("relative deviation per state:", dict(zip(STATES, err)))
    assert np.all(err < 1e-9), dict(zip(STATES, err))
    # the stuck disc holds still exactly, at the angle it stopped at
    stuck = r["time"] > stop + 0.01
    assert np.all(r["disc_speed"][stuck] == 0.0)
    assert np.ptp(r["disc_angle"][stuck]) == 0.0


def _augmented(p: dict[str, float], slip: bool) -> np.ndarray:
    """A of [theta_r, w_r, theta_g, w_g, a_r, a_g] written from the equations."""
    jr, jg, n, k, c, ks = (p[x] for x in ("rotor_inertia", "hss_inertia", "gear_ratio", "lss_stiffness",
                                          "lss_damping", "speed_hold_gain"))
    a = np.zeros((6, 6))
    a[0, 1] = 1.0
    a[1] = [-k / jr, -(ks + c) / jr, k / (n * jr), c / (n * jr), 1.0, 0.0]
    if slip:
        a[2, 3] = 1.0
        a[3] = [k / (n * jg), c / (n * jg), -k / (n * n * jg), -c / (n * n * jg), 0.0, -1.0]
    return a


LAB = dict(NREL, rotor_inertia=0.05, hss_inertia=0.2, gear_ratio=1.0, lss_stiffness=15600.0, lss_damping=1.0,
           rotor_speed_start=41.88790204786391, disc_heat_capacity=4600.0, disc_cooling=5.0, speed_hold_gain=20.0)


def test_the_lab_rig_under_a_changing_brake_equals_scipy_expm(drivetrain_fmu):
    """The lab rig's servo holding 400 rpm against a brake torque that changes every step
    (the closed loop's p_c): each step is exp(A h) of the held inputs, to rounding."""
    h, n_steps = 1e-3, 2000
    t = np.arange(n_steps) * h
    brake = 60.0 + 30.0 * np.sin(2 * math.pi * 7.0 * t)
    aero = 40.0
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**LAB, aero_torque=aero, brake_torque=brake[0], start_in_equilibrium=False)
        y = _fmu_states(inst)
        got = [y]
        for k in range(n_steps):
            inst.set(brake_torque=brake[k])
            inst.fmu.doStep(currentCommunicationPoint=t[k], communicationStepSize=h)
            got.append(_fmu_states(inst))
        slips = inst.get("slip_state")
    got_a = np.array(got)
    assert slips == [1]
    e = expm(_augmented(LAB, True) * h)
    z = np.array([*y[:4], 0.0, 0.0])
    ref = Reference(LAB, aero, 0.0, 0.0)
    truth = [z[:4]]
    y_ivp = y.copy()
    for k in range(n_steps):
        z[4] = (aero + LAB["speed_hold_gain"] * LAB["rotor_speed_start"]) / LAB["rotor_inertia"]
        z[5] = brake[k] / LAB["hss_inertia"]
        z = e @ z
        truth.append(z[:4])
        if k < 200:  # energies and temperature: DOP853 over the first 0.2 s
            ref.brake = brake[k]
            y_ivp = ref.run(y_ivp, 1, np.array([t[k], t[k] + h]))[0][-1]
    truth_a = np.array(truth)
    mech = np.max(np.abs(got_a[:, :4] - truth_a), axis=0) / np.max(np.abs(truth_a), axis=0)
    print("mechanical states vs expm:", mech)
    assert np.all(mech < 1e-10)
    rest = np.abs(got_a[200, 4:] - y_ivp[4:]) / np.abs(y_ivp[4:] - np.array([0.0, 0.0, LAB["ambient_temperature"]]))
    print("energies, temperature rise vs DOP853:", rest)
    assert np.all(rest < 1e-9)
    assert np.ptp(got_a[:, 3]) > 1.0  # the brake does move the disc speed


def test_a_tunable_stiffness_changed_mid_run_is_followed(drivetrain_fmu):
    """The step's matrices are cached per parameter set: halving the (tunable) shaft stiffness
    between two steps gives DOP853's solution for the new stiffness from there on."""
    with Instance(drivetrain_fmu, "CS") as inst:
        inst.initialize(**NREL, aero_torque=4.0e6)
        inst.set(aero_torque=0.0)
        cs_run(inst, 1.0, 1e-3, OUT)
        y1 = _fmu_states(inst)
        inst.set(lss_stiffness=0.5 * NREL["lss_stiffness"])
        r = cs_run(inst, 2.0, 1e-3, OUT)
    truth, slip, _ = Reference(dict(NREL, lss_stiffness=0.5 * NREL["lss_stiffness"]), 0.0, 0.0, 0.0).run(
        y1, 1, r["time"])
    got = np.column_stack([r[s] for s in STATES])
    err = np.max(np.abs(got - truth)[:, :4], axis=0) / np.max(np.abs(truth[:, :4]), axis=0)
    assert slip == 1 and np.all(err < 1e-9), err
    # the old stiffness would be far off: the torsional period changes by sqrt(2)
    assert np.ptp(r["lss_torque"]) > 0.0
