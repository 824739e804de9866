"""Mode 2: cancellation of the brake-disc disturbance w2 (design side).

The paper's controller (section V) rejects the input-equivalent disturbance w1 but not
w2, which enters at the caliper (``dp_c/dt = k_pc (p_o + w2 - p_c)``) and so cannot be
rewritten as an input disturbance (section VI). Mode 2 cancels it by making the valve
outlet pressure p_o carry ``-w2`` ahead of time. Four pieces, all computed here; the C FMU
and :mod:`smartbrake.controller.reference_mode2` only evaluate them.

The numbered points below are the method: what mode 2 does and why, with the constants and
parameters each names and the figures that justify them. What was measured, tried and dropped on
the way, with every figure and the command that printed it, is the record, ``docs/mode2-record.md``
(*Mode 2: the record* in the docs), under the same numbers and under the titles in italics here
("record 8" below is its point 8). A figure here is as of the change that made it.

1. **Speed-scheduled estimator.** Per tick the w2 oscillator frequency is
   ``omega = w2_order * |shaft_speed|``. The estimator of section IV runs on the model at
   that frequency: the oscillator block ``S(omega, Ts)`` of ``Phi`` is computed
   analytically per tick (:func:`oscillator`), the coupling of w2 into the pressures,
   ``Phi[0:2, 3:5]``, and the current-estimator gain ``L_c`` are linearly interpolated on
   a grid of ``omega`` (default 0 to 1000 rpm every 20 rpm: interpolation error below
   1e-4 of the gains, see ``benchmarks/w2_cancellation.py --grid``). The estimator is fed
   the applied valve input of the last tick, as in mode 1, except for its cancelling part
   ``u_L``, which it gets delayed by the dead time D (that part is large and fast, and a
   model without the dead time would explain its effect as w2). With nothing cancelled
   (near standstill, guard faded out) the estimator is mode 1's.

2. **Regulator equations** (discrete output regulation, Francis/Davison). With the
   plant ``x[k+1] = Phi_p x[k] + Gamma_p u_valve[k] + Gamma_w w[k]``, the exosystem
   ``w[k+1] = S w[k]`` (``w = [w2, dw2/dt]``) and the regulated output p_c, the pair
   ``(Pi, L)`` solving ::

        Pi S = Phi_p Pi + Gamma_p L + Gamma_w,     C_pc Pi = 0

   is the steady state ``x = Pi w`` in which p_c is free of w2 and the valve input that
   holds it, ``u_valve = L w``. It inverts the valve and line dynamics at the disturbance
   frequency exactly (including the zero-order hold). ``Pi`` has a zero p_c row, so only
   its p_o row ``Pi_po`` is needed. With a second-order valve model the plant has 4 states
   (valve pressure and rate); they are not estimated or fed back, they only shape ``Pi``
   and ``L``.

3. **Dead time and control law.** The valve acts D ticks after the command, so the
   command must be ``L w[k+D] = L S^D w[k]``; the oscillator states predict w2 exactly
   when the model holds. The state feedback regulates around the cancelling trajectory
   instead of fighting it::

        u = N_bar r - K (x_hat_p - Pi w_c) + L S^D w_c - w1_f

   where ``w_c = c * w_hat`` is the estimated oscillator state times a complex correction
   ``c`` (below); ``K Pi w_c = K[1] Pi_po w_c`` because ``Pi_pc = 0``.

4. **Adaptive correction (internal model).** The model-based feed-forward is exact only
   for the design model. A slow complex correction ``c = a + jb`` (amplitude and phase of
   the cancelling signal) is adapted from the residual p_c error at the disturbance
   frequency, demodulated with the estimated oscillator phasor
   ``q = dw2_hat/omega + j w2_hat``::

        E   = 2 (p_c - r) conj(q) / |q|^2           (instantaneous phasor of the residual)
        c  <- c - mu E / kappa(omega)

   ``kappa = dE/dc`` is the nominal closed-loop response of p_c to the cancelling signal
   (:func:`adaptation_direction`), so the update is a Newton step that moves ``c`` at the
   rate ``mu`` per tick towards the value that zeroes the residual, whatever the plant
   error (stable for a phase error of ``kappa`` below 90 degrees). Because ``q`` comes from
   the estimator, it rotates at the *true* disturbance frequency even when the measured
   shaft speed is off (a w2_order error): ``c`` is then a constant and no separate
   frequency adaptation is needed. Adaptation is frozen while the valve is saturated (no
   wind-up), below ``adapt_omega_min`` and when ``|q|`` is negligible, and ``|c - 1|`` is
   bounded by ``adapt_c_max``. It also holds while the w2 frequency or the reference is
   further than ``guard_rearm`` (relative) from its value low-passed at ``track_sigma`` (a
   step, a fast ramp) and for :data:`ADAPT_HOLD` time constants ``1 / track_sigma`` after:
   while the tracking filter re-locks, ``E`` is its transient (after a 200 -> 400 rpm step on the
   design's plant its steps pushed ``c`` 0.13 away, 1.1 s to relax; 0.55 s with the hold; record 4).
   The whole cancelling signal fades in between ``omega_min``
   and ``2 omega_min`` (near standstill w2 is a constant, which the paper does not see at
   0 rpm, and its phase is meaningless), so mode 2 at standstill is mode 1 with the
   delayed estimator input.

5. **Saturation.** The cancelling sine is shrunk to the valve headroom around the
   non-oscillating part of the command instead of being clipped (no harmonics); the estimator is
   fed the applied input and the adaptation freezes while the cancelling signal is limited or the
   valve saturates, so nothing winds up. A known fault, not fixed: at the k_dc x 0.7 corners the
   headroom is taken per tick around ``v_base``, which carries the feedback's ripple, so the shrink
   rectifies the sine and mode 2's mean p_c sags (0.652-0.686 MPa against mode 1's 0.666-0.694,
   itself off by its own clipped ripple; ``benchmarks/w2_mean.py``; record 5, *The mean it costs*).

6. **Loop-aware design for a known plant** (``loop_plant``; :func:`smartbrake.fmu_src.controller_defaults.rig_fit_mode2_design`).
   ``kappa`` above assumes the estimator's w2 is the true w2. On a plant that differs
   from the estimator's model (the rig-fit plant's resonant valve) the estimator explains
   part of the cancelling input's effect as w2, the cancelling signal feeds back into its
   own reference, and the true ``dE/dc`` can point the other way (rig-fit at 400 rpm: 160
   degrees off; ``c`` then runs to its bound). With a :class:`LoopPlant`, the design
   solves the whole linear loop at each schedule point in phasors (plant with its valve
   and dead time, the 5-state estimator, the w1 filter, the tracking filter and the
   control law; :func:`loop_residual`): ``E(c)`` is affine in ``c``, so ``kappa = E(1) - E(0)``
   and the correction that cancels, ``c* = -E(0) / kappa``, come out exactly for that
   plant. ``c*`` is folded into ``Pi_po`` and ``L`` (multiplying the oscillator state by a
   complex number commutes with ``S``), ``kappa_inv = 1 / (kappa c*)``: the FMU's
   parameters change, the C code does not, and the adaptation starts at ``c = 1`` from the
   loop-aware cancellation. For the paper's plant the loop-aware design is the plain one
   (``c* = 1``, the same ``kappa``). The schedule's own delay ``D`` (the FMU's ``dead_time``: the
   estimator's input delay and the cancellation's prediction horizon) stays the design's, 20 ms,
   whatever the plant's dead time: the loop is solved with both as they are, so the difference
   is in ``c*`` and ``kappa`` (a fit's mean dead time as ``D`` lost three hidden plants: record 6).

7. **Guard: never worse than mode 1.** A cancellation that does not fit the plant (the paper
   design on the rig-fit plant at 400 rpm, 1.2 x mode 1's residual; the rig-fit design on the
   paper's plant, 2.2 x) drives ``c`` the wrong way until the valve saturates. Two monitors at the
   rate ``guard_sigma``: the fraction of the time the valve is saturated, and the residual phasor
   ``P = 2 e conj(q)`` against ``Q = |q|^2`` (``|E|`` weighted by the disturbance, at most
   :data:`GUARD_E_CLIP` per tick, so start-up transients with a small ``q`` do not count). The guard
   trips when ``c`` sits at its bound, or when the valve is saturated more than ``guard_sat_max`` of
   the time while ``|P| / Q`` exceeds ``guard_e_max`` (the adaptation is frozen then and cannot bring
   it down), the latter only once the monitors have run :data:`GUARD_SETTLE` time constants
   ``1 / guard_sigma`` since they (re)started: tripping on the start's or a reference step's
   saturation threw away the shrunk cancellation (5) where it is all a bounded valve can do (the
   k_dc x 0.7 corners at 200 rpm, where exact cancellation needs 10.7-11.2 V: 1.000 x mode 1 with
   the trip, 0.80-0.82 without; ``benchmarks/w2_cancellation.py --adaptive``). A trip fades
   the cancellation out over ``guard_fade_out`` and resets ``c`` to 1 (the adaptation runs at the
   rate ``adapt_gain * guard``: nothing winds up); a move of the w2 frequency or the reference by
   ``guard_rearm`` (relative) re-arms it, monitors restarted, faded in over ``guard_fade_in``. The
   Newton step uses ``|E| <= 1`` (a larger ``E`` is a transient). ``w2_fallback`` says why
   (:class:`GuardTrip`). Further trips, each cutting at once (no fade):

   - *The level monitor* (``LEVEL_*``; per-tick steps and the windows of 8 alike) judges the
     residual itself, the mean square of ``p_c - r`` about its line over windows of whole w2 periods
     (at least :data:`LEVEL_DWELL`): ``|E|`` is over the *estimated* w2, which a cancellation can
     inflate (hidden plant 13 of ``benchmarks/rig_to_design.py``, its valve resonant at the w2
     frequency: 2.10 x mode 1, no trip above). A level that grows (:data:`LEVEL_RISES` windows each
     :data:`LEVEL_STEP` above the one before, to :data:`LEVEL_GROW` times the lowest and above the
     absolute :data:`LEVEL_FLOOR`), or, for the AFC by per-tick steps alone, that jumps and stays
     (:data:`LEVEL_AFC_FLAT`), has mode 1's level measured in one window with the cancellation off
     (after :data:`LEVEL_SETTLE`); above :data:`LEVEL_FRAC` of it, or :data:`LEVEL_WORSE` later windows
     above :data:`LEVEL_MARGIN` times it, mode 1 holds until the operating point moves (plant 13
     2.099 -> 0.987 x mode 1, plant 17 2.293 -> 1.147). *The rails* (:data:`LEVEL_RAILS`): the third
     level window at an operating point in which the model-based command reached both ``u_v_min``
     and ``u_v_max`` trips, a limit cycle no canceller at the w2 frequency reaches (plant 13 with the
     paper's design 1.132 -> 1.015). A search's failed step can read as growth (*A search's rise read
     as growth*): rises within :data:`LEVEL_GROW` squared of the level before them, across the step
     back from a failed, valve-limited identification step in the last :data:`LEVEL_BACK` windows,
     wait one window; below :data:`LEVEL_GROW` times that level they are forgotten (the rig-fit
     reference step at w2 phase 5.25 rad 1.066 -> 0.477 x mode 1; the cold start at 3.93 / 4.71 rad,
     its third rise two windows after the step back, 1.000 -> 0.084 / 0.233), else mode 1 is measured.
   - For the per-tick steps only (the windows of 8 measure their own ``kappa``): *the guard's
     memory* (:data:`GUARD_MEMORY`): re-armed by a move of the reference alone after a saturation or
     bound trip, it trips when ``x = c - 1`` (the AFC's ``U_1``) moves the way it did to that trip,
     ``Re(x conj x_trip) > GUARD_MEMORY |x_trip|^2`` (the goal table's per-tick rig-fit reference
     steps 1.027-1.203 -> 0.998 x mode 1); *after a move, the per-tick AFC* (:data:`GUARD_MOVE_E`):
     from a settled point the saturation trip's bound is ``GUARD_MOVE_E`` times ``|P| / Q`` before the
     move (the rig-fit speed step 1.083 -> 0.996); *a kappa the wrong way, seen early*
     (:data:`GUARD_GROW`, ``GUARD_GROW_DC``, ``GUARD_GROW_E``): ``|P| / Q`` grown while ``c`` moved and
     the valve saturates trips before ``GUARD_SETTLE`` (hidden plant 3 1.101 -> 0.996).

   *Faded out is mode 1's loop*: mode 1's estimator and w1 filter run beside the scheduled one, and
   the feedback goes over to mode 1's law on them as ``1 - guard``, so a faded-out mode 2 comes onto
   mode 1's run (plant 15 per tick: 135 Pa off it before, 0 after). Where mode 1 itself beats, table
   2 of ``rig_to_design.py`` judges a run's last half beyond mode 1's own spread
   (``rig_to_design.PAPER_JUDGED``, ``w2_cancellation.above_mode1``), not its last second.

8. **Online identification of the loop's response** (``adapt_id_*``; on by default, with the
   2x harmonic of 9, since it meets every reachable goal of ``benchmarks/w2_cancellation.py
   --adaptive`` at once). With the design's ``kappa`` per tick (``adapt_id_dwell = 0``) the guard keeps
   a design that does not fit from doing harm, but it cancels nothing: the paper design on the
   rig-fit plant at 400 rpm stays 0.999 x mode 1, its loop's ``kappa`` 160 degrees from the
   design's. The residual phasor is affine in the correction, ``E(x) = E0 + kappa x``
   (``loop_residual``: to 1e-15), for ``x = c`` and each harmonic's ``x = U_h`` (9) alike. So ``x``
   is held over windows of whole w2 periods (at least ``adapt_id_dwell``, after :data:`ID_SETTLE`
   tracking-filter time constants), each window's mean ``E`` is a point, and a secant through the
   last two gives ``kappa`` (the design's until then; only from steps whose effect is above
   ``adapt_id_e_ok``). ``E0``, mode 1's residual, is measured at ``x = 0`` (the first move from a
   residual above ``guard_e_max`` is ``c = 0``) or extrapolated. ``x`` steps from the best point to
   ``x - E / kappa``; a step no better than the best halves the next one, and after :data:`ID_FAILS`
   such steps, or once the best window is below ``adapt_id_e_ok``, ``x`` stays at the best point
   (mode 1 if nothing was better). The guard's saturation trip is off then: the level monitor
   guards. The paper design on the rig-fit plant at 400 rpm 0.999 -> 0.11 x mode 1; a design that
   fits nothing (2.2 x with ``c = 1``) 0.003. Around that (record 8, under these titles):

   - *The best point measured again* and better gives back one halving (none at mode 1 once the
     failed steps ran out); *a window at the x of the one before* is no failed step; an unlimited best
     point measured again limited twice, the two agreeing and far above its figure (:data:`ID_AGREE`), takes
     their figure and gives back one halving (a dip's figure held ``c`` for good: 0.247 -> 0.106 at 5.50 rad).
   - *Valve-limited windows* (more than ``guard_sat_max`` of the time) are no step: ``x`` holds with
     no better point known (no windup), else goes halfway back to the best point, or to it when
     worse than :data:`ID_MARGIN` ``|E0|``; with mode 1 never measured and not worse by ``E0``, halfway
     towards mode 1 (a cut there swung the loop above mode 1: plant 15 1.022 -> 0.767 x mode 1).
     After a move (:data:`ID_LIMITED`) a limited window far below the best is measured again and can
     be the best point (the rig-fit speed step 0.287 -> 0.079).
   - *The warm start after a move* by ``guard_rearm``: ``kappa`` kept, the ``c`` of before first, a
     cautious first step (:data:`ID_FAILS` - 1 halvings; the rig-fit reference step 1.35 -> 0.35 s);
     *a move beyond* :data:`ID_MOVED` forgets ``kappa`` and carries ``c`` as a time shift, ``|c|
     exp(j r arg c)`` for the frequency ratio ``r`` (model.c ``id_carry``; 0.418 -> 0.287).
   - *The hybrid*: from a window at or below ``adapt_id_e_ok``, per-tick Newton steps with the
     identified ``kappa`` (bounded to ``ID_BOUND adapt_c_max``) while windows go on measuring, back to
     windows on a worse or limited window or at that bound (corners 0.002-0.012 -> 0.000-0.002).

   Windows, since an LMS/RLS estimate of ``kappa`` from ``c``'s own movement is biased in this
   closed loop and a probe stays in the residual (record 8, *Why windows*). Their limit: mode 1's
   loop on the rig-fit plant rings near the w2 frequency, so a window after a move sees the ring
   and a rig-fit row is a sample of the w2 phase it meets (``benchmarks/w2_phases.py``; record 8,
   *What limits both rig-fit rows* on).

   *The AFC* (``w2_afc``, off by default;
   :class:`~smartbrake.controller.reference_mode2.Mode2Reference` mirrors it). ``w2_afc = 1``
   cancels the fundamental by ``u_1 = Re(U_1 z)`` with ``c = 0``, ``U_1 -= gs E / kappa``, ``kappa =
   G_1 / |q|`` (``sched_afc_G``, :func:`loop_afc_response`), per tick, then by the windows where
   their ``|E|`` stops falling (with a best point of its own: *A level that holds*). Its headroom is
   judged on the total command (``AFC_*``): out of it no step grows ``|U_1|``, ``|U_1|`` is pulled
   back, and the window counts as limited. A move scales ``U_1`` by the model's cancelling phasor's
   change. ``w2_afc = 2`` locks the phase reference to the shaft, ``z_a = exp(j th)``, ``th += omega
   Ts``, and steps at once after a move of the w2 frequency from a settled point (*After a speed
   move*, model.c ``hold_r``). After a move a limited window hands the AFC to windows, which step
   ``-2^-fails E / kappa`` less the part that grows ``|U_1|`` (*Stuck at the headroom after a speed
   move*, ``afc_limited_step``). ``w2_afc = 2`` meets 0.15 x mode 1 on 13 of the 20 hidden plants
   (the default 4) but fails goal-table rows the default passes (the paper design on the rig-fit
   plant at 400 rpm 0.778, the default 0.111): a design picks it per plant (``design --plant`` ships
   it). From cold issue 15's 1.0 s to converge is met on hidden plant 7 alone of 3, 4, 7, 18 and 20
   (0.80-2.75 s; an ideal canceller needs 0.90-1.50 s on the four others; record 8, *Convergence on
   the hidden plants*).

9. **Harmonics** (``adapt_harmonics``, at most :data:`MAX_HARMONICS`). The asymmetric valve
   of the rig-fit plant turns w2 into p_c ripple at 2 omega as well, which a canceller at
   omega does not reach. Harmonic ``h >= 2`` is a plain adaptive feed-forward on the valve
   input, ``u_h = s guard Re(U_h z^h)``, ``z = q / |q|`` the estimated w2 phase (so the
   harmonic follows the true disturbance frequency like ``c``), with the residual phasor
   ``eps_h = 2 e conj(z^h) / |q|`` and ``U_h <- U_h - mu |q| eps_h / (rho_h G_h)``:
   ``G_h`` is the design's closed-loop response of p_c to a valve input at ``h omega``
   (``sched_harm_G``; state feedback and dead time; the estimator gets ``u_h`` with the dead
   time, as the cancelling part of the fundamental, so it predicts its effect), taken at
   least ``HARM_G_MIN`` in magnitude so a small response does not make a large step. With
   the identification (8) ``c`` steps by windows and ``U_h`` keeps its per-tick step, guarded
   by measurement: once a window of ``c`` has ``|E|`` below ``HARM_C_SETTLED`` (the
   fundamental's swing, which makes the asymmetric valve's ``2 omega``, near its final
   value), one window at ``U_h = 0`` measures the residual's mean square ``p0``; ``U_h`` adapts
   from then on (on trial), and a window whose mean square is above ``ID_MARGIN^2`` times it sets
   ``U_h`` back to 0 and the harmonic off until the operating point moves (a wrong ``G_h`` turns
   ``U_h`` round in circles, and the valve's non-linearity spreads it to the other
   harmonics, so ``|eps_h|`` alone does not show it). ``|U_h| <= adapt_harm_u_max``; the headroom
   shrink of 5 takes the sum of all amplitudes; a guard that fades out resets ``U_h``.
   *Across a change*: a move of the w2 frequency by more than :data:`ID_MOVED` starts every
   harmonic afresh (``U_h = 0``, ``p0`` measured again); a nearer move, the reference's, keeps
   each harmonic's ``U_h`` and its trial's state (table 3's reference step passes on 17/20 hidden
   plants, 12/20 before). *The 2x's trial and the AFC*: on an asymmetric valve ``U_2`` also moves
   p_c at ``omega``, so while a harmonic is on trial the AFC keeps its per-tick steps whatever the
   window says (``U_1`` follows ``U_2``: *The trial on a voltage-limited plant*), and a window that
   ends the trial is no point of the AFC's: ``U_1`` goes back to where the trial began (model.c
   ``id_hx``; hidden plant 13 with ``w2_afc = 2``, the last 1 s of 6 s 0.188 -> 0.068 x mode 1).

10. **Stale feedback** (``feedback_age`` input, ``feedback_age_max``). A HIL run feeds the
    data age of the rig's feedback (the rig slot's ``feedback_age``; 0 in a simulation).
    While it is above the bound the measurements are not news: the estimator predicts
    without correcting (and so does mode 1's estimate beside it, the law a trip fades to,
    and mode 1's own in modes 0 and 1), the tracking filter predicts, and the monitors, the phase
    identification, the adaptation and the guard hold their state; the cancellation goes
    on from the predicted oscillator. When fresh feedback returns the estimator corrects
    from where the prediction is, with the adapted ``c`` and ``U_h`` of before.

A narrow tracking filter (``track_sigma``) sits between the estimator's w2 and the
cancellation: without it the fast estimator passes model mismatch straight into the
cancelling command, and the loop through an unmodelled resonant valve (the rig-fit plant)
goes unstable even at standstill.

Units: the paper's (MPa, V, s, rad/s), like :mod:`smartbrake.controller.design`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace
from typing import Any, TypedDict, Unpack

import numpy as np

from smartbrake.errors import InputError
from smartbrake.fmu_src.plant_defaults import K_DC, K_PC, K_PO

from .blas import one_blas_thread
from .design import RPM_TO_RAD_S, Design, design_grid, load_default_design
from .model import plant_matrices
from .reference import DEFAULT_DEAD_TIME, delay_ticks

#: Number of points of the mode-2 schedule (fixed in the C FMU, model.h SCHED_N).
SCHED_N = 51
#: Default adaptation rate per tick: c moves towards its target with a 0.5 s time constant
#: (0.25 s overshoots on reference staircases at some +-30 % corners).
DEFAULT_ADAPT_GAIN = 1e-3 / 0.5
#: Below this w2 frequency (rad/s, 30 rpm at order 1) the correction is frozen and faded.
DEFAULT_ADAPT_OMEGA_MIN = 30.0 * RPM_TO_RAD_S
#: Bound on |c - 1|.
DEFAULT_ADAPT_C_MAX = 2.0
#: Adaptation pauses while |q|^2 is below this (MPa^2): w2 under 1 kPa is not worth it.
DEFAULT_ADAPT_Q2_MIN = 1e-6
#: Decay rate (1/s) of the tracking filter between the estimator and the cancellation.
DEFAULT_TRACK_SIGMA = 10.0
#: Guard (module docstring, 7): rate (1/s) of its monitors of the residual phasor and the
#: valve saturation, the residual phasor magnitude it tolerates, the fraction of the time
#: the valve may sit at a limit, and the fade-out / fade-in times of the cancellation (s).
DEFAULT_GUARD_SIGMA = 1.0
DEFAULT_GUARD_E_MAX = 1.0
DEFAULT_GUARD_SAT_MAX = 0.2
DEFAULT_GUARD_FADE_OUT = 0.5
DEFAULT_GUARD_FADE_IN = 1.0
#: Relative change of the w2 frequency or the reference that re-arms a tripped guard.
DEFAULT_GUARD_REARM = 0.1
#: Harmonics of the w2 frequency cancelled (module docstring, 9; at most MAX_HARMONICS).
DEFAULT_ADAPT_HARMONICS = 2
#: Fixed in the C FMU (model.h MAX_HARM).
MAX_HARMONICS = 3
#: The identification of the loop's response (module docstring, 8): the shortest measuring
#: window (s; whole w2 periods; 0: none, the design's kappa with per-tick Newton steps), and the
#: mean residual phasor (relative to the w2 amplitude) at which a harmonic is left alone.
DEFAULT_ADAPT_ID_DWELL = 0.15
DEFAULT_ADAPT_ID_E_OK = 0.01
#: model.c's constants of the identification: a window settles ID_SETTLE tracking-filter time
#: constants before it measures; a point with |E| above ID_MARGIN |E0| + adapt_id_e_ok is worse
#: than mode 1; after ID_FAILS such steps in a row x stays at the best point; a move of the w2
#: frequency by more than ID_MOVED (relative) forgets kappa; |c - 1| stays within ID_BOUND
#: adapt_c_max (the guard trips at it); a window has at most ID_MAX_LEN ticks.
ID_SETTLE = 1.0
ID_MARGIN = 1.1
ID_FAILS = 3
#: a valve-limited window whose |E| is below ID_LIMITED times the best one's is the best point (8)
ID_LIMITED = 0.5
#: an unlimited best point measured again valve-limited twice in a row, the two within ID_AGREE |E| +
#: adapt_id_e_ok of each other and both more than that above its figure, replace it and give back one halving (8)
ID_AGREE = 0.1
ID_MOVED = 0.25
ID_BOUND = 0.99
#: model.c's HARM_G_MIN (MPa/V): a harmonic's Newton step divides by a response at least this large.
HARM_G_MIN = 0.05
#: model.c's HARM_C_SETTLED: with windows, U_h starts once a window of c has |E| below this.
HARM_C_SETTLED = 0.05
#: model.c's AFC_* (``w2_afc = 1``, module docstring, 8): the headroom's low-passes run at
#: ``omega / AFC_LP_DIV``; out of the headroom ``|U_1|`` is pulled back at that rate over AFC_PULL_DIV;
#: the fundamental's peak may leave the valve's range by AFC_OVER of its amplitude.
AFC_LP_DIV = 5.0
AFC_PULL_DIV = 4.0
AFC_OVER = 0.5
ID_MAX_LEN = 1e9
#: 2 pi as model.c's TWO_PI.
TWO_PI = 2.0 * 3.14159265358979323846
#: The guard's monitor of the residual phasor takes ``|E|`` of at most this (model.c GUARD_E_CLIP):
#: a start or a reference step is a transient the guard must not trip on.
GUARD_E_CLIP = 2.0
#: ... and judges the saturation once it has run this many of its time constants 1 / guard_sigma
#: since it restarted (model.c GUARD_SETTLE).
GUARD_SETTLE = 1.0
#: Re-armed by a move of the reference alone after a saturation or bound trip of the per-tick steps, the
#: guard cuts the cancellation at once when ``c - 1`` (the AFC's ``U_1``) is this fraction of the way along
#: its value at that trip (module docstring, 7; model.c GUARD_MEMORY): the same fixed ``kappa`` again.
GUARD_MEMORY = 0.25
#: The per-tick AFC after a move of the operating point from a settled one: the saturation trip's bound on
#: the residual phasor is this times the monitor's ``|P| / Q`` just before the move (at most ``guard_e_max``),
#: and it cuts at once (module docstring, 7; model.c GUARD_MOVE_E).
GUARD_MOVE_E = 3.0
#: The per-tick steps of the model-based ``c`` (no windows) at the full rate, the valve saturated more than
#: ``guard_sat_max`` of the time: the monitor's ``|P| / Q`` above GUARD_GROW times its lowest since the steps
#: ran at this operating point, ``c`` moved GUARD_GROW_DC from where that lowest was and ``|P| / Q`` above
#: GUARD_GROW_E ``guard_e_max`` trip the guard at once (:attr:`GuardTrip.GROWTH`; module docstring, 7; model.c
#: GUARD_GROW*): the steps grow the residual they should shrink, a ``kappa`` the wrong way.
GUARD_GROW = 1.5
GUARD_GROW_DC = 0.1
GUARD_GROW_E = 0.5
#: The guard's level monitor (module docstring, 7; model.c LEVEL_*): windows of whole w2 periods, at
#: least LEVEL_DWELL (s); LEVEL_RISES windows in a row whose RMS residual is each above LEVEL_STEP times
#: the one before, the last above LEVEL_GROW times the lowest at this operating point and above
#: LEVEL_FLOOR (MPa), measure mode 1's; that last one above LEVEL_FRAC times it trips the guard, and so
#: do, later, LEVEL_WORSE windows in a row above LEVEL_MARGIN times it.
LEVEL_DWELL = 0.1
LEVEL_RISES = 3
LEVEL_STEP = 1.1
LEVEL_WORSE = 2
LEVEL_GROW = 2.0
LEVEL_FLOOR = 0.05
LEVEL_FRAC = 0.5
LEVEL_MARGIN = 1.0
#: ... and the window with the cancellation off settles LEVEL_SETTLE tracking-filter time constants
#: (mode 1's residual builds up: after ID_SETTLE it measured 0.6 x mode 1's on hidden plant 13).
LEVEL_SETTLE = 3.0
#: With the AFC (``w2_afc``) by per-tick steps alone (``adapt_id_dwell = 0``), LEVEL_AFC_FLAT windows in a
#: row at an operating point none of which is LEVEL_STEP below the lowest level there before it, the last
#: above LEVEL_FLOOR, measure mode 1's level too, and that last one above it trips the guard (a level that jumps
#: and stays never grows on and on).
LEVEL_AFC_FLAT = 5
#: A window with the cancellation on in which the valve command reaches both u_v_min and u_v_max counts;
#: the LEVEL_RAILS-th at an operating point trips the guard (:attr:`GuardTrip.RAILS`: the loop swings rail to
#: rail, window after window; no headroom is left to cancel in).
LEVEL_RAILS = 3
#: Rises to a growth, within LEVEL_GROW^2 times the level before them, across the step back from a failed
#: identification step the valve limited (c or U_1 back from it) in the last LEVEL_BACK windows wait for the
#: window after: below LEVEL_GROW times that level forgets them (the step's own); else mode 1's level is
#: measured as after a growth. 3: a step back's own rise runs on to the end of the identification window after
#: it (the cold start at w2 phase 3.93 rad: its third rise two windows after the step back).
LEVEL_BACK = 3


class LevelState(enum.IntEnum):
    """The guard's level monitor (model.c ``LV_*``)."""

    WATCH = 0  #: the cancellation searches; mode 1's level is not known
    MEASURE = 1  #: one window with the cancellation off measures mode 1's level
    ARMED = 2  #: each window is compared with mode 1's level


