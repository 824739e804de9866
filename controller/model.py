"""The linear hydraulic model of the paper (section III) and its ZOH discretization.

Units are the paper's: pressures in MPa, voltages in V, time in s. The control input is
the deviation from the valve's virtual zero, ``u = u_v - 7 V``; the input-equivalent
disturbance ``w1`` is in V, the caliper-side disturbance ``w2`` in MPa.

The builders take the disturbance frequency ``omega0`` (rad/s) as a plain argument so
that a speed-scheduled design (``omega0 = w2_order * shaft_speed``) can call them per
speed; nothing here caches or assumes a constant speed.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from smartbrake.errors import InputError

#: Number of states of the plant, X = [p_c, p_o].
N_PLANT_STATES = 2
#: Number of states of the augmented model, X_a = [p_c, p_o, w1, w2, dw2/dt].
N_AUGMENTED_STATES = 5
#: Number of measured outputs, y = [p_c, p_o].
N_OUTPUTS = 2
#: Names of the augmented states, in order.
AUGMENTED_STATE_NAMES: tuple[str, ...] = ("p_c", "p_o", "w1", "w2", "dw2")


class StateSpace(NamedTuple):
    """Continuous-time matrices ``dx/dt = A x + B u``, ``y = C x`` (single input u)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray


class DiscreteModel(NamedTuple):
    """ZOH-discretized model ``x[k+1] = Phi x[k] + Gamma u[k]``, ``y[k] = H x[k]``."""

    Phi: np.ndarray
    Gamma: np.ndarray
    H: np.ndarray


def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise InputError(f"{name} must be a positive finite number (got {value!r})")
    return value


def disturbance_frequency(shaft_speed: float, w2_order: float = 1.0) -> float:
    """Angular frequency of the w2 disturbance for a given shaft speed.

    Parameters
    ----------
    shaft_speed : float
        Shaft speed in rad/s (``>= 0``).
    w2_order : float, optional
        Order of the disturbance: how many w2 periods per shaft revolution (default 1,
        the paper's "frequency close to the frequency of the shaft rotation").

    Returns
    -------
    float
        ``omega0 = w2_order * shaft_speed`` in rad/s.
    """
    shaft_speed = float(shaft_speed)
    if not math.isfinite(shaft_speed) or shaft_speed < 0.0:
        raise InputError(f"design_speed must be a finite speed >= 0 rad/s (got {shaft_speed!r})")
    return _check_positive("w2_order", w2_order) * shaft_speed


