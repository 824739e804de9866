"""Identify the plant from a logged run: the fit behind ``smartbrake identify``.

Model: the plant FMU itself (HydraulicBrake in Co-Simulation, one instance kept loaded and
stepped by the master's C loop), driven by the logged valve command and shaft speed, on
the log's rows (each command held one period) or, for a real-time log with its send
times, on the real time axis (:mod:`smartbrake.hil.identify_time`: 10 grid steps a
period). One run of the FMU over a 13-s excitation log took 34-55 ms on its rows and
71-117 ms on the real time axis (``benchmarks/identification_realtime.py``, its "ms/FMU
run" column, plant 7, on a 2-core VM at load 7-8); the fit file says how many runs a fit
made (``fmu_runs``). Output error in p_c and p_o, each divided by its noise level,
minimised by :func:`scipy.optimize.least_squares` (trust region, bounds):

1. the dead time on a grid (0-60 ms, one value for rising and falling), the rest at the
   paper's values, on the log at standstill;
2. the valve and line (k_pc, k_po, k_dc, u_zero, dead times, valve omega and zeta rising
   and falling) on the log at standstill, w2 held at a constant;
3. w2 linear given the rest: its harmonics at ``w2_order`` and ``1 + w2_order`` times the
   shaft angle enter the pressures through the line's linear 2-state system, so their
   coefficients are one linear least-squares solve per order on a grid of orders (on the
   samples where the shaft turns, which keep the pressures off their bounds);
4. everything together on the whole log, from there.

w2 is parameterised by the Cartesian coefficients of its two harmonics,
``a1 sin(n th) + b1 cos(n th) + a2 sin((1+n) th) + b2 cos((1+n) th)``, which map one to one
onto the FMU's ``w2_amplitude``, ``w2_phase``, ``w2_modulation`` and ``w2_pad_angle``
(the modulation's harmonic at ``1 + n`` has amplitude ``A m / 2``); a modulation near 0
leaves the pad angle undefined, never the fit.

Confidence intervals (95 %) are from the Jacobian at the solution and the residual
variance, mapped to the FMU's parameters by the delta method; the residual's whiteness is
the Ljung-Box test on its autocorrelation. A parameter that the log cannot identify (no
falling steps: no falling dead time or damping; no rotation: no w2; no pressure below the
valve's zero: w1 apart from u_zero) is held at its default and named in a warning.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import expm
from scipy.optimize import least_squares
from scipy.signal import lfilter
from scipy.stats import chi2

from smartbrake.errors import InputError, RunAborted
from smartbrake.fmu_src import fmu_cache
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO, PLANT_STARTS
from smartbrake.hil.identify_log import PlantLog
from smartbrake.hil.identify_time import TimeAxis, time_axis
from smartbrake.master.fmu_slot import FMUSlot
from smartbrake.master.master import Master
from smartbrake.master.slot import PLANT_INPUTS, ParameterValue


@dataclass(frozen=True)
class FreeParameter:
    """One entry of the fit's parameter vector."""

    name: str
    unit: str
    lower: float
    upper: float
    scale: float  # typical size, for the identifiability test and the finite differences