class GuardTrip(enum.IntEnum):
    """Why the guard holds mode 1 (the FMU's ``w2_fallback``; model.c ``GUARD_WHY_*``)."""

    NONE = 0
    BOUND = 1  #: the correction c at its bound adapt_c_max
    SATURATED = 2  #: the valve saturated with the residual above guard_e_max (per-tick steps)
    LEVEL = 3  #: the residual above mode 1's level, measured at the same operating point
    RAILS = 4  #: the valve command swung from u_v_min to u_v_max, window after window
    GROWTH = 5  #: the per-tick steps of c grew the residual, the valve saturated (a kappa the wrong way)


#: While the w2 frequency or the reference is further than guard_rearm (relative) from its
#: value low-passed at track_sigma (a step, a fast ramp), and for this many time constants
#: 1 / track_sigma after, c and U_h hold (model.c ADAPT_HOLD): while the tracking filter
#: re-locks, its residual phasor is a transient that pushed c away (module docstring, 4).
ADAPT_HOLD = 2.0
#: Bound on each harmonic's cancelling valve input amplitude (V).
DEFAULT_ADAPT_HARM_U_MAX = 1.0
#: Feedback older than this (s) is stale (module docstring, 10): 2.5 ticks at 1 ms, where a
#: lock-step HIL period's feedback is 1 tick old.
DEFAULT_FEEDBACK_AGE_MAX = 0.0025
#: How mode 2 cancels the fundamental (module docstring, 8): 0, the model-based feed-forward times
#: the adapted correction c; 1, an adaptive feed-forward U_1 on the valve input with c = 0, relative
#: to the estimated w2's phase; 2, the same relative to the integrated w2 frequency.
DEFAULT_W2_AFC = 0


