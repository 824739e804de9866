"""Pure-Python float64 reference of one mode-2 tick (w2 cancellation); the C FMU equals it
to rounding. The design behind it is :mod:`smartbrake.controller.cancellation`.

Order of operations in tick k (all arithmetic float64, evaluated exactly as written)
-----------------------------------------------------------------------------------
(a) read ``y = [p_c, p_o]`` and ``r`` (MPa) and the shaft speed (rad/s);
    ``omega = w2_order * |speed|``, clamped to ``[sched_omega[0], sched_omega[N-1]]``;
(b) schedule: the largest ``i <= N-2`` with ``sched_omega[i] <= omega``,
    ``t = (omega - sched_omega[i]) / (sched_omega[i+1] - sched_omega[i])`` and
    ``M = M[i] + t * (M[i+1] - M[i])`` for ``Phi_w2``, ``L_c``, ``Pi_po``, ``L``,
    ``kappa_inv``, ``harm_G`` and ``afc_G``;
(c) the estimator model: ``Phi`` (the parameter) with ``Phi[0:2, 3:5] = Phi_w2`` and
    ``Phi[3:5, 3:5] = oscillator(omega, Ts)``
    (:func:`~smartbrake.controller.cancellation.oscillator`);
(d) predict and correct exactly as mode 1 (:mod:`smartbrake.controller.reference`), with
    ``u_est = u_slow[k-1] + u_La[k-1-D]`` (only the cancelling part delayed; see (f));
(e) ``w1_f = SOS(x_hat[2])``;
(e') the tracking filter of the oscillator state (a narrow observer at omega driven by the
    estimate ``x_hat[3]``): ``rho = exp(-track_sigma * Ts)``, ``S = oscillator(omega, Ts)``,
    ``l0 = 1 - rho * rho``, ``l1 = S[0][0] * ((1 - rho) * (1 - rho)) / S[0][1]``;
    ``v0 = S[0][0] * wf0 + S[0][1] * wf1``, ``v1 = S[1][0] * wf0 + S[1][1] * wf1``,
    ``d = x_hat[3] - v0``, ``wf0 = v0 + l0 * d``, ``wf1 = v1 + l1 * d``. Below, ``w`` means
    ``[wf0, wf1]`` (in place of ``x_hat[3:5]``);
(f) fade ``s`` (0 up to ``omega_min``, linear to 1 at ``2 omega_min``, 1 above; with
    ``omega_min = 0``: 1 for ``omega > 0``): the cancellation is off near standstill, where
    w2 is a constant the paper does not see (section V: no w2 at 0 rpm);
    ``J0 = w[1] / omega`` (0 when ``omega == 0``), ``J1 = -omega * w[0]``;
    ``wc0 = a w[0] + b J0``, ``wc1 = a w[1] + b J1`` (the phasor times ``c``), and its
    quadrature ``jc0 = wc1 / omega`` (0 at 0), ``jc1 = -omega * wc0``;
    ``[wd0, wd1] = oscillator(omega, D Ts) [wc0, wc1]`` (row by row, ``m0 * wc0 + m1 * wc1``),
    ``[jd0, jd1]`` likewise from ``[jc0, jc1]``;
    ``u_tr = s * (K[1] * (Pi_po[0] * wc0 + Pi_po[1] * wc1))`` (the trajectory term, which in
    steady state cancels the feedback's reaction to p_o = Pi_po w),
    ``u_L = s * (L[0] * wd0 + L[1] * wd1)`` (the valve input that cancels) and its quadrature
    ``u_q = s * (L[0] * jd0 + L[1] * jd1)``;
    ``u_base = (N_bar r - (K[0] x_hat[0] + K[1] x_hat[1])) - w1_f``; while ``guard < 1``,
    ``u_base = guard * u_base + (1 - guard) * u_m1`` with ``u_m1`` mode 1's law on mode 1's own
    estimate (the base design's ``Phi`` and ``L_c``, fed ``u_applied[k-1]``, corrected on fresh feedback,
    its own ``SOS`` for ``w1_f``; run every tick between (e) and (e'));
    ``v_base = (u_base + u_tr) + u_zero``, ``u_ff = u_tr + u_L``;
    headroom ``h = min(u_v_max - v_base, v_base - u_v_min)``: if ``h <= 0`` then ``u_ff = 0``,
    else if ``u_L^2 + u_q^2 > h^2`` scale ``u_ff`` by ``h / sqrt(u_L^2 + u_q^2)`` (the
    cancelling sine is shrunk to fit the valve range instead of being clipped: no
    harmonics; its per-tick shrink does shift the mean: cancellation point 5) and call the tick limited;
    ``u = u_base + u_ff``, ``u_v = clamp(u + u_zero, u_v_min, u_v_max)``, saturated when
    limited or ``u_v != u + u_zero``; ``u_applied = u_v - u_zero``; ``u_La`` is ``u_L``
    times the same shrink factor (0 when ``h <= 0``) and goes into the delay buffer,
    ``u_slow = u_applied - u_La`` is kept for the next tick. All of ``u_tr``, ``u_L``,
    ``u_q`` carry the factor ``s * guard`` (computed as ``sg = s * guard`` first);
(g) monitors: ``alpha = 1 - exp(-guard_sigma Ts)``, ``sat_f += alpha (saturated - sat_f)``;
    ``q`` as below (``q_re = 0`` at ``omega = 0``); if ``s > 0`` and ``q2 > adapt_q2_min``:
    ``P0 += alpha (p_re - P0)``, ``P1 += alpha (p_im - P1)``, ``Q += alpha (q2 - Q)`` with
    ``[p_re, p_im] = [(2 e) q_re, -(2 e) q_im]`` times ``GUARD_E_CLIP / |E|`` when ``|E|`` is
    above GUARD_E_CLIP, else all three decay (``P -= alpha P``); ``mon_t += Ts`` (on every
    tick of (g)) while below ``settle = GUARD_SETTLE / guard_sigma`` (infinite at 0); the hold:
    ``lp = 1 - exp(-track_sigma Ts)``, ``op += lp ([omega, r] - op)``; if ``|omega - op[0]| >
    guard_rearm op[0]`` or ``|r - op[1]| > guard_rearm |op[1]|`` then ``hold_t = 0``, else
    ``hold_t += Ts`` while below ``hold = ADAPT_HOLD / track_sigma`` (0 at 0); ``hold_r`` likewise, reset when the
    reference is off, or ``omega`` is off with ``hold_t < hold`` and ``hold_r < hold`` (both before this tick's reset). Then the adaptation
    (below, with ``E`` scaled to ``|E| <= 1`` and ``g = adapt_gain * s * guard``), then the
    guard (if ``guard_fade_out > 0``; code of :meth:`Mode2Reference.tick`): re-arm if
    tripped and the frequency or the reference moved by ``guard_rearm`` (monitors and ``mon_t`` reset);
    the level monitor (:meth:`Mode2Reference._level_monitor`, model.c ``level_monitor``, after the
    adaptation; cancellation docstring, 7) on every tick of (g) with ``s > 0`` and ``q2 > adapt_q2_min``,
    whose trip sets ``guard = 0`` at once; all of ``sg`` and the per-tick step's ``g`` carry a factor
    0 while it measures mode 1's level (else 1);
    trouble = ``c`` at its bound (``|c-1|^2 >= 0.999 c_max^2``) or ``mon_t >= settle``,
    ``sat_f > guard_sat_max`` and ``P0^2 + P1^2 > e_max^2 Q^2``; trouble trips it (the operating point is kept);
    without windows it keeps ``x = c - 1`` (the AFC's ``U_1``) as ``mem_x`` and ``mem_on`` (:meth:`Mode2Reference._remember`,
    model.c ``guard_remember``, which the growth trip's memory shares), which a re-arm by a move
    of the frequency clears; untripped with ``mem_on`` and no windows, ``Re(x conj mem_x) > GUARD_MEMORY |mem_x|^2``
    (before trouble) trips it with ``guard = 0`` at once and the remembered why; then (untripped, no AFC, no windows,
    ``sg == 1``, ``hold_t >= hold``, ``Q > 0``) the growth trip: ``pe = |P| / Q`` below ``gw_min`` sets ``gw_min = pe``
    and ``gw_c = c``, else ``pe > GUARD_GROW gw_min``, ``pe > GUARD_GROW_E e_max``, ``sat_f > guard_sat_max`` and
    ``|c - gw_c| >= GUARD_GROW_DC`` trip it (GROWTH, remembered as above) with ``guard = 0``; otherwise ``gw_min = inf``;
    a move (``hold_t = 0``) from
    ``hold_t >= hold`` with ``mon_t >= settle`` and ``Q > 0`` keeps ``mv_e = |P| / Q`` (``mv_on``); with the AFC, no
    windows, ``mv_on`` and ``GUARD_MOVE_E mv_e < e_max``, trouble's ``e_max`` is ``GUARD_MOVE_E mv_e`` and its trip sets ``guard = 0``;
    tripped: ``guard -= Ts / guard_fade_out`` (to 0, where ``c = 1``), else
    ``guard += Ts / guard_fade_in`` (to 1).
    Adapt, if ``s > 0``, not saturated, ``adapt_gain > 0`` and ``hold_t >= hold`` (the AFC's ``U_1`` with
    ``w2_afc = 2``: or ``hold_r >= hold``; the harmonics only with ``hold_t >= hold``): ``q_re = w[1] / omega``,
    ``q_im = w[0]``, ``q2 = q_re * q_re + q_im * q_im``; if ``q2 > adapt_q2_min``:
    ``e = y[0] - r``, ``f = 2 e / q2``, ``E_re = f q_re``, ``E_im = -f q_im``,
    ``g = adapt_gain * s``, ``a = a - g (E_re k_re - E_im k_im)``,
    ``b = b - g (E_re k_im + E_im k_re)`` (``[k_re, k_im] = kappa_inv``); then if
    ``(a - 1)^2 + b^2 > c_max^2`` scale ``a - 1`` and ``b`` by ``c_max / sqrt(...)``.

(h) stale feedback (``feedback_age > feedback_age_max``; cancellation docstring, 10): (d)
    predicts only (``x_hat = x_bar``), (e') predicts only (``d = 0``), (g) is skipped;
(i) harmonics ``h = 2 .. adapt_harmonics`` (cancellation docstring, 9): ``z = q / |q|``,
    ``u_h = sg Re(U_h z^h)`` added to ``u_ff`` and to the delayed part ``u_La``, the shrink
    of (f) on ``|u_L + j u_q| + sum sg |U_h|``; in (g), after ``c``, each ``U_h`` takes its
    Newton step with ``G_h`` (``sched_harm_G``, interpolated as in (b));
(j) with ``adapt_id_dwell > 0`` the identification of ``c`` (cancellation docstring, 8 and 9;
    :meth:`Mode2Reference._window`, :class:`LoopIdentifier`) instead of the per-tick step of
    ``c`` in (g), and the guard of each ``U_h`` by the windows' mean square, on every tick
    of (g) with ``s > 0`` and ``q2 > adapt_q2_min``; the guard's saturation trip is off then. The
    hybrid (``id_pt``): after a window at or below ``adapt_id_e_ok``, (g)'s per-tick step of ``c``
    with ``kappa_inv = 1 / kappa`` identified (the design's if none) and ``|c - 1|`` bounded to
    ``ID_BOUND c_max``; back to windows (:meth:`Mode2Reference._to_windows`) at that bound, or at
    a window's end that was limited or has ``|E| > adapt_id_e_ok`` and ``|E| >=`` the last one's. After a move
    of the operating point (not from the start) a limited window with ``|E| < ID_LIMITED`` times the best holds
    ``x``; the next one at that ``x``, limited and below it again, is the best point (:meth:`LoopIdentifier.point`).
(k) ``w2_afc = 1``, the fundamental by an adaptive feed-forward (cancellation docstring, 8):
    ``c = 0`` from the start and at the guard's fade-out; ``u_1 = sg Re(U_1 z)`` added to ``u_ff``
    and ``u_La`` after the shrink of (f) (outside it); then the headroom on the total command
    (:meth:`Mode2Reference._afc_headroom`), and out of it (``ex > 0``, with ``sg > 0``) ``U_1`` times
    ``1 - (rate / AFC_PULL_DIV) Ts min(ex, |U_1|) / |U_1|``, ``rate = omega / AFC_LP_DIV``
    (``track_sigma`` at 0); such a tick counts as limited in a window. In (g) the per-tick step is
    :meth:`Mode2Reference._afc_step` in place of ``c``'s, from the start (``id_pt`` set at every
    restart); a window's end with ``id_pt`` goes back to windows only on ``|E|`` not falling, and not
    while a harmonic is on trial (its ``p0`` measured, not off), whatever the window (a window's end
    with ``id_pt`` and no best point makes its ``|E|`` the best; one below the best makes it the best and
    the ``U_1`` of then the best point: the windows' fall-back after the hand-over); a window that turns a
    harmonic off (above ``ID_MARGIN^2 p0``) is no point of ``U_1``'s,
    which goes back to its value where ``p0`` was measured (``id_hx``), ``id_plast = inf``
    (cancellation docstring, 9); a window's end
    without ``id_pt`` takes a point of ``x = U_1`` with the prior ``G_1 / |q|`` (``sched_afc_G``), centre 0,
    radius the valve's range; on a move of the operating point ``U_1`` is first multiplied by
    ``M(omega) / M(omega_old)`` (:meth:`Mode2Reference._afc_model`); ``c`` has no bound trip.
    ``w2_afc = 2``: the same with ``z_a = exp(j th)`` in place of ``z`` for ``u_1``, the headroom,
    the AFC's step and its windows (``E_a = 2 e conj(z_a) / |q|``), ``th`` the w2 frequency
    integrated (``th += omega Ts`` at each tick's end, less ``2 pi floor(th / 2 pi)`` from
    ``2 pi`` on; 0 at the start).

Initial values: ``x_hat = 0``, past inputs 0, filter states 0, ``wf = 0``, ``c = a + jb = 1``,
``guard = 1``, monitors 0, ``mon_t = hold_t = 0``, ``op = [0, 0]``, not tripped, every ``U_h = 0``, no identified point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .cancellation import (ADAPT_HOLD, AFC_LP_DIV, AFC_OVER, AFC_PULL_DIV, GUARD_E_CLIP, GUARD_GROW, GUARD_GROW_DC, GUARD_GROW_E,
                           GUARD_MEMORY, GUARD_MOVE_E, GUARD_SETTLE, HARM_C_SETTLED,
                           HARM_G_MIN, ID_AGREE, ID_BOUND, ID_FAILS, ID_LIMITED, ID_MARGIN,
                           ID_MAX_LEN, ID_MOVED, ID_SETTLE, LEVEL_DWELL, LEVEL_FLOOR, LEVEL_FRAC, LEVEL_GROW, LEVEL_MARGIN, LEVEL_RISES,
                           LEVEL_AFC_FLAT, LEVEL_BACK, LEVEL_RAILS, LEVEL_SETTLE, LEVEL_STEP, LEVEL_WORSE, MAX_HARMONICS,
                           TWO_PI, GuardTrip, LevelState, Mode2Design, oscillator)
from .filter import SosFilter
from .reference import control_law

Cplx = tuple[float, float]


def _cmul(a: Cplx, b: Cplx) -> Cplx:
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def _cdiv(a: Cplx, b: Cplx) -> Cplx:
    d = b[0] * b[0] + b[1] * b[1]
    return ((a[0] * b[0] + a[1] * b[1]) / d, (a[1] * b[0] - a[0] * b[1]) / d)


def _f(M: np.ndarray) -> list:
    return np.asarray(M, dtype=float).tolist()


def _afc_limited_step(kap: Cplx, fails: int, E: Cplx, x: list[float]) -> list[float]:
    """model.c ``afc_limited_step``: from the AFC's window after a move that the headroom limited, no better point known,
    ``U_1 - 2^-fails E / kappa`` without the step's part that would grow ``|U_1|``."""
    v2 = x[0] * x[0] + x[1] * x[1]
    if v2 <= 0.0 or kap[0] * kap[0] + kap[1] * kap[1] <= 0.0:
        return x
    lam = math.ldexp(1.0, -fails)
    st = _cdiv(E, kap)
    st = (-lam * st[0], -lam * st[1])
    dot = st[0] * x[0] + st[1] * x[1]
    if dot > 0.0:
        st = (st[0] - (dot / v2) * x[0], st[1] - (dot / v2) * x[1])
    return [x[0] + st[0], x[1] + st[1]]


