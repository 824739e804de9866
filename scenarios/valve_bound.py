"""What a valve within its range allows against w2: the voltage exact cancellation needs, and the
smallest residual any voltage in range gives, on a plant's mean linearisation.

One implementation for the benchmarks that print it beside their goals (``benchmarks/w2_voltage_bound.py``,
the goal table of ``benchmarks/w2_cancellation.py --adaptive``, ``benchmarks/rig_to_design.py``'s
valve table):

- :func:`needed_voltage`: the regulator equations on the plant's linear model
  (:func:`~smartbrake.controller.cancellation.cancelling_input_range`, ZOH at :data:`TS`), its
  lowest and highest u_v against the range the valve acts on (:func:`valve_range`);
- :func:`voltage_floor`: a linear programme (scipy's HiGHS, :func:`lp_bound`) over one w2 period
  of valve-input samples on the exact zero-order-hold discretisation of the FMU's equations in
  periodic steady state (:func:`periodic_model`), the residual metric (p_c peak to peak over the
  last ``window`` of ``duration`` s, linear detrend, ``metrics.detrended``) unrolled from the
  period (:func:`window_operator`), the period's mean p_c held at ``p_ref``.

On the paper's first-order valve that linear model is the FMU between the valve's limits, so the
floor is a global minimum: no controller of any structure does better. On a second-order valve with
rising and falling damping and dead time (the rig-fit plant, the hidden plants) it is the mean
linearisation's (``plant_file.loop_plant``, the design's), an ESTIMATE of what the asymmetric valve
allows, not a proof (:class:`Voltage` gives the peaks of the rising and falling valve alone beside it).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize

from smartbrake.controller.cancellation import (
    LoopPlant,
    cancelling_input_range,
    discretize_with_oscillator,
    valve_plant_matrices,
)
from smartbrake.controller.design import RPM_TO_RAD_S
from smartbrake.controller.plant_file import loop_plant
from smartbrake.fmu_src.plant_defaults import PLANT_STARTS, U_V_MAX, U_V_MIN
from smartbrake.scenarios import metrics

#: Communication step of the closed loop the model is of (s).
TS = 1e-3
MPA = 1e6


@dataclass(frozen=True)
class PeriodicModel:
    """The plant's periodic steady state on the 1-ms grid, in MPa and V.

    ``p_c[k] = M @ u + p_w`` for the valve input ``u`` (V above u_zero, the command in
    effect at sample k, one w2 period of ``n`` samples) and w2's own response ``p_w``.

    Attributes
    ----------
    M : ndarray, shape (n, n)
        Circulant map from the periodic valve input to the sampled periodic p_c.
    p_w : ndarray, shape (n,)
        p_c of w2 alone (w2 = A sin(omega t), the FMU's angle from 0 at t = 0).
    n : int
        Samples per w2 period.
    dead : int
        Dead time in samples (the command leads the input in effect by it; an asymmetric
        valve's mean, as the linear model's).
    plant : LoopPlant
        The linear plant (k_dc in MPa/V).
    w1 : float
        The plant's constant input disturbance (V).
    rpm : float
        Shaft speed (rpm); w2 of order 1.
    """

    M: np.ndarray
    p_w: np.ndarray
    n: int
    dead: int
    plant: LoopPlant
    w1: float
    rpm: float

    def response(self, u: np.ndarray) -> np.ndarray:
        """Periodic p_c (MPa) for the periodic valve input ``u`` (V above u_zero)."""
        return np.asarray(self.M @ (np.asarray(u) + self.w1) + self.p_w)

    def transfer(self, m: np.ndarray) -> np.ndarray:
        """The discrete transfer from the valve input to p_c at harmonics ``m`` of the period."""
        return np.asarray(np.fft.fft(self.M[:, 0])[m])


def periodic_model(plant: LoopPlant, rpm: float, w1: float = 0.0,
                   amplitude: float = float(PLANT_STARTS["w2_amplitude"]) / MPA) -> PeriodicModel:
    """The exact discretisation of the FMU's equations in periodic steady state at ``rpm``, w2 of
    ``amplitude`` (MPa; HydraulicBrake's default).

    The ZOH step and w2's effect over one tick come from the design's own discretisation
    (``cancellation.discretize_with_oscillator``: one matrix exponential with w2 as an
    oscillator state, exact for a sinusoid); the periodic solution is the DFT of the
    resolvent at the period's harmonics.
    """
    omega = rpm * RPM_TO_RAD_S
    n = round(2.0 * math.pi / omega / TS)
    if not math.isclose(n * TS * omega, 2.0 * math.pi, rel_tol=1e-9):
        raise ValueError(f"{rpm} rpm: the w2 period is not a whole number of {TS} s steps")
    A, B_u, B_w2 = valve_plant_matrices(plant.k_pc, plant.k_po, plant.k_dc, plant.valve)
    Phi, Gamma, Gamma_w = discretize_with_oscillator(A, B_u, B_w2, omega, TS)
    eye = np.eye(A.shape[0])
    z = np.exp(2j * np.pi * np.arange(n) / n)
    H = np.array([np.linalg.solve(zm * eye - Phi, Gamma)[0] for zm in z])
    h = np.fft.ifft(H).real
    M = h[(np.arange(n)[:, None] - np.arange(n)[None, :]) % n]
    # w2 = Im(a e^{j omega t}), its oscillator state [w2, dw2/dt] = Im(a [1, j omega] e^{j omega t})
    X = np.linalg.solve(z[1] * eye - Phi, Gamma_w @ np.array([1.0, 1j * omega]) * amplitude)
    p_w = np.imag(X[0] * z[1] ** np.arange(n))
    dead = round(plant.dead_time / TS)
    return PeriodicModel(M, p_w, n, dead, plant, w1, rpm)


def window_operator(n: int, duration: float, window: float) -> np.ndarray:
    """The residual metric as a matrix on one period: the detrended samples of the last ``window``
    of a ``duration``-s run of a periodic sequence (``metrics.detrended`` of that window)."""
    t = np.arange(round(duration / TS) + 1) * TS
    mask = metrics.window_mask(t, t[-1] - window, t[-1])
    tw = t[mask]
    phase = np.nonzero(mask)[0] % n
    select = np.zeros((tw.size, n))
    select[np.arange(tw.size), phase] = 1.0
    return np.column_stack([metrics.detrended(tw, select[:, j]) for j in range(n)])


@dataclass(frozen=True)
class Bound:
    """The LP's optimum: the residual p-p (Pa) and the valve input in effect (V above u_zero)."""

    pp: float
    u: np.ndarray


def lp_bound(model: PeriodicModel, u_range: tuple[float, float] | None, p_ref: float, duration: float,
             window: float) -> Bound:
    """min (hi - lo) over the periodic valve input ``u`` (V above u_zero, within ``u_range``;
    None: unlimited) with every detrended sample of p_c in the last ``window`` of ``duration`` s in
    [lo, hi] and the period's mean p_c at ``p_ref`` (MPa). HiGHS (scipy.optimize.linprog).

    Raises
    ------
    RuntimeError
        HiGHS found no optimum.
    """
    n = model.n
    W = window_operator(n, duration, window)
    G = W @ model.M  # detrended window samples = G u + g
    g = W @ (model.M @ np.full(n, model.w1) + model.p_w)
    rows = G.shape[0]
    # variables [u_0 .. u_{n-1}, hi, lo]: G u + g - hi <= 0, lo - G u - g <= 0
    A_ub = np.block([[G, -np.ones((rows, 1)), np.zeros((rows, 1))], [-G, np.zeros((rows, 1)), np.ones((rows, 1))]])
    b_ub = np.concatenate([-g, g])
    mean_row = model.M.mean(axis=0)
    A_eq = np.concatenate([mean_row, [0.0, 0.0]])[None, :]
    b_eq = [p_ref - float(np.mean(model.M @ np.full(n, model.w1) + model.p_w))]
    cost = np.zeros(n + 2)
    cost[n], cost[n + 1] = 1.0, -1.0
    bounds = [u_range if u_range is not None else (None, None)] * n + [(None, None)] * 2
    res = scipy.optimize.linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq, bounds=bounds, method="highs")
    if res.status != 0 or res.x is None or res.fun is None:
        raise RuntimeError(f"linprog: {res.message}")
    return Bound(float(res.fun) * MPA, np.asarray(res.x[:n]))


def valve_range(parameters: Mapping[str, Any]) -> tuple[float, float]:
    """The valve input range (V above u_zero) that acts: the plant takes u_v within
    [U_V_MIN, U_V_MAX] (it refuses a value outside) and ignores what is below u_zero."""
    u_zero = float(parameters.get("u_zero", PLANT_STARTS["u_zero"]))
    return max(U_V_MIN, u_zero) - u_zero, U_V_MAX - u_zero


@dataclass(frozen=True)
class Needed:
    """The valve command that cancels w2 exactly (:func:`needed_voltage`) beside the one that acts.

    Attributes
    ----------
    low, high : float
        Lowest and highest u_v (V) of the exact cancellation.
    acting : tuple of float
        The u_v range (V) the valve acts on (:func:`valve_range` above u_zero).
    """

    low: float
    high: float
    acting: tuple[float, float]

    @property
    def reachable(self) -> bool:
        """Whether exact cancellation fits in the valve's range."""
        return self.acting[0] <= self.low and self.high <= self.acting[1]

    @property
    def label(self) -> str:
        return "reachable" if self.reachable else "voltage-limited"


def needed_voltage(parameters: Mapping[str, Any], rpm: float, p_ref: float) -> Needed:
    """The u_v (V) exact cancellation of the plant's w2 needs at a constant ``p_ref`` (MPa) and
    shaft speed ``rpm``: the regulator equations on the plant's linear model
    (:func:`~smartbrake.controller.cancellation.cancelling_input_range`, ZOH at ``TS``), the mean
    ``p_ref / k_dc - w1`` above u_zero. w2 is the parameters' (amplitude and order); the linear
    model is ``plant_file.loop_plant``'s, the mean of an asymmetric valve's rising and falling
    damping (the dead time does not change the amplitude)."""
    p = {**PLANT_STARTS, **parameters}
    omega = float(p["w2_order"]) * rpm * RPM_TO_RAD_S
    low, high = cancelling_input_range(loop_plant(p), omega, p_ref, float(p["w2_amplitude"]) / MPA, TS)
    u_zero = float(p["u_zero"])
    shift = u_zero - float(p["w1"])
    lo, hi = valve_range(p)
    return Needed(shift + low, shift + high, (u_zero + lo, u_zero + hi))


def voltage_floor(parameters: Mapping[str, Any], rpm: float, p_ref: float, duration: float, window: float) -> float:
    """The smallest residual p_c p-p (Pa; the last ``window`` of ``duration`` s) any u_v in the
    valve's range gives on the plant's linear model (:func:`lp_bound`; the model of
    :func:`needed_voltage`, w2 of order ``w2_order``). 0 where exact cancellation fits in the
    range, without an LP."""
    p = {**PLANT_STARTS, **parameters}
    if needed_voltage(p, rpm, p_ref).reachable:
        return 0.0
    model = periodic_model(loop_plant(p), rpm * float(p["w2_order"]), float(p["w1"]), float(p["w2_amplitude"]) / MPA)
    return lp_bound(model, valve_range(p), p_ref, duration, window).pp


@dataclass(frozen=True)
class Voltage:
    """What the valve must do to cancel a plant's w2 exactly at an operating point (:func:`plant_voltage`).

    Attributes
    ----------
    needed : Needed
        On the plant's mean linearisation (:func:`needed_voltage`): its class.
    rising, falling : float
        The highest u_v (V) on the rising and on the falling valve's model alone.
    floor : float
        The smallest residual p-p (Pa) any u_v in range gives on the mean linearisation
        (:func:`voltage_floor`; 0 where the plant is reachable; NaN where the LP found no optimum).
    """

    needed: Needed
    rising: float
    falling: float
    floor: float


def plant_voltage(parameters: Mapping[str, Any], rpm: float, p_ref: float, duration: float, window: float) -> Voltage:
    """:class:`Voltage` of a HydraulicBrake parameter set at ``rpm`` and a constant ``p_ref`` (MPa), the
    residual the last ``window`` of ``duration`` s."""
    p = {**PLANT_STARTS, **parameters}
    rising = needed_voltage({**p, "valve_zeta_fall": p["valve_zeta"]}, rpm, p_ref)
    falling = needed_voltage({**p, "valve_zeta": p["valve_zeta_fall"]}, rpm, p_ref)
    try:
        floor = voltage_floor(p, rpm, p_ref, duration, window)
    except RuntimeError:  # HiGHS without an optimum: the tables say so rather than losing their runs
        floor = math.nan
    return Voltage(needed_voltage(p, rpm, p_ref), rising.high, falling.high, floor)