def default_schedule_omegas(w2_order: float = 1.0) -> np.ndarray:
    """Default schedule: ``w2_order`` times 0 to 1000 rpm every 20 rpm, in rad/s (51 points).

    Parameters
    ----------
    w2_order : float
        Disturbance periods per shaft revolution.

    Returns
    -------
    ndarray, shape (51,)
    """
    return float(w2_order) * np.linspace(0.0, 1000.0, SCHED_N) * RPM_TO_RAD_S


def oscillator(omega: float, tau: float) -> np.ndarray:
    """Transition matrix of ``d2w/dt2 = -omega^2 w`` over ``tau``, state ``[w, dw/dt]``.

    Parameters
    ----------
    omega : float
        Angular frequency in rad/s (>= 0; 0 gives the double integrator).
    tau : float
        Time in s.

    Returns
    -------
    ndarray, shape (2, 2)
        ``[[cos(omega tau), sin(omega tau)/omega], [-omega sin(omega tau), cos(omega tau)]]``,
        evaluated exactly as the C FMU does (``sin(omega tau)/omega`` is ``tau`` at 0).
    """
    c = math.cos(omega * tau)
    s = math.sin(omega * tau)
    s_over = tau if omega == 0.0 else s / omega
    return np.array([[c, s_over], [-omega * s, c]])


