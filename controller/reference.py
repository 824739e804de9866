"""Pure-Python float64 reference of one controller tick; the C FMU is tested against it.

Control law (mode 1, section V: reject w1, not w2)
--------------------------------------------------
All quantities in MPa and V; ``u = u_v - u_zero`` is the deviation from the valve's
virtual zero::

    u        = (N_bar * r - (K[0] * x_hat[0] + K[1] * x_hat[1])) - w1_filtered
    u_v      = u + u_zero
    u_v_sat  = min(max(u_v, u_v_min), u_v_max)
    u_applied = u_v_sat - u_zero          # what the estimator is fed

``w1_filtered`` is the estimate ``x_hat[2]`` of the input-equivalent disturbance w1 (V)
through the Butterworth low-pass; subtracting it cancels w1, because w1 enters the plant
exactly where u does (``k_dc (u + w1)``). ``r`` is the caliper-pressure reference in MPa.
The estimator is fed the *applied* (saturated) input, so saturation does not corrupt the
estimates (no wind-up of w1_hat).

Order of operations in tick k (all arithmetic float64, evaluated exactly as written)
-----------------------------------------------------------------------------------
(a) read ``y[k] = [p_c, p_o]`` (MPa) and ``r[k]`` (MPa);
(b) predict, for i = 0..4::

        acc = 0.0;  for j = 0..4: acc = acc + Phi[i][j] * x_hat[j]
        x_bar[i] = acc + Gamma[i] * u_est

    where ``u_est = u_applied[k-1]``, or ``u_applied[k-1-D]`` with the delay option
    (``D = floor(dead_time / Ts + 0.5)``); inputs before tick 0 are 0;
(c) correct: for m = 0..1::

        acc = 0.0;  for j = 0..4: acc = acc + H[m][j] * x_bar[j]
        innov[m] = y[m] - acc

    then for i = 0..4: ``x_hat[i] = x_bar[i] + (L_c[i][0] * innov[0] + L_c[i][1] * innov[1])``;
    on stale feedback (``tick(..., fresh=False)``, the FMU's ``feedback_age > feedback_age_max``)
    no correction: ``x_hat = x_bar``;
(d) ``w1_filtered = SOS(x_hat[2])``: sections in order, Direct Form II transposed
    (see :mod:`smartbrake.controller.filter`);
(e) compute u and saturate as above; store ``u_applied`` for the next prediction
    (push it into the delay ring buffer); return ``u_v_sat``.

Initial values (``reset()``): ``x_hat[-1] = 0``, ``u[-1] = 0`` (and the whole delay
buffer 0), filter state 0.

Delay ring buffer
-----------------
A fixed array of ``D + 1`` slots and a write index ``head`` (initially 0). In (b) the
estimator reads ``buffer[head]``; in (e) it writes ``buffer[head] = u_applied`` and then
``head = (head + 1) % (D + 1)``. So the slot read is the value written D + 1 ticks ago:
``u_applied[k-1-D]``. With ``D = 0`` this is the no-delay estimator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import DEAD_TIME

from .design import Design
from .filter import SosFilter

#: Default dead time of the valve in s (paper, section III.D).
DEFAULT_DEAD_TIME = DEAD_TIME  # s, the plant's (HydraulicBrake's dead_time)


def control_law(N_bar: float, K: Sequence[float], r: float, x_hat: Sequence[float], w1f: float) -> float:
    """The paper's law ``u = (N_bar r - (K[0] x_hat[0] + K[1] x_hat[1])) - w1f`` (V about ``u_zero``), in the
    FMU's order of operations (model.c ``lqr_law``): mode 1's, and mode 2's on either estimate."""
    return (N_bar * r - (K[0] * x_hat[0] + K[1] * x_hat[1])) - w1f


def _rows(M: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in np.asarray(M, dtype=float))


def delay_ticks(dead_time: float, Ts: float) -> int:
    """Dead time in ticks, ``floor(dead_time / Ts + 0.5)``.

    Parameters
    ----------
    dead_time : float
        Dead time in s (>= 0).
    Ts : float
        Sample time in s.

    Returns
    -------
    int
    """
    dead_time = float(dead_time)
    if not math.isfinite(dead_time) or dead_time < 0.0:
        raise InputError(f"dead_time must be a finite time >= 0 s (got {dead_time!r})")
    return int(math.floor(dead_time / float(Ts) + 0.5))


