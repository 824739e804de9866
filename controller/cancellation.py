"""Mode 2: cancellation of the brake-disc disturbance w2 (design side).

The paper's controller (section V) rejects the input-equivalent disturbance w1 but not
w2, which enters at the caliper (``dp_c/dt = k_pc (p_o + w2 - p_c)``) and so cannot be
rewritten as an input disturbance (section VI). Mode 2 cancels it by making the valve
outlet pressure p_o carry ``-w2`` ahead of time. Four pieces, all computed here; the C FMU
and :mod:`smartbrake.controller.reference_mode2` only evaluate them.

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
   while the tracking filter re-locks, ``E`` is the filter's transient, and the Newton steps
   it drove pushed ``c`` 0.13 away in 0.1 s, which then took 1.1 s to relax after a
   200 -> 400 rpm step on the design's plant (0.55 s with the hold; the AFC on the integrated w2
   frequency does not hold after a move of the frequency from a settled point: 8, *After a speed move*).
   The whole cancelling signal fades in between ``omega_min``
   and ``2 omega_min`` (near standstill w2 is a constant, which the paper does not see at
   0 rpm, and its phase is meaningless), so mode 2 at standstill is mode 1 with the
   delayed estimator input.

5. **Saturation.** The cancelling sine is shrunk to the valve headroom around the
   non-oscillating part of the command instead of being clipped (no harmonics); the estimator is
   fed the applied input and the adaptation freezes while the cancelling signal is limited or the
   valve saturates, so nothing winds up.

   *The mean it costs* (a known tracking fault, not fixed; ``benchmarks/w2_mean.py`` prints it). At the k_dc x 0.7
   corners 0.7 MPa needs a mean command of 9.86 V, 0.14 V below the valve's top, and any ripple of
   the command above that is clipped there, which lowers the mean. Mode 1 has it too: its loop's own
   ripple (9.29-10 V, at 10 V 40-52 % of the ticks) leaves the mean p_c at 0.666-0.694 MPa, within 2 %
   only at 0.7/0.7 and 0.7/1.3 at 400 rpm (``benchmarks/w2_mean.py``: the four corners at 200 and 400
   rpm, 6 s, last 1 s), so no headroom rule alone gets mode 2 within 2 %. The loop's integral state,
   the estimated w1, does not make up for it: it estimates the input disturbance from the applied
   (clipped) input, not the tracking error (``-w1_filtered`` 0.82-0.85 V in both modes). Mode 2 adds
   to it: the headroom is taken per tick around ``v_base``, which carries the feedback's ripple, so
   the shrink factor follows that ripple's phase and rectifies the sine: ``u_ff`` has a mean of -0.127
   to -0.137 V at 200 rpm and -0.023 to -0.075 V at 400, its mean u_v is 0.06 V below mode 1's at 200
   rpm, and its mean p_c 0.652-0.686 MPa (0.7/0.7, 1.3/1.3 x 200, 400 rpm: 0.665, 0.686, 0.658,
   0.676; mode 1 0.679, 0.692, 0.673, 0.682). Tried (commit 10e03cd, reverted): the headroom
   around ``v_base`` through the AFC's two low-passes at ``omega / AFC_LP_DIV`` (a shrink constant
   over a period: ``u_ff``'s mean +0.013-0.018 V) and alone that only matches mode 1's mean (0.680,
   0.694, 0.674, 0.685) at mode 1's residual (the goal table's corners at 200 rpm 0.79-0.82 -> 0.93-1.00
   x mode 1, and the rig-fit design at 400 rpm per tick 0.096 -> 0.567); with the valve's range
   also made symmetric about that mean (a ripple clipped on both sides keeps its mean) the mean p_c
   is 0.691 / 0.701 / 0.687 / 0.701 (7 of the 8 within 2 %; 1.3/0.7 at 200 rpm 0.684) and the goal table holds the mean on 31 rows of the default
   variant and 26 of ``w2_afc = 2`` that failed it (none lost; the corners at 200 rpm at 1.04-1.13 x
   mode 1, at 400 rpm 0.89-0.94, the rig-fit reference step with the AFC 0.571 -> 0.401 with its mean
   held), but three rows that passed fail (the rig-fit design on its plant at 400 rpm with the
   identification 0.067 -> 0.112, goal 0.1; with ``w2_afc = 2`` at 200 rpm 0.064 -> 0.190), the
   clamp saturates where the shrink did not (``test_saturation_degrades_gracefully``: 15 % of the
   ticks at 0.9 MPa) and ``c`` no longer holds at the corner (``test_no_windup_...``). The symmetric
   range only while the sine is limited lost the means at 200 rpm and the paper design on the rig-fit
   plant at 400 rpm (0.111 -> 1.035).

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
   is in ``c*`` and ``kappa``. ``D`` set to a fit's mean dead time instead (15-30 ms on the hidden
   plants of ``benchmarks/rig_to_design.py``; fit's design, last 1 s of 3 s) took plant 3 from
   0.441 to 0.204 x mode 1, left plant 7 at 0.057, and took plants 13, 17 and 20 from 0.987,
   1.147 and 0.405 to 1.822, 1.594 and 0.536, so it stays.

7. **Guard: never worse than mode 1.** A cancellation that does not fit the plant (a
   design for another plant: the paper design on the rig-fit plant at 400 rpm, 1.2 x mode
   1's residual; the rig-fit design on the paper's plant, 2.2 x) drives ``c`` the wrong way
   until the valve saturates. Two monitors at the rate ``guard_sigma``: the fraction of the
   time the valve is saturated, and the residual phasor ``P = 2 e conj(q)`` against
   ``|q|^2`` (``|E|`` weighted by the disturbance, so start-up transients with a small ``q``
   do not count). The guard trips when ``c`` sits at its bound, or when the valve is
   saturated more than ``guard_sat_max`` of the time while the residual exceeds
   ``guard_e_max`` times the estimated w2 (the adaptation is frozen then and cannot bring
   it down). The monitor takes ``|E|`` of at most :data:`GUARD_E_CLIP` per tick, and the
   saturation trip waits until the monitors have run :data:`GUARD_SETTLE` time constants
   ``1 / guard_sigma`` since they (re)started: the start's pressure step and a reference
   step saturate the valve with a residual far above w2, and tripping on them threw away
   the shrunk cancellation (5) where it is all a bounded valve can do (the k_dc x 0.7
   corners at 200 rpm: 1.000 x mode 1 with the trip, 0.80-0.82 without; exact cancellation
   there needs 10.7-11.2 V, ``benchmarks/w2_cancellation.py --adaptive``). ``c`` at its
   bound trips at once. A tripped guard fades the cancellation (``c`` times a gain 1 -> 0) out over
   ``guard_fade_out`` and resets ``c`` to 1 (nothing winds up: the adaptation runs at the
   rate ``adapt_gain * guard``), and the feedback goes over to mode 1's own estimator with
   it: mode 2 is then mode 1 (*Faded out is mode 1's loop*, below). It re-arms when the w2 frequency or the reference moves by ``guard_rearm``
   (relative), monitors restarted, and fades back in over ``guard_fade_in``. The Newton
   step uses ``|E| <= 1`` (a larger ``E`` is a transient: a reference step, the start).

   **The level monitor** (:data:`LEVEL_DWELL` and the other ``LEVEL_*``; on with the guard, for both
   the per-tick steps and the identification of 8). Neither trip above sees a cancellation that
   makes the residual a user sees worse than mode 1's on a plant whose valve resonates at the w2
   frequency (hidden plant 13 of ``benchmarks/rig_to_design.py``: 36.9 rad/s at 400 rpm's 41.9,
   its rising and falling loops 2.4x apart in gain there; 2.10 x mode 1 before, and 2.29 x on
   plant 17): with the identification ``c`` never reaches the bound (8 keeps ``|c - 1|`` within
   ``ID_BOUND adapt_c_max``) and the saturation trip is off; ``|E|`` is the residual over the
   *estimated* w2, which the cancellation inflates (``|q|`` 41-464 kPa against the true 150 kPa
   while p_c's peak to peak went 55 -> 403 kPa, ``|E|`` stayed 0.39-0.45), ``E0`` was never
   measured (the first ``|E|`` was below ``guard_e_max``) but extrapolated by secants of a loop
   that is not affine there (0.14-3.3), and the residual grew even at a constant ``c`` (the
   plain feed-forward ``c = 1``: 94 -> 247 kPa over 3 s). So the monitor judges the residual
   itself: the mean square of ``p_c - r`` about its least-squares line over windows of whole w2
   periods (at least ``LEVEL_DWELL``, one after the other while the cancellation is fully on).
   While the cancellation searches it is compared only with itself: :data:`LEVEL_RISES` windows in
   a row each above :data:`LEVEL_STEP` times the one before, the last above :data:`LEVEL_GROW`
   times the lowest at this operating point and above :data:`LEVEL_FLOOR`, say it grows on and on
   (a search's failed step rises once and settles). Then one window with the cancellation off
   (after :data:`LEVEL_SETTLE` tracking-filter time constants) measures mode 1's level there; the
   growing level above :data:`LEVEL_FRAC` times it trips the guard, else each later window is
   compared with mode 1's level and :data:`LEVEL_WORSE` in a row above it trip. This trip cuts
   the cancellation at once (no fade: each tick of it is a tick worse than mode 1) and holds mode 1
   until the operating point moves by ``guard_rearm``; the FMU's ``w2_fallback`` says why
   (:class:`GuardTrip`) and its log says so once, with both levels. Measured on the rig emulator
   with the fit's design (last 1 s of 3 s): plant 13 2.099 -> 0.987 x mode 1, plant 17 2.293 ->
   1.147 (the fall-back comes at 1.9 s and mode 1's loop takes 0.4 s to forget the cancelled
   oscillation). Mode 2 searching from a poor start (the paper design on the rig-fit plant at 400
   rpm: 0.8-1.0 x mode 1 for its first second) is let search: judging it against mode 1 from the
   start failed the goal table's rows it meets. The floor is absolute (0.05 MPa RMS, against the
   60-145 kPa RMS of mode 1 with w2 0.15 MPa here): a residual below it is not judged.

   *A level that jumps and stays* (the AFC of 8 by per-tick steps alone, ``w2_afc`` 1 or 2 with
   ``adapt_id_dwell = 0``: nothing else there measures mode 1's residual, where the identification's
   windows do). With the design's far-off ``G_1`` the per-tick AFC's level jumps within 0.5 s and then
   stays (hidden plant 11 with the paper's design, its true parameters, no noise: 92, 109, 141, 163,
   162, 162 kPa RMS from 0.7 s on, against mode 1's 97), never twice the lowest, so the growth rule
   never measures mode 1's level. So :data:`LEVEL_AFC_FLAT` windows in a row none of which is
   :data:`LEVEL_STEP` below the lowest level at this operating point before it, the last above
   :data:`LEVEL_FLOOR`, measure it too (the same window, the AFC off and ``U_1`` held), and that last
   window above it trips the guard at once; else the monitor is armed as after a growth. A search
   that brings its level down makes a new low by 10 % within five windows and is let be (the rig-fit
   design on the rig-fit plant at 400 rpm per tick: 130, 147, 142, 120, 89 kPa, then on down to 0.116
   x mode 1, mode 1 never measured). Measured (``w2_cancellation.py --adaptive --set
   controller.w2_afc=2``, per-tick rows, before / after): the rig-fit design on the paper's plant at
   400 rpm 1.457 / 1.000, the four k_dc x 0.7 corners at 400 rpm with the 2x harmonic 1.006, 1.034,
   1.028, 1.103 / 1.000; every other row of that table as before (the rows with windows and the
   convergence figures identical), and ``w2_afc = 0`` identical row for row. The measured mode-1 level
   is low (plant 11: 61 kPa against 97 kPa from a mode-1 run: its residual still builds up), which
   trips sooner, not later. Tried and not kept: the rule with the identification's windows too (the
   rig-fit design on the paper's plant 0.000 -> 1.000, the rig-fit steps' convergence failed,
   settling above mode 1); a window that is not 10 % below the one before (the rig-fit row 0.116 ->
   0.130: it measured mode 1 at 1 s, before the search came down); no new low at all for four windows
   (a level creeping down 1-3 % a window above mode 1's, hidden plant 3 on the emulator, 1.044, was
   never judged).

   *Why the cut is abrupt, and the floor absolute* (measured; none of these landed). Plant 17
   (``rig_to_design.py --only 17 --mode2-only``, p_c peak to peak over 2-3 s, mode 1's 273.8 kPa):
   the cut to measure mode 1's level comes at 1.888 s, when the cancelled residual, growing, is
   already as large as mode 1's and about half a period off its phase; mode 1's loop then swings
   once (+150 / -165 kPa at 2.0-2.1 s) and follows mode 1 from 2.25 s. The cut at once gives 314 kPa
   (1.147 x). Fading the cancellation out instead, over ``guard_fade_out``, gives more: 339 kPa
   over 0.05 s, 365 over 0.15 s, 371 over 0.5 s (the growing loop stays closed while it fades);
   fading it out with the tracking filter predicting only (an open-loop sine, the loop through
   the estimator's w2 cut) 354-359 over 0.1-0.5 s; holding that open-loop sine on at full gain
   405 (its phasor is the inflated estimate); the cut 20-140 ticks later (another phase) 349-400;
   setting the estimator's w2 states to 0 at the cut 313.5 (the estimator is not the swing: the
   plant's own state, half a period off mode 1's trajectory, is). Only a cut before the growth
   gets to about 1.0 x (at 1.588 s, the first rise; the rules that fire there, tried, broke the goal
   table's rig-fit rows, whose searches jump more). A floor relative to the
   estimated w2, :data:`LEVEL_FLOOR` times the lowest window mean of ``|q|`` at this operating
   point (0.33: 0.05 MPa at 0.15 MPa, scaling down for a small w2 so a residual far above a small
   mode 1's is judged, and up for a large one so a good search's jumps are not): plants 13, 16
   and 17 unchanged, but the goal table's rig-fit reference step, where ``|q|`` is 108 kPa against
   the true 150, measures mode 1 after a harmless growth 21 -> 43 kPa and settles in 1.85 s at
   0.445 x (goal 1.0 s; 0.35 s, 0.289 x with the absolute floor). The factor that keeps that row
   and still catches plant 17 (``|q|`` 137 kPa, trip at 59.5 kPa) is 0.395-0.435: too narrow, since
   the cancellation moves ``|q|`` both ways (41-464 kPa on plant 13). Plant 16's fall-back (0.988
   x; 0.716 before the monitor): the identification's first step, ``c = 0`` at 0.7-0.84 s, measures
   mode 1 while its residual still builds up (44.7 kPa RMS; the monitor's own window at 1.29-1.74
   s: 97.7), and the secant steps after it grow the level 44.7 -> 58 -> 89 -> 103 kPa, three rises
   to above twice that low first level, and 103 is above mode 1's 97.7: by the rule it is worse than mode
   1, but the search would have gone on to 0.716. Plant 13 with the paper's design (1.132 x over
   5-6 s): mode 1 itself beats there (0.15-s windows 190-850 kPa peak to peak), mode 2's windows
   swing 42-216 kPa RMS at the identification's final ``c``, never three rises in a row, so mode 1's
   level is never measured; a comparison with one window of a beating mode 1 would trip at random.
   The beat is mode 1's own: the paper's mode-1 loop on plant 13 is a limit cycle, with no w2 at all
   827 kPa peak to peak at 34.5 rad/s (not w2's 41.9), u_v rail to rail (7-10 V; no noise, last 1 s
   of 4 s, ``tests/test_mode2_identification.py``); so are hidden plants 4, 9, 16, 17 and 18 with
   the paper's design (562-863 kPa with no w2). A canceller at the w2 frequency does not reach it,
   and the identification's windows of a loop that rails both ways do not judge ``c`` (its secant
   there: -12.2-9.5j against the linear loop's -0.98-0.19j). Hence *the rails* (:data:`LEVEL_RAILS`):
   a level window with the model-based cancellation on in which the valve command (before the
   clamp) reached both ``u_v_min`` and ``u_v_max`` counts, and the third at an operating point trips
   the guard at once (:attr:`GuardTrip.RAILS`; the AFC's command is not counted: :data:`AFC_OVER`
   lets it clip by design, and counting it cut the goal table's paper design on the rig-fit plant at
   400 rpm with ``w2_afc = 2`` from 0.778 to 0.999). Measured on table 2 (``rig_to_design.py
   --mode2-only``'s scenarios, the last 1 s of 6 s, before / after): plant 13 1.132 / 1.015 x mode 1
   (the trip at 2.038 s); it trips on plants 3, 4, 9, 16, 17, 18 and 20 too, at 1.1-1.7 s (1.020 /
   1.012, 0.961 / 0.879, 0.937 / 1.000, 1.006 / 1.001, 1.009 / 0.972, 0.922 / 0.871, 0.931 / 0.985;
   before, the level fell back on 3, 4 and 18 at 3.8-4.1 s), and plant 10, whose first windows rail
   twice while its cancellation comes in, is not cut (0.397). The goal table
   (``w2_cancellation.py --adaptive``, with and without ``--set controller.w2_afc=2``) prints the
   same, row for row: there no mode-2 command reaches both limits. These ratios are of two limit
   cycles, not a canceller's: with the guard fallen back (LEVEL) at 1.5-2.0 s, plant 13 with noise
   seeds 1-3 ends at 0.977, 1.169 and 1.050 x mode 1 (722-729 kPa), and tripped at once
   (``adapt_c_max`` 0.05) at 1.030.
   Nor does a residual that settles above mode 1's without growing trip it, whatever the floor:
   plant 13 with its own design and w2 0.03 MPa (no noise, ``benchmarks/w2_cancellation.simulate``,
   last 1 s of 3 s) settles at 1.109 x mode 1, its windows flat at 9-11 kPa RMS from 1.1 s on
   (0.862 x at 0.05 MPa, 0.995 x with the trip at 0.15, 0.254 x at 0.3, with either floor).
   *A search's rise read as growth* (not fixed; ``benchmarks/w2_guard_timeline.py --phase 5.25``, the goal
   table's rig-fit reference step at w2 phase 5.25 rad, ``w2_phases.py``'s 1.066 x mode 1). Mode 1 is steady
   there (1-s windows 463-484 kPa p-p, 3-12 s), so the excess is real, and the guard makes it: the
   identification's failed step (``c`` 0.446+1.901j at 4.75 s) and its halfway step back (0.154+1.761j at 5.0
   s) raise the level windows 25.4 -> 36.8 -> 48.9 -> 66.6 kPa RMS, three rises to above twice the lowest
   and the floor, so mode 1 is measured from 5.15 s: 94.8 kPa, its residual still building up (194.5-199.2
   built up), 66.6 above LEVEL_FRAC of it, a LEVEL trip at 5.6 s, and mode 1's loop's tail after the cut
   fills the last second; within 0.1 kPa of mode 1 from 7 s on. Without the guard (``guard_fade_out = 0``)
   the same search is 0.301 x mode 1 over 5-6 s, 0.165 at 11-12 s. Tried, none kept: LEVEL_SETTLE 6 (the row
   0.406, table 2's plant 8 default 0.199 -> 0.399, losing its pass; with ``w2_afc = 2`` the rig-fit design
   on its plant at 400 rpm 0.921 -> 0.999); measuring on while each window is LEVEL_STEP above the one before
   (0.406, plant 8 0.238), or that only at a point moved to (still trips, 1.065). Rises counted only between
   level windows with no step of the identification (any window's end that moved ``x``): the row 0.301, plant
   8 0.125, but plant 13 with its own design is never caught (0.995 -> 1.352 x mode 1,
   ``tests/test_mode2_identification.py``: its 15 -> 27 -> 120 -> 154 kPa rise spans two secant steps). A
   step the identification judges failed (``id_fails`` up, a harmonic's trial off) ending the rises in a row,
   as a fall does (rises across accepted steps still counted): plant 13 caught as before (0.995), the row
   1.066 -> 0.301, its cold starts at 0.7 MPa / 5.25 rad and 0.5 MPa / 3.75 rad 1.000 -> 0.235 / 0.226;
   ``w2_phases.py``'s eight phases, median and count within 0.2 (cold 0.7 / cold 0.5 / speed step /
   reference step) 0.257 1/8 -> 0.237 2/8, 0.290 1/8 -> 0.250 2/8, 0.150 5/8 the same, 0.332 1/8 -> 0.296
   2/8 (but the reference step at 0.79 rad 0.361 -> 0.551, at 4.71 rad 0.412 -> 0.458: other searches);
   table 2 (``--only 3,5,8,12,13,16,17,18``) the same but plant 8 default 0.199 -> 0.125; the goal table the
   same, with ``w2_afc = 2`` the rig-fit design on its plant at 400 rpm 0.921 -> 0.376; table 1's mode 2 as
   designed (``rig_to_design.py --only 13,16,17 --mode2-only``) plant 16 0.998 -> 0.716, but plant 17 1.147
   -> 2.293, the loss this monitor is for, so not kept: there (its own design, no noise, 3 s) the step to
   ``c`` 1.242-0.831j rises 21 -> 34 -> 88 -> 153 kPa, is judged failed, and the steps back to the best
   point (1.052-0.777j, ``|E|`` 0.100 in its first window) leave the level flat at 148-160 kPa there, seven
   times its 21 before: the loop grew into another state at the same ``c``, which ``|E|`` over the inflated
   estimated w2 does not see. A failed step's rises are not growth only if the step back brings the level
   down (untried, read off the twin's windows: the three after plant 17's first step back, 153-160 kPa, end
   at 1.89 s, as the catch that gives 1.147; the three after its last one at 2.64 s, too late for the 3-s
   run; and at 5.25 rad the windows after the step back run at 44-47 kPa, near twice the lowest, 22-25).

   *After a change, per tick* (the goal table's convergence rows with ``adapt_id_dwell = 0`` on the
   rig-fit plant, the paper's design; ``benchmarks/w2_guard_timeline.py``). Those that settle above mode
   1 (the reference step 1.027, with the 2x 1.029; with ``w2_afc = 2`` the speed step 1.083, the
   reference step 1.195 and 1.203) are caught: the saturation trip fires 1.2-1.7 s after the change
   (the reference step re-arms a guard that tripped at 1.1-1.2 s, and the design's ``kappa``, 160 degrees
   off, drives it the wrong way again), but its 0.5-s fade and mode 1's lightly damped loop there (590
   kPa peak to peak) leave their tail in the last 1 s of 3. Tried (``--set``), not kept:
   ``guard_fade_out`` 0.2 / 0.05 / 0.002 s (reference step 1.007 / 1.002 / 1.000, with the AFC 1.017 /
   1.005 / 1.006, its speed step 1.032 / 1.020 / 1.020); ``guard_sigma`` 3 with ``guard_fade_in`` 0.5 s
   (all five 0.995-0.999), but in the goal table the per-tick rig-fit speed step went 0.921 -> 1.020
   (with the 2x 0.737 -> 1.021) and the k_dc x 0.7 corner at 200 rpm 0.817 -> 1.000 (the start's trip
   ``GUARD_SETTLE`` keeps away); with ``guard_fade_out`` 0.25 s instead the same. That speed step's 0.921
   on main is a late trip's (5.45 s, the fade in the last second): tripped at 3.96 s, the loop's tail is
   still 1.043 x mode 1 over 5.0-5.5 s. Switching the cancellation off on this plant costs 1-1.5 s
   above mode 1's peak to peak, so a guarantee over the last 1 s of 3 needs the trip within about 0.5 s
   of the change, or none after it. *The guard's memory* (:data:`GUARD_MEMORY`): a saturation or bound
   trip of the per-tick steps (no windows) keeps ``x = c - 1`` (the AFC's ``U_1``) as it was at the trip;
   re-armed by a move of the reference alone (a move of the w2 frequency forgets it: another ``kappa``),
   the guard cuts the cancellation at once (no fade) with the same ``w2_fallback`` when ``Re(x conj x_trip)``
   exceeds ``GUARD_MEMORY |x_trip|^2``: the same fixed ``kappa`` driving ``x`` the same way. The identification
   (8) measures its own ``kappa`` and is not touched. Measured (the goal table, with and without ``--set
   controller.w2_afc=2``, before / after): the four per-tick rig-fit reference steps 1.027, 1.029, 1.195,
   1.203 / 0.998 x mode 1 (the second trip 0.51-0.53 s after the step, 1.19-1.39 s before;
   ``tests/test_mode2_guard_memory.py``), every other row digit for digit. *After a move, the per-tick
   AFC* (:data:`GUARD_MOVE_E`): the speed step 200 -> 400 rpm (1.083) had no trip at 400 rpm before it,
   nothing to remember; ``U_1`` carried from 200 rpm leaves the residual above mode 1's from the step on (424
   against 163 kPa peak to peak at 3.2-3.3 s) while the monitor's ``|P| / Q`` climbs 0.13 -> 1.02 over 1.7 s
   to the saturation trip at 4.72 s (the AFC's flat watch measured mode 1 at 4.4 s and armed without
   tripping). A cut at 3.3, 3.5 or 3.7 s (a scratch trip at a fixed tick) gives 0.999, 0.998, 0.996. So a
   move of the operating point from a settled one (``hold_t`` at its hold, the monitors settled) keeps
   ``|P| / Q`` as it was just before; with the AFC's per-tick steps the saturation trip then takes
   ``GUARD_MOVE_E`` times it as its bound (at most ``guard_e_max``) and cuts at once: the trip at 3.69 s,
   0.996 x mode 1; with the 2x harmonic 0.985 -> 0.998 (a trip at 3.7 s instead of a late one whose fade
   fell into the last second); the nominal plant's speed step is not touched (``|P| / Q`` 0.11-0.20 there,
   the valve never saturated) and every other row of both tables digit for digit. Both rules are off with
   the identification's windows: ``rig_to_design.py --plants 20 --only 3,15 --mode2-only --mode2-duration 6``
   prints the same tables before and after (its per-tick column too: 0.976, 0.999).
   *A kappa the wrong way, seen early* (:data:`GUARD_GROW`, :attr:`GuardTrip.GROWTH`; ``rig_to_design.py`` table 2,
   per tick, hidden plant 3: 1.101 x mode 1 over the last 3 s, WORSE). Traced (no noise, the FMU plant and the twin):
   the design's ``kappa`` (162 degrees off) walks ``c`` from 1 to 0.72-0.48j while the monitor's ``|P| / Q`` grows
   0.42 -> 0.97 (the valve saturated 20-40 % of the time, mode 1's own loop rail to rail at the start too); the
   saturation trip waits for ``GUARD_SETTLE`` and comes at 1.27 s, p_c then 400 kPa off mode 1's run, and mode 1's
   loop there forgets that at about 1/e per 0.8 s whatever the fall-back does: the fade (a cut at once at the same
   trip 1.040, faded 1.054 x mode 1 over 3-6 s), its estimator is mode 1's own already (*Faded out*, below). A cut
   at a fixed earlier tick (scratch) gives 0.996 / 1.006 / 1.006 / 1.009 at 0.5 / 0.7 / 0.9 / 1.05 s. A secant of
   the per-tick ``E`` against the steps taken (both low-passed at ``track_sigma``) does not show the wrong way
   there (its angle against the design's ``kappa`` 83, -56, 127 degrees over 0.8-1.2 s: the railing loop is not
   affine in ``c``); the slow monitor's growth does. So with the per-tick steps of the model-based ``c`` at the
   full rate (no windows, no AFC, ``guard`` 1, out of the hold), ``|P| / Q`` above ``GUARD_GROW`` times its lowest
   since they ran at this operating point, ``c`` ``GUARD_GROW_DC`` from where that lowest was, ``|P| / Q`` above
   ``GUARD_GROW_E guard_e_max`` and the valve saturated more than ``guard_sat_max`` of the time cut the
   cancellation at once, remembered as the saturation trip (*The guard's memory*). Plant 3 no noise: the trip at
   0.71 s, 1.004 x mode 1 (``tests/test_mode2_guard_growth.py``). ``rig_to_design.py --plants 20 --logs DIR
   --table2`` (before / after, the per-tick mean over the last 3 s; the emulator's first trip): plant 3 1.101
   WORSE / 0.996 (1.20 / 0.70 s), 5 1.001 / 1.002 (1.26 / 0.81 s), 20 0.989 / 0.993 (2.23 / 1.21 s), 13 0.836 /
   1.067 (its last 1 s 0.909 / 1.230; RAILS at 2.49 s / this trip at 0.63 s: two limit cycles, mode 1's own
   682-962 kPa per second, not above it by the 2 s.e. rule), every other cell digit for digit (4 and 18 trip as
   before); above mode 1: plant 3 / none. The goal table (``w2_cancellation.py --adaptive --no-figures``): the cold starts digit for digit;
   per tick, the paper design's rig-fit speed step 0.913 / 1.004 (with the 2x 0.725 / 1.001: main's were a late
   saturation trip's fade in the last second), the rig-fit reference step 1.000 / 1.000 (the first trip 0.64 s,
   the second 0.39 s after the step), every verdict as before; with ``--set controller.w2_afc=2`` (the AFC: not
   this rule's) digit for digit. Not done: a wrong-way ``kappa`` whose loop stays below the valve's limits still
   runs to the bound trip.

   *Faded out is mode 1's loop* (``rig_to_design.py`` table 2: the paper's design from a cold start on the
   hidden plants). Rows ended 1.0-1.6 % above mode 1 with the guard tripped and faded (the emulator:
   plants 3 and 13 default, RAILS at 1.29 and 2.04 s; 18 per tick, RAILS at 1.29 s; every ``U_h`` and the
   AFC are 0 then): at ``guard = 0`` mode 2 ran mode 1's law on its *scheduled* estimator (w2 at 41.9 rad/s;
   the paper's ``design_speed`` puts mode 1's at 0), another loop, which never came onto mode 1's
   trajectory (plant 15 per tick, no noise: p_c 135 Pa off mode 1's at 4-5 s; plant 13 default 1.008 x).
   So mode 1's estimator and w1 filter run beside the scheduled one (mode 1's input, every tick
   corrected), and ``u_base`` goes over to mode 1's law on them as ``1 - guard``: faded out, mode 2 is
   mode 1's loop, and comes onto mode 1's run where that loop has one attractor (plant 15 per tick 0 Pa
   off at 4-5 s, 13 default 1.000; ``tests/test_mode2_never_worse.py``). Table 2 (``--plants 20 --only
   3,5,7,11,13,15,18 --logs DIR --mode2-only --mode2-duration 6``, before / after), per tick: 3 0.976 /
   0.992, 5 0.995 / 1.000, 7 1.000 / 1.000, 11 0.998 / 1.000, 13 0.937 / 0.909, 15 0.999 / 1.000, 18 1.016
   / 0.941 (the tripped rows at mode 1's kPa to the digit); default: 3 1.012 / 1.014, 13 1.015 / 1.056,
   18 0.871 / 0.905; tables 1 and 3 as before but for plant 13's "as designed" 1.000 / 1.002; the goal
   table's tripped rows 0.996-0.999 / 0.998-1.000 x mode 1, every verdict as before (with and without
   ``w2_afc = 2``). Rows 3 and 13 default stay above mode 1 in the last second (table 2 said WORSE, by
   ``Settled``'s rule on it alone): there mode 1 does not repeat from second to second, and one second's
   ratio is the phase of that (mode 1's own last four 1-s residuals 341-375 kPa on plant 3, a beat that
   persists without noise too: mode 2 fallen back at 1.14 s is 0.990-1.011 x mode 1 per second out to 12 s;
   682-962 kPa on plant 13's limit cycle). So table 2 judges the mean 1-s residual of its runs' last half
   beyond mode 1's own spread (``rig_to_design.PAPER_JUDGED``, ``w2_cancellation.above_mode1``): 3 and 13
   default 0.990 and 0.931 x mode 1 over 3-6 s, not above it.
   Row 15 default (voltage-limited, never tripped, 1.010) was the identification (8): every step
   from mode 1 limited, the failed steps ran out at ``x = 0``, and each window there lower than the one
   before (mode 1's own level moving) gave back a halving, a limited trial every third window; mode 1 as the
   best point measured better again gives none now (0.999; no noise 1.083 -> 0.999; every other row of the
   three tables and of the goal table as before). Tried and dropped: the rails count only once the monitors
   settled (``GUARD_SETTLE``, as the saturation trip): plant 3's rails at 0.69-0.99 s are the start's (mode 1's
   own at ``c = 0`` among them), but its search then ran to a level trip at 4.29 s, 1.037 (no noise; 1.005
   with the rails trip). Plants 3 and 5 (clean mode 1, reachable; default 1.012 and 0.287, goal 0.2): the
   windows measure a transient of a slow loop, not ``E(c)``. The linear loop on the true plant
   (:func:`loop_residual`, its mean linearisation) has ``kappa`` 162 / 179 degrees from the design's and
   ``c*`` -0.40+0.61j / -0.28+0.76j; plant 5's search held -0.44+0.60j, measured at |E| 0.126 at 1.99 s and
   0.22-0.27 after at the same ``c`` (the linear loop: 0.28), so the best point was a transient's; plant 3's
   windows at one ``c`` (-0.40+0.08j) gave 0.145-0.99. Longer windows (``adapt_id_dwell`` 0.5 / 1 s, no
   noise, 10 s) bring plant 5 to 0.203 / 0.133 x mode 1 at 9-10 s, not within 6 s, and plant 3 still trips;
   so does :data:`ID_SETTLE` 4 (plant 5 0.215 at 5-6 s, 0.188 at 7-8 s; not kept, not run on the goal table:
   every window 0.3 s longer, where its convergence rows have 1 s).

8. **Online identification of the loop's response** (``adapt_id_*``; on by default, with the
   2x harmonic of 9, since it meets every reachable goal of ``benchmarks/w2_cancellation.py
   --adaptive`` at once; ``adapt_id_dwell = 0`` is the per-tick Newton step with the design's
   ``kappa``, which is exact where the design fits, 0.999 where it does not). The guard keeps a
   design that does not fit the plant from doing harm, but then it cancels nothing: the paper
   design on the rig-fit plant at 400 rpm is 0.999 x mode 1's residual, because there the
   loop's ``kappa`` is about 160 degrees from the design's. The residual phasor is affine in
   the correction, ``E(x) = E0 + kappa x`` (``loop_residual``: to 1e-15), for ``x = c`` and for
   each harmonic's ``x = U_h`` (9) alike. So ``x`` is held over windows of whole w2 periods (at
   least ``adapt_id_dwell``, after :data:`ID_SETTLE` tracking-filter time constants), each
   window's mean ``E`` is a point, and a secant through the last two points gives ``kappa``
   (the design's until one does; only from steps whose effect is above ``adapt_id_e_ok``).
   ``E0``, mode 1's residual at this operating point, is measured at ``x = 0`` or extrapolated;
   the fundamental's first move from a residual above ``guard_e_max`` is ``c = 0``, which is
   mode 1 and measures it. ``x`` then steps from the best point to ``x - E / kappa``; a step
   that does not improve on the best halves the next one, and after :data:`ID_FAILS` such
   steps ``x`` stays at the best point (mode 1 if nothing was better), as it does once the
   best window is below ``adapt_id_e_ok``. The best point measured again and found better
   gives back one of those halvings, not all, and none when it is mode 1 (``x = 0``: its own level
   moves; table 2's plant 15, 7) once the failed steps ran out there (:data:`ID_FAILS`; before that it
   does: table 2's plant 12 default, one step limited and worse than mode 1, then mode 1 lower, 1.002 x mode 1
   with none, the half step's secant ending in a guard trip, 0.463 with it; 15 and 19 stay 0.999, 3, 4, 5
   and the goal table as before; 19's 0.971 before 50f5667 was the cycle of 15's 1.010, a limited trial
   every other window at mode 1, that fell into its last second): a re-measurement is no step (with all of them
   back, ``x`` left the best point again and again on a secant taken near convergence, and
   the rig-fit design at 400 rpm wandered at 0.10 x mode 1 instead of settling at 0.07). A window whose cancellation the valve limited more
   than ``guard_sat_max`` of the time is no step: ``x`` holds when no better point is known
   (no windup: the k_dc x 0.7 corners), goes halfway back to the best point, or to it at once
   when it was worse than :data:`ID_MARGIN` ``|E0|``. When the failed steps run out at such a window
   with nothing measured better (the fall-back mode 1, ``x = 0``, never measured), and ``E0`` (measured,
   or extrapolated ``E - kappa x``) says it is not worse than mode 1, ``x`` goes halfway towards mode 1,
   one more try, not to it: the cut to mode 1 swings the loop above mode 1's residual (hidden plant 15,
   ``rig_to_design.py`` table 3's speed step: the AFC's per-tick steps hand over at 5.17 s, every window
   limited at ``|E|`` 0.32 against ``E0``'s 0.89 extrapolated, ``U_1 = 0`` at 6.57 s, where ``|E|`` measured
   0.68, the last 1 s 1.022 x
   mode 1; now halfway at 6.57 s, 0.50 unlimited, the search on from there, 0.767; ``--only
   3,7,13,15,19 --mode2-only`` otherwise digit for digit, the goal table with and without ``w2_afc=2``
   row for row; ``tests/test_mode2_never_worse.py``). Tried and dropped: no failed step at such windows
   (``x`` then held there for good: plant 15 with ``--mode2-duration 6``, table 1 0.375 -> 0.514, its
   reference step 0.123 -> 0.617); halfway also where the AFC's per-tick phase left a fall-back ``U_1``
   (table 1 0.486). A window at the ``x`` of the window before (held: no step was taken) is a
   re-measurement, no failed step: the warm start after hidden plant 11's table-3 reference step
   (``rig_to_design.py --only 11 --mode2-only --mode2-duration 6``) measured its first window at the
   ``c`` of before (1.0, limited, ``|E|`` 0.052 against the extrapolated ``E0``'s 0.377), counted it as the
   warm start's last failed step, and went halfway (``c`` 0.5, ``|E|`` 0.459; the search from there ended
   at 0.997 x mode 1; to mode 1 before the halfway rule, 0.625); now ``c`` holds at 1, 0.112 in 0.65 s
   (plants 3, 7, 13, 15, 19, 20 digit for digit, the goal table with and without ``w2_afc = 2`` row for row;
   ``tests/test_mode2_never_worse.py``, noise-free 0.576 -> 0.067). A move of the operating point by
   ``guard_rearm`` starts afresh (``kappa`` kept unless the w2 frequency moved by more than
   :data:`ID_MOVED`); with ``kappa`` kept the start is warm: the first point is the ``c`` of
   before and the fundamental's first step from it a cautious one, :data:`ID_FAILS` - 1
   halvings (a full step on the old secant overshot: the rig-fit reference step 0.7 -> 0.5 MPa
   settled in 1.35 s, with this 0.35 s). *A move beyond* :data:`ID_MOVED` (model.c ``id_carry``)
   carries ``c``, the model's correction, over as a time shift: ``c = |c| exp(j r arg c)`` for the
   frequency ratio ``r`` (within ``ID_BOUND adapt_c_max`` of 1); ``kappa`` is forgotten. Before,
   ``c`` of the old frequency was kept as it was: after the goal table's rig-fit speed step 200 ->
   400 rpm its first window at the old ``c`` (0.97+0.63j) was valve-limited, the secant through it
   wrong, and the search wandered as from cold (``benchmarks/w2_readapt.py``, p-p over mode 1 per
   1-s window from the search's start: cold start 1.521 0.495 0.337 0.237 0.126 0.111, after the
   step 0.751 0.523 0.418 0.292 0.283 0.182). The carried ``c`` is 0.47+1.05j, beside the
   0.05-0.35+1.1-1.3j the searches end at; now after the step 0.453 0.269 0.287 0.263 0.203 0.189,
   the goal table's row 0.418 -> 0.287 x mode 1 (without the 2x 0.510 -> 0.276), every other row as
   before; the AFC (``w2_afc`` > 0) is not touched (its ``U_1`` moves with the model's phasor).
   Tried and dropped: ``kappa`` carried too, as its identified ratio to the design's, ``rho``, at
   the new frequency: the goal row 0.266 0.240 0.235 0.203 0.210 0.223 with the warm start's
   cautious first step (``ID_FAILS`` - 1), 0.286 0.301 0.239 0.251 0.252 0.279 with a full one,
   but hidden plant 11 (model-based, ``rig_to_design.py --only 7,11 --mode2-only --mode2-duration
   6``, table 3) went from 0.101 to 0.810 x mode 1 after its speed step: its first window after
   the step is valve-limited, and with ``kappa`` known ``id_point`` counts it as a failed step, the
   last one allowed, so ``c`` went to the best point, mode 1 (0.133 and 0.135 x mode 1 with 0 and
   1 halvings). Tried again with :data:`ID_LIMITED` in place, none kept (``benchmarks/w2_readapt.py
   --windows``, per 1-s window after the step, against 0.453 0.264 0.079 0.077 0.076 0.075 settling in
   1.40 s): ``rho`` (0.888-0.903j at 200 rpm) as the first step's prior only, ``kappa`` still unknown,
   0.286 0.379 0.625 0.477 0.222 0.256 (the step to 0.726+1.612j, limited, 0.476); ``rho``'s phase
   scaled by the frequency ratio as ``c``'s is 0.257 0.231 0.273 0.171 0.191 0.185 (the step to
   0.251+1.626j, limited, 0.261, measured again 0.332, not below ``ID_LIMITED`` times the carried
   point's 0.633: halfway back, and the search creeps), digit for digit the same with that ``kappa``
   taken as known; that first limited window the best point at once 0.259 0.199 0.156 0.156 0.162 0.157
   (it holds at 0.251+1.626j, 0.35-0.37 there); ``rho`` unscaled as the known ``kappa`` 0.286 0.301
   0.239 0.251 0.252 0.279, as before digit for digit; a half first step after the carry (the design's
   ``kappa``, one halving) 0.335 0.869 0.734 0.249 0.230 0.110; that first step, limited and worse, followed
   by a step from the best point on its secant (-0.06-0.44j) instead of back to it, 0.486 0.428 0.097 0.091
   0.093 0.092 (to -0.727+0.968j, 0.925). *Why 1 s is beyond the carry*: the first
   window after the step ends 0.618 s after it, and the settling time runs to the end of the last 0.3-s
   window above 2x the final p-p, so within 1 s the ``c`` that first window sets must be the final one
   (about -0.12+1.64j; carried 0.472+1.052j) and its ring gone by 0.7 s: one step on a ``kappa`` right to
   some 10-20 %. What 200 rpm knows is not that: ``rho`` there 0.888-0.903j (-46 degrees), the secants at
   400 rpm about -0.60-0.79j (-127 degrees) and swinging (``kappa`` -0.06-0.45j, 0.25-0.76j, 0.32-0.74j,
   -0.15-0.78j: ``--windows`` prints it); the design's first step is the wrong way (1.203+1.319j, 0.967),
   but its long secant is what finds 0.067+1.734j. The search after the carry stalls at about 0.2 x
   mode 1 to 6 s (the cold start
   reaches 0.111 at 5-6 s). *Why* (``benchmarks/w2_readapt.py --windows``, the step run's points
   through the twin, which ticks as the FMU): not the first window (the carried ``c`` 0.47+1.05j is
   unlimited, ``|E|`` 0.63), but that the steps that help are the ones the valve limits (``|E|`` 0.055
   at 0.07+1.73j, 0.046 at 0.12+1.31j; the cold start's smallest, 0.085 and 0.106, are limited too):
   each counts as a failed step and goes back halfway, three in a row return ``x`` to the best
   unlimited point, and that point measured again at one ``c`` gives 0.48-0.72 (its windows are a
   transient, below), so the search creeps about the carried ``c`` and ends at 0.36+1.19j, every window
   there limited, ``|E|`` 0.47; the secants through limited windows swing (-0.06-0.45j to 2.45+2.08j).
   Tried, none kept (``w2_readapt.py``, after the step, 2-3 / 5-6 s; the goal table with and
   without ``w2_afc = 2``; ``rig_to_design.py --only 7,11,15 --mode2-only --mode2-duration 6``):
   no secant through a limited window, after the step 0.252 / 0.213, but the cold start 1.069 /
   0.999; a cautious first step after the carry (``ID_FAILS`` - 1), 0.249 / 0.280; a limited window
   half the best's ``|E|`` taken as the best point, 0.125 / 0.124, but the cold start held a limited
   point (0.386 / 0.376); a limited window no failed step where a best point exists, 0.232 / 0.118,
   but the cold start's row 0.111 -> 0.210 (goal 0.2); that only after a carry, 0.232 / 0.118 and the
   cold start as before, but the goal table's identification row without the 2x 0.276 -> 0.511, plant
   11's speed step 0.099 -> 0.105 (``w2_afc = 2`` and plants 7, 15 the same): a search on windows
   that move 0.1-0.3 at one ``c`` trades one row's luck for another's. *What limits both rig-fit rows*
   (``benchmarks/w2_readapt.py --windows --periods --ring``, with ``--p-ref-step`` for the reference step: the
   residual phasor per w2 period through the twin, and mode 1's own loop). Mode 1's loop on the rig-fit plant
   rings at 35-45 rad/s, beside w2's 41.9 at 400 rpm: after a reference step with no w2 its largest
   ``|p_c - r|`` per 0.25 s is 200, 67, 19, 4.9, 1.4 kPa (a decay of about 4.8/s, 0.21 s). Every move of ``c``
   or of the operating point rings it, near the w2 frequency, so whole periods do not average its transient out,
   and the settle gap (:data:`ID_SETTLE`, 0.1 s) leaves about half of it in the window: the windows see dips.
   After the speed step the window at 0.07+1.73j measured 0.055 and the next one at the same ``c`` 0.299 (per
   period 0.131, 0.097, 0.302; 72-88 % of the ticks limited). After the reference step the warm ``c``'s first
   window (0.237) is the step's transient crossing 0 (per period 2.500, 0.946, 0.578, 0.226, ...; measured again
   at that ``c`` 0.569, 0.614, 0.545), and the failed steps against it cost three windows. The second limit is
   the valve: the settled residual at the limited points next to the bound (-0.12+1.64j: ``|E|`` 0.114-0.127,
   77-78 % limited) is below every unlimited point these searches measure (0.43-0.72). Kept, :data:`ID_LIMITED`:
   after a move of the operating point (not from the start), a limited window below ``ID_LIMITED`` times the
   best ``|E|`` holds ``c`` (no failed step) and is measured again; below it again, it is the best point,
   measured again it stays so, and the next step goes from it, not halfway back. The goal table (before /
   after): the default's speed step 0.287 / 0.079 x mode 1, settling in 1.40 s, mean p_c 0.675 MPa (the shrink's
   mean of 5), so the row still fails, now on its settling time and its mean; without the 2x 0.276 / 0.110 (1.40
   s); the corner 0.7/0.7/0.7's reference step 0.268 / 0.228; every other row of both tables as before (with
   ``w2_afc = 2`` row for row). The rig-fit reference step stays at 0.289: its search has no limited window far
   below its best. ``rig_to_design.py --plants 20 --only 3,11,13,15,16,20 --mode2-only --mode2-duration 6``:
   every table identical. Tried and dropped (the same figures): the rule from the start too (the start's first
   step from mode 1 runs to the bound, 1.38+1.94j, limited, 0.755 and 0.847 against mode 1's 1.902, and holds
   there: the paper design on the rig-fit plant at 400 rpm 0.111 -> 0.376), with a limited best dropped when it
   is measured again above ``ID_LIMITED`` times the best unlimited one's (halfway back to that) 0.219, with
   limited candidates only inside the bound 0.302 (the speed step 0.122); a window a point only once two at one
   ``c`` agree (to 0.25 ``|E|`` + ``adapt_id_e_ok``, at most three): 400 rpm 0.111 -> 0.075 but 200 rpm 0.174 ->
   0.245 (the 2x's per-tick steps move its windows: 0.50, 0.34, 0.43 at one ``c``), and the speed step 1.002
   (the slower search at 200 rpm carries a ``c`` whose first window is above ``guard_e_max``: ``c = 0``, and the
   level monitor trips), and only for a window that would be the best 0.091, 0.233, 1.002 (the rig-fit design at
   400 rpm 0.067 -> 0.119); ``ID_SETTLE`` 2: the speed step 0.176 (1.30 s), the reference step 0.143 (2.00 s),
   but 400 rpm from cold 0.251 and the AFC's speed step 0.526 -> 1.194; the best point measured again far above
   its figure voiding the failed steps against it: the reference step 0.212 (1.75 s), 400 rpm from cold 0.186,
   only after a move (with ``ID_LIMITED``) 0.254 (its windows at one ``c`` still 0.33 then 0.57); the first
   window after a move no point: 0.244 and 0.319; ``adapt_id_dwell`` 0.3: the speed step 0.074 (1.85 s), the
   reference step 0.554, 400 rpm from cold 0.999. What it would take: a window that models the ring (its decay
   and frequency identified from the windows), not a longer gap. *Windows that see their own ring*
   (``benchmarks/w2_readapt.py --drift [--p-ref-step]``: each window's ``|E|`` and ``|E - E'|``, ``E'`` the same
   mean over as many ticks half the settle gap earlier, O(1) per tick in C). The false windows stand out: after
   the reference step 0.237 against 0.224 of movement, after the speed step 0.055 against 0.181; the others there
   0.005-0.084, but three right after a large move of ``c`` (0.226-0.238). Tried and dropped (C and twin, branch ``ring``): a window
   that moved more than half its ``|E|`` is no point, once (``c`` holds, measured again): the goal table's rig-fit
   reference step 0.289 -> 0.180 x mode 1 (passes), the speed step 0.079 -> 0.100, steady rows better (the corner
   0.7/1.3/1.3 at 200 rpm 0.029 -> 0.000, the rig-fit design at 200 rpm 0.047 -> 0.019) and worse (the paper's
   design on the rig-fit plant at 400 rpm 0.111 -> 0.151, at 200 rpm 0.174 -> 0.189), ``w2_afc = 2`` row for row,
   table 2's plant 3 1.014 -> 0.993 (no longer above mode 1), plant 11 0.691 -> 0.537; but table 3's plant 11
   speed step 0.099 -> 0.179 (fails), and ``tests/test_mode2_feedback.py``'s stale-feedback inputs held ``c`` for
   good. Only where ``kappa`` is known or from the start: the feedback test as on main, every figure above the same,
   but table 2's plant 5 0.287 -> 1.003, plant 13's valve resonance (``test_mode2_identification.py``) 1.73 x
   mode 1, the guard-rail and re-arm tests fail. Only where ``kappa`` is known: the rig-fit design at 400 rpm
   0.067 -> 0.105 (its goal 0.1 fails). Only after a move with ``kappa`` known: everything identical (the goal
   table, ``w2_afc = 2``, ``rig_to_design.py --only 3,11,15,20 --mode2-only --mode2-duration 6`` tables 1 and 3,
   table 2 on 3, 5, the guard-rail, identification and feedback tests) but the reference step 0.289 -> 0.244
   and the speed step 0.079 -> 0.105: a trade again. A Shanks limit of three such shifted means
   (``(S_a S_c - S_b^2) / (S_a - 2 S_b + S_c)``, shifts of 20-50 ticks) and a least-squares fit with the ring
   (``exp(-4.8 t)``) and the tracking filter (``exp(-10 t)``) as regressors, offline on the twin's ticks: the
   reference step's first window 0.237 -> 0.25-0.34 (settled 0.55-0.61), the speed step's 0.055 -> 0.13-0.85
   (0.299), the fitted ratio ``z`` 0.05-11 from window to window, the fit 0.4-3.1 where windows read 0.2-1.9:
   one mode does not describe the window (the loop rings in several, the valve limits 72-88 % of the ticks).
   *The reference step's level* (``benchmarks/w2_readapt.py --cold-p-ref 0.5 [--phases ...]``,
   ``benchmarks/w2_phases.py [--set ...]``; the goal table's convergence rows print it as ``cold there``). The
   rig-fit reference step's 0.289 x mode 1 is not a search that fails after the move: from cold at 0.5 MPa
   (400 rpm, mode 1 there) mode 2 ends at 0.248, and at the plant's w2 phases k pi / 4 at 0.248 0.530 1.000
   0.328 0.192 0.206 1.000 0.253 (median 0.290). Every rig-fit row is a sample of the phase its start or change
   meets: from cold at 0.7 MPa 0.111 (phase 0, the table's row, goal 0.2) 0.260 0.255 0.240 0.250 1.000 1.000
   0.259; the reference step 0.289 0.361 0.157 0.300 0.304 0.370 0.412 0.397, settled within 1 s and 0.2 at 0/8
   (``--phases 5.25,3.75``: 1.066 x mode 1, above it, and 0.139 in 0.60 s, a pass); the speed step 0.079
   0.076 0.291 0.268 0.083 0.197 0.250 0.102 (0/8 within both). What the windows see is the loop's ring (above),
   and a longer settle gap or window brings every cold start down, at every phase, and the speed step's 3-s
   search up (``w2_phases.py``, median final and count within 0.2 of cold 0.7 / cold 0.5 / speed step /
   reference step; reference step passing both rules): the default 0.257 1/8, 0.290 1/8, 0.150 5/8, 0.332 1/8,
   0/8; :data:`ID_SETTLE` 1.5 0.214 3/8, 0.200 4/8, 0.189 4/8, 0.311 3/8; 2 0.229 3/8, 0.186 4/8, 0.084 7/8,
   0.230 3/8; 2.5 0.141 8/8, 0.193 4/8, 0.207 4/8, 0.130 5/8; 3 0.099 7/8, 0.140 8/8, 0.269 2/8, 0.146 7/8, 7/8
   (the cold starts settle in 2.5 s); ``adapt_id_dwell`` 0.3 0.531 2/8, 0.275 1/8, 0.094 6/8, 0.343 0/8; 0.45
   0.147 6/8, 0.162 6/8, 0.251 0/8, 0.245 2/8; 0.6 0.095 6/8, 0.117 8/8, 0.301 0/8, 0.145 8/8, 6/8. At phase 0
   alone (the goal table) ``ID_SETTLE`` 2 lost the paper design at 400 rpm (0.111 -> 0.251) and took the AFC's
   rig-fit reference step above mode 1 (1.439), and 3 there passes the reference step (0.102 in 0.70 s) but
   fails the rig-fit design at 400 rpm (0.067 -> 0.102, goal 0.1) and takes the AFC's rig-fit speed step above
   mode 1 (1.142), so no constant is kept; ``adapt_id_dwell`` 0.6 there: the
   reference step 0.157 in 0.60 s (passes), 400 rpm 0.069, the rig-fit design at 400 rpm 0.087, the speed step
   0.219, but with the AFC (``w2_afc = 2``) both rig-fit steps settle above mode 1 (1.175, 1.286; tables 2 and
   3 not run). Tried, C only, not kept (``w2_phases.py``): the windows
   doubled (to 4x) when the best point measured again is more than 0.5 (0.2) of its ``|E|`` off its figure,
   0.328 0/8, 0.341 0/8, 0.137 5/8, 0.365 1/8 (0.351, 0.341, 0.142, 0.359); the gap 3 after a move of the
   reference alone, the reference step 0.346 0/8 (the rest as the default): a long gap helps the reference
   step through the point the search at 0.7 MPa reached, not after the move. *The gap from the ring's own
   movement* (tried, C and twin, ``ringgap`` e48356f, reverted; not kept): a window of ``c`` (not the AFC's, not the
   hybrid's per-tick phase) kept its settle gap open, one window length at a time, while its mean moved more
   than ``ID_DRIFT`` (0.5) of its ``|E|`` against the same mean ``ID_SETTLE / 2`` earlier (``--drift``'s
   ``|E - E'|``, one more running sum, O(1) per tick, no buffer; the twin to 1e-9 on the FMU), up to a gap of
   ``ID_GAP_MAX`` (2.5) time constants: at 400 rpm (windows of 0.15 s) one window more at most, at 200 rpm
   (0.3 s) none. ``w2_phases.py`` (median, within 0.2; main at af1f086 / that): cold 0.7 MPa 0.257 1/8 / 0.184 5/8,
   cold 0.5 MPa 0.290 1/8 / 0.212 4/8, the speed step 0.150 5/8 / 0.151 5/8, the reference step 0.332 1/8 /
   0.279 2/8 (per phase 0.152 0.186 0.164 0.182 0.223 1.000 0.142 0.999; 0.231 0.192 1.000 0.169 0.108 0.339
   1.000 0.154; 0.128 0.066 0.291 0.268 0.095 0.174 0.250 0.060; 0.165 0.311 0.319 0.170 0.228 0.335 0.247
   0.997: the reference step at 1.57 rad 0.157 -> 0.319 lost, and the cold start at 5.50 rad 0.259 -> 0.999,
   a limited window at the first step's half, 0.72+0.96j, sending ``c`` halfway back to mode 1, which stays
   the best point). The goal table (phase 0): the rig-fit reference step 0.289 -> 0.165 x mode 1 in 0.65 s
   (a pass), the paper design on the rig-fit plant at 400 rpm 0.111 -> 0.152 (goal 0.2), the rig-fit design
   there 0.067 -> 0.059, the rig-fit speed step 0.079 -> 0.128 (fails on its mean as before), the AFC rows and
   the whole table with ``w2_afc = 2`` row for row; ``rig_to_design.py --plants 20 --only 3,5,8,11,13,20
   --mode2-only --mode2-duration 6``: table 1's plant 11 (model-based) 0.085 -> 0.151 (fails 0.15: its
   windows at ``|E|`` 0.02-0.07 move by more than half of it, every one waits), table 2 (``--only 1,3,5,8
   --table2``) plant 1 0.092 -> 0.075, 3 1.014 -> 0.973, 11 0.691 -> 1.060, table 3's plant 11 reference step
   0.112 -> 0.054, the rest digit for digit. What cannot be kept: on a loop that rings by itself (hidden plant
   13, the valve resonant at 400 rpm, ``tests/test_mode2_identification.py``) the search takes another path,
   427 kPa over the last second of 3 s against mode 1's 225 (the test's bound 1.01 x), no LEVEL trip by 2 s in
   its guard re-arm tests, and ``test_mode2_guard_rails.py``'s cancellation that helps is cut by the rails;
   neither a floor (the move also above 0.05; ``w2_phases.py`` as above) nor, on top, no gap kept open at an
   operating point once a window still moved at the cap (0.193 4/8, 0.264 3/8, 0.151 5/8, 0.315 2/8) changed
   those tests (427 kPa again; tables 1-3 of these two not run). Also tried (``w2_phases.py``, the same four): ``ID_DRIFT`` 0.5 with
   ``ID_GAP_MAX`` 4 (two windows more at 400 rpm, one at 200) 0.204 4/8, 0.222 3/8, 0.111 6/8, 0.290 0/8;
   1.0 and 4 0.260 1/8, 0.275 2/8, 0.151 5/8, 0.302 2/8; 0.7 and 2.5 0.201 3/8, 0.296 1/8, 0.151 5/8, 0.252
   2/8; 0.3 and 2.5 0.224 3/8, 0.280 0/8, 0.126 5/8, 0.195 4/8; only after a move 0.257 1/8, 0.290 1/8 (the
   cold starts as main), 0.151 5/8, 0.379 1/8; the AFC's windows too (``--set controller.w2_afc=2``, main /
   that) 0.814 0/8 / 0.999 0/8, 0.705 0/8 / 0.480 3/8, 0.588 0/8 / 0.543 0/8, 0.676 0/8 / 0.435 3/8, with the
   goal table's AFC rig-fit reference step 0.597 -> 1.100 x mode 1 (above it). A gap from the ring's movement
   helps the rig-fit cold starts but cannot tell the move's ring from a loop that rings for good.
   **The hybrid**: once the identification has a
   window at or
   below ``adapt_id_e_ok`` (``c`` at that best point), ``c`` takes the per-tick Newton step of 7 again,
   with the identified ``kappa`` (the design's if none), bounded to ``ID_BOUND adapt_c_max``: the
   windows stop at the noise level of their means, the per-tick step goes on to about 0 where it
   helps. The windows go on measuring meanwhile; a window whose ``|E|`` is above ``adapt_id_e_ok`` and
   not below the last one's, a window the valve limited, or ``c`` at that bound ends it: windows at a
   constant ``c`` from where it is, started warm as after a move. A move of the operating point
   starts with windows. Measured (the default, ``benchmarks/w2_cancellation.py --adaptive``): the
   corners the design fits from 0.002-0.012 to 0.000-0.002 x mode 1 (but 1.3/1.3/1.3 at 200 rpm
   0.009 -> 0.006, 0.7/1.3/1.3 0.030 as before), the rig-fit rows unchanged. The end-to-end test's
   hidden plant 7 is unchanged (0.103 with the paper's tuning, 0.058 with the robust design of
   ``design --plant``): its windows never get below ``adapt_id_e_ok`` (per tick
   from the design's kappa there it was 0.038, but that start cost the rig-fit rows their goal).
   On the 20 hidden plants of ``benchmarks/rig_to_design.py`` (the fit's design, 3 s) this default
   has mode 2 <= 0.15 x mode 1 on 4. The sensor noise is not what stops the windows there (its
   2 kPa rms puts about 0.002 into a window's ``|E|``): at a constant ``c`` the loop settles
   slowly (hidden plant 20, at one ``c`` from 0.84 s on: its residual at omega went from 4 kPa at
   1.05 s to 42 kPa at 2.7 s, the estimated w2 from 271 to 326 kPa), so a window measures a
   transient and the secant after it is wrong; and on plant 1 a quarter or more of every
   window's ticks are limited, so ``c`` holds at 1. Hand-overs
   tried there, with their count of plants (none kept): ``adapt_id_e_ok`` 0.05, 4; per tick from
   the best point once a window is no better than the one before, 4 with the identified kappa
   (plant 5 to 1.01) and 4 with the design's; per tick with the design's kappa once its first
   step halved ``|E|``, 4 (plant 5 to 0.12, plant 11 to 1.00), and at a quarter of the rate plant
   5 lost that too; per tick alone (``adapt_id_dwell = 0``), 7, but 0.999 on the goal table's
   rig-fit row. Longer runs of this default: 5 at 6 s; at 10 s plants 3, 4 and 18 reach it too
   (0.106, 0.134, 0.097) and plants 1, 5, 9, 16 and 20 do not (0.155-0.574). Windows that
   settle 4 time constants instead of :data:`ID_SETTLE` (the transient's cause, not a
   hand-over) add plants 4 and 9 (0.146, 0.138), but cost the goal table its paper design on the
   rig-fit plant at 200 rpm (0.205) and the rig-fit speed step's convergence (1.80 s).
   With the identification the guard's saturation trip (7) is off: the
   comparison with the measured mode-1 level is the guard. Measured
   (``benchmarks/w2_cancellation.py --adaptive``, 6-s runs): the paper design on the rig-fit
   plant at 400 rpm from 0.999 to 0.11 x mode 1, a design that fits nothing (the rig-fit
   design on the paper's plant at 400 rpm: 2.2 x mode 1 with ``c = 1``) 0.003.

   Why windows and not the standard alternatives, tried here before: an LMS/RLS estimate of
   the complex ``kappa`` from the per-tick adaptation's own movement of ``c`` (FxLMS with online
   secondary-path modelling) is biased to uselessness in this closed loop, since ``c`` is driven
   by the same residual it is regressed against; a rotating probe on ``c`` must be slower than
   the tracking filter and stays in the residual. A window at a constant ``x`` measures the
   steady response the step needs, with no excitation beyond the steps themselves.

   The fundamental's adaptive feed-forward (``w2_afc = 1``, opt-in: the default 0 is the
   model-based cancellation above; :class:`~smartbrake.controller.reference_mode2.Mode2Reference`
   mirrors both tick for tick):
   ``u_1 = Re(U_1 z)`` with ``c = 0``, ``U_1 -= gs E / kappa``, ``kappa = G_1 / |q|`` (the design's
   ``sched_afc_G``, :func:`loop_afc_response`). ``u_1`` is not shrunk per tick (the base command
   it acts against oscillates, and a per-tick shrink kinks it); its headroom is judged on the
   total command: the mean and the fundamental phasor of ``u_v_raw`` through two first-order
   low-passes at ``omega / 5`` each. While mean +- half the amplitude is outside the valve's
   range (the peak may clip by half the amplitude: the bounded optimum rides the rail, and a sine
   shrunk into the range costs the voltage-limited hidden plants 2, 6, 12, 15 and 19 their
   cancellation, e.g. plant 2 0.116 -> 0.398 x mode 1), the AFC's step keeps no part that grows
   ``|U_1|``, ``|U_1|`` shrinks by the excess at ``omega / 20`` (so it falls back to mode 1 where
   the valve has no headroom), and the window counts as limited. Measured: at the k_dc x 0.7
   corners the AFC is mode 1 (1.000 x), where without the bound the valve clipped it and the mean
   sagged to 0.57-0.66 MPa. On a move of the operating point ``U_1`` is scaled by the model's
   cancelling phasor's change (the c = 1 feed-forward as a phasor per unit ``|q|``): the nominal
   speed step converges in 0.95 s instead of 1.65 s. *A level that holds*: where the per-tick
   windows' ``|E|`` stops falling the windows take over, and their fall-back (the best point, where
   a window the valve limited sends them) was mode 1, ``U_1 = 0``; on the voltage-limited hidden
   plants, whose windows are all limited, ``U_1`` fell there after about 3.5 s and the windows'
   search from mode 1 wandered (``rig_to_design.py``'s fit's design, the noisy emulator, last 1 s
   of 3 s / of 6 s: plant 15 0.385 / 0.607, 19 0.325 / 0.538 x mode 1). So per tick the AFC's
   windows keep a best point too: the first window's ``|E|`` (the fall-back stays mode 1, or the
   windows' best of before), and the ``U_1`` at the end of a window below it. Now 15 0.385 /
   0.375, 19 0.325 / 0.312 (``benchmarks/rig_to_design.py --plants 20 --only 15,19 --mode2-only
   --mode2-duration 6``), 14 0.254 / 0.220 (0.219 before); every other hidden plant digit for
   digit as before, and the goal table with ``w2_afc = 2`` row for row. Plant 13 still ends its
   6 s higher (0.132 / 0.187): its 2x harmonic's doing (with ``adapt_harmonics = 1``, 0.131 /
   0.112). Tried and left: the pull-back only while ``U_1`` steps per tick (the rig-fit reference
   step then settles at 1.260 x mode 1, not 0.571); the fall-back at ``U_1`` of the hand-over (the
   paper design on the rig-fit plant at 400 rpm 0.778 -> 1.020, where the steps make ``|E|`` worse
   from their first window on); no hand-over but from a limited window (13 0.068 and 3 0.070 at 6 s,
   but the rig-fit design on the paper's plant at 400 rpm with windows 1.920 x mode 1); twice the
   step (``adapt_gain``; plant 3 0.172 at 3 s, not faster: what is left at 3 s is the loop's slow
   settling, which the steps follow). ``w2_afc`` is off by default since the AFC
   fails goal-table rows the model-based cancellation passes (``benchmarks/w2_cancellation.py
   --adaptive --set controller.w2_afc=1``, the default variant, AFC / main): paper design on the
   rig-fit plant 0.212 / 0.174 at 200 rpm and 0.654 / 0.111 at 400 rpm, the rig-fit design on it
   0.069 / 0.047 and 1.000 / 0.067, the corner reference step 1.70 s (main passes); it passes
   the nominal, k_dc x 1.3 and rig-fit-design-on-the-paper's-plant rows as main does, and holds
   mode 1 at the k_dc x 0.7 corners (1.000; main 0.79-0.88 there, which fails the mean pressure).
   On the hidden plants with the fit's design (``benchmarks/rig_to_design.py --set
   controller.w2_afc=1``) it met the 0.15 goal on 7 of 20 (main 4 of 20), none worse than mode 1
   (session 8, branch figures); with the paper's design plant 11 went to 1.59 x mode 1, so a
   design picks it per plant. On the rig-fit design at 400 rpm the residual grows from 80 to
   500 kPa at a constant ``U_1`` while the tracked w2 drifts from 113 to 168 kPa: the phase
   reference ``z`` is the estimated w2, which ``u_1`` itself shifts.

   ``w2_afc = 2`` is the same AFC with its phase reference the w2 frequency integrated,
   ``z_a = exp(j th)``, ``th += omega Ts``, for ``u_1``, its headroom, its step and its windows
   (``E_a = 2 e conj(z_a) / |q|``; ``|q|`` stays the scale, so ``kappa = G_1 / |q|`` as before):
   a constant ``U_1`` is then a sine locked to the shaft, whatever the estimate does. Measured
   (w2_afc = 0 / 1 / 2):

   - hidden plants with the fit's design (``benchmarks/rig_to_design.py --plants 20 --only
     3,13,17 --mode2-only --set controller.w2_afc=N``, last 1 s of 3 s): plant 3 0.441 / 0.160 /
     0.163, plant 13 0.987 / 0.571 / 0.132, plant 17 1.147 / 0.219 / 0.115 x mode 1; the paper's
     design there (6 s): 3 1.020 / 0.989 / 0.979, 13 1.132 / 0.989 / 0.948, 17 1.009 / 1.051 /
     0.669; per tick (adapt_id_dwell 0) 3 0.976 / 1.026 / 1.044;
   - all 20 hidden plants with ``w2_afc = 2`` (the same command without ``--only``; 21 min):
     table 1 13/20 at or below 0.15 (main 4/20, ``w2_afc = 1`` 7/20), 7 of the 11 reachable,
     worst 0.385 (plant 15), none worse than mode 1: 1 0.107, 2 0.112, 3 0.163, 4 0.163, 5 0.112,
     6 0.111, 7 0.057, 8 0.063, 9 0.069, 10 0.085, 11 0.095, 12 0.107, 13 0.132, 14 0.254,
     15 0.385, 16 0.136, 17 0.115, 18 0.165, 19 0.325, 20 0.259; table 2 (the paper's design,
     6 s) 1/20 at or below 0.2, worst 1.005 (plant 11), and per tick (the design's far-off
     ``G_1``, no windows) worse than mode 1 on plants 11 1.531, 12 1.418, 14 1.368, 15 1.176,
     7 1.055 and 3 1.044: the level monitor tripped on growth only, and there the level jumps
     within 0.5 s and then stays (plant 11, its true parameters, no noise, 400 rpm: ``|U_1|`` 1.78
     V after 1.5 s, the valve at a limit 62 % of the time, the level flat at 150-166 kPa, 1.55 x
     mode 1 over the last 1 s of 6 s), so mode 1's level was never measured. The monitor's watch
     on a level that does not fall (7, *A level that jumps and stays*) measures it: the same
     command with ``--only 3,11,12,13,17`` and ``--only 7,14,15`` (the kept logs), per tick 11
     0.998, 12 0.999, 14 0.999, 15 0.999, 7 1.000, 3 1.016, 13 0.948 and 17 0.972 (13 and 17 as
     before), table 1 and the default column unchanged;
   - the true plants' own designs, no noise, 400 rpm, last 1 s of 3 s: plant 13 0.995 (the guard
     fell back) / 2.205 / 0.113, plant 17 1.015 / 0.198 / 0.074 (plant 13 with ``w2_afc = 1`` is a
     transient: a burst at 2.5-3 s the guard does not cut, then 75 kPa, 0.34 x mode 1, over 3.5-6 s);
   - the goal table (the default variant, 1 / 2): paper design on the rig-fit plant 0.212 / 0.262
     and 0.654 / 0.778, the rig-fit design on it 0.069 / 0.089 and 1.000 / 0.921 (the residual
     cycles between 100 and 550 kPa over seconds at 400 rpm, an adaptation cycle, not the phase
     reference), convergence after the nominal speed and reference steps 0.95 / 0.85 s and 0.55 /
     0.40 s, after the rig-fit speed step 0.00 s at 0.612 x / 1.60 s at 0.526 x (fails); the
     other rows as ``w2_afc = 1``.

   *Convergence on the hidden plants* (issue 15: the residual within 2x its final value within 1.0 s
   of a change). ``rig_to_design.py``'s table 1 times it from the w2 scenario's start with the goal
   table's ``settling_time`` (``--plants 20 --only 3,4,18,20,7 --mode2-only --mode2-duration 6``):
   plants 3, 4, 18 and 20 (the AFC, ``w2_afc = 2``, ships) settle in 3.00, 1.70, 3.60 and 3.05 s, plant 7
   (model-based) in 0.80 s; mode 1 on the same runs in 0.35, 0.00, 0.00, 0.35 and 0.00 s, so mode 1's
   loop (the estimator and LQR) is not what is slow. Nor is the mean level
   (``benchmarks/w2_residual_parts.py out/r2d/flow_20/mode2_fit``, plant 20, 0.3-s windows over 1-3 s):
   its peak to peak is 4-13 kPa (mode 1's 1-7); the fundamental falls from 31 kPa at 1.0-1.3 s to 5 kPa
   at 1.75-2.05 s and comes back to 16-21 kPa over 2.0-3.05 s, beside a 2x of 3-7 kPa (mode 1's about 2) and
   12-40 kPa of the rest (mode 1's rest there, the sensor noise, is 12-17 kPa).
   The per-tick steps alone (the same command with ``--set controller.adapt_id_dwell=0``, no windows)
   settle in 1.65, 1.70, 1.85 and 1.40 s (plant 7 0.85 s), and lower the 6-s ratios: 0.069 / 0.071,
   0.105 / 0.056, 0.099 / 0.065, 0.123 / 0.081, plant 7 0.069 / 0.038 (table 2's default worst 1.012 /
   1.017): the windows' steps after the hand-over are what brings the fundamental back. Still none of the
   four within 1.0 s: from ``U_1 = 0`` the per-tick steps take about a second to bring the fundamental
   to the bound, and a larger step (``adapt_gain``) rings. Tried and left (branch warm, commit 146f63f, before drift13):
   ``U_1`` set to the model's cancelling phasor (``afc_model``, ``Re(U_1 z_a) = Re(M q)``) on the AFC's
   first tick in the headroom (at the very first AFC tick the headroom's low-passes still leave none,
   and without that gate the k_dc x 0.7 corners wound up to 0.66 V). The same command: 3, 4, 18, 20
   in 1.30, 1.35, 3.20, 2.30 s (6-s ratios 0.111, 0.105, 0.094, 0.108: plant 3 worse), and plant 7
   then ships the AFC (0.039, but 1.85 s): 0/5 within 1 s instead of 1/5; table 2 digit for digit;
   the goal table with ``w2_afc = 2`` (default variant) mixed: the rig-fit design on its plant at
   400 rpm 0.921 -> 0.999, the rig-fit reference step's final 0.571 -> 0.770 x mode 1, the rig-fit
   speed step 1.60 -> 1.85 s, the corner reference step 1.45 -> 1.10 s, the paper design on the
   rig-fit plant at 400 rpm 0.778 -> 0.688.
   After a change once mode 2 has adapted (``rig_to_design.py`` table 3, the same command: a speed
   step 200 -> 400 rpm and a reference step 0.7 -> 0.5 MPa at 4 s, 3 s on after it), plants 3, 4, 7,
   18, 20 settle in 0.75, 0.90, 0.40, 1.00, 0.85 s and 0.65, 0.35, 0.60, 0.80, 1.50 s, but to final
   ratios 0.205, 0.147, 0.087, 0.150, 0.157 and 0.161, 0.260, 0.071, 0.097, 0.085: 3/5 and 2/5 pass
   (settled within 1 s to a final within 0.15 x mode 1); ``--step-at 6`` also 3/5 and 2/5.
   *From cold* (branch conv, commit 22edb87, tried and reverted). With the kept logs of plants 3, 4, 7,
   18, 20 (the command above with ``--only 3,4,7,18,20 --logs DIR``) main converges in 2.75, 1.60, 0.80,
   1.85 and 1.50 s at 0.072, 0.116, 0.069, 0.096 and 0.108 x mode 1. What 1.0 s allows at all:
   mode 1's run less its steady 1x and 2x (an ideal canceller from t = 0; ``benchmarks/w2_settling_floor.py
   DIR/flow_N/mode1_fit``) settles in 1.00, 1.40, 1.50 and 0.90 s on plants 3, 4, 18 and 20: the
   start's pressure step (mode 1's mean level 30-85 kPa peak to peak over 0.7-1.0 s) and the 12-17 kPa of
   sensor noise stay above twice a final of 0.04-0.07 x mode 1 until then. The AFC's own slowness
   there: its per-tick steps wait 0.44 s for the start's hold (the operating point's low-pass re-locks
   from 0 in 0.24 s, then ``ADAPT_HOLD``), and then ``|E| <= 1`` clips 47-93 % of the ticks over
   0.2-0.8 s (the step in ``e``, ``|q|`` still building; plant 18). Tried for ``w2_afc = 2``: the steps
   from the start, within its hold (``E_a`` is not the tracking filter's phase), the rate and the bound
   on ``|E|`` both ``1 + exp(-t / 0.5 s)`` times theirs. The fundamental came down 2-4x sooner (plant 3
   over 0.6-0.9 s 19.6 kPa against 79.0; hidden plant 7 with its shipped fit's design and the AFC, no
   noise, over 0.7-1.0 s 0.31 x mode 1's fundamental against 0.67) and the same command gave 1.30, 1.35,
   0.80, 1.65, 1.10 s, but at 0.106, 0.123, 0.069, 0.096, 0.093 x mode 1: plant 3's level lost. The 2x's
   trial (9) is the cause: its ``p0`` is now measured with the fundamental already cancelled, and
   ``U_2``'s coupling into the fundamental then fails it (plant 3: ``U_2`` off from 2.3 s, the 2x 6 kPa
   at the end against 0.3-0.6 kPa on main, whose ``p0`` window, 0.5 s later in the fundamental's fall,
   held 8-13 kPa of it against 5). Over
   noise seeds 3 and 101-103 (a scratch harness, the same scenarios) plant 3 ended at 0.100 x mode 1 on
   average against main's 0.085, plant 18 at 0.088 against 0.061. Variants, same command (plants 3, 4,
   18, 20): the start within its hold alone 1.00, 1.60, 1.75, 1.25 s at 0.131, 0.107, 0.096, 0.112;
   all of it also after every move of the operating point (bound 2) 1.60, 1.35, 1.35, 1.60 s at 0.071,
   0.105, 0.098, 0.074, but the goal table's rig-fit speed step with ``w2_afc = 2`` then settled at 1.177
   x mode 1 (main 0.526, 1.60 s) and its reference step at 0.933 (main 0.571); the rate's boost alone
   at the start's bound 1.35, 1.40, 3.05, 2.10 s at 0.086, 0.102, 0.055, 0.071; no hand-over to windows
   plant 3 0.160; a trial that fails only on two windows in a row plant 18 0.194 on seed 102; a trial
   that judges the window's mean square less the AFC's fundamental (``|E_w|^2 |q|^2 / 2``) 1.40, 1.35,
   3.20, 1.10 s at 0.077, 0.123, 0.055, 0.093, plant 3 on seeds 101, 102 0.124, 0.066 (main 0.092,
   0.060), plant 18 0.049, 0.047 (main 0.055, 0.049): mixed, none within 1.0 s. The rig-fit
   rows with ``w2_afc = 2`` are an adaptation cycle whose last second lands anywhere as the start moves.

   *After a speed move* (model.c ``hold_r``). Traced (hidden plant 13's kept table-3 run through the twin,
   the fit's design): at the step 200 -> 400 rpm the warm start takes ``U_1`` from -0.668+0.051j to
   0.393-0.129j (the AFC ends at 0.13-0.61j), and it then stays there 0.375 s, the hold of 4 (the
   operating point's low-pass 10 % off for 0.175 s, then ``ADAPT_HOLD / track_sigma``): that is the half
   second in which mode 2 cancels nothing; the per-tick steps then bring the 1x down about x0.45 per
   0.25 s (``w2_residual_parts.py DIR/flow_13/mode2_fit_speed_step``, the 1x per 0.3-s window from the
   step: 96.7, 99.4, 61.1, 25.5, 19.9, 8.4 kPa, mode 1's 105; now 100.4, 70.7, 22.4, 16.7, 7.7, 6.6, ``U_1``
   and the holds by ``w2_replay_windows.py --afc 3.95 5.05`` on the same run). The AFC on the integrated w2
   frequency needs no such hold: its step is ``gs 2 e conj(z_a) /
   G_1`` (``|q|`` cancels but for the ``|E| <= 1`` clip), no tracking filter in it. So after a move of the
   w2 frequency from a settled point it steps at once; after a move of the reference it holds as before
   (the residual there is the step's transient, not w2: without that hold plants 13, 9, 3, 20 with their
   true parameters' designs, no noise, settled 1.20 -> 1.30, 0.80 -> 0.85, 1.05 -> 1.30, 0.80 -> 1.00 s),
   and so it does at the start and after a move within a hold (the start's steps within the hold were
   *From cold*'s plant 3 loss: with the frequency's hold dropped there too, table 1 went 0.072 -> 0.114
   on plant 3, 0.108 -> 0.131 on plant 20). ``rig_to_design.py --plants 20 --only 3,7,9,11,13,16,20
   --logs DIR --mode2-only --mode2-duration 6`` (table 3, speed step, before / after): plant 3 0.205 in
   0.75 s / 0.125 in 0.55 s, 9 0.053 in 1.25 / 0.058 in 1.05, 13 0.118 in 1.35 / 0.124 in 1.00, 16 0.078
   in 1.10 / 0.073 in 1.05, 20 0.157 in 0.85 / 0.127 in 0.75: 2/7 -> 5/7 pass (7 and 11, model-based,
   as before); the reference step and tables 1 and 2 digit for digit. The goal table (with and without
   ``--set controller.w2_afc=2``, the same rows move): the AFC's nominal speed step per tick 1.75 s at
   0.013 -> 1.45 s at 0.006 x mode 1, with the identification 0.85 -> 0.45 s; the rig-fit speed step
   (the paper's design, its ``G_1`` far off there) with the identification 0.765 -> 0.546 x mode 1, with
   the 2x too 0.526 (1.60 s) -> 0.975 (both fail; its windows' search lands elsewhere); every other row
   as before. The warm start itself (plant 13, its true parameters' design, no noise, the 1x over 0.3-s
   windows every 0.1 s from the step, main: 100, 115, 105, 92 kPa; mode 1 124, 115, 106, 103): ``U_1``
   kept 135, 173, 177, 168; ``U_1 = 0`` 103, 119, 114, 107; the model's ratio with ``c``'s time shift
   (``id_carry``) on top 94, 107, 98, 84: the model's ratio stays (without the hold 104, 118, 98, 58, 23;
   with the time shift 96, 109, 89, 52, 18; not taken: with the steps at once it settled plants 9, 16, 13
   in 1.20, 0.90, 1.40 s against 0.90, 1.00, 1.40, and 3, 11, 20 as before, their true parameters' designs,
   no noise, a scratch harness of the FMU plant and the twin). Left: plants 9 and 16 settle 0.05 s late;
   on plant 13 (its true parameters' design, no noise) the first window after the step is now below the
   next (the loop rings near w2 on the valve's resonance), which hands the AFC to the windows. Checked in
   ``tests/test_mode2_identification.py`` (the 1x 0.3-0.6 s after the step 0.89 -> 0.56 x mode 1's).
   *Stuck at the headroom after a speed move* (model.c ``afc_limited_step``; table 3's voltage-limited
   plants, whose speed-step finals were above their cold starts'). Traced (the kept runs of ``--logs``
   through the twin, ``w2_replay_windows.py``, and ``w2_residual_parts.py``): on plants 1 and 2 it is
   no stuck state, ``U_1`` reaches the cold start's (2: 1.05 V at -121 deg against 1.06 at -120) and the last second holds the 2x's trial
   instead, which fails there as it did from cold (``U_2`` on 1.5 s after the step, off at 6.2-6.4 s, ``U_1``
   back to where the trial began; its ``p0`` and windows are dominated by the clipped valve's mean offset,
   9-15 kPa of their 12-15 kPa RMS: left). Plant 6 was stuck: the warm start leaves ``U_1`` 33 deg off the
   cancelling phasor, the uncancelled 1x swells the command's fundamental (``|V|`` 1.3-1.45 V, cold 1.2) out
   of the AFC's headroom on 30-100 % of the ticks, so per tick the steps that grow ``|U_1|`` were dropped
   (its windows crawled 0.27 -> 0.11 over 2 s), and once handed to the windows (8.2 s) every window was
   limited with no better point known, and ``U_1`` held for good: a 12-s run's 1x 15 kPa from 7 to 12 s (cold
   1-4), 0.19 x mode 1. Now after a move a limited window hands the per-tick AFC to the windows, and a
   limited window with no better point known (fewer than ``ID_FAILS`` failed steps) takes the step
   ``-2^-fails E / kappa`` less its part that would grow ``|U_1|`` (no windup) instead of holding; neither
   alone does it (the test below: the hold alone 0.197, the hand-over alone 0.430 x mode 1). Tried and
   dropped: that step at the start too (table 1's plant 15 0.375 -> 0.500, its reference step 0.123 ->
   0.250); only while ``kappa`` is the design's (no secant through the limited windows' small steps yet):
   table 3's speed step 6 0.141, 15 0.432, 19 0.585, but 14 0.219 -> 0.655. ``rig_to_design.py --plants 20
   --only 1,2,3,6,8,12,13,14,15,19,20 --logs DIR --mode2-only --mode2-duration 6`` (table 3's speed step,
   main / now, all FAIL before and after): plant 6 0.231 in 0.75 s / 0.115 in 1.20 s (now by its settling:
   its first window's step comes 0.87 s after the step), 15 0.790 / 0.708 (LP bound 0.383), 19 0.346 / 0.576
   (bound 0.430), 14 0.219 in 0.90 / 1.00 s; tables 1 and 2, the reference steps and every other plant digit
   for digit. The goal table (with and without ``--set controller.w2_afc=2``): every verdict as before, only
   AFC convergence rows move, all FAIL before and after: the k_dc x 0.7 corner's speed step 1.000 -> 0.908 x
   mode 1, the rig-fit speed step 0.546 -> 0.457 (1.85 -> 1.50 s; with the 2x 0.975 -> 0.620), the rig-fit
   reference step 0.571 -> 0.597. ``tests/test_mode2_never_worse.py`` (plant 6, its true
   parameters' design, no noise: the last 1 s 0.197 -> 0.097 x mode 1, cold 0.082).
   *Settling 0.05-0.15 s late* (not fixed; table 3's speed step on hidden plants 9, 16, 17: 1.05, 1.05, 1.15 s
   at 0.058, 0.073, 0.071 x mode 1; ``benchmarks/w2_afc_newton.py DIR/flow_N mode2_fit_speed_step --against
   mode1_fit_speed_step``, the kept runs). No hand-over, no hold: the AFC steps per tick from the move to
   past 5.3 s. On 9 and 16 the last windows above the bound (63-67 against 56-59 kPa at 1.00-1.05 s) are the
   1x still coming down (11-17 kPa at 4.75-5.05 s) at about the Newton rate ``adapt_gain / Ts`` (2/s) from a
   warm start 0.21 / 0.34 V off the last ``U_1`` (49 / 90 % of it: the fit's model is right at 200 rpm, its
   ``U_1 / M`` at 0 deg there, and 23 / 34 deg off at 400, 17 3 -> 15 deg, so nothing 200 rpm knows corrects
   it), beside the 2x (``U_2`` set to 0 by the move, back from 0.8-0.9 s on 16 and 17, still 0 at 1.3 s on 9:
   9-12 kPa at 4.75-5.05 s) and 25-37 kPa p-p of the rest; 16's
   ``U_1`` still creeps 0.08 V over 5-7 s. Plant 17 is flat at 31-37 kPa from 0.80 s against a bound of 36.5
   (the noise's 12-17 kPa p-p, 1x and 2x 5-11 kPa each, the 1x up again at 5.0-5.3 s as ``U_2`` comes back).
   The clip ``|E| <= 1`` costs little: without it (scratch C) 1.05 / 0.95 / 0.75 s, finals as before (17's
   0.75 s is its plateau just under the bound). Tried (scratch C; ``smartbrake run
   DIR/flow_N/mode2_fit_speed_step.toml``; 9 / 16 / 17), none kept: one Newton step ``U_1 = mean U_1 - mean P
   / G_1`` on the first whole period after the hold (``P = 2 e conj(z_a)``, the design's ``G_1``; replayed,
   at 4.35-4.55 s its target is 0.05-0.10 V from the last ``U_1`` where ``U_1`` is 0.08-0.22 off) 0.80 / 1.20 /
   1.25 s at 0.085 / 0.127 / 0.079 x mode 1 (16's 1x 18 kPa at 4.5-4.8 s, then 51 at 4.75-5.05: the steps
   after the jump run back off); the
   same step spread over the next period 1.45 / 0.75 / 0.55 s at 0.053 / 0.175 / 0.113; the rate 1.5x for
   1 s after a move (a constant, for the figure) 1.05 / 0.80 / 1.25 s at 0.039 / 0.114 / 0.062: the windows
   come down 0.1-0.15 s sooner (9: 41 kPa at 1.00 s against 63), but the last second moves with the search
   and the 2x's trial after it, so the 2x-of-final bound moves too. The implied response ``mean P / (U_1 -
   U_1 last)`` swings 0.14-0.20j to -0.62-0.17j against the design's -0.41+0.04j on plant 9 (the last
   ``U_1`` is no fixed point either), too loose for a step sized by it.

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
   value), one window at ``U_h = 0`` measures the residual's mean square; ``U_h`` adapts from
   then on, and a window whose mean square is above ``ID_MARGIN^2`` times it sets ``U_h``
   back to 0 and the harmonic off until the operating point moves (a wrong ``G_h`` turns
   ``U_h`` round in circles, and the valve's non-linearity spreads it to the other
   harmonics, so ``|eps_h|`` alone does not show it). ``|U_h| <= adapt_harm_u_max``; the headroom
   shrink of 5 takes the sum of all amplitudes; a guard that fades out resets ``U_h``.
   *Across a change*: a move of the w2 frequency by more than :data:`ID_MOVED` starts every
   harmonic afresh (``U_h = 0``, ``p0`` measured again); a nearer move, the reference's, keeps
   each harmonic's ``U_h`` and its trial's state (on, or off since a failed trial). Before, a
   reference step set ``U_h`` to 0 and began a new trial: where the 2x was on it was lost until
   the new trial (hidden plant 3), and where it was off the new trial's ``U_2`` moved the AFC's
   fundamental through the asymmetric valve. ``rig_to_design.py --plants 20 --only 3,4,16,17,20
   --mode2-only --mode2-duration 6``, table 3's reference step 0.7 -> 0.5 MPa (before / after,
   final x mode 1 and settling): 3 0.161 / 0.133 (0.65 / 0.60 s), 4 0.260 / 0.112 (0.35 / 0.65 s),
   16 0.081 / 0.082 (1.75 / 0.50 s), 17 0.070 / 0.107 (1.10 / 0.60 s), 20 0.085 / 0.118 (1.50 /
   0.65 s): all five pass now, none before (17's and 20's finals are higher: the new trial's 2x
   helped there at 0.5 MPa once it settled). Their speed steps and tables 1 and 2 are unchanged;
   the goal table (``w2_cancellation.py --adaptive``, with and without ``--set
   controller.w2_afc=2``) prints the same. All 20 plants (the same command without ``--only``):
   the reference step passes on 17/20 (12/20 before; 11/11 of the reachable, 6/11 before), no pass
   lost, the speed step 7/20 as before; but some finals that passed are higher (5 0.071 -> 0.095,
   8 0.049 -> 0.072, 9 0.033 -> 0.057, 12 0.102 -> 0.133: the 2x's new trial at 0.5 MPa helped
   there), others lower (2 0.079 -> 0.075, 18 0.097 -> 0.088). Tried (scratch C + twin), none kept: a passed
   trial's ``U_h`` carried over a far move by ``G_h(old) / G_h(new)`` (``sched_harm_G``); table 3's speed step
   (``smartbrake run DIR/flow_N/mode2_fit_speed_step.toml``, ``w2_afc_newton.py``; 2 / 16 / 17 settle, final kPa;
   main 0.75, 38.9 / 1.05, 29.5 / 1.15, 18.3) on trial against the old ``p0``: 0.40, 58.1 / 1.15, 62.1 / 0.55, 18.9
   (2's and 16's finals fail); ``|U_h|`` not grown 0.40, 60.4 / 0.90, 71.9 / 0.70, 15.4; as the start of a new trial
   (``p0`` at 0 first) 0.75, 39.2 / 1.65, 31.9 / 1.35, 15.8. The old ``p0`` drops ``U_2`` late, the new trial fails.

   *The 2x's trial and the AFC* (``w2_afc`` 1 or 2; the model-based ``c`` is as before). On an
   asymmetric valve (rising and falling dynamics apart) a valve input at ``2 omega`` also moves p_c
   at ``omega``: the valve's switching between its two loops at the w2 frequency mixes ``2 omega``
   down to ``omega``. Hidden plant 13 (its valve damped 0.41 rising, 0.92 falling) with the AFC of 8:
   as ``U_2`` adapted over 2.2-2.8 s (0 -> 0.083 V, no noise) the 2x residual phasor fell 4.2 -> 2.3
   kPa but the AFC's went 2.4 -> 7.9 kPa, 4-5 times ``|G_2|`` per volt. The AFC's per-tick watch
   (8, the hybrid) read that rise as its own steps no longer helping and handed ``U_1`` to windows,
   which searched on from the disturbed ``U_1`` while ``U_2`` went on per tick: on the noisy rig
   emulator (its design, noise seed 13; ``tests/test_mode2_identification.py``) ``p0`` 6.5 kPa RMS at
   2.14 s, the hand-over at 2.94 s (``|E|`` 0.029 against 0.013, the residual 4.8 kPa RMS, below
   ``p0``), ``U_2`` off at 4.34 s (7.6 kPa) with ``U_1`` left where the windows had taken it, and
   from there 10-11 kPa RMS: p_c 30.4 -> 43.1 kPa peak to peak over 2-3 s -> 5-6 s; the fit's design
   in ``benchmarks/rig_to_design.py --only 13 --mode2-duration 6`` 0.132 -> 0.188 x mode 1 (3 s ->
   6 s; 0.131 -> 0.112 with ``adapt_harmonics = 1``). So while a harmonic is on trial (``p0``
   measured, not off) a window whose residual power is no worse than ``p0`` does not count a rise of
   the AFC's ``|E|`` against its per-tick steps: ``U_1`` follows ``U_2`` and the two settle
   together. A window worse than ``ID_MARGIN^2 p0`` ends the trial as before and is no point of the
   AFC's: ``U_1`` goes back to where the trial began (``id_hx``), the per-tick watch starts afresh.
   Measured (before / after): plant 13 with its design, no noise, 400 rpm, the last 1 s of 6 s 1.13 /
   0.41 x the run with the 2x off (``U_2`` 0.185 V), 1-s windows from 2 s on at most 5.2 / 1.44 x it;
   the noisy emulator run above 43.1 / 17.8 kPa (30.4 at 2-3 s both); ``rig_to_design.py --plants 20
   --only 13 --mode2-only --mode2-duration 6`` (the fit's design, what ``design --plant`` ships:
   ``w2_afc = 2``) 0.188 / 0.068 x mode 1, and 0.132 / 0.132 at 3 s; the same command with ``--only
   3,10,16,18`` (6 s) 0.069 / 0.072, 0.068 / 0.070, 0.068 / 0.077, 0.099 / 0.096; the goal table
   (``benchmarks/w2_cancellation.py --adaptive --no-figures``) row for row as before, and with ``--set
   controller.w2_afc=2`` as before but three identification + 2x rows: the paper design on the rig-fit
   plant at 200 rpm 0.262 / 0.218, the rig-fit design there 0.089 / 0.064, the rig-fit design on the
   paper's plant at 400 rpm 0.01 / 0.04 kPa (0.000 x both). Tried and dropped: ending the
   trial (and not the per-tick steps) on that rise (the rig-fit design on the rig-fit plant at 200
   rpm with ``w2_afc = 2`` 0.089 -> 0.191: there the 2x helps while it raises the AFC's ``|E|``);
   the exemption with no bound on the window's power (the AFC's rig-fit speed step 200 -> 400 rpm
   then settled at 1.19 x mode 1: its 2x trial at 200 rpm, 22.3 kPa RMS against ``p0`` 21.3, had
   handed over before, and the state at the step is another).

   *The trial on a voltage-limited plant* (hidden plants 1 and 2 of ``rig_to_design.py``: exact cancellation
   needs more than ``u_v_max``). The trial judges each window's raw mean square of ``p_c - r``, and there the
   valve's clipped mean offset is most of it (plant 2 from cold: ``p0`` 156.7 kPa^2, its mean 102.8), but it is
   not what fails the trial: the failing window's mean is ``p0``'s, its excess is the 1x, which ``U_2`` moves
   through the asymmetric valve (``w2_replay_windows.py --trial DIR/flow_N RUN`` on main's runs, kPa^2, failing
   window / ``p0``'s: plant 2 from cold at 3.44 s mean 106.1 / 102.8, 1x 112.4 / 32.3, 2x 13.0 / 17.1; its
   speed step at 6.42 s mean 125.9 / 116.0, 1x 76.6 / 20.1; plant 1 from cold at 2.79 s 1x 52.1 / 4.3, 2x 4.5
   / 30.0, the AFC having handed ``U_1`` to windows at 2.39 s on a window 43.5 against ``p0`` 42.4, its 1x
   28.9, its 2x 8.3; its speed step the same at 5.97 and 6.37 s, 1x 68.7 / 17.4, 2x 9.7 / 24.2). So the
   trial's verdict stays on the mean square, and the AFC's exemption (above) judges the window less its
   mean and its 1x (``harm_power``, ``id_p0h`` its value at ``p0``): a 1x that ``U_2`` moves no longer hands
   ``U_1`` to windows that hold it (plant 1 from cold: per tick on through 2.39 s, the 1x 28.9 -> 0.3 and the
   2x 8.3 -> 0.1 kPa^2 by 4.09 s; its speed step's window at 5.97 s, 31.5 against 28.2, still hands over).
   ``rig_to_design.py --plants 20 --only 1,2,4,8,12,18 --logs DIR
   --mode2-only --mode2-duration 6`` (before / after): table 1 plant 1 0.105 / 0.067, 18 0.096 / 0.098, the
   rest digit for digit; table 3 plant 1's reference step 0.119 / 0.110, its speed step 0.158 / 0.158
   (1.05 s, a fail both: the trial still fails at 6.37 s), every other change as before; table 2 and the goal
   table with and without ``w2_afc = 2`` digit for digit; ``tests/test_mode2_harmonic_trial.py``. Tried and
   dropped (C and twin): the trial's verdict and ``p0`` on the window less its mean and its 1x (``U_2`` then
   stays, the 1x it moves is left to the AFC's windows, which hold ``U_1``): table 1 plant 1 0.105 / 0.067,
   2 0.078 / 0.073, 18 0.096 / 0.106, table 3's speed step plant 1 0.158 / 0.136 (1.10 s), 18 0.136 / 0.119,
   but 2 0.119 / 0.207 (the trial fails at 6.82 s, the 1x at 225 kPa^2), 4 0.149 / 0.161, 12 0.121 / 0.177
   lose their passes; on the window less its mean alone: the goal table's rig-fit design on its plant at
   200 rpm with the 2x 0.047 / 0.190 (goal 0.1) loses its pass. What would keep the 2x on 1 and 2 is ``U_1``
   following the 1x in windows too. *U_1 following* (since): while a harmonic is on trial the AFC keeps its
   per-tick steps whatever the window says (``harm_power``, ``id_p0h`` gone). Before / after: table 1 18 0.098 /
   0.096, table 3 plant 1's speed step 0.158 / 0.141 (1.05 / 1.10 s: a fail), 18's 'before' 0.188 / 0.181;
   the goal table with ``w2_afc = 2`` the paper design on the rig-fit plant at 200 rpm 0.218 / 0.181 (now a
   pass), both tables' convergence row of its speed step 0.620 / 0.439 (a fail both; the unbounded exemption
   dropped above at 1.19 x mode 1 predates the failed trial's return of ``U_1``), every other row as before.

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
#: measured as after a growth.
LEVEL_BACK = 2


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
