"""The LQR state feedback and the reference gain of section V.

K is designed on the 2-state plant from u only (B_w ignored), discretized by ZOH at Ts:
``x[k+1] = Phi_p x[k] + Gamma_p u[k]``, cost ``sum x^T Q x + R u^2``. The reference gain
N_bar scales r so that p_c = r in steady state under ``u = -K x + N_bar r``.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from smartbrake.errors import InputError


def validate_weights(Q: npt.ArrayLike, R: float, n: int) -> tuple[np.ndarray, float]:
    """Check LQR weights: Q symmetric positive semidefinite (n, n), R > 0.

    Parameters
    ----------
    Q : array_like, shape (n, n)
    R : float
    n : int

    Returns
    -------
    Q : ndarray, shape (n, n)
    R : float
    """
    try:
        Qa = np.array(Q, dtype=float)
    except (TypeError, ValueError):
        raise InputError("Q must be a square matrix of numbers") from None
    if Qa.shape != (n, n) or not np.all(np.isfinite(Qa)):
        raise InputError(f"Q must be a finite {n}x{n} matrix (got shape {Qa.shape})")
    if not np.allclose(Qa, Qa.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(Qa).max())):
        raise InputError("Q must be symmetric")
    if np.linalg.eigvalsh(Qa).min() < -1e-12 * max(1.0, np.abs(Qa).max()):
        raise InputError("Q must be positive semidefinite")
    R = float(R)
    if not math.isfinite(R) or R <= 0.0:
        raise InputError(f"R must be a positive finite number (got {R!r})")
    return Qa, R


def lqr_gain(Phi_p: np.ndarray, Gamma_p: np.ndarray, Q: np.ndarray, R: float) -> np.ndarray:
    """Discrete infinite-horizon LQR gain for a single-input plant.

    Parameters
    ----------
    Phi_p : ndarray, shape (n, n)
    Gamma_p : ndarray, shape (n,)
    Q : ndarray, shape (n, n)
    R : float

    Returns
    -------
    K : ndarray, shape (n,)
        ``u = -K x`` minimises ``sum x^T Q x + R u^2``;
        ``K = (R + Gamma^T P Gamma)^{-1} Gamma^T P Phi`` with P the DARE solution.
    """
    import control  # heavy (it imports matplotlib.pyplot): only a design pays for it

    n = Phi_p.shape[0]
    Q, R = validate_weights(Q, R, n)
    try:
        K, _, _ = control.dlqr(Phi_p, Gamma_p.reshape(n, 1), Q, np.array([[R]]))
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise InputError(f"LQR design failed: {exc}") from None
    return np.asarray(K, dtype=float).reshape(n)


def reference_gain(Phi_p: np.ndarray, Gamma_p: np.ndarray, K: np.ndarray) -> float:
    """Reference gain N_bar giving unit DC gain from r to p_c.

    Parameters
    ----------
    Phi_p : ndarray, shape (n, n)
    Gamma_p : ndarray, shape (n,)
    K : ndarray, shape (n,)

    Returns
    -------
    float
        ``N_bar = 1 / (C1 (I - Phi_p + Gamma_p K)^{-1} Gamma_p)`` with ``C1 = [1, 0, ...]``.
    """
    n = Phi_p.shape[0]
    closed = np.eye(n) - Phi_p + np.outer(Gamma_p, K)
    dc = np.linalg.solve(closed, Gamma_p)[0]
    if not math.isfinite(dc) or dc == 0.0:
        raise InputError("the closed loop has no DC gain from r to p_c; N_bar is undefined")
    return float(1.0 / dc)