class ControllerReference:
    """One controller tick at a time, exactly as the C FMU must compute it.

    Parameters
    ----------
    design : Design
        The controller design (``Phi``, ``Gamma``, ``H``, ``L_c``, ``K``, ``N_bar``,
        ``filter_sos``, and the voltage limits from ``design.inputs``).
    delay_estimator_input : bool, optional
        Feed the estimator the applied input delayed by the dead time (default False).
    dead_time : float, optional
        Dead time in s used when ``delay_estimator_input`` is True (default 0.02).

    Examples
    --------
    >>> from smartbrake.controller.design import design
    >>> from smartbrake.controller.reference import ControllerReference
    >>> ctrl = ControllerReference(design())
    >>> u_v = ctrl.tick(0.5, 0.0, 0.0)
    """

    def __init__(self, design: Design, *, delay_estimator_input: bool = False, dead_time: float = DEFAULT_DEAD_TIME) -> None:
        self.design = design
        self._Phi = _rows(design.Phi)
        self._Gamma = tuple(float(v) for v in design.Gamma)
        self._H = _rows(design.H)
        self._L = _rows(design.L_c)
        self._K = tuple(float(v) for v in design.K)
        self._N_bar = float(design.N_bar)
        self._u_zero = float(design.inputs.u_zero)
        self._u_v_min = float(design.inputs.u_v_min)
        self._u_v_max = float(design.inputs.u_v_max)
        self._n = len(self._Gamma)
        self.delay_estimator_input = bool(delay_estimator_input)
        self.delay_ticks = delay_ticks(dead_time, design.inputs.Ts) if self.delay_estimator_input else 0
        self._filter = SosFilter(design.filter_sos)
        self.reset()

    def reset(self) -> None:
        """Back to the initial values: x_hat = 0, past inputs = 0, filter state = 0."""
        self._x_hat = [0.0] * self._n
        self._x_bar = [0.0] * self._n
        self._innovation = [0.0] * len(self._H)
        self._buffer = [0.0] * (self.delay_ticks + 1)
        self._head = 0
        self._filter.reset()
        self._w1_filtered = 0.0
        self._u = 0.0
        self._u_applied = 0.0
        self._u_v = self._u_zero
        self._ticks = 0

    def tick(self, p_ref_MPa: float, p_c_MPa: float, p_o_MPa: float, *, fresh: bool = True) -> float:
        """Run one controller tick.

        Parameters
        ----------
        p_ref_MPa : float
            Caliper pressure reference r[k].
        p_c_MPa, p_o_MPa : float
            Measured caliper and valve outlet pressures y[k].
        fresh : bool, optional
            The measurement is fresh (the FMU's ``feedback_age <= feedback_age_max``; default True).
            A stale one is not corrected with: (c) is skipped, ``x_hat = x_bar`` and the innovation is 0.

        Returns
        -------
        float
            Saturated valve voltage u_v[k] in V, to be held until the next tick.
        """
        n = self._n
        # (a) read
        r = float(p_ref_MPa)
        y = (float(p_c_MPa), float(p_o_MPa))
        # (b) predict
        u_est = self._buffer[self._head]
        x_hat = self._x_hat
        x_bar = [0.0] * n
        for i in range(n):
            acc = 0.0
            row = self._Phi[i]
            for j in range(n):
                acc = acc + row[j] * x_hat[j]
            x_bar[i] = acc + self._Gamma[i] * u_est
        # (c) correct, on fresh feedback only
        innov = [0.0] * len(self._H)
        new_hat = list(x_bar)
        if fresh:
            for m, row in enumerate(self._H):
                acc = 0.0
                for j in range(n):
                    acc = acc + row[j] * x_bar[j]
                innov[m] = y[m] - acc
            for i in range(n):
                L = self._L[i]
                new_hat[i] = x_bar[i] + (L[0] * innov[0] + L[1] * innov[1])
        # (d) filter w1_hat
        w1f = self._filter.step(new_hat[2])
        # (e) control law, saturation, store the applied input
        u = control_law(self._N_bar, self._K, r, new_hat, w1f)
        u_v = u + self._u_zero
        u_v_sat = min(max(u_v, self._u_v_min), self._u_v_max)
        u_applied = u_v_sat - self._u_zero
        self._buffer[self._head] = u_applied
        self._head = (self._head + 1) % len(self._buffer)

        self._x_bar = x_bar
        self._innovation = innov
        self._x_hat = new_hat
        self._w1_filtered = w1f
        self._u = u
        self._u_applied = u_applied
        self._u_v = u_v_sat
        self._ticks += 1
        return u_v_sat

    @property
    def ticks(self) -> int:
        """Number of ticks since the last reset."""
        return self._ticks

    @property
    def x_hat(self) -> np.ndarray:
        """Current estimate x_hat[k] = [p_c, p_o, w1, w2, dw2/dt] (copy)."""
        return np.array(self._x_hat)

    @property
    def x_bar(self) -> np.ndarray:
        """Prediction x_bar[k] of the last tick (copy)."""
        return np.array(self._x_bar)

    @property
    def innovation(self) -> np.ndarray:
        """Innovation y[k] - H x_bar[k] of the last tick (copy)."""
        return np.array(self._innovation)

    @property
    def w1_hat(self) -> float:
        """Estimate of the input-equivalent disturbance w1 in V."""
        return self._x_hat[2]

    @property
    def w2_hat(self) -> float:
        """Estimate of the caliper-side disturbance w2 in MPa."""
        return self._x_hat[3]

    @property
    def w1_filtered(self) -> float:
        """Low-pass filtered w1 estimate in V, as used by the control law."""
        return self._w1_filtered

    @property
    def u_unsaturated(self) -> float:
        """Control law output u[k] before saturation, in V relative to u_zero."""
        return self._u

    @property
    def u_applied(self) -> float:
        """Applied input u[k] = u_v_sat - u_zero in V, fed to the estimator."""
        return self._u_applied

    @property
    def u_v(self) -> float:
        """Saturated valve voltage of the last tick in V (u_zero before the first tick)."""
        return self._u_v