@dataclass(frozen=True)
class ValveModel:
    """Optional second-order valve in the cancellation design: the valve's regulated
    pressure follows ``k_dc u`` through ``omega^2 / (s^2 + 2 zeta omega s + omega^2)``
    (HydraulicBrake's ``valve_order = 2``). ``None`` in a design means the paper's
    first-order valve."""

    omega: float
    zeta: float


@dataclass(frozen=True)
class LoopPlant:
    """The plant a loop-aware mode-2 design is made for (see the module docstring, 6).

    Attributes
    ----------
    k_pc, k_po, k_dc : float
        Line, valve and gain constants (1/s, 1/s, MPa/V).
    valve : ValveModel or None
        Second-order valve (None: the paper's first-order valve).
    dead_time : float
        Valve dead time (s); need not be a whole number of ticks (a phase lag
        ``exp(-j omega dead_time)`` on the held input).
    """

    k_pc: float = K_PC
    k_po: float = K_PO
    k_dc: float = K_DC * 1e-6
    valve: ValveModel | None = None
    dead_time: float = DEFAULT_DEAD_TIME


def valve_plant_matrices(k_pc: float, k_po: float, k_dc: float, valve: ValveModel | None) -> tuple[np.ndarray, ...]:
    """The continuous plant with its valve model: ``dx/dt = A x + B_u u + B_w2 w2``.

    The paper's plant (:func:`~smartbrake.controller.model.plant_matrices`) with, given a
    ``valve``, HydraulicBrake's second-order valve in front of it. The cancellation design and
    the loop margins of ``design --plant`` (:mod:`~smartbrake.controller.loop_margin`) use it.

    Parameters
    ----------
    k_pc, k_po : float
        Line and valve constants (1/s).
    k_dc : float
        Valve gain (MPa/V).
    valve : ValveModel or None
        Second-order valve (None: the paper's first-order valve).

    Returns
    -------
    A : ndarray, shape (n, n)
        ``n = 2``: ``x = [p_c, p_o]``; ``n = 4``: ``x = [p_c, p_o, v, dv/dt]``, ``v`` the valve's
        regulated pressure (MPa).
    B_u : ndarray, shape (n,)
        Of the valve input ``u`` (V above u_zero).
    B_w2 : ndarray, shape (n,)
        Of w2 (MPa), which enters at the caliper.

    Raises
    ------
    InputError
        A valve model without ``omega > 0`` and ``zeta > 0``.
    """
    A2, B_u2, B_w, _ = plant_matrices(k_pc, k_po, k_dc)
    if valve is None:
        return A2, B_u2, B_w[:, 1]
    w, z = float(valve.omega), float(valve.zeta)
    if not (math.isfinite(w) and w > 0 and math.isfinite(z) and z > 0):
        raise InputError(f"valve model needs omega > 0 and zeta > 0 (got {valve})")
    # x = [p_c, p_o, v, dv/dt]; dp_o = k_po (v - p_o) + k_pc (p_c - p_o); v'' = w^2 (k_dc u - v) - 2 z w v'
    A = np.zeros((4, 4))
    A[:2, :2] = A2
    A[1, 2] = k_po
    A[2, 3] = 1.0
    A[3, 2] = -w * w
    A[3, 3] = -2.0 * z * w
    B_u = np.array([0.0, 0.0, 0.0, w * w * k_dc])
    B_w2 = np.array([k_pc, 0.0, 0.0, 0.0])
    return A, B_u, B_w2