def _response(G: Cplx) -> Cplx:
    """A loop response ``G_h`` or ``G_1`` (MPa/V) raised to at least HARM_G_MIN in magnitude (model.c
    ``bounded_response``): a Newton step divides by it."""
    g2 = G[0] * G[0] + G[1] * G[1]
    if g2 < HARM_G_MIN * HARM_G_MIN:
        fg = HARM_G_MIN / math.sqrt(g2 if g2 > 0.0 else HARM_G_MIN * HARM_G_MIN)
        G = (G[0] * fg, G[1] * fg)
    return G


class LoopIdentifier:
    """The online identification of one harmonic's loop response (model.c ``id_point``;
    cancellation docstring, 8): points ``(x, E)`` of windows at a constant ``x`` (``c`` or
    ``U_h``), a secant for ``kappa``, ``E0`` measured at ``x = 0`` or extrapolated; after a move of the
    operating point (``moved``) a valve-limited window far below the best (``ID_LIMITED``), measured so twice
    at one ``x``, is the best point (``blim``)."""

    def __init__(self) -> None:
        self.kap: Cplx = (0.0, 0.0)
        self.kknown = False
        self.e0: Cplx = (0.0, 0.0)
        self.px: Cplx = (0.0, 0.0)
        self.pe: Cplx = (0.0, 0.0)
        self.bx: Cplx = (0.0, 0.0)
        self.be: Cplx = (0.0, 0.0)
        self.blim = False  # the best point's window was valve-limited (ID_LIMITED)
        self.moved = False  # the operating point moved since the start (set by Mode2Reference)
        self.restart(True)

    def restart(self, far_away: bool, fundamental: bool = False, keep_trial: bool = False) -> None:
        """Forget the points of the last operating point (``kappa`` too if ``far_away``); the
        fundamental's warm start (``kappa`` kept) takes a cautious first step; ``keep_trial``: a
        harmonic keeps its trial's verdict (``E0`` known, failed steps) across a near move."""
        self.have = 0
        self.best = math.inf
        self.bx = (0.0, 0.0)  # the fallback before any point: mode 1
        self.blim = False
        if far_away:
            self.kknown = False
        if keep_trial:
            return
        self.e0known = 0  # 1: measured at x = 0; 2: extrapolated by the secant
        self.fails = 0
        if not far_away and fundamental and self.kknown:
            self.fails = ID_FAILS - 1  # warm: c and kappa of before, a cautious first step

    def point(self, E: Cplx, prior: Cplx, e_ok: float, e_max: float, limited: bool, fundamental: bool, ctr: Cplx,
              rad: float, x: list[float]) -> None:
        """A window's point ``(x, E)``; ``x`` takes the next value in place."""
        mag = math.sqrt(E[0] * E[0] + E[1] * E[1])
        known_before = self.kknown
        if x[0] == 0.0 and x[1] == 0.0:  # nothing cancelled: mode 1's residual
            self.e0 = E
            self.e0known = 1
        if not self.kknown:
            self.kap = prior
        if self.have > 0:
            dE = (E[0] - self.pe[0], E[1] - self.pe[1])
            dx = (x[0] - self.px[0], x[1] - self.px[1])
            kd = _cmul(self.kap, dx)
            if dE[0] * dE[0] + dE[1] * dE[1] > e_ok * e_ok and kd[0] * kd[0] + kd[1] * kd[1] > e_ok * e_ok:
                self.kap = _cdiv(dE, dx)
                self.kknown = True
        kap = self.kap
        if self.e0known != 1 and self.kknown:
            d = _cmul(kap, (x[0], x[1]))
            self.e0 = (E[0] - d[0], E[1] - d[1])
            self.e0known = 2
        worse = bool(self.e0known) and mag > ID_MARGIN * math.sqrt(self.e0[0] * self.e0[0] + self.e0[1] * self.e0[1]) + e_ok
        at_best = x[0] == self.bx[0] and x[1] == self.bx[1] and self.have > 0
        # a limited window far below the best: a candidate, the best point once measured so again at its x
        cand = limited and self.moved and e_ok < self.best < math.inf and mag < ID_LIMITED * self.best
        confirmed = cand and (x[0], x[1]) == self.px
        improved = mag < self.best and (not limited or confirmed)
        first = self.best == math.inf
        # an unlimited best point measured again limited, twice in a row, the two within ID_AGREE |E| + e_ok of each
        # other and both more than that above its figure: the figure was a passing dip, so they replace it and give
        # back one halving: the search steps again
        band = ID_AGREE * mag + e_ok
        d_re, d_im = E[0] - self.pe[0], E[1] - self.pe[1]
        again = (at_best and limited and not self.blim and not improved and (x[0], x[1]) == self.px
                 and mag - self.best > band and math.sqrt(self.pe[0] * self.pe[0] + self.pe[1] * self.pe[1]) - self.best > band
                 and math.sqrt(d_re * d_re + d_im * d_im) <= band)
        if improved or again or (at_best and (not limited or self.blim)):
            self.best = mag  # a better point, or the best one measured again (a limited best, limited or not)
            self.bx = (x[0], x[1])
            self.be = E
            self.blim = limited
        if again:
            self.fails = self.fails - 1 if self.fails > 0 else 0
        elif improved and at_best:  # measured better again: one more try; not mode 1 (x = 0) once the steps ran out there
            if x[0] != 0.0 or x[1] != 0.0 or self.fails < ID_FAILS:  # (its own level moves: no evidence for a step)
                self.fails = self.fails - 1 if self.fails > 0 else 0
        elif improved:
            self.fails = self.fails if first else 0  # a first point keeps a warm start's caution
        elif known_before and not at_best and (x[0], x[1]) != self.px and not cand:
            self.fails = self.fails + 1  # a step that did not help (x where it was: a re-measurement, no step)
        self.px = (x[0], x[1])
        self.pe = E
        self.have = self.have + 1
        if limited and self.e0known and not worse and self.best == math.inf and self.bx == (0.0, 0.0) and self.fails >= ID_FAILS:
            x[0], x[1] = 0.5 * x[0], 0.5 * x[1]  # limited, nothing better measured, not worse than mode 1:
            self.fails = ID_FAILS - 1  # halfway towards mode 1, not to it (a cut swings above mode 1), one more try
        elif cand and not confirmed and not worse:
            pass  # a limited candidate: x holds, measured again before it is the best point
        elif (self.have > 0 and (self.best <= e_ok or self.fails >= ID_FAILS)) or (limited and worse):
            x[0], x[1] = self.bx
        elif fundamental and not self.kknown and self.e0known != 1 and mag > e_max:
            x[0], x[1] = 0.0, 0.0  # the fundamental, a residual above guard_e_max: measure mode 1's first
        elif limited and self.best == math.inf:
            pass  # the valve limits the cancellation, no better point known: x holds (no windup)
        elif limited and not (self.blim and (x[0], x[1]) == self.bx):  # halfway back to the best point
            x[0] = 0.5 * (x[0] + self.bx[0])
            x[1] = 0.5 * (x[1] + self.bx[1])
        else:
            lam = math.ldexp(1.0, -self.fails)
            st = _cdiv(self.be, kap)
            d0 = (self.bx[0] - lam * st[0]) - ctr[0]
            d1 = (self.bx[1] - lam * st[1]) - ctr[1]
            r2 = d0 * d0 + d1 * d1
            if r2 > rad * rad:
                f = rad / math.sqrt(r2)
                d0 = d0 * f
                d1 = d1 * f
            x[0] = ctr[0] + d0
            x[1] = ctr[1] + d1


