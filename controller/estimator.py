"""The current estimator of section IV (eqs. 7-8) and its gain by pole placement.

Per tick k::

    x_bar[k] = Phi x_hat[k-1] + Gamma u[k-1]               (7)  predict
    x_hat[k] = x_bar[k] + L_c (y[k] - H x_bar[k])          (8)  correct

The estimation error ``e = x - x_hat`` then obeys ``e[k] = (Phi - L_c H Phi) e[k-1]``, so
L_c is chosen such that the eigenvalues of ``Phi - L_c H Phi`` are the requested poles.
This is the transpose of a state-feedback placement on ``(Phi^T, (H Phi)^T)``.

How L_c is made unique and smooth in speed
------------------------------------------
With two outputs, five poles do not fix L_c: for every pole there is a free direction
(the eigenvector). A per-speed "robust" placement (Tits-Yang, ``scipy.signal.place_poles``)
picks these by an iterative optimisation whose optimum jumps from one speed to the next
(we measured gain jumps of ~230 between neighbouring 10 rpm grid points), which would make
linear interpolation of L_c over a speed grid useless. So the free directions are fixed
once, by a Tits-Yang placement at a *reference* model (standstill, ``omega0 = 0``), as
parameter vectors ``g_i`` (one per pole). At any speed the gain then follows from the
parametric eigenstructure assignment

    v_i = (Phi^T - lambda_i I)^{-1} (H Phi)^T g_i,     L_c^T = [g_1 .. g_5] [v_1 .. v_5]^{-1},

which is an analytic function of ``omega0``. At the reference speed it reproduces the
Tits-Yang gain (up to rounding).

Observability, also at standstill
---------------------------------
At ``omega0 = 0`` the w2 model is a double integrator. The augmented model is still
observable from ``y = [p_c, p_o]``: ``dp_c/dt = k_pc (p_o + w2 - p_c)`` gives w2 (and hence
dw2/dt) from the measured pressures, and ``dp_o/dt`` gives w1 because ``k_po k_dc != 0``.
The continuous PBH test holds for every ``omega0 >= 0``. Both measurements are needed:
from p_c alone the standstill model is unobservable (w1 and w2 both act as constants on
p_c). The sampled model loses observability only when ``omega0 Ts`` is a non-zero
multiple of 2 pi (w2 completes whole periods between samples, 60 000 rpm at Ts = 1 ms
for the first order); at ``omega0 Ts = pi`` the two outputs still see w2 and dw2/dt
through the inter-sample response of the plant. :func:`current_estimator_gain` refuses
unobservable designs (:func:`observability_margin` below ``OBSERVABILITY_TOLERANCE``).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from smartbrake.errors import InputError

#: Relative size of the smallest singular value of the (scaled) observability matrix
#: below which a design is refused as unobservable.
OBSERVABILITY_TOLERANCE = 1e-10
#: How far the placed eigenvalues may be from the requested ones before the design is
#: refused as numerically unreliable.
PLACEMENT_TOLERANCE = 1e-7


class EigenvectorParameters(NamedTuple):
    """The fixed free directions of a multi-output placement.

    ``poles[i]`` is placed with parameter vector ``g[i]`` (complex, length = number of
    outputs). Conjugate poles have conjugate parameter vectors, so the gain is real.
    """

    poles: np.ndarray
    g: np.ndarray


def validate_poles(poles: Sequence[complex] | np.ndarray, n: int, max_multiplicity: int) -> np.ndarray:
    """Check a set of discrete-time estimator poles and return them as a complex array.

    Parameters
    ----------
    poles : sequence of complex
        Requested poles in the z-plane.
    n : int
        Number of poles required (the model order).
    max_multiplicity : int
        Largest multiplicity that can be placed (the number of outputs).

    Returns
    -------
    ndarray of complex, shape (n,)
        The poles, with the members of each conjugate pair made exact conjugates.

    Raises
    ------
    InputError
        Wrong count, non-finite, on or outside the unit circle, not closed under
        conjugation, or repeated more than ``max_multiplicity`` times.
    """
    try:
        p = np.asarray(poles, dtype=complex).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InputError(f"estimator_poles must be complex numbers ({exc})") from None
    if p.size != n:
        raise InputError(f"estimator_poles needs exactly {n} poles (got {p.size})")
    if not np.all(np.isfinite(p)):
        raise InputError("estimator_poles must be finite")
    if np.any(np.abs(p) >= 1.0):
        raise InputError(f"estimator_poles must lie strictly inside the unit circle (got {p.tolist()})")
    tol = 1e-12
    result = p.copy()
    used = np.zeros(n, dtype=bool)
    for i in range(n):
        if used[i]:
            continue
        used[i] = True
        if abs(p[i].imag) <= tol:
            result[i] = complex(p[i].real, 0.0)
            continue
        partner = [j for j in range(n) if not used[j] and abs(p[j] - np.conj(p[i])) <= tol]
        if not partner:
            raise InputError(f"estimator_poles: complex pole {p[i]} has no conjugate partner")
        used[partner[0]] = True
        result[partner[0]] = np.conj(p[i])
    for z in result:
        if np.count_nonzero(np.abs(result - z) <= tol) > max_multiplicity:
            raise InputError(f"estimator_poles: pole {z} repeated more than {max_multiplicity} times")
    return result


def observability_margin(Phi: np.ndarray, H: np.ndarray) -> float:
    """Smallest relative singular value of the column-scaled observability matrix.

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
    H : ndarray, shape (p, n)

    Returns
    -------
    float
        ``sigma_min / sigma_max`` of ``O = [H; H Phi; ...; H Phi^(n-1)]`` after scaling
        each column to unit norm (the states have very different scales: dw2/dt reaches
        the outputs only through Ts^2 terms). Zero means unobservable.
    """
    n = Phi.shape[0]
    blocks = [H]
    for _ in range(n - 1):
        blocks.append(blocks[-1] @ Phi)
    O = np.vstack(blocks)
    norms = np.linalg.norm(O, axis=0)
    if np.any(norms == 0.0):
        return 0.0
    s = np.linalg.svd(O / norms, compute_uv=False)
    return float(s[-1] / s[0])


def error_dynamics(Phi: np.ndarray, H: np.ndarray, L_c: np.ndarray) -> np.ndarray:
    """Error dynamics matrix of the current estimator, ``Phi - L_c H Phi``.

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
    H : ndarray, shape (p, n)
    L_c : ndarray, shape (n, p)

    Returns
    -------
    ndarray, shape (n, n)
    """
    return Phi - L_c @ H @ Phi


def eigenvector_parameters(Phi_reference: np.ndarray, H: np.ndarray, poles: np.ndarray) -> EigenvectorParameters:
    """Fix the free directions of the placement by a robust placement at a reference model.

    Parameters
    ----------
    Phi_reference : ndarray, shape (n, n)
        Discrete model at the reference speed (standstill in :func:`current_estimator_gain`).
    H : ndarray, shape (p, n)
        Output matrix.
    poles : ndarray of complex, shape (n,)
        Validated poles, see :func:`validate_poles`.

    Returns
    -------
    EigenvectorParameters
        Poles in the order used, with one unit-norm parameter vector each.
    """
    import scipy.signal  # heavy (1-2 s, 60 MB): only where a design is computed

    A_dual = Phi_reference.T
    B_dual = (H @ Phi_reference).T
    try:
        with warnings.catch_warnings():
            # Tits-Yang may stop before its robustness optimum; that only affects how
            # well-conditioned the directions are, and the placement is verified after.
            warnings.simplefilter("ignore", UserWarning)
            placed = scipy.signal.place_poles(A_dual, B_dual, poles, method="YT")
    except ValueError as exc:
        raise InputError(f"estimator_poles cannot be placed: {exc}") from None
    ordered = np.asarray(placed.requested_poles, dtype=complex)
    F = np.asarray(placed.gain_matrix)
    X = np.asarray(placed.X, dtype=complex)
    g = np.array([F @ X[:, i] for i in range(ordered.size)], dtype=complex)
    for i in range(g.shape[0]):
        k = int(np.argmax(np.abs(g[i]) > 1e-12 * np.linalg.norm(g[i])))
        g[i] *= np.exp(-1j * np.angle(g[i, k])) / np.linalg.norm(g[i])
    # Make conjugate poles carry exactly conjugate parameters, so the gain is real.
    for i in range(ordered.size):
        if ordered[i].imag > 0.0:
            j = int(np.argmin(np.abs(ordered - np.conj(ordered[i]))))
            g[j] = np.conj(g[i])
    return EigenvectorParameters(ordered, g)


def place_with_parameters(Phi: np.ndarray, H: np.ndarray, parameters: EigenvectorParameters) -> np.ndarray:
    """Current-estimator gain by parametric eigenstructure assignment.

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
        Discrete model at the design speed.
    H : ndarray, shape (p, n)
        Output matrix.
    parameters : EigenvectorParameters
        Poles and their fixed parameter vectors, see :func:`eigenvector_parameters`.

    Returns
    -------
    L_c : ndarray, shape (n, p)
        Real gain with ``eig(Phi - L_c H Phi) == parameters.poles``.

    Raises
    ------
    InputError
        A pole coincides with an eigenvalue of ``Phi`` or the eigenvector matrix is
        singular, so the assignment is not defined.
    """
    n = Phi.shape[0]
    A_dual = Phi.T
    B_dual = (H @ Phi).T
    V = np.empty((n, n), dtype=complex)
    for i, (lam, g) in enumerate(zip(parameters.poles, parameters.g)):
        M = A_dual - lam * np.eye(n)
        if np.linalg.cond(M) > 1e12:
            raise InputError(f"estimator pole {lam} coincides with an open-loop eigenvalue of Phi")
        V[:, i] = np.linalg.solve(M, B_dual @ g)
    if np.linalg.cond(V) > 1e12:
        raise InputError("estimator_poles cannot be placed: singular eigenvector matrix")
    F = np.linalg.solve(V.T, parameters.g).T  # F V = G
    if np.max(np.abs(F.imag)) > 1e-8 * max(1.0, np.max(np.abs(F.real))):
        raise InputError("estimator_poles: placement gave a complex gain (poles not conjugate-closed?)")
    return np.ascontiguousarray(F.real.T)


def current_estimator_gain(
    Phi: np.ndarray,
    H: np.ndarray,
    poles: Sequence[complex] | np.ndarray,
    Phi_reference: np.ndarray | None = None,
) -> np.ndarray:
    """Current-estimator gain L_c with ``eig(Phi - L_c H Phi)`` equal to ``poles``.

    Parameters
    ----------
    Phi : ndarray, shape (n, n)
        Discrete augmented model at the design speed.
    H : ndarray, shape (p, n)
        Output matrix.
    poles : sequence of complex
        Requested poles (n of them, conjugate-closed, inside the unit circle).
    Phi_reference : ndarray, shape (n, n), optional
        Model at which the free eigenvector directions are fixed (see the module
        docstring). Default: ``Phi`` itself. :func:`smartbrake.controller.design.design`
        passes the standstill model so that L_c is continuous in speed.

    Returns
    -------
    L_c : ndarray, shape (n, p)

    Raises
    ------
    InputError
        Bad poles, an unobservable model, or a placement that misses the requested
        poles by more than ``PLACEMENT_TOLERANCE``.
    """
    n, p = Phi.shape[0], H.shape[0]
    z = validate_poles(poles, n, p)
    reference = Phi if Phi_reference is None else Phi_reference
    for name, M in (("design model", Phi), ("reference model", reference)):
        if observability_margin(M, H) < OBSERVABILITY_TOLERANCE:
            raise InputError(
                f"the {name} is not observable from y (omega0*Ts near a non-zero multiple of 2 pi?); "
                "choose another design_speed or Ts"
            )
    L_c = place_with_parameters(Phi, H, eigenvector_parameters(reference, H, z))
    achieved = np.linalg.eigvals(error_dynamics(Phi, H, L_c))
    if pole_distance(achieved, z) > PLACEMENT_TOLERANCE:
        raise InputError(f"estimator_poles could not be placed accurately (got {np.sort_complex(achieved)})")
    return L_c


def pole_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between two pole sets after optimal one-to-one matching.

    Parameters
    ----------
    a, b : ndarray of complex, same length

    Returns
    -------
    float
        ``max_i |a_i - b_pi(i)|`` for the matching ``pi`` that minimises the total distance.
    """
    from scipy.optimize import linear_sum_assignment  # heavy, as scipy.signal above

    a = np.asarray(a, dtype=complex)
    b = np.asarray(b, dtype=complex)
    cost = np.abs(a[:, None] - b[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())
