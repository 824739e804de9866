"""HydraulicBrake against the paper's linear model, computed here another way.

* Valve steps (paper III.A/III.D): the steady state k_dc (u_v - 7 V), the 20 ms dead time,
  and the whole p_c(t), p_o(t) in ME (fmpy CVode) and CS against the exact ZOH solution
  (scipy expm of the augmented [[A, B], [0, 0]]).
* The brake-disc disturbance w2 (III.B, eq. 1): p_c oscillates at the shaft frequency with
  the amplitude and phase of the analytic frequency response G(j omega) from w2 to p_c.
* Directional derivatives against finite differences.
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from fmu_harness import MPa, Instance, Linear, cs_run

T_STEP = 0.1
DEAD = 0.02
H = 1e-3
STEPS = [(8.0, 0.35), (9.0, 0.70), (10.0, 1.05)]

# measured accuracies are printed with -s; the asserted bounds are the brief's 1e-3 MPa
# and a tighter one that documents what the FMU achieves
TOL_MPA = 1e-3


def _me_step(fmu, u1: float, t_end: float = 0.6, rtol: float = 1e-8):
    sig = np.array([(0.0, 7.0), (T_STEP, 7.0), (T_STEP, u1), (t_end, u1)],
                   dtype=[("time", float), ("u_v", float)])
    sig2 = np.zeros(len(sig), dtype=[("time", float), ("u_v", float), ("shaft_speed", float)])
    sig2["time"], sig2["u_v"] = sig["time"], sig["u_v"]
    return simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=t_end, output_interval=H,
                        input=sig2, output=["p_c", "p_o"], relative_tolerance=rtol)


def _cs_step(fmu, u1: float, t_end: float = 0.6, **params):
    with Instance(fmu, "CS") as inst:
        inst.initialize(**params)
        return cs_run(inst, t_end, H, ["p_c", "p_o", "u_eff"], [(T_STEP, {"u_v": u1})])


@pytest.mark.parametrize("u1, p_final", STEPS)
def test_step_settles_at_k_dc_times_the_command(plant_fmu, u1, p_final):
    r = _cs_step(plant_fmu, u1, t_end=1.5)
    assert r["p_c"][-1] / MPa == pytest.approx(p_final, abs=1e-6)
    assert r["p_o"][-1] / MPa == pytest.approx(p_final, abs=1e-6)


@pytest.mark.parametrize("u1, p_final", STEPS)
def test_nothing_moves_during_the_dead_time(plant_fmu, u1, p_final):
    r = _cs_step(plant_fmu, u1, t_end=0.2)
    t = r["time"]
    dead = (t >= T_STEP) & (t <= T_STEP + DEAD - 1e-9)
    assert dead.sum() == 20
    assert np.all(r["p_c"][dead] == 0.0) and np.all(r["p_o"][dead] == 0.0)
    # ... and it does move right after
    after = np.searchsorted(t, T_STEP + DEAD + 2e-3)
    assert r["p_o"][after] > 1e-3 * p_final * MPa


@pytest.mark.parametrize("u1, p_final", STEPS)
def test_step_response_matches_the_exact_linear_solution(plant_fmu, u1, p_final):
    ref_model = Linear()
    me = _me_step(plant_fmu, u1)
    cs = _cs_step(plant_fmu, u1)
    errors = {}
    for name, r in (("ME", me), ("CS", cs)):
        ref = ref_model.step_response(r["time"], 0.0, u1 - 7.0, T_STEP, DEAD)
        errors[name] = (np.max(np.abs(r["p_c"] - ref[:, 0])) / MPa, np.max(np.abs(r["p_o"] - ref[:, 1])) / MPa)
    print(f"\nstep 7->{u1} V: max |p_c - ref|, |p_o - ref| [MPa]: ME {errors['ME'][0]:.2e}, {errors['ME'][1]:.2e};"
          f" CS {errors['CS'][0]:.2e}, {errors['CS'][1]:.2e}")
    for name, (e_c, e_o) in errors.items():
        assert e_c < TOL_MPA and e_o < TOL_MPA, name
    # tighter: what the FMU actually achieves (CS: RK4 at 0.1 ms; ME: CVode at rtol 1e-8)
    assert max(errors["CS"]) < 1e-8
    assert max(errors["ME"]) < 1e-5


# ---------------------------------------------------------------- the brake-disc disturbance w2

def _fit_sine(t: np.ndarray, y: np.ndarray, omega: float) -> tuple[float, float, float]:
    """Least-squares y ~ c + a sin(omega t) + b cos(omega t): (amplitude, phase, offset)."""
    M = np.column_stack([np.ones_like(t), np.sin(omega * t), np.cos(omega * t)])
    (c, a, b), *_ = np.linalg.lstsq(M, y, rcond=None)
    return float(np.hypot(a, b)), float(np.arctan2(b, a)), float(c)


@pytest.mark.parametrize("rpm", [200.0, 400.0])
def test_w2_oscillation_has_shaft_frequency_and_the_linear_gain(plant_fmu, rpm):
    omega = rpm * 2 * np.pi / 60
    amp = 0.15 * MPa
    p0 = 0.7 * MPa
    with Instance(plant_fmu, "CS") as inst:
        inst.initialize(u_v=9.0, shaft_speed=omega, w2_amplitude=amp, p_c_start=p0, p_o_start=p0)
        r = cs_run(inst, 3.0, H, ["p_c", "w2"])
    t, p_c = r["time"], r["p_c"]
    tail = t >= 1.0  # transients (slowest eigenvalue -21.8 1/s) are gone
    # the w2 output itself is A sin(omega t)
    assert np.max(np.abs(r["w2"] - amp * np.sin(omega * t))) < 1e-6 * amp
    # FFT peak at the shaft frequency
    y = p_c[tail] - p_c[tail].mean()
    n = len(y)
    spec = np.abs(np.fft.rfft(y * np.hanning(n), n=16 * n))
    freqs = np.fft.rfftfreq(16 * n, d=H)
    f_peak = freqs[np.argmax(spec)]
    assert f_peak == pytest.approx(rpm / 60, rel=0.01)
    # amplitude and phase against |G(j omega)|, arg G(j omega) of w2 -> p_c
    G = Linear().w2_gain(omega)
    a_fit, ph_fit, offset = _fit_sine(t[tail], p_c[tail], omega)
    print(f"\n{rpm} rpm: amplitude {a_fit / MPa:.6f} MPa, analytic {abs(G) * amp / MPa:.6f} MPa;"
          f" phase {ph_fit:.5f}, analytic {np.angle(G):.5f} rad")
    assert a_fit == pytest.approx(abs(G) * amp, rel=1e-4)
    assert ph_fit == pytest.approx(np.angle(G), abs=1e-3)
    assert offset == pytest.approx(p0, rel=1e-5)


# ---------------------------------------------------------------- directional derivatives

STATES = ["p_c", "p_o", "theta", "valve_pressure", "valve_rate"]
OUTPUTS = ["p_c", "p_o", "brake_torque", "w2"]


def test_directional_derivatives_match_finite_differences(plant_fmu):
    rng = np.random.default_rng(7)
    with Instance(plant_fmu, "ME") as inst:
        inst.initialize(valve_order=2, u_v=8.5, shaft_speed=30.0, w2_amplitude=1.5e5, w2_modulation=0.4,
                        w2_order=2.0, w2_phase=0.3, w2_pad_angle=0.7, valve_omega=80.0, valve_zeta=0.3)
        fmu = inst.fmu
        svr = [inst.vrs[s][0] for s in STATES]
        dvr = [inst.vrs[f"der({s})"][0] for s in STATES]
        ovr = [inst.vrs[o][0] for o in OUTPUTS]
        scale = np.array([1e6, 1e6, 1.0, 1e6, 1e7])
        nx = inst.nx
        assert nx == len(STATES)

        def evaluate(x):
            fmu.setContinuousStates((np.ctypeslib.as_ctypes(np.asarray(x, float))), nx)
            dx = np.zeros(nx)
            fmu.getDerivatives(np.ctypeslib.as_ctypes(dx), nx)
            return dx, np.array(fmu.getReal(ovr))

        for _ in range(5):
            x0 = rng.uniform(-1, 1, nx) * scale
            fmu.setTime(float(rng.uniform(0.0, 1.0)))
            evaluate(x0)
            jac_dd = np.array([fmu.getDirectionalDerivative(dvr, [vr], [1.0]) for vr in svr]).T
            jac_out = np.array([fmu.getDirectionalDerivative(ovr, [vr], [1.0]) for vr in svr]).T
            jac_fd = np.zeros((nx, nx))
            jac_ofd = np.zeros((len(ovr), nx))
            for j in range(nx):
                h = 1e-6 * scale[j]
                xp, xm = x0.copy(), x0.copy()
                xp[j] += h
                xm[j] -= h
                (dp, op), (dm, om) = evaluate(xp), evaluate(xm)
                jac_fd[:, j] = (dp - dm) / (2 * h)
                jac_ofd[:, j] = (op - om) / (2 * h)
            evaluate(x0)
            np.testing.assert_allclose(jac_dd, jac_fd, rtol=1e-6, atol=1e-6 * np.abs(jac_fd).max())
            np.testing.assert_allclose(jac_out, jac_ofd, rtol=1e-6, atol=1e-9 * max(1.0, np.abs(jac_ofd).max()))
            # a combined seed is the sum of the columns
            seed = rng.normal(size=nx)
            combo = fmu.getDirectionalDerivative(dvr, svr, list(seed))
            np.testing.assert_allclose(combo, jac_dd @ seed, rtol=1e-9, atol=1e-9 * np.abs(jac_dd).max())
        # d der(theta) / d shaft_speed = 1: the derivative w.r.t. an input
        sp = inst.vrs["shaft_speed"][0]
        assert fmu.getDirectionalDerivative([inst.vrs["der(theta)"][0]], [sp], [1.0]) == [1.0]