def discretize_with_oscillator(A: np.ndarray, B_u: np.ndarray, B_w2: np.ndarray, omega: float,
                              Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exact ZOH discretisation of :func:`valve_plant_matrices` with w2 an oscillator at ``omega``.

    One matrix exponential of the plant augmented with the held input and the oscillator state
    ``[w2, dw2/dt]``, so w2's effect over a tick is exact for a sinusoid.

    Parameters
    ----------
    A, B_u, B_w2 : ndarray
        The continuous plant (:func:`valve_plant_matrices`).
    omega : float
        w2's angular frequency (rad/s).
    Ts : float
        Sample time (s).

    Returns
    -------
    Phi_p : ndarray, shape (n, n)
    Gamma_p : ndarray, shape (n,)
        Of the input held over the tick.
    Gamma_w : ndarray, shape (n, 2)
        The effect of the oscillator state at the tick's start over the tick.
    """
    import scipy.linalg

    n = A.shape[0]
    M = np.zeros((n + 3, n + 3))
    M[:n, :n] = A
    M[:n, n] = B_u
    M[:n, n + 1] = B_w2
    M[n + 1, n + 2] = 1.0
    M[n + 2, n + 1] = -omega * omega
    E = scipy.linalg.expm(M * Ts)
    return E[:n, :n], E[:n, n], E[:n, n + 1:n + 3]


def regulator_equations(Phi_p: np.ndarray, Gamma_p: np.ndarray, Gamma_w: np.ndarray,
                        S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``Pi S = Phi_p Pi + Gamma_p L + Gamma_w`` with ``Pi[0, :] = 0`` (p_c row).

    Parameters
    ----------
    Phi_p : ndarray, shape (n, n)
        Discrete plant, p_c is state 0.
    Gamma_p : ndarray, shape (n,)
        Discrete input vector (of the valve input, after the dead time).
    Gamma_w : ndarray, shape (n, 2)
        Effect of the exosystem state ``[w2, dw2/dt]`` over one tick.
    S : ndarray, shape (2, 2)
        Exosystem transition matrix over one tick.

    Returns
    -------
    Pi : ndarray, shape (n, 2)
        Steady state ``x = Pi w``; ``Pi[0] == 0``.
    L : ndarray, shape (2,)
        Valve input ``u_valve = L w`` that holds it.

    Raises
    ------
    InputError
        The equations are singular (a transmission zero of u -> p_c at the disturbance
        frequency; does not happen for this plant).
    """
    n = Phi_p.shape[0]
    m = S.shape[0]
    # unknowns: vec of Pi[1:, :] (row-major, (n-1)*m) then L (m)
    nu = (n - 1) * m + m
    A = np.zeros((n * m, nu))
    b = np.zeros(n * m)
    for i in range(n):
        for j in range(m):
            row = i * m + j
            b[row] = Gamma_w[i, j]
            # (Pi S)[i, j] = sum_l Pi[i, l] S[l, j]
            if i > 0:
                for l_ in range(m):
                    A[row, (i - 1) * m + l_] += S[l_, j]
            # - (Phi_p Pi)[i, j] = - sum_r Phi_p[i, r] Pi[r, j]
            for r in range(1, n):
                A[row, (r - 1) * m + j] -= Phi_p[i, r]
            # - Gamma_p[i] L[j]
            A[row, (n - 1) * m + j] -= Gamma_p[i]
    if np.linalg.cond(A) > 1e12:
        raise InputError("the regulator equations are singular at this disturbance frequency")
    x = np.linalg.solve(A, b)
    Pi = np.zeros((n, m))
    Pi[1:] = x[: (n - 1) * m].reshape(n - 1, m)
    return Pi, x[(n - 1) * m:]


def adaptation_direction(Phi_p: np.ndarray, Gamma_p: np.ndarray, K: np.ndarray, D: int, omega: float,
                         Ts: float, g: np.ndarray) -> complex:
    """``kappa = dE/dc``: the p_c phasor produced by the cancelling signal per unit of ``c``.

    Parameters
    ----------
    Phi_p, Gamma_p : ndarray
        Discrete plant (p_c first, p_o second).
    K : ndarray, shape (2,)
        State feedback on ``[p_c, p_o]``.
    D : int
        Dead time in ticks.
    omega : float
        Disturbance frequency (rad/s).
    Ts : float
        Sample time (s).
    g : ndarray, shape (2,)
        The cancelling signal per oscillator state, ``u_ff = g . w``
        (``g = K[1] Pi_po + L S^D``).

    Returns
    -------
    complex
        With ``q = dw2/omega + j w2`` and a signal ``x[k] = Re(X q[k])``: the cancelling
        signal is ``Re(U q)``, ``U = -j g[0] + omega g[1]``, and the closed loop
        ``x[k+1] = Phi_p x + Gamma_p u[k-D]``, ``u = -K [p_c, p_o] + u_ff`` turns it into
        ``p_c = Re(T(z) U q)``, ``kappa = T(e^{j omega Ts}) U``.
    """
    U = -1j * g[0] + omega * g[1]
    return closed_loop_response(Phi_p, Gamma_p, K, D, omega, Ts) * U


def closed_loop_response(Phi_p: np.ndarray, Gamma_p: np.ndarray, K: np.ndarray, D: int, w: float,
                         Ts: float) -> complex:
    """The nominal closed-loop response of p_c to a valve input at ``w`` (rad/s): the plant
    under ``u = -K [p_c, p_o] + v``, ``v`` acting D ticks late,
    ``T = [(zI - Phi_p + z^-D Gamma_p K)^-1 Gamma_p z^-D]_pc`` at ``z = exp(j w Ts)``."""
    n = Phi_p.shape[0]
    z = complex(math.cos(w * Ts), math.sin(w * Ts))
    zd = z ** (-D)
    Kfull = np.zeros(n)
    Kfull[:2] = np.ravel(K)
    M = z * np.eye(n) - Phi_p + zd * np.outer(Gamma_p, Kfull)
    return complex(np.linalg.solve(M.astype(complex), Gamma_p.astype(complex) * zd)[0])


def cancelling_input_range(plant: LoopPlant, omega: float, p_ref: float, amplitude: float,
                           Ts: float) -> tuple[float, float]:
    """The valve input (V above u_zero) that cancels a w2 of ``amplitude`` (MPa) at ``omega``
    exactly on ``plant`` at a constant ``p_ref`` (MPa): its lowest and highest value.

    The regulator equations (2) for the true plant give the cancelling input ``L w``; the
    steady input that holds ``p_ref`` is ``p_ref / k_dc``. A highest value above the valve's
    range means no controller can cancel w2 there: the shrunk sine of 5 is the best left.
    """
    A, B_u, B_w2 = valve_plant_matrices(plant.k_pc, plant.k_po, plant.k_dc, plant.valve)
    Phi_p, Gamma_p, Gamma_w = discretize_with_oscillator(A, B_u, B_w2, float(omega), Ts)
    _, L = regulator_equations(Phi_p, Gamma_p, Gamma_w, oscillator(float(omega), Ts))
    swing = float(amplitude) * math.hypot(L[0], float(omega) * L[1])
    mean = float(p_ref) / plant.k_dc
    return mean - swing, mean + swing


def _sos_response(sos: np.ndarray, z: complex) -> complex:
    out = complex(1.0)
    for row in np.asarray(sos, dtype=float):
        out *= (row[0] + row[1] / z + row[2] / z**2) / (row[3] + row[4] / z + row[5] / z**2)
    return out


def loop_residual(base: Design, D: int, track_sigma: float, omega: float, Phi_w2: np.ndarray, L_c: np.ndarray,
                  Pi_po: np.ndarray, L: np.ndarray, plant: LoopPlant, c: complex) -> complex:
    """The demodulated p_c residual ``E`` of the closed loop at one w2 frequency, correction ``c``.

    The loop is linear for a fixed ``c`` (no saturation), so its steady state under the
    plant's w2 at ``omega`` is one complex linear solve (:func:`_loop_phasors`). The result
    is ``E = P_c / (j W_0)``, the mean of the adaptation's ``2 (p_c - r) conj(q) / |q|^2``.

    Parameters
    ----------
    base : Design
        The mode-1 design (``Phi``, ``Gamma``, ``H``, ``K``, filter).
    D : int
        Controller dead time in ticks (estimator input delay, prediction horizon).
    track_sigma : float
        Tracking filter decay rate (1/s).
    omega : float
        w2 angular frequency (rad/s, > 0).
    Phi_w2, L_c, Pi_po, L : ndarray
        The schedule at ``omega``.
    plant : LoopPlant
        The plant in the loop.
    c : complex
        The correction.

    Returns
    -------
    complex
    """
    x, iX, iW = _loop_phasors(base, D, track_sigma, omega, Phi_w2, L_c, Pi_po, L, plant, c, 1, True)
    return complex(x[iX] / (1j * x[iW]))


def loop_harmonic_response(base: Design, D: int, track_sigma: float, omega: float, Phi_w2: np.ndarray,
                           L_c: np.ndarray, Pi_po: np.ndarray, L: np.ndarray, plant: LoopPlant, h: int) -> complex:
    """The p_c phasor (MPa) per valve-input phasor (V) of harmonic ``h`` of the w2 frequency
    ``omega``, in the closed loop with ``c = 1`` and no w2 (:func:`_loop_phasors`): the
    response ``G_h`` the harmonic canceller's Newton step divides by (module docstring, 9).
    The estimator gets the harmonic's input with the dead time, as the FMU feeds it."""
    x, iX, _ = _loop_phasors(base, D, track_sigma, omega, Phi_w2, L_c, Pi_po, L, plant, 1 + 0j, h, False)
    return complex(x[iX])


def loop_afc_response(base: Design, D: int, track_sigma: float, omega: float, Phi_w2: np.ndarray,
                      L_c: np.ndarray, plant: LoopPlant) -> complex:
    """The p_c phasor (MPa) per valve-input phasor (V) at the w2 frequency ``omega`` in mode 1's
    loop (``c = 0``, no w2; :func:`_loop_phasors`): the response ``G_1`` the fundamental's adaptive
    feed-forward divides by (``w2_afc = 1``, module docstring, 8). The estimator gets ``u_1`` with
    the dead time, as the FMU feeds it."""
    zero = np.zeros(2)
    x, iX, _ = _loop_phasors(base, D, track_sigma, omega, Phi_w2, L_c, zero, zero, plant, 0j, 1, False)
    return complex(x[iX])


def _loop_phasors(base: Design, D: int, track_sigma: float, omega: float, Phi_w2: np.ndarray, L_c: np.ndarray,
                  Pi_po: np.ndarray, L: np.ndarray, plant: LoopPlant, c: complex,
                  h: int, w2: bool) -> tuple[np.ndarray, int, int]:
    """The loop's steady state in phasors at ``h omega``: unknowns the plant state, the estimate
    ``x_hat``, the tracking filter state ``w`` and the valve input ``u``. ``w2`` (``h = 1``): under
    the plant's w2 at ``omega`` (unit w2 amplitude); else under a unit valve-input phasor at
    ``h omega`` added to the command (and, D ticks later, to the estimator's input), no w2.
    Returns the solution and the indices of p_c and of ``w[0]``."""
    Ts = base.inputs.Ts
    wh = h * omega
    z = complex(math.cos(wh * Ts), math.sin(wh * Ts))
    A, B_u, B_w2 = valve_plant_matrices(plant.k_pc, plant.k_po, plant.k_dc, plant.valve)
    Phi_p, Gamma_p, Gamma_w = discretize_with_oscillator(A, B_u, B_w2, omega, Ts)
    n = Phi_p.shape[0]
    phi = np.array(base.Phi, dtype=float)
    phi[0:2, 3:5] = Phi_w2
    S = oscillator(omega, Ts)
    phi[3:5, 3:5] = S
    K = np.ravel(base.K)
    rho = math.exp(-track_sigma * Ts)
    lt = np.array([1.0 - rho * rho, S[0, 0] * (1.0 - rho) ** 2 / S[0, 1]])
    g = K[1] * np.asarray(Pi_po) + np.asarray(L) @ oscillator(omega, D * Ts)
    Cc = np.array([[c.real, c.imag / omega], [-c.imag * omega, c.real]])
    iX, iE, iW, iU = 0, n, n + 5, n + 7
    M = np.zeros((n + 8, n + 8), complex)
    rhs = np.zeros(n + 8, complex)
    M[iX:iX + n, iX:iX + n] = z * np.eye(n) - Phi_p
    M[iX:iX + n, iU] = -Gamma_p * np.exp(-1j * wh * plant.dead_time)
    IL = np.eye(5) - L_c @ base.H
    late = z ** (-1 - D) - 1.0 / z  # an input part the estimator gets D ticks late
    if w2:
        rhs[iX:iX + n] = Gamma_w @ np.array([1.0, 1j * omega])
    else:
        rhs[iU] = 1.0
        rhs[iE:iE + 5] = (IL @ base.Gamma) * late
    M[iE:iE + 5, iE:iE + 5] = np.eye(5) - IL @ phi / z
    # the estimator's input: the applied input of the last tick, its cancelling part u_L D ticks older
    gL = (np.asarray(L) @ oscillator(omega, D * Ts)) @ Cc
    M[iE:iE + 5, iU] = -(IL @ base.Gamma) / z
    M[iE:iE + 5, iW:iW + 2] = -np.outer(IL @ base.Gamma, gL) * late
    M[iE:iE + 5, iX:iX + 2] = -L_c
    M[iW:iW + 2, iW:iW + 2] = np.eye(2) - (np.eye(2) - np.outer(lt, [1.0, 0.0])) @ S / z
    M[iW:iW + 2, iE + 3] = -lt
    M[iU, iU] = 1.0
    M[iU, iE:iE + 2] = K
    M[iU, iE + 2] += _sos_response(base.filter_sos, z)
    M[iU, iW:iW + 2] = -(g @ Cc)
    return np.linalg.solve(M, rhs), iX, iW


def _fold(c: complex, omega: float, v: np.ndarray) -> np.ndarray:
    """``v C(c)``: the gain row ``v`` applied to ``c`` times the oscillator state."""
    return np.asarray(v) @ np.array([[c.real, c.imag / omega], [-c.imag * omega, c.real]])


class AdaptationSettings(TypedDict, total=False):
    """The settings :meth:`Mode2Design.with_adaptation` may change (see its attributes)."""

    adapt_gain: float
    adapt_omega_min: float
    adapt_c_max: float
    adapt_q2_min: float
    track_sigma: float
    guard_sigma: float
    guard_e_max: float
    guard_sat_max: float
    guard_fade_out: float
    guard_fade_in: float
    guard_rearm: float
    adapt_harmonics: int
    adapt_id_dwell: float
    adapt_id_e_ok: float
    adapt_harm_u_max: float
    feedback_age_max: float
    w2_afc: int


@dataclass(frozen=True, eq=False)
class Mode2Design:
    """Everything mode 2 needs beyond the mode-1 design.

    Attributes
    ----------
    base : Design
        The mode-1 design (``Phi``, ``Gamma``, ``H``, ``K``, ``N_bar``, filter, limits);
        its ``Phi`` supplies the speed-independent blocks.
    dead_time : float
        Valve dead time (s) the schedule was computed for; ``D = delay_ticks(dead_time, Ts)``.
    valve : ValveModel or None
        Valve model of the cancellation design (None: the paper's first-order valve).
    omega : ndarray, shape (SCHED_N,)
        Schedule points, w2 angular frequencies in rad/s, strictly increasing.
    Phi_w2 : ndarray, shape (SCHED_N, 2, 2)
        ``Phi[0:2, 3:5]`` of the estimator model at each point.
    L_c : ndarray, shape (SCHED_N, 5, 2)
        Current-estimator gain at each point.
    Pi_po : ndarray, shape (SCHED_N, 2)
        p_o row of ``Pi``.
    L : ndarray, shape (SCHED_N, 2)
        Valve input of the regulator equations.
    kappa_inv : ndarray, shape (SCHED_N, 2)
        ``1 / kappa`` as ``[re, im]``.
    harm_G : ndarray, shape (SCHED_N, MAX_HARMONICS - 1, 2)
        ``G_h`` as ``[re, im]`` (MPa/V) for ``h = 2 .. MAX_HARMONICS``: the loop's response of
        p_c to the harmonic's valve input (module docstring, 9; :func:`loop_harmonic_response`
        for a loop-aware design, the nominal closed loop otherwise).
    adapt_gain, adapt_omega_min, adapt_c_max, adapt_q2_min : float
        Adaptation rate per tick, frequency below which it is frozen (rad/s), bound on
        ``|c - 1|``, and the ``|q|^2`` (MPa^2) below which it pauses.
    guard_sigma, guard_e_max, guard_sat_max, guard_fade_out, guard_fade_in, guard_rearm : float
        The guard (module docstring, 7): monitor rate (1/s), tolerated residual phasor
        ``|E|``, tolerated saturated fraction, fade-out and fade-in times (s; fade-out 0: no
        guard), relative change of the operating point that re-arms it.
    track_sigma : float
        Decay rate (1/s) of the tracking filter: a second, narrow observer of the
        oscillator at omega, driven by the estimator's w2. It passes the disturbance
        frequency with unit gain and zero phase, and attenuates everything else the fast
        estimator lets through (model mismatch, noise) by about ``track_sigma / |delta omega|``,
        which keeps the cancelling loop from exciting unmodelled valve dynamics.
    """

    base: Design
    dead_time: float
    valve: ValveModel | None
    omega: np.ndarray
    Phi_w2: np.ndarray
    L_c: np.ndarray
    Pi_po: np.ndarray
    L: np.ndarray
    kappa_inv: np.ndarray
    harm_G: np.ndarray
    afc_G: np.ndarray = field(default_factory=lambda: np.zeros((SCHED_N, 2)))
    adapt_gain: float = DEFAULT_ADAPT_GAIN
    adapt_omega_min: float = DEFAULT_ADAPT_OMEGA_MIN
    adapt_c_max: float = DEFAULT_ADAPT_C_MAX
    adapt_q2_min: float = DEFAULT_ADAPT_Q2_MIN
    track_sigma: float = DEFAULT_TRACK_SIGMA
    guard_sigma: float = DEFAULT_GUARD_SIGMA
    guard_e_max: float = DEFAULT_GUARD_E_MAX
    guard_sat_max: float = DEFAULT_GUARD_SAT_MAX
    guard_fade_out: float = DEFAULT_GUARD_FADE_OUT
    guard_fade_in: float = DEFAULT_GUARD_FADE_IN
    guard_rearm: float = DEFAULT_GUARD_REARM
    adapt_harmonics: int = DEFAULT_ADAPT_HARMONICS
    adapt_id_dwell: float = DEFAULT_ADAPT_ID_DWELL
    adapt_id_e_ok: float = DEFAULT_ADAPT_ID_E_OK
    adapt_harm_u_max: float = DEFAULT_ADAPT_HARM_U_MAX
    feedback_age_max: float = DEFAULT_FEEDBACK_AGE_MAX
    w2_afc: int = DEFAULT_W2_AFC
    extra: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def delay_ticks(self) -> int:
        """Dead time in ticks, D."""
        return delay_ticks(self.dead_time, self.base.inputs.Ts)

    def with_adaptation(self, **changes: Unpack[AdaptationSettings]) -> Mode2Design:
        """A copy with other adaptation or guard settings (``adapt_gain=0`` gives the plain
        feed-forward, ``guard_fade_out=0`` switches the guard off)."""
        return replace(self, **changes)

    def parameters(self) -> dict[str, Any]:
        """The BrakeController start values of the mode-2 schedule, by array name."""
        return {
            "sched_omega": self.omega.tolist(),
            "sched_Phi_w2": self.Phi_w2.tolist(),
            "sched_L_c": self.L_c.tolist(),
            "sched_Pi_po": self.Pi_po.tolist(),
            "sched_L": self.L.tolist(),
            "sched_kappa_inv": self.kappa_inv.tolist(),
            "sched_harm_G": self.harm_G.tolist(),
            "sched_afc_G": self.afc_G.tolist(),
            "adapt_gain": float(self.adapt_gain),
            "adapt_omega_min": float(self.adapt_omega_min),
            "adapt_c_max": float(self.adapt_c_max),
            "adapt_q2_min": float(self.adapt_q2_min),
            "track_sigma": float(self.track_sigma),
            "guard_sigma": float(self.guard_sigma),
            "guard_e_max": float(self.guard_e_max),
            "guard_sat_max": float(self.guard_sat_max),
            "guard_fade_out": float(self.guard_fade_out),
            "guard_fade_in": float(self.guard_fade_in),
            "guard_rearm": float(self.guard_rearm),
            "adapt_harmonics": int(self.adapt_harmonics),
            "adapt_id_dwell": float(self.adapt_id_dwell),
            "adapt_id_e_ok": float(self.adapt_id_e_ok),
            "adapt_harm_u_max": float(self.adapt_harm_u_max),
            "feedback_age_max": float(self.feedback_age_max),
            "w2_afc": int(self.w2_afc),
            "dead_time": float(self.dead_time),
        }


@one_blas_thread
def design_mode2(base: Design | None = None, *, dead_time: float = DEFAULT_DEAD_TIME,
                 valve: ValveModel | None = None, omegas: np.ndarray | None = None,
                 adapt_gain: float = DEFAULT_ADAPT_GAIN, adapt_omega_min: float = DEFAULT_ADAPT_OMEGA_MIN,
                 adapt_c_max: float = DEFAULT_ADAPT_C_MAX, adapt_q2_min: float = DEFAULT_ADAPT_Q2_MIN,
                 track_sigma: float = DEFAULT_TRACK_SIGMA, loop_plant: LoopPlant | None = None,
                 guard_sigma: float = DEFAULT_GUARD_SIGMA, guard_e_max: float = DEFAULT_GUARD_E_MAX,
                 guard_sat_max: float = DEFAULT_GUARD_SAT_MAX, guard_fade_out: float = DEFAULT_GUARD_FADE_OUT,
                 guard_fade_in: float = DEFAULT_GUARD_FADE_IN, guard_rearm: float = DEFAULT_GUARD_REARM) -> Mode2Design:
    """Compute the mode-2 schedule for a mode-1 design.

    Parameters
    ----------
    base : Design, optional
        The mode-1 design (default: the shipped default design). Its plant constants,
        Ts, estimator poles and K are used.
    dead_time : float
        Valve dead time in s (default 0.02).
    valve : ValveModel, optional
        Second-order valve for the cancellation (regulator equations and kappa); the
        estimator keeps the paper's model.
    omegas : array_like, shape (SCHED_N,), optional
        Schedule points in rad/s, strictly increasing, from 0 (default
        :func:`default_schedule_omegas` at the design's ``w2_order``).
    adapt_gain, adapt_omega_min, adapt_c_max, adapt_q2_min : float
        Adaptation settings (see :class:`Mode2Design`).
    track_sigma : float
        Decay rate (1/s) of the tracking filter (see :class:`Mode2Design`).
    loop_plant : LoopPlant, optional
        Make the design loop-aware for this plant (module docstring, 6): the correction
        that cancels on it and its ``kappa`` are folded into the schedule.
    guard_sigma, guard_e_max, guard_sat_max, guard_fade_out, guard_fade_in, guard_rearm : float
        The guard (see :class:`Mode2Design`; ``guard_fade_out = 0`` switches it off).

    Returns
    -------
    Mode2Design

    Raises
    ------
    InputError
        Bad schedule points or settings.
    """
    base = load_default_design() if base is None else base
    inp = base.inputs
    om = default_schedule_omegas(inp.w2_order) if omegas is None else np.asarray(omegas, dtype=float).reshape(-1)
    if om.size != SCHED_N or not np.all(np.isfinite(om)) or om[0] != 0.0 or np.any(np.diff(om) <= 0.0):
        raise InputError(f"the mode-2 schedule needs {SCHED_N} strictly increasing frequencies from 0 rad/s")
    for name, value in (("adapt_gain", adapt_gain), ("adapt_omega_min", adapt_omega_min),
                        ("adapt_c_max", adapt_c_max), ("adapt_q2_min", adapt_q2_min),
                        ("track_sigma", track_sigma), ("guard_sigma", guard_sigma), ("guard_e_max", guard_e_max),
                        ("guard_sat_max", guard_sat_max), ("guard_fade_out", guard_fade_out),
                        ("guard_fade_in", guard_fade_in), ("guard_rearm", guard_rearm)):
        if not math.isfinite(float(value)) or float(value) < 0.0:
            raise InputError(f"{name} must be a finite number >= 0 (got {value!r})")
    if float(adapt_gain) >= 0.5:
        raise InputError(f"adapt_gain must be below 0.5 per tick (got {adapt_gain!r})")
    D = delay_ticks(dead_time, inp.Ts)
    grid = design_grid(om / inp.w2_order, k_pc=inp.k_pc, k_po=inp.k_po, k_dc=inp.k_dc, Ts=inp.Ts,
                       w2_order=inp.w2_order, estimator_poles=inp.estimator_poles, Q=inp.Q, R=inp.R)
    A, B_u, B_w2 = valve_plant_matrices(inp.k_pc, inp.k_po, inp.k_dc, valve)
    Pi_po = np.empty((SCHED_N, 2))
    L = np.empty((SCHED_N, 2))
    kinv = np.empty((SCHED_N, 2))
    for i, w in enumerate(om):
        Phi_p, Gamma_p, Gamma_w = discretize_with_oscillator(A, B_u, B_w2, float(w), inp.Ts)
        S = oscillator(float(w), inp.Ts)
        Pi, L[i] = regulator_equations(Phi_p, Gamma_p, Gamma_w, S)
        Pi_po[i] = Pi[1]
        g = base.K[1] * Pi[1] + L[i] @ oscillator(float(w), D * inp.Ts)
        if w > 0.0:
            kappa = adaptation_direction(Phi_p, Gamma_p, base.K, D, float(w), inp.Ts, g)
            kinv[i] = [(1 / kappa).real, (1 / kappa).imag]
        else:
            kinv[i] = [0.0, 0.0]
    Phi_w2 = np.ascontiguousarray(grid["Phi"][:, 0:2, 3:5])
    L_c = np.ascontiguousarray(grid["L_c"])
    if loop_plant is not None:
        for i, w in enumerate(om):
            if w <= 0.0:
                continue
            args = (base, D, float(track_sigma), float(w), Phi_w2[i], L_c[i], Pi_po[i], L[i], loop_plant)
            E0 = loop_residual(*args, 0j)
            kappa = loop_residual(*args, 1 + 0j) - E0
            c_star = -E0 / kappa
            Pi_po[i] = _fold(c_star, float(w), Pi_po[i])
            L[i] = _fold(c_star, float(w), L[i])
            k = 1.0 / (kappa * c_star)
            kinv[i] = [k.real, k.imag]
    # the harmonics' responses in the loop the FMU runs (after the fold: c = 1 cancels)
    harm_G = np.zeros((SCHED_N, MAX_HARMONICS - 1, 2))
    Phi_n, Gamma_n = np.asarray(base.Phi)[0:2, 0:2], np.asarray(base.Gamma)[0:2]
    for i, w in enumerate(om):
        for j in range(MAX_HARMONICS - 1):
            if loop_plant is not None and w > 0.0:
                args = (base, D, float(track_sigma), float(w), Phi_w2[i], L_c[i], Pi_po[i], L[i], loop_plant)
                G = loop_harmonic_response(*args, j + 2)
            else:
                G = closed_loop_response(Phi_n, Gamma_n, base.K, D, (j + 2) * float(w), inp.Ts)
            harm_G[i, j] = [G.real, G.imag]
    # the fundamental's adaptive feed-forward: G_1 in mode 1's loop (c = 0)
    afc_G = np.zeros((SCHED_N, 2))
    for i, w in enumerate(om):
        if loop_plant is not None and w > 0.0:
            G = loop_afc_response(base, D, float(track_sigma), float(w), Phi_w2[i], L_c[i], loop_plant)
        else:
            G = closed_loop_response(Phi_n, Gamma_n, base.K, D, float(w), inp.Ts)
        afc_G[i] = [G.real, G.imag]
    return Mode2Design(base=base, dead_time=float(dead_time), valve=valve, omega=om,
                       Phi_w2=Phi_w2, L_c=L_c, Pi_po=Pi_po, L=L, kappa_inv=kinv, harm_G=harm_G, afc_G=afc_G,
                       adapt_gain=float(adapt_gain), adapt_omega_min=float(adapt_omega_min),
                       adapt_c_max=float(adapt_c_max), adapt_q2_min=float(adapt_q2_min),
                       track_sigma=float(track_sigma), guard_sigma=float(guard_sigma),
                       guard_e_max=float(guard_e_max), guard_sat_max=float(guard_sat_max),
                       guard_fade_out=float(guard_fade_out), guard_fade_in=float(guard_fade_in),
                       guard_rearm=float(guard_rearm))