#: The parameter vector, in order. w2_a1 ... w2_b2 are the Cartesian w2 coefficients.
PARAMETERS: tuple[FreeParameter, ...] = (
    FreeParameter("k_pc", "1/s", 1.0, 1000.0, K_PC),
    FreeParameter("k_po", "1/s", 1.0, 1000.0, K_PO),
    FreeParameter("k_dc", "Pa/V", 1e4, 5e6, K_DC),
    FreeParameter("u_zero", "V", 0.0, 10.0, 1.0),
    FreeParameter("w1", "V", -2.0, 2.0, 0.1),
    FreeParameter("dead_time", "s", 0.0, 0.2, 0.02),
    FreeParameter("dead_time_fall", "s", 0.0, 0.2, 0.02),
    FreeParameter("valve_omega", "rad/s", 5.0, 2000.0, 50.0),
    FreeParameter("valve_zeta", "1", 0.05, 5.0, 0.5),
    FreeParameter("valve_zeta_fall", "1", 0.05, 5.0, 1.0),
    FreeParameter("w2_order", "1", 0.5, 3.0, 1.0),
    FreeParameter("w2_a1", "Pa", -5e6, 5e6, 1e5),
    FreeParameter("w2_b1", "Pa", -5e6, 5e6, 1e5),
    FreeParameter("w2_a2", "Pa", -5e6, 5e6, 1e5),
    FreeParameter("w2_b2", "Pa", -5e6, 5e6, 1e5),
)
INDEX = {p.name: i for i, p in enumerate(PARAMETERS)}
W2_LINEAR = ("w2_a1", "w2_b1", "w2_a2", "w2_b2")
W2_NAMES = ("w2_order", *W2_LINEAR)

#: The parameters a fit writes, with their units (the FMU's names; SI).
REPORTED: dict[str, str] = {
    "k_pc": "1/s", "k_po": "1/s", "k_dc": "Pa/V", "u_zero": "V", "w1": "V", "dead_time": "s",
    "dead_time_fall": "s", "valve_omega": "rad/s", "valve_zeta": "1", "valve_zeta_fall": "1",
    "w2_amplitude": "Pa", "w2_order": "1", "w2_phase": "rad", "w2_modulation": "1", "w2_pad_angle": "rad",
    "w2_second_harmonic_amplitude": "Pa", "w2_second_harmonic_phase": "rad",
}
#: Derived quantities that are not FMU parameters (written to the fit's ``[identify]`` table only).
NOT_FMU = ("w2_second_harmonic_amplitude", "w2_second_harmonic_phase")

#: Dead-time grid of stage 1, s.
DEAD_TIME_GRID = np.arange(0.0, 0.0501, 0.0025)
#: w2_order grid of stage 3.
ORDER_GRID = np.round(np.arange(0.90, 1.1001, 0.0025), 6)
#: Ljung-Box lags.
LJUNG_BOX_LAGS = 20
#: Two-sided 95 % normal quantile.
Z95 = 1.959963984540054


def w2_fmu_parameters(a1: float, b1: float, a2: float, b2: float) -> dict[str, float]:
    """The FMU's w2 parameters from the Cartesian coefficients of its two harmonics.

    ``A sin(n th + phi) (1 + m sin(th - pad))`` has ``A sin(n th + phi)`` at order n and
    ``-(A m / 2) cos((1 + n) th + phi - pad)`` at order 1 + n.
    """
    amplitude = math.hypot(a1, b1)
    phase = math.atan2(b1, a1)
    h2 = math.hypot(a2, b2)
    modulation = min(2.0 * h2 / amplitude, 1.0) if amplitude > 0.0 else 0.0
    pad = _wrap(phase - math.atan2(a2, -b2)) if h2 > 0.0 else 0.0
    return {"w2_amplitude": amplitude, "w2_phase": phase, "w2_modulation": modulation, "w2_pad_angle": pad,
            "w2_second_harmonic_amplitude": h2, "w2_second_harmonic_phase": math.atan2(b2, a2)}


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _fmu_values(x: np.ndarray, free: Sequence[str], fixed: Mapping[str, float]) -> dict[str, ParameterValue]:
    v = dict(fixed)
    v.update({name: float(x[i]) for i, name in enumerate(free)})
    values: dict[str, ParameterValue] = {k: v[k] for k in ("k_pc", "k_po", "k_dc", "u_zero", "w1", "dead_time",
                                                            "dead_time_fall", "valve_omega", "valve_zeta",
                                                            "valve_zeta_fall", "w2_order")}
    w2 = w2_fmu_parameters(v["w2_a1"], v["w2_b1"], v["w2_a2"], v["w2_b2"])
    values.update({k: w2[k] for k in ("w2_amplitude", "w2_phase", "w2_modulation", "w2_pad_angle")})
    values.update(valve_order=2, dead_time_asymmetric=True)
    return values