class Mode2Reference:
    """One mode-2 tick at a time, exactly as the C FMU computes it.

    Parameters
    ----------
    design : Mode2Design
        The mode-2 schedule and its mode-1 base design.
    w2_order : float, optional
        Disturbance order the controller assumes (default: the base design's).

    Examples
    --------
    >>> from smartbrake.fmu_src.controller_defaults import default_mode2_design
    >>> ctrl = Mode2Reference(default_mode2_design())
    >>> u_v = ctrl.tick(0.7, 0.0, 0.0, 20.9)
    """

    def __init__(self, design: Mode2Design, w2_order: float | None = None) -> None:
        b = design.base
        self.design = design
        self._Phi = _f(b.Phi)
        self._Gamma = _f(b.Gamma)
        self._H = _f(b.H)
        self._K = _f(b.K)
        self._N_bar = float(b.N_bar)
        self._u_zero = float(b.inputs.u_zero)
        self._u_v_min = float(b.inputs.u_v_min)
        self._u_v_max = float(b.inputs.u_v_max)
        self._Ts = float(b.inputs.Ts)
        self._order = float(b.inputs.w2_order if w2_order is None else w2_order)
        self._om = _f(design.omega)
        self._sched = {
            "Phi_w2": _f(design.Phi_w2.reshape(len(self._om), -1)),
            "L_c": _f(design.L_c.reshape(len(self._om), -1)),
            "Pi_po": _f(design.Pi_po),
            "L": _f(design.L),
            "kappa_inv": _f(design.kappa_inv),
            "harm_G": _f(design.harm_G.reshape(len(self._om), -1)),
            "afc_G": _f(design.afc_G),
        }
        self._afc = bool(design.w2_afc)
        self._afc_shaft = int(design.w2_afc) == 2  # the AFC's phase reference: the integrated w2 frequency
        self.D = design.delay_ticks
        self._gain = float(design.adapt_gain)
        self._om_min = float(design.adapt_omega_min)
        self._c_max = float(design.adapt_c_max)
        self._q2_min = float(design.adapt_q2_min)
        self._sigma = float(design.track_sigma)
        self._g_sigma = float(design.guard_sigma)
        self._settle = GUARD_SETTLE / self._g_sigma if self._g_sigma > 0.0 else math.inf
        self._hold = ADAPT_HOLD / self._sigma if self._sigma > 0.0 else 0.0
        self._g_e_max = float(design.guard_e_max)
        self._g_sat_max = float(design.guard_sat_max)
        self._g_out = float(design.guard_fade_out)
        self._g_in = float(design.guard_fade_in)
        self._g_rearm = float(design.guard_rearm)
        self._n_h = min(max(int(design.adapt_harmonics), 1), MAX_HARMONICS)
        self._dwell = float(design.adapt_id_dwell)
        self._windows = self._dwell > 0.0 and self._gain > 0.0
        self._settle_n = math.floor(ID_SETTLE / self._sigma / self._Ts + 0.5) if self._sigma > 0.0 else 0
        self._e_ok = float(design.adapt_id_e_ok)
        self._u_h_max = float(design.adapt_harm_u_max)
        self._age_max = float(design.feedback_age_max)
        self._Phi_p = [row[:2] for row in self._Phi[:2]]
        self._filter = SosFilter(b.filter_sos)
        # mode 1's estimator beside the scheduled one (model.c m1_x_hat): L_c row by row, as the schedule's L_c
        self._L_c1 = [v for row in _f(b.L_c) for v in row]
        self._filter1 = SosFilter(b.filter_sos)
        self.reset()

    def reset(self) -> None:
        """Back to the initial values."""
        self._x_hat = [0.0] * 5
        self._buffer = [0.0] * (self.D + 1)
        self._head = 0
        self._filter.reset()
        self._x1 = [0.0] * 5
        self._u1_prev = 0.0
        self._filter1.reset()
        self._wf = [0.0, 0.0]
        self._slow_prev = 0.0
        self.a = 0.0 if self._afc else 1.0  # the AFC cancels the fundamental by U_1: c = 0
        self.b = 0.0
        self.guard = 1.0
        self.sat_f = 0.0
        self.P_f = [0.0, 0.0, 0.0]
        #: time (s) the guard's monitors have run since they restarted
        self.mon_t = 0.0
        #: the operating point (omega, r) low-passed at track_sigma, and the time (s) it has been near it
        self.hold_op = [0.0, 0.0]
        self.hold_t = 0.0
        self.hold_r = 0.0
        self.trouble = False
        self.tripped = False
        self.trip_omega = 0.0
        self.trip_ref = 0.0
        #: why the guard tripped (GuardTrip.NONE while it has not)
        self.trip_why = GuardTrip.NONE
        #: the guard's memory (model.c mem_*): c - 1 (the AFC's U_1) at its last saturation or bound trip,
        #: kept across a reference move with the per-tick steps, and why it tripped
        self.mem_x = (0.0, 0.0)
        self.mem_on = False
        self.mem_why = GuardTrip.NONE
        #: the monitor's |P| / Q at the last move from a settled point, and whether there was one (model.c mv_*)
        self.mv_e = 0.0
        self.mv_on = False
        #: the per-tick steps' monitor |P| / Q at its lowest since they ran at this operating point, and c there
        #: (model.c gw_*: the growth trip)
        self.gw_min = math.inf
        self.gw_c: Cplx = (1.0, 0.0)
        #: the guard's level monitor: its state, window (ticks, measuring ticks, sums of e, j e, e^2),
        #: the lowest level at this operating point, mode 1's and the last window's (MPa^2), windows
        #: in a row above the bound, and the operating point it belongs to
        self.lv_state = LevelState.WATCH
        self.lv_best = math.inf
        self.lv_n = 0
        self.lv_len = 0
        self.lv_sum = [0.0, 0.0, 0.0]
        self.lv_ref = 0.0
        self.lv_last = 0.0
        self.lv_worse = 0
        #: the AFC's windows in a row not LEVEL_STEP below the lowest (while watching); mode 1's level measured
        #: since the AFC's level did not fall (not since it grew)
        self.lv_count = 0
        self.lv_flat = False
        self.lv_rail = 0  # the limits the valve command reached in this window: 1 u_v_min, 2 u_v_max
        self.lv_rails = 0  # windows at this operating point in which it reached both
        self.lv_op = [0.0, 0.0]
        #: the identification stepped back from a failed step the valve limited, since the last level window; level windows since the
        #: one in which it did (at most LEVEL_BACK); a step back during the present rises; a growth across it waiting
        #: for the next window; the level before the present rises' first (MPa^2)
        self.lv_back = False
        self.lv_since = LEVEL_BACK
        self.lv_stepped = False
        self.lv_wait = False
        self.lv_start = 0.0
        self.w1_filtered = 0.0
        self.u_ff = 0.0
        self.u_unsaturated = 0.0
        self.saturated = False
        self.omega = 0.0
        self.u_v = self._u_zero
        self.fresh = True
        #: per harmonic: the identification of the loop's response (windows shared by all)
        self.ident = [LoopIdentifier() for _ in range(MAX_HARMONICS)]
        self.id_n = 0
        self.id_len = 0
        self.id_sat = 0
        self.id_sq = 0.0
        self.id_p0 = [0.0] * MAX_HARMONICS
        #: the AFC's U_1 where the harmonics' trial began (their p0 measured): where a failed trial sends it back
        self.id_hx: Cplx = (0.0, 0.0)
        self.id_sum = [[0.0, 0.0] for _ in range(MAX_HARMONICS)]
        self.id_op = [0.0, 0.0]
        self.id_rho: Cplx = (1.0, 0.0)
        #: the hybrid: per-tick steps of c while the windows' |E| falls (id_plast: the last one's);
        #: the AFC starts per tick, the windows watch it
        self.id_pt = self._afc
        self.id_plast = math.inf
        #: per harmonic h >= 2 (index h - 1): the cancelling valve-input phasor U_h (V); index 0: the
        #: AFC's U_1 (w2_afc = 1)
        self.harm_u = [[0.0, 0.0] for _ in range(MAX_HARMONICS)]
        #: the AFC's headroom (model.c afc_headroom): the total command's mean and fundamental phasor,
        #: each through two first-order low-passes (V), started from the first tick's command
        self.afc_init = False
        self.afc_m = [0.0, 0.0]
        self.afc_p = [[0.0, 0.0], [0.0, 0.0]]
        self._afc_ex = 0.0
        #: w2_afc = 2: the AFC's phase reference, the w2 frequency integrated (rad, within [0, 2 pi))
        self.afc_th = 0.0
        self._za: Cplx = (1.0, 0.0)
        self._Ea: Cplx = (0.0, 0.0)

    def _interp(self, x: float) -> dict[str, list[float]]:
        s = self._om
        n = len(s)
        if x <= s[0]:
            x = s[0]
        if x >= s[n - 1]:
            x = s[n - 1]
        i = 0
        while i < n - 2 and s[i + 1] <= x:
            i += 1
        t = (x - s[i]) / (s[i + 1] - s[i])
        out = {}
        for key, M in self._sched.items():
            lo, hi = M[i], M[i + 1]
            out[key] = [lo[j] + t * (hi[j] - lo[j]) for j in range(len(lo))]
        return out

    def tick(self, p_ref_MPa: float, p_c_MPa: float, p_o_MPa: float, shaft_speed: float,
             feedback_age: float = 0.0) -> float:
        """Run one tick; returns the saturated valve voltage u_v in V.

        Parameters
        ----------
        p_ref_MPa, p_c_MPa, p_o_MPa : float
            Reference and measured pressures in MPa.
        shaft_speed : float
            Measured shaft speed in rad/s (sign ignored).
        feedback_age : float
            Age of the measurements in s (above ``feedback_age_max``: stale, (h) below).

        Returns
        -------
        float
        """
        r = float(p_ref_MPa)
        y = (float(p_c_MPa), float(p_o_MPa))
        fresh = float(feedback_age) <= self._age_max
        omega = self._order * abs(float(shaft_speed))
        if omega <= self._om[0]:
            omega = self._om[0]
        if omega >= self._om[-1]:
            omega = self._om[-1]
        g = self._interp(omega)
        phi = [row[:] for row in self._Phi]
        for i in range(2):
            for j in range(2):
                phi[i][3 + j] = g["Phi_w2"][2 * i + j]
        S = oscillator(omega, self._Ts)
        for i in range(2):
            for j in range(2):
                phi[3 + i][3 + j] = float(S[i, j])
        lc = g["L_c"]
        # predict, correct (prediction only on stale feedback)
        u_est = self._slow_prev + self._buffer[self._head]
        xh = self._estimate(phi, lc, self._x_hat, u_est, y, fresh)
        w1f = self._filter.step(xh[2])
        x1 = self._x1_estimate(y, fresh)  # mode 1's estimator and w1 filter (prediction only on stale feedback)
        w1_m1 = self._filter1.step(x1[2])
        rho = math.exp(-self._sigma * self._Ts)
        S00, S01, S10, S11 = float(S[0, 0]), float(S[0, 1]), float(S[1, 0]), float(S[1, 1])
        l0 = 1.0 - rho * rho
        l1 = S00 * ((1.0 - rho) * (1.0 - rho)) / S01
        wf0, wf1 = self._wf
        v0 = S00 * wf0 + S01 * wf1
        v1 = S10 * wf0 + S11 * wf1
        d = xh[3] - v0 if fresh else 0.0
        w = [v0 + l0 * d, v1 + l1 * d]
        self._wf = w
        # cancellation
        om_min = self._om_min
        if om_min > 0.0:
            if omega <= om_min:
                s = 0.0
            elif omega >= 2.0 * om_min:
                s = 1.0
            else:
                s = (omega - om_min) / om_min
        else:
            s = 1.0 if omega > 0.0 else 0.0
        J0 = w[1] / omega if omega > 0.0 else 0.0
        J1 = -omega * w[0]
        wc0 = self.a * w[0] + self.b * J0
        wc1 = self.a * w[1] + self.b * J1
        jc0 = wc1 / omega if omega > 0.0 else 0.0
        jc1 = -omega * wc0
        SD = oscillator(omega, self.D * self._Ts)
        Pi, L, K = g["Pi_po"], g["L"], self._K
        wd0 = float(SD[0, 0]) * wc0 + float(SD[0, 1]) * wc1
        wd1 = float(SD[1, 0]) * wc0 + float(SD[1, 1]) * wc1
        jd0 = float(SD[0, 0]) * jc0 + float(SD[0, 1]) * jc1
        jd1 = float(SD[1, 0]) * jc0 + float(SD[1, 1]) * jc1
        lv_on = 0.0 if self.lv_state == LevelState.MEASURE else 1.0  # off while the level monitor measures mode 1
        sg = (s * self.guard) * lv_on
        u_tr = sg * (K[1] * (Pi[0] * wc0 + Pi[1] * wc1))
        u_L = sg * (L[0] * wd0 + L[1] * wd1)
        u_q = sg * (L[0] * jd0 + L[1] * jd1)
        # the phasor of the estimated w2 and its harmonics' unit phasors
        q_re = w[1] / omega if omega > 0.0 else 0.0
        q_im = w[0]
        q2 = q_re * q_re + q_im * q_im
        qa = math.sqrt(q2)
        zh = [(q_re / qa, q_im / qa) if qa > 0.0 else (1.0, 0.0)]
        u_hsum = 0.0
        A_h = 0.0
        U1 = self.harm_u[0]  # the AFC's u_1 = Re(U_1 z_a), outside the headroom's shrink
        za = self._za = (math.cos(self.afc_th), math.sin(self.afc_th)) if self._afc_shaft else zh[0]
        u_1 = sg * (U1[0] * za[0] - U1[1] * za[1]) if self._afc else 0.0
        for k in range(1, MAX_HARMONICS):
            zh.append(_cmul(zh[k - 1], zh[0]))
            u_k = 0.0
            if k < self._n_h:
                U = self.harm_u[k]
                u_k = sg * (U[0] * zh[k][0] - U[1] * zh[k][1])
                A_h = A_h + sg * math.sqrt(U[0] * U[0] + U[1] * U[1])
            u_hsum = u_hsum + u_k
        u_base = control_law(self._N_bar, K, r, xh, w1f)
        if self.guard < 1.0:  # the guard fades the feedback over to mode 1's (its estimator, not the scheduled one)
            u_m1 = control_law(self._N_bar, K, r, x1, w1_m1)
            u_base = self.guard * u_base + (1.0 - self.guard) * u_m1
        v_base = (u_base + u_tr) + self._u_zero
        h = min(self._u_v_max - v_base, v_base - self._u_v_min)
        A = math.sqrt(u_L * u_L + u_q * u_q) + A_h
        u_ff = (u_tr + u_L) + u_hsum
        limited = False
        u_La = u_L + u_hsum
        if h <= 0.0:
            limited = u_ff != 0.0
            u_ff = 0.0
            u_La = 0.0
        elif h < A:
            scale = h / A
            u_ff = u_ff * scale
            u_La = u_La * scale
            limited = True
        u_ff = u_ff + u_1
        u_La = u_La + u_1
        u = u_base + u_ff
        u_v_raw = u + self._u_zero
        u_v = min(max(u_v_raw, self._u_v_min), self._u_v_max)
        railed = u_v != u_v_raw
        saturated = limited or railed
        self._limited = limited
        self._u_v_raw = u_v_raw
        self._afc_ex = 0.0
        if self._afc:  # the headroom on the total command: out of it, |U_1| shrinks by the excess
            self._afc_ex = ex = self._afc_headroom(omega, za, u_v_raw)
            va = math.sqrt(U1[0] * U1[0] + U1[1] * U1[1])
            if ex > 0.0 and va > 0.0 and sg > 0.0:
                rate = omega / AFC_LP_DIV if omega > 0.0 else self._sigma
                pull = ((rate / AFC_PULL_DIV) * self._Ts) * (ex if ex < va else va) / va
                U1[0] = U1[0] * (1.0 - pull)
                U1[1] = U1[1] * (1.0 - pull)
        u_applied = u_v - self._u_zero
        self._u1_prev = u_applied  # mode 1's estimator input (delay_estimator_input is not modelled: false)
        self._slow_prev = u_applied - u_La
        self._buffer[self._head] = u_La
        self._head = (self._head + 1) % len(self._buffer)
        if fresh:
            self._adapt(g, y[0] - r, omega, r, s, sg, lv_on, saturated, q_re, q_im, q2, qa, zh)
        self._x_hat = xh
        self.w1_filtered = w1f
        self.u_ff = u_ff
        self.u_unsaturated = u_v_raw
        self.saturated = saturated
        self.omega = omega
        self.u_v = u_v
        self.fresh = fresh
        if self._afc_shaft:  # the AFC's phase reference: the w2 frequency integrated, within [0, 2 pi)
            th = self.afc_th + omega * self._Ts
            self.afc_th = th - TWO_PI * math.floor(th / TWO_PI) if th >= TWO_PI else th
        return u_v

    def _x1_estimate(self, y: tuple[float, float], fresh: bool) -> list[float]:
        """Mode 1's estimate beside the scheduled one (model.c ``m1_x_hat``): the base design's Phi and L_c,
        fed the applied input of the last tick, corrected as mode 1 is, but only on fresh feedback: the command
        faded to mode 1's law after a trip never uses a stale measurement."""
        self._x1 = self._estimate(self._Phi, self._L_c1, self._x1, self._u1_prev, y, fresh)
        return self._x1

    def _estimate(self, phi: Sequence[Sequence[float]], lc: Sequence[float], x: Sequence[float],
                  u: float, y: tuple[float, float], fresh: bool) -> list[float]:
        """Predict x with (phi, Gamma) from the input u, correct with lc (L_c row by row, 10 values; model.c
        ``estimate``, its order of operations): eqs. (7)-(8); the prediction alone on stale feedback."""
        x_bar = [0.0] * 5
        for i in range(5):
            acc = 0.0
            for j in range(5):
                acc = acc + phi[i][j] * x[j]
            x_bar[i] = acc + self._Gamma[i] * u
        if not fresh:
            return x_bar
        innov = [0.0, 0.0]
        for m in range(2):
            acc = 0.0
            for j in range(5):
                acc = acc + self._H[m][j] * x_bar[j]
            innov[m] = y[m] - acc
        return [x_bar[i] + (lc[2 * i] * innov[0] + lc[2 * i + 1] * innov[1]) for i in range(5)]

    def _adapt(self, g: dict[str, list[float]], e: float, omega: float, r: float, s: float, sg: float, lv_on: float,
               saturated: bool, q_re: float, q_im: float, q2: float, qa: float, zh: list[Cplx]) -> None:
        """(g), (i), (j) of a tick with fresh feedback: monitors, adaptation, harmonics, identification, guard."""
        alpha = 1.0 - math.exp(-self._g_sigma * self._Ts)
        self.sat_f = self.sat_f + alpha * ((1.0 if saturated else 0.0) - self.sat_f)
        if self.mon_t < self._settle:
            self.mon_t = self.mon_t + self._Ts
        rearm = self._g_rearm  # the operating point low-passed at the tracking filter's rate
        lp = 1.0 - math.exp(-self._sigma * self._Ts)
        op = self.hold_op
        op[0] = op[0] + lp * (omega - op[0])
        op[1] = op[1] + lp * (r - op[1])
        far_w = abs(omega - op[0]) > rearm * op[0]
        far_r = abs(r - op[1]) > rearm * abs(op[1])
        # the AFC on the integrated w2 frequency holds after a move of the reference, and after a move of the w2
        # frequency that does not start from a settled point (the start, a move during a hold)
        if far_r or (far_w and self.hold_t < self._hold and self.hold_r < self._hold):
            self.hold_r = 0.0
        elif self.hold_r < self._hold:
            self.hold_r = self.hold_r + self._Ts
        if far_w or far_r:
            Pm = self.P_f
            if self.hold_t >= self._hold and self.mon_t >= self._settle and Pm[2] > 0.0:  # a move from a settled point
                self.mv_e = math.sqrt(Pm[0] * Pm[0] + Pm[1] * Pm[1]) / Pm[2]
                self.mv_on = True
            self.hold_t = 0.0  # a step or a fast ramp: the tracking filter re-locks first
        elif self.hold_t < self._hold:
            self.hold_t = self.hold_t + self._Ts
        P0, P1, Q = self.P_f
        if s > 0.0 and q2 > self._q2_min:
            f = 2.0 * e / q2
            E_re = f * q_re
            E_im = -f * q_im
            za = self._za  # the AFC's residual phasor, relative to its reference
            self._Ea = (((2.0 * e) * za[0]) / qa, (-(2.0 * e) * za[1]) / qa) if self._afc_shaft else (E_re, E_im)
            pr = (2.0 * e) * q_re
            pi = -(2.0 * e) * q_im
            Em = E_re * E_re + E_im * E_im
            if Em > GUARD_E_CLIP * GUARD_E_CLIP:  # a transient (the start, a step) does not trip the guard
                fm = GUARD_E_CLIP / math.sqrt(Em)
                pr = pr * fm
                pi = pi * fm
            P0 = P0 + alpha * (pr - P0)
            P1 = P1 + alpha * (pi - P1)
            Q = Q + alpha * (q2 - Q)
            held = self.hold_t < self._hold  # c and U_h wait while the tracking filter re-locks; the AFC on the
            afc_free = self._afc_shaft and self.hold_r >= self._hold  # integrated w2 frequency only after the reference moved
            if not saturated and self._gain > 0.0 and (not held or afc_free):  # c per tick without windows
                gs = ((self._gain * s) * self.guard) * lv_on
                if self._afc and (not self._windows or self.id_pt):
                    if self._afc_step(g["afc_G"], gs, self._Ea[0], self._Ea[1], qa) and self._windows:
                        self._to_windows()  # U_1 ran to its bound: the per-tick step does not help
                elif not self._windows:
                    self._step_c(g["kappa_inv"], gs, E_re, E_im, self._c_max)
                elif self.id_pt:  # the hybrid's per-tick phase: the identified kappa, or the design's
                    id0 = self.ident[0]
                    kinv = _cdiv((1.0, 0.0), id0.kap) if id0.kknown else (g["kappa_inv"][0], g["kappa_inv"][1])
                    if self._step_c(kinv, gs, E_re, E_im, ID_BOUND * self._c_max):
                        self._to_windows()  # c ran to its bound: the per-tick step does not help
                for k in range(1, 1 if held else self._n_h):  # the harmonics: U_h -= gs |q| eps_h / G_h
                    if self._windows and (self.ident[k].e0known != 1 or self.ident[k].fails != 0):
                        continue  # measuring E0_h at U_h = 0, or off: it made E_h worse
                    G = _response((g["harm_G"][2 * (k - 1)], g["harm_G"][2 * (k - 1) + 1]))
                    eps = (((2.0 * e) * zh[k][0]) / qa, (-(2.0 * e) * zh[k][1]) / qa)
                    U = self.harm_u[k]
                    e2 = eps[0] * eps[0] + eps[1] * eps[1]
                    if e2 > 1.0:
                        fe = 1.0 / math.sqrt(e2)
                        eps = (eps[0] * fe, eps[1] * fe)
                    st = _cdiv(eps, G)
                    U[0] = U[0] - (gs * qa) * st[0]
                    U[1] = U[1] - (gs * qa) * st[1]
                    ue = U[0] * U[0] + U[1] * U[1]
                    if ue > self._u_h_max * self._u_h_max:
                        f2 = self._u_h_max / math.sqrt(ue)
                        U[0], U[1] = U[0] * f2, U[1] * f2
            if self._windows:  # the identification: windows at a constant x (c, U_h)
                self._window(g, e, omega, r, sg, f, q_re, q_im, qa, zh)
            why = self._level_monitor(e, omega, r, sg) if self._g_out > 0.0 else GuardTrip.NONE
            if why and not self.tripped:
                self._trip(omega, r, why)  # worse than mode 1: the cancellation off at once, until the operating point moves
                self.guard = 0.0
                self.lv_state = LevelState.ARMED
        else:
            P0 = P0 - alpha * P0
            P1 = P1 - alpha * P1
            Q = Q - alpha * Q
        self.P_f = [P0, P1, Q]
        # the guard: fade the cancellation out while the adaptation cannot reduce the residual
        if self._g_out > 0.0:
            if self.tripped and (abs(omega - self.trip_omega) > self._g_rearm * self.trip_omega or
                                 abs(r - self.trip_ref) > self._g_rearm * abs(self.trip_ref)):
                self.tripped = False  # a new operating point: the monitors start afresh
                if abs(omega - self.trip_omega) > self._g_rearm * self.trip_omega:
                    self.mem_on = False  # another kappa
                self.sat_f = 0.0
                P0 = P1 = Q = 0.0
                self.P_f = [0.0, 0.0, 0.0]
                self.mon_t = 0.0
                self.trip_why = GuardTrip.NONE
                self._id_restart(False)
                self.id_pt = self._afc
            d_re = self.a - 1.0
            at_bound = not self._afc and self._c_max > 0.0 and d_re * d_re + self.b * self.b >= 0.999 * (self._c_max * self._c_max)
            x = (self.harm_u[0][0], self.harm_u[0][1]) if self._afc else (d_re, self.b)  # what the memory keeps
            if not self.tripped and self.mem_on and not self._windows:  # the fixed kappa that failed here: the same way again
                x_re, x_im = x
                m_re, m_im = self.mem_x
                if x_re * m_re + x_im * m_im > GUARD_MEMORY * (m_re * m_re + m_im * m_im):
                    self._trip(omega, r, self.mem_why)
                    self.guard = 0.0
            if not self.tripped and not self._afc and not self._windows and sg == 1.0 and self.hold_t >= self._hold and Q > 0.0:
                # the per-tick steps of c at the full rate: a residual that grows as they move c is a kappa the wrong way
                pe = math.sqrt(P0 * P0 + P1 * P1) / Q
                dc0, dc1 = self.a - self.gw_c[0], self.b - self.gw_c[1]
                if pe < self.gw_min:
                    self.gw_min = pe
                    self.gw_c = (self.a, self.b)
                elif (pe > GUARD_GROW * self.gw_min and pe > GUARD_GROW_E * self._g_e_max and self.sat_f > self._g_sat_max
                      and dc0 * dc0 + dc1 * dc1 >= GUARD_GROW_DC * GUARD_GROW_DC):
                    self._trip(omega, r, GuardTrip.GROWTH)
                    self._remember(True, x)  # as the saturation trip (no AFC: x is c - 1)
                    self.guard = 0.0  # cut at once: each step made it worse
            else:
                self.gw_min = math.inf
            moved = self._afc and not self._windows and self.mv_on and GUARD_MOVE_E * self.mv_e < self._g_e_max
            e_max = GUARD_MOVE_E * self.mv_e if moved else self._g_e_max  # judged against the evidence before the move
            trouble = at_bound or (not self._windows and self.mon_t >= self._settle and self.sat_f > self._g_sat_max and
                                   (e_max * e_max) * (Q * Q) < P0 * P0 + P1 * P1)
            if trouble and not self.tripped:
                self._trip(omega, r, GuardTrip.BOUND if at_bound else GuardTrip.SATURATED)
                self._remember(not self._windows, x)  # across a reference move, with the per-tick steps
                if moved:
                    self.guard = 0.0  # cut at once: the change already made it worse
            if self.tripped:
                gd = self.guard - self._Ts / self._g_out
                self.guard = gd if gd > 0.0 else 0.0
                if self.guard == 0.0:
                    self.a, self.b = (0.0 if self._afc else 1.0), 0.0
                    self.harm_u = [[0.0, 0.0] for _ in range(MAX_HARMONICS)]
            else:
                gd = self.guard + (self._Ts / self._g_in if self._g_in > 0.0 else 1.0)
                self.guard = gd if gd < 1.0 else 1.0
            self.trouble = trouble

    def _level_monitor(self, e: float, omega: float, r: float, sg: float) -> GuardTrip:
        """The guard's level monitor on a fresh tick with a residual ``e`` (MPa; model.c ``level_monitor``,
        cancellation docstring, 7): why the guard trips (``LEVEL`` or ``RAILS``), ``NONE`` while it does not."""
        rearm = self._g_rearm
        if abs(omega - self.lv_op[0]) > rearm * self.lv_op[0] or abs(r - self.lv_op[1]) > rearm * abs(self.lv_op[1]):
            self.lv_state = LevelState.WATCH  # a new operating point
            self.lv_op = [omega, r]
            self.lv_n = 0
            self.lv_worse = 0
            self.lv_count = 0
            self.lv_rails = 0
            self.lv_best = math.inf
            self.lv_wait = False
            self.lv_stepped = False
        if self.hold_t < self._hold or (self.lv_state != LevelState.MEASURE and sg != 1.0):
            self.lv_n = 0  # settling, or the cancellation is not fully on: no window
            return GuardTrip.NONE
        settle_n = self._settle_n if self.lv_state != LevelState.MEASURE else (
            math.floor(LEVEL_SETTLE / self._sigma / self._Ts + 0.5) if self._sigma > 0.0 else 0)
        self.lv_n = self.lv_n + 1
        if self.lv_n <= settle_n:
            return GuardTrip.NONE  # settling
        S = self.lv_sum
        if self.lv_n == settle_n + 1:  # a window's first measuring tick
            periods = float(math.ceil(LEVEL_DWELL * omega / TWO_PI))
            if periods < 1.0:
                periods = 1.0
            n_len = max(math.floor(periods * TWO_PI / (omega * self._Ts) + 0.5), 1)
            self.lv_len = int(n_len) if n_len < ID_MAX_LEN else int(ID_MAX_LEN)
            S = self.lv_sum = [0.0, 0.0, 0.0]
            self.lv_rail = 0
        if self._u_v_raw <= self._u_v_min:
            self.lv_rail = self.lv_rail | 1
        if self._u_v_raw >= self._u_v_max:
            self.lv_rail = self.lv_rail | 2
        j = float(self.lv_n - settle_n - 1)
        S[0] = S[0] + e
        S[1] = S[1] + j * e
        S[2] = S[2] + e * e
        if self.lv_n < settle_n + self.lv_len:
            return GuardTrip.NONE
        n = float(self.lv_len)
        mj = 0.5 * (n - 1.0)
        sjj = n * (n * n - 1.0) / 12.0
        sje = S[1] - mj * S[0]
        level = (S[2] - S[0] * S[0] / n) - (sje * sje / sjj if sjj > 0.0 else 0.0)
        level = level / n if level > 0.0 else 0.0
        self.lv_n = settle_n  # the next window measures on at once
        if self.lv_state == LevelState.MEASURE:  # mode 1's level: the cancellation goes on again, and settles
            self.lv_ref = level
            self.lv_state = LevelState.ARMED
            self.lv_n = 0
            self.lv_worse = 0
            # a level that stopped falling trips above mode 1's, one that grew above half of it
            worse = self.lv_last > ((LEVEL_MARGIN * LEVEL_MARGIN) if self.lv_flat else (LEVEL_FRAC * LEVEL_FRAC)) * level
            return GuardTrip.LEVEL if worse else GuardTrip.NONE
        if self.lv_rail == 3 and not self._afc:  # the command reached both limits in this window (the AFC's may clip)
            self.lv_rails = self.lv_rails + 1
            if self.lv_rails >= LEVEL_RAILS:
                return GuardTrip.RAILS
        rise = self.lv_best < math.inf and level > (LEVEL_STEP * LEVEL_STEP) * self.lv_last  # above the last here
        flat = level * (LEVEL_STEP * LEVEL_STEP) >= self.lv_best  # not LEVEL_STEP below the lowest level at this point
        back = self.lv_back  # the identification stepped back from a failed step during this window
        self.lv_back = False
        self.lv_since = 0 if back else min(self.lv_since + 1, LEVEL_BACK)
        if level < self.lv_best:
            self.lv_best = level
        if self.lv_state == LevelState.ARMED:
            self.lv_last = level
            self.lv_worse = self.lv_worse + 1 if level > (LEVEL_MARGIN * LEVEL_MARGIN) * self.lv_ref else 0
            return GuardTrip.LEVEL if self.lv_worse >= LEVEL_WORSE else GuardTrip.NONE
        if self.lv_wait:  # a growth across a step back, judged by the window after it
            self.lv_last = level
            self.lv_wait = False
            if level < (LEVEL_GROW * LEVEL_GROW) * self.lv_start:
                self.lv_worse = 0  # down again: the rises were the failed step's own
                self.lv_stepped = False
                return GuardTrip.NONE
            self.lv_stepped = False  # up there: it grows
            self.lv_state = LevelState.MEASURE
            self.lv_n = 0
            self.lv_flat = False
            return GuardTrip.NONE
        self.lv_worse = self.lv_worse + 1 if rise else 0
        if self.lv_worse == 1:
            self.lv_start = self.lv_last
            self.lv_stepped = False
        self.lv_last = level
        if back and self.lv_worse > 0:
            self.lv_stepped = True
        grows = (self.lv_worse >= LEVEL_RISES and level > (LEVEL_GROW * LEVEL_GROW) * self.lv_best
                 and level > LEVEL_FLOOR * LEVEL_FLOOR)
        if (grows and self.lv_stepped and self.lv_since < LEVEL_BACK
                and level < (LEVEL_GROW * LEVEL_GROW) * (LEVEL_GROW * LEVEL_GROW) * self.lv_start):
            self.lv_wait = True  # across a failed step's step back, within LEVEL_GROW^2 of their start: the next window says
        elif grows:  # the residual grows on and on: measure mode 1's level
            self.lv_state = LevelState.MEASURE
            self.lv_n = 0
            self.lv_flat = False
        elif self._afc and not self._windows:  # the AFC by per-tick steps alone
            self.lv_count = self.lv_count + 1 if flat else 0
            if self.lv_count >= LEVEL_AFC_FLAT and level > LEVEL_FLOOR * LEVEL_FLOOR:
                # the AFC's level does not fall, above the floor: the growth rule might never measure mode 1's
                self.lv_state = LevelState.MEASURE
                self.lv_n = 0
                self.lv_flat = True
        return GuardTrip.NONE

    @property
    def fallback(self) -> GuardTrip:
        """Why the guard holds mode 1 (model.c ``w2_fallback``; ``GuardTrip.NONE`` while it does not)."""
        return self.trip_why if self.tripped else GuardTrip.NONE

    def _step_c(self, kinv: list[float] | Cplx, gs: float, E_re: float, E_im: float, rad: float) -> bool:
        """(g)'s per-tick Newton step of ``c``: ``c -= gs E kinv``, ``|E|`` at most 1, ``|c - 1|`` at
        most ``rad``; True if it was bounded there."""
        k_re, k_im = kinv[0], kinv[1]
        E2 = E_re * E_re + E_im * E_im
        if E2 > 1.0:  # a Newton step of at most the rate: |E| > 1 is a transient
            fe = 1.0 / math.sqrt(E2)
            E_re = E_re * fe
            E_im = E_im * fe
        a = self.a - gs * (E_re * k_re - E_im * k_im)
        b = self.b - gs * (E_re * k_im + E_im * k_re)
        d_re = a - 1.0
        d2 = d_re * d_re + b * b
        bounded = d2 > rad * rad
        if bounded:
            f2 = rad / math.sqrt(d2)
            a = 1.0 + d_re * f2
            b = b * f2
        self.a, self.b = a, b
        return bounded

    def _afc_step(self, G: list[float], gs: float, E_re: float, E_im: float, qa: float) -> bool:
        """(k)'s per-tick Newton step of the AFC (model.c ``afc_step``): ``U_1 -= gs E / kappa``,
        ``kappa`` identified (with windows) or ``G_1 / |q|``, ``|E|`` at most 1; out of the headroom
        no part that grows ``|U_1|``; ``|U_1|`` at most the valve's range; True if bounded there."""
        U = self.harm_u[0]
        id0 = self.ident[0]
        if self._windows and id0.kknown:
            kap = id0.kap
        else:
            G1 = _response((G[0], G[1]))
            kap = (G1[0] / qa, G1[1] / qa)
        E2 = E_re * E_re + E_im * E_im
        if E2 > 1.0:  # |E| > 1 is a transient
            fe = 1.0 / math.sqrt(E2)
            E_re = E_re * fe
            E_im = E_im * fe
        st = _cdiv((E_re, E_im), kap)
        st = (-gs * st[0], -gs * st[1])
        v2 = U[0] * U[0] + U[1] * U[1]
        if self._afc_ex > 0.0 and v2 > 0.0:  # out of the headroom: no step that grows |U_1|
            dot = st[0] * U[0] + st[1] * U[1]
            if dot > 0.0:
                st = (st[0] - (dot / v2) * U[0], st[1] - (dot / v2) * U[1])
        U[0] = U[0] + st[0]
        U[1] = U[1] + st[1]
        u2 = U[0] * U[0] + U[1] * U[1]
        rad = self._u_v_max - self._u_v_min
        if u2 > rad * rad:
            f2 = rad / math.sqrt(u2)
            U[0] = U[0] * f2
            U[1] = U[1] * f2
            return True
        return False

    def _afc_headroom(self, omega: float, z: Cplx, u_v_raw: float) -> float:
        """By how much (V) the total command's mean +- (1 - AFC_OVER) times its fundamental's amplitude
        leaves the valve's range (model.c ``afc_headroom``; <= 0: inside)."""
        rate = omega / AFC_LP_DIV if omega > 0.0 else self._sigma
        a = 1.0 - math.exp(-rate * self._Ts)
        m, p = self.afc_m, self.afc_p
        if not self.afc_init:
            m[0] = m[1] = u_v_raw
            p[0] = [0.0, 0.0]
            p[1] = [0.0, 0.0]
            self.afc_init = True
        m[0] = m[0] + a * (u_v_raw - m[0])
        m[1] = m[1] + a * (m[0] - m[1])
        d = 2.0 * (u_v_raw - m[1])
        pr = d * z[0]
        pi = -d * z[1]
        p[0][0] = p[0][0] + a * (pr - p[0][0])
        p[0][1] = p[0][1] + a * (pi - p[0][1])
        p[1][0] = p[1][0] + a * (p[0][0] - p[1][0])
        p[1][1] = p[1][1] + a * (p[0][1] - p[1][1])
        va = (1.0 - AFC_OVER) * math.sqrt(p[1][0] * p[1][0] + p[1][1] * p[1][1])
        hi = (m[1] + va) - self._u_v_max
        lo = self._u_v_min - (m[1] - va)
        return hi if hi > lo else lo

    def _afc_model(self, omega: float) -> Cplx:
        """The model's cancelling valve phasor per unit ``|q|`` at ``omega`` (V/MPa, model.c ``afc_model``):
        the c = 1 feed-forward ``K[1] Pi_po w + L S(D Ts) w`` as ``Re(M q)``."""
        omega = min(max(omega, self._om[0]), self._om[-1])
        g = self._interp(omega)
        Pi, L = g["Pi_po"], g["L"]
        SD = oscillator(omega, self.D * self._Ts)
        a = self._K[1] * Pi[0] + (L[0] * float(SD[0, 0]) + L[1] * float(SD[1, 0]))
        b = self._K[1] * Pi[1] + (L[0] * float(SD[0, 1]) + L[1] * float(SD[1, 1]))
        return (b * omega, -a)

    def _to_windows(self) -> None:
        """The hybrid's per-tick phase stops helping: windows at a constant ``c`` from here (warm)."""
        self.id_pt = False
        self.id_n = 0
        self.ident[0].restart(False, True)

    def _id_restart(self, far_away: bool, keep_trials: bool = False) -> None:
        """model.c ``id_restart``: ``keep_trials``, the harmonics keep ``U_h`` and their trial's verdict."""
        self.id_n = 0
        self.id_pt = False  # windows first: per tick once a window is good
        self.id_plast = math.inf
        for k, ident in enumerate(self.ident):
            ident.restart(far_away, k == 0, keep_trials and k > 0)
        for k in range(1, MAX_HARMONICS) if not keep_trials else ():  # U_h measures its E0_h at 0 first
            self.harm_u[k] = [0.0, 0.0]

    def _trip(self, omega: float, r: float, why: GuardTrip) -> None:
        """model.c ``guard_trip``: the guard trips at the operating point ``(omega, r)`` for ``why``."""
        self.tripped = True
        self.trip_omega = omega
        self.trip_ref = r
        self.trip_why = why

    def _remember(self, on: bool, x: Cplx) -> None:
        """model.c ``guard_remember``: the trip just made (its why) and ``x`` (``c - 1``, the AFC's ``U_1``) kept,
        remembered across a reference move if ``on``; untripped there, ``x`` along it again trips at once
        (``GUARD_MEMORY``)."""
        self.mem_on = on
        self.mem_why = self.trip_why
        self.mem_x = x

    def _carry(self, ratio: float) -> None:
        """After a move of the w2 frequency by more than ID_MOVED, by ``ratio`` (model.c ``id_carry``):
        ``c = |c| exp(j ratio arg c)`` within ``ID_BOUND c_max`` of 1 (``kappa`` forgotten)."""
        rad = ID_BOUND * self._c_max
        mag, ph = math.sqrt(self.a * self.a + self.b * self.b), math.atan2(self.b, self.a) * ratio
        d_re, d_im = mag * math.cos(ph) - 1.0, mag * math.sin(ph)
        r2 = d_re * d_re + d_im * d_im
        if r2 > rad * rad:
            f = rad / math.sqrt(r2)
            d_re, d_im = d_re * f, d_im * f
        self.a, self.b = 1.0 + d_re, d_im

    def _window(self, g: dict[str, list[float]], e: float, omega: float, r: float, sg: float, f: float,
                q_re: float, q_im: float, qa: float, zh: list[Cplx]) -> None:
        """The identification's windows (model.c, ``if (windows)``): restarted at a new operating
        point, none while faded or re-locking; at a window's end each harmonic's point."""
        rearm = self._g_rearm
        if abs(omega - self.id_op[0]) > rearm * self.id_op[0] or abs(r - self.id_op[1]) > rearm * abs(self.id_op[1]):
            if self._afc and self.id_op[0] > 0.0:  # warm start: U_1 moves with the model's cancelling phasor
                Mo, Mn = self._afc_model(self.id_op[0]), self._afc_model(omega)
                if Mo[0] * Mo[0] + Mo[1] * Mo[1] > 0.0:
                    U = _cmul((self.harm_u[0][0], self.harm_u[0][1]), _cdiv(Mn, Mo))
                    self.harm_u[0] = [U[0], U[1]]
            far_away = abs(omega - self.id_op[0]) > ID_MOVED * self.id_op[0]
            self._id_restart(far_away, not far_away)  # a near move (the reference) keeps the harmonics' trials
            if far_away and not self._afc and self.id_op[0] > 0.0:  # c carried to the new frequency
                self._carry(omega / self.id_op[0])
            self.id_pt = self._afc  # the AFC starts per tick, the windows watch it
            self.ident[0].moved = self.id_op[0] > 0.0  # a move, not the start
            self.id_op = [omega, r]
        if sg != 1.0 or self.hold_t < self._hold:
            self.id_n = 0
            return
        if self.id_n == 0:  # a new window: whole w2 periods, at least adapt_id_dwell
            periods = float(math.ceil(self._dwell * omega / TWO_PI))
            if periods < 1.0:
                periods = 1.0
            n_len = math.floor(periods * TWO_PI / (omega * self._Ts) + 0.5) if omega * self._Ts > 0.0 else math.inf
            self.id_len = int(n_len) if n_len < ID_MAX_LEN else int(ID_MAX_LEN)
            self.id_sat = 0
            self.id_sq = 0.0
            self.id_sum = [[0.0, 0.0] for _ in range(MAX_HARMONICS)]
        self.id_n = self.id_n + 1
        if self.id_n > self._settle_n:
            S = self.id_sum
            S[0][0] = S[0][0] + (self._Ea[0] if self._afc_shaft else f * q_re)
            S[0][1] = S[0][1] + (self._Ea[1] if self._afc_shaft else -f * q_im)
            self.id_sq = self.id_sq + e * e
            for k in range(1, self._n_h):
                S[k][0] = S[k][0] + ((2.0 * e) * zh[k][0]) / qa
                S[k][1] = S[k][1] + (-(2.0 * e) * zh[k][1]) / qa
            if self._limited or self._afc_ex > 0.0:  # shrunk to the headroom, or the AFC out of it
                self.id_sat = self.id_sat + 1
        if self.id_n >= self._settle_n + self.id_len:
            lim = float(self.id_sat) > self._g_sat_max * float(self.id_len)
            n = float(self.id_len)
            Ew = (self.id_sum[0][0] / n, self.id_sum[0][1] / n)
            kinv = (g["kappa_inv"][0], g["kappa_inv"][1])  # kappa of c: the design's 1 / kappa_inv
            pw = self.id_sq / n
            mag = math.sqrt(Ew[0] * Ew[0] + Ew[1] * Ew[1])
            trial_failed = trial = False  # the harmonics on trial: adapting since their p0 was measured
            for k in range(1, self._n_h):
                ident = self.ident[k]
                if ident.e0known == 1 and ident.fails == 0:
                    if pw > (ID_MARGIN * ID_MARGIN) * self.id_p0[k]:  # worse than U_h = 0: off until the operating point moves
                        ident.fails = 1
                        self.harm_u[k] = [0.0, 0.0]
                        trial_failed = self._afc
                    else:  # on trial: what the AFC's E does is the trial's, U_1 follows it per tick
                        trial = self._afc
            if trial_failed:  # the AFC: the window is the trial's, no point of U_1's, which goes back to where it began
                self.harm_u[0] = [self.id_hx[0], self.id_hx[1]]
                self.id_plast = math.inf
            elif self.id_pt:  # per tick: c moved over the window, so it is no point; it helps while |E| falls
                if ((lim and (not self._afc or self.ident[0].moved)) or (not self._afc and mag > self._g_e_max) or
                        (mag > self._e_ok and mag >= self.id_plast and not trial)):  # (U_h on trial moves the AFC's E)
                    low = self.ident[0].bx
                    self._to_windows()
                    if self._afc:  # the windows' fall-back: U_1 at the per-tick AFC's lowest window, not mode 1
                        self.ident[0].bx = low
                else:
                    if self._afc and self.ident[0].best == math.inf:
                        self.ident[0].best = mag  # the AFC's first window: the fall-back stays (mode 1, or the best point)
                    elif self._afc and mag < self.ident[0].best:  # a lower one: the fall-back is its U_1
                        self.ident[0].best = mag
                        self.ident[0].bx = (self.harm_u[0][0], self.harm_u[0][1])
                        self.ident[0].blim = False
                    self.id_plast = mag
            elif self._afc:  # x = U_1 (V), kappa = dE/dU_1 = G_1 / |q|
                G1 = _response((g["afc_G"][0], g["afc_G"][1]))
                x = list(self.harm_u[0])
                fails0 = self.ident[0].fails
                self.ident[0].point(Ew, (G1[0] / qa, G1[1] / qa), self._e_ok, self._g_e_max, lim, True, (0.0, 0.0),
                                    self._u_v_max - self._u_v_min, x)
                id0 = self.ident[0]
                if lim and id0.moved and id0.best == math.inf and id0.fails < ID_FAILS and x == self.harm_u[0]:
                    x = _afc_limited_step(id0.kap, id0.fails, Ew, x)  # held at a limited window: a step not growing |U_1|
                if lim and id0.fails > fails0 and x != self.harm_u[0]:
                    self.lv_back = True  # a failed step the valve limited, U_1 back from it (the level monitor)
                self.harm_u[0] = x
                if self.ident[0].best <= self._e_ok:
                    self.id_pt = True
                    self.id_plast = math.inf
            else:
                x = [self.a, self.b]
                fails0 = self.ident[0].fails
                self.ident[0].point(Ew, _cdiv((1.0, 0.0), kinv), self._e_ok, self._g_e_max, lim, True, (1.0, 0.0),
                                    ID_BOUND * self._c_max, x)
                if lim and self.ident[0].fails > fails0 and x != [self.a, self.b]:
                    self.lv_back = True  # a failed step the valve limited, c back from it (the level monitor)
                self.a, self.b = x
                if self.ident[0].best <= self._e_ok:  # a good point: per tick from it, the identified kappa
                    self.id_pt = True
                    self.id_plast = math.inf
            self.id_rho = _cmul(self.ident[0].kap, kinv)
            c_settled = Ew[0] * Ew[0] + Ew[1] * Ew[1] < HARM_C_SETTLED * HARM_C_SETTLED
            for k in range(1, self._n_h):  # U_h's guard: the residual's power with U_h = 0 (each window against it above)
                ident = self.ident[k]
                if ident.e0known != 1 and c_settled and not lim:  # measured once c cancels, the valve not limited
                    self.id_p0[k] = pw
                    ident.e0known = 1
                    self.id_hx = (self.harm_u[0][0], self.harm_u[0][1])  # where the trial begins (the AFC's U_1)
            self.id_n = 0

    @property
    def x_hat(self) -> np.ndarray:
        """Current estimate ``[p_c, p_o, w1, w2, dw2/dt]`` (copy)."""
        return np.array(self._x_hat)

    @property
    def w_tracked(self) -> np.ndarray:
        """The tracking filter's oscillator state ``[w2, dw2/dt]`` (copy)."""
        return np.array(self._wf)

    @property
    def correction(self) -> complex:
        """The adapted correction ``c = a + jb``."""
        return complex(self.a, self.b)

    @property
    def kappa_ratio(self) -> complex:
        """``rho``: the identified loop response to ``c`` over the design's (1 until identified)."""
        return complex(*self.id_rho)

    @property
    def afc(self) -> complex:
        """The AFC's cancelling valve-input phasor ``U_1`` at the w2 frequency (V; 0 with ``w2_afc = 0``)."""
        return complex(*self.harm_u[0])

    @property
    def harmonic(self) -> complex:
        """The cancelling valve-input phasor at twice the w2 frequency (V)."""
        return complex(*self.harm_u[1])