def plant_matrices(k_pc: float, k_po: float, k_dc: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Plant matrices of eqs. (5)-(6): state X = [p_c, p_o], w = [w1, w2].

    Parameters
    ----------
    k_pc : float
        Hydraulic line / caliper constant in 1/s (paper: 40).
    k_po : float
        Valve internal regulation constant in 1/s (paper: 70).
    k_dc : float
        Valve steady-state gain in MPa/V (paper: 0.35).

    Returns
    -------
    A : ndarray, shape (2, 2)
    B_u : ndarray, shape (2,)
    B_w : ndarray, shape (2, 2)
    C : ndarray, shape (2, 2)
    """
    k_pc = _check_positive("k_pc", k_pc)
    k_po = _check_positive("k_po", k_po)
    k_dc = _check_positive("k_dc", k_dc)
    A = np.array([[-k_pc, k_pc], [k_pc, -k_pc - k_po]])
    B_u = np.array([0.0, k_po * k_dc])
    B_w = np.array([[0.0, k_pc], [k_po * k_dc, 0.0]])
    C = np.eye(N_PLANT_STATES)
    return A, B_u, B_w, C


def disturbance_matrices(omega0: float) -> tuple[np.ndarray, np.ndarray]:
    """Disturbance model of section III.E: X_d = [w1, w2, dw2/dt], w = C_d X_d.

    Parameters
    ----------
    omega0 : float
        Angular frequency of w2 in rad/s. ``omega0 = 0`` makes w2 a double integrator
        (a ramp), which is still observable through p_c (see
        :func:`smartbrake.controller.estimator.current_estimator_gain`).

    Returns
    -------
    A_d : ndarray, shape (3, 3)
    C_d : ndarray, shape (2, 3)
    """
    omega0 = float(omega0)
    if not math.isfinite(omega0) or omega0 < 0.0:
        raise InputError(f"omega0 must be a finite frequency >= 0 rad/s (got {omega0!r})")
    A_d = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -(omega0**2), 0.0]])
    C_d = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    return A_d, C_d


def augmented_model(k_pc: float, k_po: float, k_dc: float, omega0: float) -> StateSpace:
    """Continuous augmented model of section III.F, X_a = [p_c, p_o, w1, w2, dw2/dt].

    ``A_a = [[A, B_w C_d], [0, A_d]]``, ``B_a = [B_u; 0]``, ``C_a = [C, 0]``.

    Parameters
    ----------
    k_pc, k_po, k_dc : float
        Plant constants, see :func:`plant_matrices`.
    omega0 : float
        Angular frequency of w2 in rad/s.

    Returns
    -------
    StateSpace
        ``A`` (5, 5), ``B`` (5,), ``C`` (2, 5).
    """
    A, B_u, B_w, C = plant_matrices(k_pc, k_po, k_dc)
    A_d, C_d = disturbance_matrices(omega0)
    n, nd = N_PLANT_STATES, A_d.shape[0]
    A_a = np.zeros((n + nd, n + nd))
    A_a[:n, :n] = A
    A_a[:n, n:] = B_w @ C_d
    A_a[n:, n:] = A_d
    B_a = np.concatenate([B_u, np.zeros(nd)])
    C_a = np.hstack([C, np.zeros((C.shape[0], nd))])
    return StateSpace(A_a, B_a, C_a)


def discretize_zoh(model: StateSpace, Ts: float) -> DiscreteModel:
    """Zero-order-hold discretization of a single-input model.

    Parameters
    ----------
    model : StateSpace
        Continuous-time matrices; ``B`` is a 1-D vector.
    Ts : float
        Sample time in s.

    Returns
    -------
    DiscreteModel
        ``Phi = exp(A Ts)``, ``Gamma = int_0^Ts exp(A s) ds B``, ``H = C``.
    """
    Ts = _check_positive("Ts", Ts)
    A, B, C = model
    n = A.shape[0]
    import scipy.signal  # heavy (1-2 s, 60 MB): only where a design is computed

    Phi, Gamma, H, _, _ = scipy.signal.cont2discrete(
        (A, B.reshape(n, 1), C, np.zeros((C.shape[0], 1))), Ts, method="zoh"
    )
    return DiscreteModel(np.asarray(Phi), np.asarray(Gamma).reshape(n), np.asarray(H))


def discrete_augmented_model(k_pc: float, k_po: float, k_dc: float, omega0: float, Ts: float) -> DiscreteModel:
    """ZOH-discretized augmented model: ``Phi`` (5, 5), ``Gamma`` (5,), ``H`` (2, 5).

    Parameters
    ----------
    k_pc, k_po, k_dc : float
        Plant constants, see :func:`plant_matrices`.
    omega0 : float
        Angular frequency of w2 in rad/s.
    Ts : float
        Sample time in s.

    Returns
    -------
    DiscreteModel
    """
    return discretize_zoh(augmented_model(k_pc, k_po, k_dc, omega0), Ts)


def discrete_plant_model(k_pc: float, k_po: float, k_dc: float, Ts: float) -> DiscreteModel:
    """ZOH-discretized 2-state plant from ``u`` only (B_w ignored), as used for the LQR.

    Parameters
    ----------
    k_pc, k_po, k_dc : float
        Plant constants, see :func:`plant_matrices`.
    Ts : float
        Sample time in s.

    Returns
    -------
    DiscreteModel
        ``Phi`` (2, 2), ``Gamma`` (2,), ``H`` (2, 2).
    """
    A, B_u, _, C = plant_matrices(k_pc, k_po, k_dc)
    return discretize_zoh(StateSpace(A, B_u, C), Ts)