class PlantModel:
    """The plant FMU driven by a log's inputs on its :class:`~smartbrake.hil.identify_time.TimeAxis`:
    p_c and p_o at the grid points, or as each row's feedback, for given parameters."""

    def __init__(self, log: PlantLog, fmu: Path | None = None) -> None:
        self.log = log
        self.axis = time_axis(log)
        self.slot = FMUSlot(fmu or fmu_cache.fmu(fmu_cache.PLANT), "plant", PLANT_INPUTS, ("p_c", "p_o"),
                            keep_loaded=True)
        self.master = Master([self.slot], self.axis.step)
        self.master.feed("u_v", "plant.u_v")
        self.master.feed("shaft_speed", "plant.shaft_speed")
        self.runs = 0

    def simulate(self, values: Mapping[str, ParameterValue], n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(p_c, p_o) in Pa at the first ``n`` (default all) grid points (without send times: the log's rows)."""
        self.runs += 1
        axis = self.axis
        n = len(axis.u_v) if n is None else n
        r = self.master.run(round((n - 1) * axis.step, 9),
                            {"u_v": axis.u_v[:n], "shaft_speed": axis.shaft_speed[:n]}, {"plant": dict(values)})
        return np.asarray(r["plant.p_c"]), np.asarray(r["plant.p_o"])

    def feedback(self, values: Mapping[str, ParameterValue], n: int) -> tuple[np.ndarray, np.ndarray]:
        """(p_c, p_o) in Pa as the first ``n`` rows' feedback holds them (the log's ``feedback_shift``)."""
        if self.log.sent is None:  # the rows themselves: the grid from the shift on
            shift = self.log.feedback_shift
            p_c, p_o = self.simulate(values, n + shift)
            return p_c[shift:], p_o[shift:]
        rows = self.axis.rows[:n]
        p_c, p_o = self.simulate(values, self.axis.points(n))
        return p_c[rows], p_o[rows]

    def close(self) -> None:
        self.slot.release()


def noise_level(y: np.ndarray) -> float:
    """Standard deviation of white noise on a smooth signal, from its second differences (robust)."""
    d2 = np.diff(y, 2)
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return max(mad / 0.6744897501960817 / math.sqrt(6.0), 1.0)


def ljung_box(r: np.ndarray, lags: int = LJUNG_BOX_LAGS) -> tuple[float, float]:
    """Ljung-Box statistic Q and its p-value (chi-squared, ``lags`` degrees of freedom); both NaN for a
    residual that is constant (a noise-free log the model fits exactly): it has no autocorrelation to test."""
    r = r - r.mean()
    n = len(r)
    denom = float(r @ r)
    if denom == 0.0:
        return math.nan, math.nan
    acf = np.array([float(r[k:] @ r[:-k]) / denom for k in range(1, lags + 1)])
    q = n * (n + 2) * float(np.sum(acf**2 / (n - np.arange(1, lags + 1))))
    return q, float(chi2.sf(q, lags))


def w2_regressors(axis: TimeAxis, k_pc: float, k_po: float, order: float) -> np.ndarray:
    """p_c and p_o responses to each unit w2 harmonic at the grid points of ``axis``, shape
    (2, 4, points): sin/cos at n and 1 + n.

    The line's 2-state system ``dp_c = k_pc (p_o + w2 - p_c)``, ``dp_o = k_pc (p_c - p_o) - k_po p_o``
    discretised exactly for w2 held at its mid-step value over each step.
    """
    h = axis.step
    A = np.array([[-k_pc, k_pc], [k_pc, -k_pc - k_po]])
    M = expm(np.block([[A, np.array([[k_pc], [0.0]])], [np.zeros((1, 3))]]) * h)
    Ad, Bd = M[:2, :2], M[:2, 2]
    theta_mid = axis.theta() + 0.5 * h * axis.shaft_speed
    out = np.empty((2, 4, len(axis.u_v)))
    # transfer functions of the discrete system from w2 to each state (z^-1 polynomials)
    a = np.array([1.0, -np.trace(Ad), np.linalg.det(Ad)])
    adj = np.array([[Ad[1, 1], -Ad[0, 1]], [-Ad[1, 0], Ad[0, 0]]])
    for j, (n_harm, fn) in enumerate(((order, np.sin), (order, np.cos), (1.0 + order, np.sin), (1.0 + order, np.cos))):
        w = fn(n_harm * theta_mid)
        for s in range(2):
            # x(z) = (zI - Ad)^-1 Bd w(z): numerator z Bd_s - (adj Bd)_s over z^2 - tr z + det
            b = np.array([0.0, Bd[s], -(adj @ Bd)[s]])
            y = lfilter(b, a, w)
            out[s, j] = y
    return out


@dataclass
class Fit:
    """The result of :func:`identify`."""

    log: PlantLog
    values: dict[str, float]  # REPORTED names -> value (SI)
    ci95: dict[str, tuple[float, float]]
    unidentified: dict[str, str]  # name -> why
    fixed: dict[str, float]
    rms: dict[str, float]  # Pa, residual of p_c and p_o
    noise: dict[str, float]  # Pa, the noise level estimated from the log
    ljung_box: dict[str, tuple[float, float]]  # signal -> (Q, p)
    p_c_fit: np.ndarray
    p_o_fit: np.ndarray
    fmu_runs: int
    valve_order: int = 2

    def parameter_set(self) -> dict[str, ParameterValue]:
        """The FMU parameters of the fit, as ``[plant] parameter_set`` applies them."""
        out: dict[str, ParameterValue] = {k: v for k, v in self.values.items() if k not in NOT_FMU}
        if self.valve_order == 1:
            for name in ("valve_omega", "valve_zeta", "valve_zeta_fall"):
                out.pop(name)
        out.update(valve_order=self.valve_order, dead_time_asymmetric=True)
        return out


def _stand_still(log: PlantLog) -> np.ndarray:
    """Samples before the shaft first turns (theta stays 0 there)."""
    moving = np.nonzero(np.abs(log.shaft_speed) > 1e-3)[0]
    end = int(moving[0]) if moving.size else len(log.t)
    mask = np.zeros(len(log.t), dtype=bool)
    mask[:end] = True
    return mask


def _decide_free(log: PlantLog, u_zero: float, still: np.ndarray) -> tuple[list[str], dict[str, str]]:
    """Which parameters the log can identify, and why the others cannot."""
    why: dict[str, str] = {}
    du = np.diff(log.u_v)
    above = log.u_v[:-1] > u_zero + 0.2
    if not np.any((du < -0.1) & above):
        why["dead_time_fall"] = "no falling valve step above the valve's zero in the log"
        why["valve_zeta_fall"] = "no falling valve step above the valve's zero in the log"
    if not np.any(du > 0.1):
        why["dead_time"] = "no rising valve step in the log"
        why["valve_zeta"] = "no rising valve step in the log"
        why["valve_omega"] = "no rising valve step in the log"
    below = log.u_v < u_zero - 0.2
    if np.sum(below) < 0.2 / log.step:
        why["w1"] = "no command below the valve's zero long enough: w1 is not apart from u_zero (held at 0)"
    else:
        floor = float(np.median(log.p_o[below]))
        if floor < 5.0 * noise_level(log.p_o):
            why["w1"] = "no pressure at commands below the valve's zero: w1 <= 0 is not apart from u_zero (held at 0)"
    moving = np.abs(log.shaft_speed) > 1.0
    if np.sum(moving) * log.step < 0.5:
        for name in W2_NAMES:
            why[name] = "the shaft turns for less than 0.5 s in the log"
    free = [p.name for p in PARAMETERS if p.name not in why]
    return free, why


def _bounds(free: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    return (np.array([PARAMETERS[INDEX[n]].lower for n in free]), np.array([PARAMETERS[INDEX[n]].upper for n in free]))


def _clip(x: np.ndarray, free: Sequence[str]) -> np.ndarray:
    lo, hi = _bounds(free)
    return np.clip(x, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))


Progress = Callable[[str], None]


def identify(log: PlantLog, fmu: Path | None = None, progress: Progress | None = None) -> Fit:
    """Fit the plant to a log (see the module docstring).

    Parameters
    ----------
    log
        The run, from :func:`smartbrake.hil.identify_log.read_log`.
    fmu
        The plant FMU to fit (default: HydraulicBrake from the FMU cache).
    progress
        Called with one line per stage.
    """
    say = progress or (lambda _text: None)
    model = PlantModel(log, fmu)
    try:
        return _identify(log, model, say)
    finally:
        model.close()


def _identify(log: PlantLog, model: PlantModel, say: Progress) -> Fit:
    shift = log.feedback_shift
    n_used = len(log.t) - shift  # measured sample k <-> simulated sample k + shift
    y_c, y_o = log.p_c[:n_used], log.p_o[:n_used]
    sigma_c, sigma_o = noise_level(log.p_c), noise_level(log.p_o)
    defaults = {p.name: float(PLANT_STARTS.get(p.name, 0.0)) for p in PARAMETERS}
    defaults.update(dead_time_fall=float(PLANT_STARTS["dead_time"]), valve_omega=60.0, valve_zeta=0.5,
                    valve_zeta_fall=1.0, w2_order=1.0, w2_a1=0.0, w2_b1=0.0, w2_a2=0.0, w2_b2=0.0, w1=0.0)
    still_all = _stand_still(log)[:n_used]
    still = still_all[: int(np.sum(still_all))]  # the prefix at standstill
    free_all, why = _decide_free(log, defaults["u_zero"], still)

    def simulated(x: np.ndarray, free: Sequence[str], fixed: Mapping[str, float], n: int = n_used
                  ) -> tuple[np.ndarray, np.ndarray]:
        return model.feedback(_fmu_values(x, free, fixed), n)

    def residual(x: np.ndarray, free: Sequence[str], fixed: Mapping[str, float], mask: np.ndarray) -> np.ndarray:
        n = len(mask)
        p_c, p_o = simulated(x, free, fixed, n)
        return np.concatenate((((y_c[:n] - p_c) / sigma_c)[mask], ((y_o[:n] - p_o) / sigma_o)[mask]))

    # 1. dead time on a grid, at standstill
    say(f"identify: dead time on a {len(DEAD_TIME_GRID)}-point grid")
    current = dict(defaults)
    costs = []
    for d in DEAD_TIME_GRID:
        trial = {**current, "dead_time": float(d), "dead_time_fall": float(d)}
        costs.append(float(np.sum(residual(np.zeros(0), [], trial, still) ** 2)))
    best = float(DEAD_TIME_GRID[int(np.argmin(costs))])
    current.update(dead_time=best, dead_time_fall=best)

    # 2. valve and line at standstill, w2 as a constant at the caliper (theta = 0 there)
    stage2 = [n for n in free_all if n not in W2_NAMES]
    if "w2_b1" in free_all:
        stage2.append("w2_b1")
    say(f"identify: valve and line at standstill ({', '.join(stage2)})")
    x0 = _clip(np.array([current[n] for n in stage2]), stage2)
    scale = np.array([PARAMETERS[INDEX[n]].scale for n in stage2])
    r2 = least_squares(residual, x0, bounds=_bounds(stage2), x_scale=scale, diff_step=np.full(len(stage2), 1e-4),
                       args=(stage2, current, still), xtol=1e-8, ftol=1e-8, max_nfev=20 * len(stage2))
    current.update({n: float(v) for n, v in zip(stage2, r2.x, strict=True)})

    # 3. w2 linear given the rest, on a grid of orders
    if "w2_a1" in free_all:
        say(f"identify: w2 harmonics, linear, over {len(ORDER_GRID)} orders")
        base = {**current, "w2_a1": 0.0, "w2_b1": 0.0, "w2_a2": 0.0, "w2_b2": 0.0}
        p_c, p_o = simulated(np.zeros(0), [], base)
        # only where the shaft turns: at standstill w2 is a constant that can push the
        # pressures to their bounds (at the valve's zero), where it is not linear
        rows = model.axis.rows
        turning = np.abs(model.axis.shaft_speed[rows]) > 1.0
        rhs = np.concatenate(((y_c - p_c)[turning] / sigma_c, (y_o - p_o)[turning] / sigma_o))
        best_cost, best_order, best_coef = math.inf, 1.0, np.zeros(4)
        for order in ORDER_GRID:
            R = w2_regressors(model.axis, current["k_pc"], current["k_po"], float(order))[:, :, rows]
            X = np.concatenate((R[0][:, turning] / sigma_c, R[1][:, turning] / sigma_o), axis=1).T
            coef, *_ = np.linalg.lstsq(X, rhs, rcond=None)
            cost = float(np.sum((rhs - X @ coef) ** 2))
            if cost < best_cost:
                best_cost, best_order, best_coef = cost, float(order), coef
        current.update(w2_order=best_order, **dict(zip(W2_LINEAR, (float(c) for c in best_coef), strict=True)))
        say(f"identify: w2_order {best_order:g}, rms {math.sqrt(best_cost / len(rhs)):.3g} of the noise")

    # 4. everything together
    say(f"identify: all {len(free_all)} parameters on the whole log")
    everywhere = np.ones(n_used, dtype=bool)
    x0 = _clip(np.array([current[n] for n in free_all]), free_all)
    scale = np.array([PARAMETERS[INDEX[n]].scale for n in free_all])
    r4 = least_squares(residual, x0, bounds=_bounds(free_all), x_scale=scale, diff_step=np.full(len(free_all), 1e-5),
                       args=(free_all, current, everywhere), xtol=1e-10, ftol=1e-10, max_nfev=20 * len(free_all))
    # polish by Levenberg-Marquardt from there (inside the bounds): the trust-region steps stop
    # on a small decrease of the cost while k_dc and u_zero still move along their valley
    x4 = _clip(r4.x, free_all)
    outside = "the fit left the parameters' physical bounds; the log does not fit this plant model"
    try:
        r4 = least_squares(residual, x4, method="lm", x_scale=scale, diff_step=np.full(len(free_all), 1e-6),
                           args=(free_all, current, everywhere), xtol=1e-14, ftol=1e-14, gtol=1e-14,
                           max_nfev=6 * (len(free_all) + 1))
    except RunAborted as exc:  # LM is unbounded: the FMU refused a value past its range (the log ran before)
        raise InputError(f"{outside} ({exc.reason})") from None
    lo, hi = _bounds(free_all)
    if not np.all((r4.x > lo) & (r4.x < hi)):
        raise InputError(outside)
    current.update({n: float(v) for n, v in zip(free_all, r4.x, strict=True)})
    say(f"identify: converged ({r4.nfev} evaluations in the Levenberg-Marquardt polish)")

    # statistics: residual variance, covariance from the Jacobian, delta method
    dof = max(2 * n_used - len(free_all), 1)
    s2 = float(2.0 * r4.cost / dof)
    J = _jacobian(lambda x: residual(x, free_all, current, everywhere), r4.x, free_all)
    cov = s2 * np.linalg.pinv(J.T @ J)
    fixed = {n: current[n] for n in why}
    values, ci = _report(current, free_all, cov)
    for name, reason in list(why.items()):
        if name == "w2_order" and "w2_a1" in why:
            why.update({k: reason for k in ("w2_amplitude", "w2_phase", "w2_modulation", "w2_pad_angle",
                                              "w2_second_harmonic_amplitude", "w2_second_harmonic_phase")})
    for name in ("w2_a1", "w2_b1", "w2_a2", "w2_b2"):
        why.pop(name, None)
    if "w2_pad_angle" not in why and values["w2_second_harmonic_amplitude"] < 0.5 * (
            ci["w2_second_harmonic_amplitude"][1] - ci["w2_second_harmonic_amplitude"][0]):
        why["w2_pad_angle"] = "no second harmonic of w2 above the noise: the modulation is about 0, its angle undefined"
    valve_order = 2
    if "valve_omega" in free_all and current["valve_omega"] > 0.5 * PARAMETERS[INDEX["valve_omega"]].upper:
        valve_order = 1  # as fast as the fit allows: the log sees no second-order valve
        for name in ("valve_omega", "valve_zeta", "valve_zeta_fall"):
            why[name] = "the valve responds as a first-order one (omega at its bound): valve_order = 1"
    p_c, p_o = simulated(np.zeros(0), [], current)
    r_c, r_o = y_c - p_c, y_o - p_o
    return Fit(log=log, values=values, ci95=ci, unidentified=why, fixed=fixed,
               rms={"p_c": float(np.sqrt(np.mean(r_c**2))), "p_o": float(np.sqrt(np.mean(r_o**2)))},
               noise={"p_c": sigma_c, "p_o": sigma_o},
               ljung_box={"p_c": ljung_box(r_c), "p_o": ljung_box(r_o)},
               p_c_fit=p_c, p_o_fit=p_o, fmu_runs=model.runs, valve_order=valve_order)


#: Relative step (of each parameter's typical size) of the Jacobian behind the intervals:
#: large enough to step over the small jumps the dead times make where commands that a
#: shorter falling dead time lets overtake each other reorder (the chirp's turns).
JACOBIAN_STEP = 5e-3


def _jacobian(fun: Callable[[np.ndarray], np.ndarray], x: np.ndarray, free: Sequence[str]) -> np.ndarray:
    """Central differences of the weighted residual at the solution (2 runs per parameter)."""
    cols = []
    for i, name in enumerate(free):
        h = JACOBIAN_STEP * PARAMETERS[INDEX[name]].scale
        dx = np.zeros(len(x))
        dx[i] = h
        cols.append((fun(x + dx) - fun(x - dx)) / (2.0 * h))
    return np.column_stack(cols)


def _report(current: Mapping[str, float], free: Sequence[str], cov: np.ndarray
            ) -> tuple[dict[str, float], dict[str, tuple[float, float]]]:
    """The reported values and their 95 % intervals (delta method through the w2 mapping)."""

    def reported(x: np.ndarray) -> np.ndarray:
        v = dict(current)
        v.update({n: float(x[i]) for i, n in enumerate(free)})
        w2 = w2_fmu_parameters(v["w2_a1"], v["w2_b1"], v["w2_a2"], v["w2_b2"])
        return np.array([w2[k] if k in w2 else v[k] for k in REPORTED])

    x = np.array([current[n] for n in free])
    y = reported(x)
    G = np.empty((len(y), len(x)))
    for i, n in enumerate(free):
        h = 1e-6 * PARAMETERS[INDEX[n]].scale
        dx = np.zeros(len(x))
        dx[i] = h
        dy = reported(x + dx) - reported(x - dx)
        angles = [k in ("w2_phase", "w2_pad_angle", "w2_second_harmonic_phase") for k in REPORTED]
        dy[angles] = (dy[angles] + math.pi) % (2 * math.pi) - math.pi
        G[:, i] = dy / (2 * h)
    sd = np.sqrt(np.maximum(np.diag(G @ cov @ G.T), 0.0))
    values = {k: float(v) for k, v in zip(REPORTED, y, strict=True)}
    ci = {k: (float(v - Z95 * s), float(v + Z95 * s)) for k, v, s in zip(REPORTED, y, sd, strict=True)}
    return values, ci
