/* BrakeController: the paper's current estimator (5-state augmented model), LQR and
 * input-disturbance rejection with a Butterworth-filtered w1 estimate (sections IV-V).
 *
 * One controller tick k, in the paper's units (MPa, V):
 *   y[k]     = [p_c, p_o] / 1e6
 *   x_bar[k] = Phi x_hat[k-1] + Gamma u[k-1]                (7)
 *   x_hat[k] = x_bar[k] + L_c (y[k] - H x_bar[k])           (8)
 *   w1_f[k]  = Butterworth(x_hat_w1[k])                      (second-order sections, DF II transposed)
 *   u        = -K x_hat[k](p_c, p_o) + N_bar r[k] - w1_f[k]
 *   u_v      = clamp(u + u_zero, u_v_min, u_v_max)
 *   u[k]     = max(u_v - u_zero, 0)                          (the applied input, as the valve sees it)
 * Mode 0 (open loop) passes u_v_open_loop through and runs the estimator on it.
 *
 * Mode 2 cancels the brake-disc disturbance w2 (controller.cancellation; its docstring's items
 * 8-10: the online identification of the loop's response, harmonics, stale feedback): per tick the
 * estimator model is scheduled at omega = w2_order |shaft_speed| (oscillator block exact,
 * w2 coupling and L_c interpolated on the sched_* parameters), the estimator input is the
 * applied input delayed by the dead time D, and
 *   u = N_bar r - K (x_hat_p - Pi w_c) + L S^D w_c - w1_f,   w_c = c w_hat,
 * the cancelling part faded out near standstill and shrunk (not clipped) to the valve headroom,
 * w_hat the estimated oscillator state through a narrow tracking filter at omega,
 * with the complex correction c adapted from the p_c residual demodulated by the estimated
 * oscillator phasor (frozen while saturated, near standstill, for a negligible w2 and while the
 * tracking filter re-locks after a change of speed or reference), and a
 * guard that fades the cancellation out (mode-1 behaviour) while the adaptation cannot reduce
 * the residual, back in when the operating point moves. Only the cancelling part of the input
 * reaches the estimator delayed by D. Mode 1's own estimator and w1 filter (the design_speed model,
 * mode 1's input) run beside the scheduled one, and the guard fades the feedback over to them with the
 * cancellation: faded out, mode 2 is mode 1's loop itself, not mode 1's law on the scheduled estimator.
 *
 * A communication step of n * Ts runs n ticks on the inputs sampled at its start (n = 0 for a
 * step shorter than the rounding tolerance, a no-op).
 * The same order of operations is controller.reference.ControllerReference (modes 0, 1) and
 * controller.reference_mode2.Mode2Reference (mode 2). */
#include <math.h>
#include <string.h>
#include "fmi_layer.h"
#include "design_grid.h"

#define MPA 1e6
#define MAX_TICKS_PER_STEP 10000000L /* 10^4 s at 1 ms: a step that long is a mistake */
#define STEP_TOLERANCE 1e-6          /* of a tick: what rounding of a communication step may leave */

static int design_set_explicitly(const ModelInstance *m) {
    unsigned k;
    for (k = 0; k < N_Phi; k++)
        if (m->v.set_by_user[VR_Phi + k]) return 1;
    for (k = 0; k < N_Gamma; k++)
        if (m->v.set_by_user[VR_Gamma + k]) return 1;
    for (k = 0; k < N_L_c; k++)
        if (m->v.set_by_user[VR_L_c + k]) return 1;
    return 0;
}

/* Linear interpolation of the built-in grid at the w2 angular frequency omega0. */
static void design_from_grid(ModelState *s, double omega0) {
    int i = 0, r, c;
    double t;
    if (omega0 <= GRID_OMEGA[0]) omega0 = GRID_OMEGA[0];
    if (omega0 >= GRID_OMEGA[GRID_N - 1]) omega0 = GRID_OMEGA[GRID_N - 1];
    while (i < GRID_N - 2 && GRID_OMEGA[i + 1] <= omega0) i++;
    t = GRID_N > 1 ? (omega0 - GRID_OMEGA[i]) / (GRID_OMEGA[i + 1] - GRID_OMEGA[i]) : 0.0;
    for (r = 0; r < NXA; r++) {
        for (c = 0; c < NXA; c++)
            s->phi[r][c] = GRID_PHI[i][r * NXA + c] + t * (GRID_PHI[i + 1][r * NXA + c] - GRID_PHI[i][r * NXA + c]);
        s->gamma[r] = GRID_GAMMA[i][r] + t * (GRID_GAMMA[i + 1][r] - GRID_GAMMA[i][r]);
        for (c = 0; c < NY; c++)
            s->lc[r][c] = GRID_LC[i][r * NY + c] + t * (GRID_LC[i + 1][r * NY + c] - GRID_LC[i][r * NY + c]);
    }
}

static void design_from_parameters(ModelInstance *m) {
    ModelState *s = &m->v.model;
    int r, c;
    for (r = 0; r < NXA; r++) {
        for (c = 0; c < NXA; c++) s->phi[r][c] = m->v.r[VR_Phi + r * NXA + c];
        s->gamma[r] = m->v.r[VR_Gamma + r];
        for (c = 0; c < NY; c++) s->lc[r][c] = m->v.r[VR_L_c + r * NY + c];
    }
}

/* Transition matrix of the oscillator d2w/dt2 = -omega^2 w over tau (cancellation.oscillator). */
static void oscillator(double omega, double tau, double out[2][2]) {
    double c = cos(omega * tau), s = sin(omega * tau);
    out[0][0] = c;
    out[0][1] = omega == 0.0 ? tau : s / omega;
    out[1][0] = -omega * s;
    out[1][1] = c;
}

/* Why the mode-2 schedule cannot be used, or NULL if it can. */
static const char *schedule_problem(const ModelInstance *m) {
    int i;
    if (m->v.r[VR_sched_omega] < 0.0) return "sched_omega[1] must be >= 0";
    for (i = 0; i + 1 < SCHED_N; i++)
        if (!(m->v.r[VR_sched_omega + i + 1] > m->v.r[VR_sched_omega + i])) return "sched_omega must be strictly increasing";
    if (floor(R(m, dead_time) / R(m, Ts) + 0.5) > MAX_DELAY) return "dead_time / Ts exceeds the ticks the FMU can delay";
    return 0;
}

static double clamp(double x, double lo, double hi) {
    return x < lo ? lo : (x > hi ? hi : x);
}

static void publish(ModelInstance *m) {
    const ModelState *s = &m->v.model;
    R(m, p_c_hat) = s->x_hat[0] * MPA;
    R(m, p_o_hat) = s->x_hat[1] * MPA;
    R(m, w1_hat) = s->x_hat[2];
    R(m, w2_hat) = s->x_hat[3] * MPA;
    R(m, w2_dot_hat) = s->x_hat[4] * MPA;
    R(m, w2_correction_re) = s->c_re;
    R(m, w2_correction_im) = s->c_im;
    R(m, w2_tracked) = s->wf[0] * MPA;
    R(m, w2_guard) = s->guard;
    R(m, w2_kappa_ratio_re) = s->id_rho[0];
    R(m, w2_kappa_ratio_im) = s->id_rho[1];
    R(m, w2_harmonic2_re) = s->harm_u[1][0];
    R(m, w2_harmonic2_im) = s->harm_u[1][1];
    R(m, w2_afc_re) = s->harm_u[0][0];
    R(m, w2_afc_im) = s->harm_u[0][1];
    R(m, w2_fallback) = s->tripped ? (double)s->trip_why : 0.0;
    R(m, w2_level_mode1) = sqrt(s->lv_ref) * MPA;
    R(m, w2_level) = sqrt(s->lv_last) * MPA;
}

/* The paper's law, u = N_bar r - K x_hat - w1 (V about u_zero), for reference r (MPa) on an estimate
 * x_hat and its filtered w1: mode 1's, mode 2's on the scheduled estimate, and the fall-back's on mode 1's own */
static double lqr_law(const ModelInstance *m, double r, const double x_hat[NXA], double w1) {
    return (R(m, N_bar) * r - (m->v.r[VR_K] * x_hat[0] + m->v.r[VR_K + 1] * x_hat[1])) - w1;
}

/* The w1 low-pass: cascaded second-order sections, Direct Form II transposed. */
static double filter_w1(ModelInstance *m, double z[NSOS][2], double x) {
    int k;
    for (k = 0; k < NSOS; k++) {
        const double *c = &m->v.r[VR_filter_sos + 6 * k];
        double b0 = c[0] / c[3], b1 = c[1] / c[3], b2 = c[2] / c[3], a1 = c[4] / c[3], a2 = c[5] / c[3];
        double y = b0 * x + z[k][0];
        z[k][0] = b1 * x - a1 * y + z[k][1];
        z[k][1] = b2 * x - a2 * y;
        x = y;
    }
    return x;
}

/* Push the applied input into the dead-time history; returns the input the estimator
 * predicts with next tick: u_applied[k-D] when delayed, else u_applied[k]. */
static double store_input(ModelInstance *m, double u_applied, int delayed) {
    ModelState *s = &m->v.model;
    double u_old = u_applied;
    if (s->delay_ticks > 0) {
        u_old = s->u_hist[s->hist_pos];
        s->u_hist[s->hist_pos] = u_applied;
        s->hist_pos = (s->hist_pos + 1) % s->delay_ticks;
    }
    return delayed ? u_old : u_applied;
}

/* Predict x_hat with (phi, gamma) from the input u_prev, correct with lc: eqs. (7)-(8), the reference's
 * order. With stale feedback (fresh == 0) only the prediction: x_hat = x_bar. */
static void estimate(ModelInstance *m, const double phi[NXA][NXA], const double lc[NXA][NY], const double y[NY],
                     int fresh, double x_hat[NXA], double u_prev) {
    ModelState *s = &m->v.model;
    double x_bar[NXA], innov[NY];
    int r, c;
    for (r = 0; r < NXA; r++) {
        double acc = 0.0;
        for (c = 0; c < NXA; c++) acc = acc + phi[r][c] * x_hat[c];
        x_bar[r] = acc + s->gamma[r] * u_prev;
    }
    if (!fresh) {
        for (r = 0; r < NXA; r++) x_hat[r] = x_bar[r];
        return;
    }
    for (r = 0; r < NY; r++) {
        double acc = 0.0;
        for (c = 0; c < NXA; c++) acc = acc + m->v.r[VR_H + r * NXA + c] * x_bar[c];
        innov[r] = y[r] - acc;
    }
    for (r = 0; r < NXA; r++) x_hat[r] = x_bar[r] + (lc[r][0] * innov[0] + lc[r][1] * innov[1]);
}

/* Complex numbers as two doubles (complex.h's I would shadow the I() accessor). */
typedef struct {
    double re, im;
} cplx;

static cplx cmul(cplx a, cplx b) {
    cplx out;
    out.re = a.re * b.re - a.im * b.im;
    out.im = a.re * b.im + a.im * b.re;
    return out;
}

static cplx cdiv(cplx a, cplx b) {
    double d = b.re * b.re + b.im * b.im;
    cplx out;
    out.re = (a.re * b.re + a.im * b.im) / d;
    out.im = (a.im * b.re - a.re * b.im) / d;
    return out;
}

#define GUARD_E_CLIP 2.0 /* the guard's monitor takes a residual phasor |E| of at most this */
#define GUARD_SETTLE 1.0 /* ... and judges saturation after this many of its time constants */
#define GUARD_MEMORY 0.25 /* re-armed by a reference move after a saturation or bound trip (per tick), the guard */
                          /* cuts at once when c - 1 (the AFC's U_1) is this far along its value at that trip */
#define GUARD_MOVE_E 3.0 /* the per-tick AFC after a move: the saturation trip's residual bound is this times */
                         /* the monitor's |P| / Q before the move (at most guard_e_max), and it cuts at once */
#define GUARD_GROW 1.5   /* the per-tick steps (model-based c, no windows), the valve saturated: the monitor's |P| / Q */
#define GUARD_GROW_DC 0.1 /* above this times its lowest since the steps ran, c moved this far from there and */
#define GUARD_GROW_E 0.5  /* |P| / Q above this times guard_e_max: the steps grow the residual (kappa the wrong way) */
#define ADAPT_HOLD 2.0   /* c and U_h adapt this many tracking-filter time constants after a change */
#define TWO_PI (2.0 * 3.14159265358979323846)
#define ID_SETTLE 1.0    /* a window settles this many tracking-filter time constants before it measures */
#define ID_MARGIN 1.1    /* a point with |E| above this times |E0| (plus adapt_id_e_ok) is worse than mode 1 */
#define ID_FAILS 3       /* after this many such steps in a row, x stays at the best point */
#define ID_LIMITED 0.5   /* after a move, a valve-limited window below this times the best |E|, twice, is the best point */
#define ID_AGREE 0.1     /* two windows at the best point agree within this times |E| (plus adapt_id_e_ok) */
#define ID_MOVED 0.25    /* a move of the w2 frequency by more than this (relative) forgets kappa */
#define ID_MAX_LEN 1e9   /* ticks: the longest window (a w2 frequency near 0 with adapt_omega_min = 0) */
#define HARM_C_SETTLED 0.05 /* U_h starts once a window of c has |E| below this (the fundamental cancelled) */
#define AFC_LP_DIV 5.0     /* the AFC's headroom low-passes run at omega / this */
#define AFC_PULL_DIV 4.0   /* ... and U_1 is pulled back into the headroom at their rate / this */
#define AFC_OVER 0.5       /* ... and the fundamental's peak may leave the range by this part of its amplitude */
#define HARM_G_MIN 0.05 /* MPa/V: a harmonic's Newton step divides by a response at least this large */
#define ID_BOUND 0.99    /* the identification keeps |c - 1| within this times adapt_c_max (the guard trips at it) */
#define LV_WATCH 0       /* the level monitor watches the cancellation's level (mode 1's unknown) */
#define LV_MEASURE 1     /* ... measures mode 1's level: the cancellation is off */
#define LV_ARMED 2       /* ... compares each window with the cancellation on against mode 1's level */
#define LEVEL_DWELL 0.1  /* s: a level window's shortest length (whole w2 periods) */
#define LEVEL_RISES 3    /* windows in a row each above LEVEL_STEP times the one before (RMS), the last */
#define LEVEL_STEP 1.1   /* above LEVEL_GROW times the lowest level and above LEVEL_FLOOR (MPa), measure */
#define LEVEL_GROW 2.0   /* mode 1's level; the last window above LEVEL_FRAC times it trips the guard */
#define LEVEL_FLOOR 0.05
#define LEVEL_FRAC 0.5
#define LEVEL_WORSE 2    /* then LEVEL_WORSE windows in a row above LEVEL_MARGIN times mode 1's trip it */
#define LEVEL_MARGIN 1.0
#define LEVEL_SETTLE 3.0 /* the measuring window settles this many tracking-filter time constants */
#define LEVEL_AFC_FLAT 5 /* the AFC per tick (w2_afc): this many windows in a row none LEVEL_STEP below the */
                         /* lowest level at the operating point, the last above LEVEL_FLOOR, measure mode 1's */
#define LEVEL_BACK 3     /* rises to a growth within LEVEL_GROW^2 times the level before them, across the step back */
                         /* from a failed, valve-limited identification step in the last LEVEL_BACK windows: the window after */
                         /* judges them, back below LEVEL_GROW times that level forgets them (the step's own) */
#define LEVEL_RAILS 3    /* this many windows at the operating point in which the valve command reaches both */
                         /* its limits (the loop swings rail to rail: no headroom to cancel in) trip the guard */
#define GUARD_WHY_BOUND 1     /* the guard tripped: c at its bound */
#define GUARD_WHY_SATURATED 2 /* ... the valve saturated with a residual above guard_e_max */
#define GUARD_WHY_LEVEL 3     /* ... the residual above mode 1's */
#define GUARD_WHY_RAILS 4     /* ... the valve command swung rail to rail, window after window */
#define GUARD_WHY_GROWTH 5    /* ... the per-tick steps of c grew the residual, the valve saturated */

static double cabs2(cplx a) {
    return a.re * a.re + a.im * a.im;
}

/* The guard trips at the operating point (omega, r_ref), for why (GUARD_WHY_*), reported in the step's log. */
static void guard_trip(ModelState *s, double omega, double r_ref, int why) {
    s->tripped = 1;
    s->trip_omega = omega;
    s->trip_ref = r_ref;
    s->trip_why = why;
    s->trip_event = 1;
}

/* The guard keeps the trip just made (its why) and x (c - 1, the AFC's U_1), remembered across a reference
 * move if on: untripped there, x along it again trips at once (GUARD_MEMORY). */
static void guard_remember(ModelState *s, int on, const double x[2]) {
    s->mem_on = on;
    s->mem_why = s->trip_why;
    s->mem_x[0] = x[0];
    s->mem_x[1] = x[1];
}

/* The identification forgets the points of the last operating point; kappa too if far_away, else
 * the fundamental starts warm (its c and kappa of before, a cautious first step). keep_trials: the
 * harmonics keep U_h and their trial's verdict (E0_h known, failed steps): a near move, the reference. */
static void id_restart(ModelState *s, int far_away, int keep_trials) {
    int k;
    s->id_n = 0;
    s->id_pt = 0; /* windows first: per tick once a window is good */
    s->id_plast = HUGE_VAL;
    for (k = 0; k < MAX_HARM; k++) {
        s->id_have[k] = 0;
        s->id_best[k] = HUGE_VAL;
        s->id_bx[k][0] = s->id_bx[k][1] = 0.0; /* the fallback before any point: mode 1 */
        s->id_blim[k] = 0;
        if (far_away) s->id_kknown[k] = 0;
        if (k > 0 && keep_trials) continue;
        s->id_e0known[k] = 0;
        s->id_fails[k] = 0;
        if (!far_away && k == 0 && s->id_kknown[k]) s->id_fails[k] = ID_FAILS - 1; /* warm: c and kappa of before, a cautious first step */
        if (k > 0) s->harm_u[k][0] = s->harm_u[k][1] = 0.0; /* U_h measures its E0_h at 0 first */
    }
}

/* After a move of the w2 frequency by more than ID_MOVED, by the factor ratio (controller.cancellation,
 * 8): c's correction of the model is carried over as a time shift, its phase scaled by ratio and its
 * magnitude kept (c = |c| exp(j ratio arg c)), within rad of 1 (kappa is forgotten: id_restart). */
static void id_carry(ModelState *s, double ratio, double rad) {
    double mag = sqrt(s->c_re * s->c_re + s->c_im * s->c_im), ph = atan2(s->c_im, s->c_re) * ratio, d_re, d_im, r2;
    d_re = mag * cos(ph) - 1.0;
    d_im = mag * sin(ph);
    r2 = d_re * d_re + d_im * d_im;
    if (r2 > rad * rad) {
        double f = rad / sqrt(r2);
        d_re = d_re * f;
        d_im = d_im * f;
    }
    s->c_re = 1.0 + d_re;
    s->c_im = d_im;
}

/* The hybrid's per-tick phase stops helping: windows at a constant c from here (the fundamental's
 * points restarted warm). */
static void id_to_windows(ModelState *s) {
    s->id_pt = 0;
    s->id_n = 0;
    s->id_have[0] = 0;
    s->id_e0known[0] = 0;
    s->id_best[0] = HUGE_VAL;
    s->id_bx[0][0] = s->id_bx[0][1] = 0.0;
    s->id_blim[0] = 0;
    s->id_fails[0] = s->id_kknown[0] ? ID_FAILS - 1 : 0;
}

/* One point (x, E) of harmonic k at a window's end (controller.cancellation, 8): the secant
 * through the last point gives kappa (the design's, prior, until one does), E0 is measured at
 * x = 0 or extrapolated, and x steps to the best point's -E/kappa (the fundamental's first
 * step, from a residual above e_max, is x = 0, mode 1, which measures E0); a step that did not
 * improve on the best point halves the next one, and after ID_FAILS in a row x stays at the best
 * point (the best point measured better again gives back one halving, but not mode 1 (x = 0) once ID_FAILS ran out there; a warm restart, kappa
 * kept, starts at ID_FAILS - 1 and a first point keeps them; a window at the x of the one before is no
 * failed step: a re-measurement). A window the valve limited is no step: x holds, or goes halfway back to the best point,
 * or to it at once if worse than mode 1; after a move of the operating point (id_moved) one below ID_LIMITED times
 * the best |E| holds x and, measured so again, is the best point, stepped from. x stays within rad of ctr. */
static void id_point(ModelState *s, int k, cplx E, cplx prior, double e_ok, double e_max, int limited,
                     const double ctr[2], double rad, double x[2]) {
    cplx xp, kap, d;
    double mag = sqrt(cabs2(E)), band;
    int known_before = s->id_kknown[k], worse, improved, at_best, first, cand, confirmed, again;
    xp.re = x[0];
    xp.im = x[1];
    if (x[0] == 0.0 && x[1] == 0.0) { /* nothing cancelled: this is mode 1's residual */
        s->id_e0[k][0] = E.re;
        s->id_e0[k][1] = E.im;
        s->id_e0known[k] = 1;
    }
    if (!s->id_kknown[k]) {
        s->id_kap[k][0] = prior.re;
        s->id_kap[k][1] = prior.im;
    }
    if (s->id_have[k] > 0) { /* the secant, where the step was worth measuring */
        cplx dE, dx;
        dE.re = E.re - s->id_pe[k][0];
        dE.im = E.im - s->id_pe[k][1];
        dx.re = xp.re - s->id_px[k][0];
        dx.im = xp.im - s->id_px[k][1];
        kap.re = s->id_kap[k][0];
        kap.im = s->id_kap[k][1];
        if (cabs2(dE) > e_ok * e_ok && cabs2(cmul(kap, dx)) > e_ok * e_ok) {
            kap = cdiv(dE, dx);
            s->id_kap[k][0] = kap.re;
            s->id_kap[k][1] = kap.im;
            s->id_kknown[k] = 1;
        }
    }
    kap.re = s->id_kap[k][0];
    kap.im = s->id_kap[k][1];
    if (s->id_e0known[k] != 1 && s->id_kknown[k]) {
        d = cmul(kap, xp);
        s->id_e0[k][0] = E.re - d.re;
        s->id_e0[k][1] = E.im - d.im;
        s->id_e0known[k] = 2;
    }
    worse = s->id_e0known[k] &&
            mag > ID_MARGIN * sqrt(s->id_e0[k][0] * s->id_e0[k][0] + s->id_e0[k][1] * s->id_e0[k][1]) + e_ok;
    at_best = x[0] == s->id_bx[k][0] && x[1] == s->id_bx[k][1] && s->id_have[k] > 0;
    /* a limited window far below the best: a candidate, the best point once measured so again at its x */
    cand = limited && s->id_moved && e_ok < s->id_best[k] && s->id_best[k] < HUGE_VAL && mag < ID_LIMITED * s->id_best[k];
    confirmed = cand && x[0] == s->id_px[k][0] && x[1] == s->id_px[k][1];
    improved = mag < s->id_best[k] && (!limited || confirmed);
    first = s->id_best[k] == HUGE_VAL;
    /* an unlimited best point measured again limited, twice in a row, the two within ID_AGREE |E| + e_ok of each
     * other and both more than that above its figure: the figure was a passing dip, so they replace it and give
     * back one halving: the search steps again */
    band = ID_AGREE * mag + e_ok;
    again = at_best && limited && !s->id_blim[k] && !improved && x[0] == s->id_px[k][0] && x[1] == s->id_px[k][1] &&
            mag - s->id_best[k] > band && sqrt(s->id_pe[k][0] * s->id_pe[k][0] + s->id_pe[k][1] * s->id_pe[k][1]) - s->id_best[k] > band &&
            sqrt((E.re - s->id_pe[k][0]) * (E.re - s->id_pe[k][0]) + (E.im - s->id_pe[k][1]) * (E.im - s->id_pe[k][1])) <= band;
    if (improved || again || (at_best && (!limited || s->id_blim[k]))) {
        s->id_best[k] = mag; /* a better point, or the best one measured again (a limited best, limited or not) */
        s->id_bx[k][0] = x[0];
        s->id_bx[k][1] = x[1];
        s->id_be[k][0] = E.re;
        s->id_be[k][1] = E.im;
        s->id_blim[k] = limited;
    }
    if (again) s->id_fails[k] = s->id_fails[k] > 0 ? s->id_fails[k] - 1 : 0;
    else if (improved && at_best) { /* measured better again: one more try; not mode 1 (x = 0) once the steps ran out there */
        if (x[0] != 0.0 || x[1] != 0.0 || s->id_fails[k] < ID_FAILS) s->id_fails[k] = s->id_fails[k] > 0 ? s->id_fails[k] - 1 : 0;
    }
    else if (improved) s->id_fails[k] = first ? s->id_fails[k] : 0; /* a first point keeps a warm start's caution */
    else if (known_before && !at_best && (x[0] != s->id_px[k][0] || x[1] != s->id_px[k][1]) && !cand)
        s->id_fails[k] = s->id_fails[k] + 1; /* a step that did not help (x where it was: a re-measurement, no step) */
    s->id_px[k][0] = x[0];
    s->id_px[k][1] = x[1];
    s->id_pe[k][0] = E.re;
    s->id_pe[k][1] = E.im;
    s->id_have[k] = s->id_have[k] + 1;
    if (limited && s->id_e0known[k] && !worse && s->id_best[k] == HUGE_VAL && s->id_bx[k][0] == 0.0 && s->id_bx[k][1] == 0.0 &&
        s->id_fails[k] >= ID_FAILS) {
        x[0] = 0.5 * x[0]; /* the valve limits it, no better point measured, not worse than mode 1: halfway */
        x[1] = 0.5 * x[1]; /* towards mode 1, not to it (a cut makes a swing above mode 1's), one more try */
        s->id_fails[k] = ID_FAILS - 1;
    } else if (cand && !confirmed && !worse) {
        /* a limited candidate: x holds, measured again before it is the best point */
    } else if ((s->id_have[k] > 0 && (s->id_best[k] <= e_ok || s->id_fails[k] >= ID_FAILS)) || (limited && worse)) {
        x[0] = s->id_bx[k][0]; /* good enough, nothing better found, or back from a limited point */
        x[1] = s->id_bx[k][1];
    } else if (k == 0 && !s->id_kknown[k] && s->id_e0known[k] != 1 && mag > e_max) {
        x[0] = x[1] = 0.0; /* a residual above guard_e_max: measure mode 1's first */
    } else if (limited && s->id_best[k] == HUGE_VAL) {
        /* the valve limits the cancellation, no better point known: x holds (no windup) */
    } else if (limited && !(s->id_blim[k] && x[0] == s->id_bx[k][0] && x[1] == s->id_bx[k][1])) { /* halfway back to the best point */
        x[0] = 0.5 * (x[0] + s->id_bx[k][0]);
        x[1] = 0.5 * (x[1] + s->id_bx[k][1]);
    } else {
        double lam = ldexp(1.0, -s->id_fails[k]), r2;
        cplx be, st;
        be.re = s->id_be[k][0];
        be.im = s->id_be[k][1];
        st = cdiv(be, kap);
        d.re = (s->id_bx[k][0] - lam * st.re) - ctr[0];
        d.im = (s->id_bx[k][1] - lam * st.im) - ctr[1];
        r2 = cabs2(d);
        if (r2 > rad * rad) {
            double f = rad / sqrt(r2);
            d.re = d.re * f;
            d.im = d.im * f;
        }
        x[0] = ctr[0] + d.re;
        x[1] = ctr[1] + d.im;
    }
}

/* A loop response (MPa/V) a Newton step divides by, raised to at least HARM_G_MIN in magnitude: a
 * harmonic's G_h (sched_harm_G) or the AFC's G_1, the response of p_c to U_1 (sched_afc_G). */
static cplx bounded_response(double re, double im) {
    cplx G;
    double g2 = re * re + im * im;
    G.re = re;
    G.im = im;
    if (g2 < HARM_G_MIN * HARM_G_MIN) {
        double fg = HARM_G_MIN / sqrt(g2 > 0.0 ? g2 : HARM_G_MIN * HARM_G_MIN);
        G.re = G.re * fg;
        G.im = G.im * fg;
    }
    return G;
}

/* The model's cancelling valve phasor per unit |q| at omega (V/MPa, relative to z): the c = 1
 * feed-forward K[1] Pi_po w + L S(D Ts) w written as Re(M q), M = b omega - j a for a w2 + b dw2/dt.
 * The AFC's warm start on a speed move scales U_1 by M(new) / M(old) (controller.cancellation, 8). */
static cplx afc_model(const ModelInstance *m, double omega) {
    const double *om = &m->v.r[VR_sched_omega];
    double SD[2][2], Pi[2], L[2], t, a, b;
    int i = 0, j;
    cplx M;
    if (omega <= om[0]) omega = om[0];
    if (omega >= om[SCHED_N - 1]) omega = om[SCHED_N - 1];
    while (i < SCHED_N - 2 && om[i + 1] <= omega) i++;
    t = (omega - om[i]) / (om[i + 1] - om[i]);
    for (j = 0; j < 2; j++) {
        Pi[j] = m->v.r[VR_sched_Pi_po + 2 * i + j] + t * (m->v.r[VR_sched_Pi_po + 2 * (i + 1) + j] - m->v.r[VR_sched_Pi_po + 2 * i + j]);
        L[j] = m->v.r[VR_sched_L + 2 * i + j] + t * (m->v.r[VR_sched_L + 2 * (i + 1) + j] - m->v.r[VR_sched_L + 2 * i + j]);
    }
    oscillator(omega, (double)m->v.model.delay_ticks * R(m, Ts), SD);
    a = m->v.r[VR_K + 1] * Pi[0] + (L[0] * SD[0][0] + L[1] * SD[1][0]);
    b = m->v.r[VR_K + 1] * Pi[1] + (L[0] * SD[0][1] + L[1] * SD[1][1]);
    M.re = b * omega;
    M.im = -a;
    return M;
}

/* The AFC's headroom (controller.cancellation, 8), judged on the total command, not per tick (the
 * base command oscillates: a per-tick shrink kinks u_1): the mean and the fundamental phasor V of
 * u_v_raw (relative to z), two first-order low-passes each at omega / AFC_LP_DIV. Returns by how
 * much (V) mean +- (1 - AFC_OVER) |V| leaves the valve's range (<= 0: inside). */
static double afc_headroom(ModelInstance *m, double omega, cplx z, double u_v_raw, cplx *V) {
    ModelState *s = &m->v.model;
    double rate = omega > 0.0 ? omega / AFC_LP_DIV : R(m, track_sigma);
    double a = 1.0 - exp(-rate * R(m, Ts)), d, pr, pi, va, lo, hi;
    int j;
    if (!s->afc_init) {
        s->afc_m[0] = s->afc_m[1] = u_v_raw;
        for (j = 0; j < 2; j++) s->afc_p[j][0] = s->afc_p[j][1] = 0.0;
        s->afc_init = 1;
    }
    s->afc_m[0] = s->afc_m[0] + a * (u_v_raw - s->afc_m[0]);
    s->afc_m[1] = s->afc_m[1] + a * (s->afc_m[0] - s->afc_m[1]);
    d = 2.0 * (u_v_raw - s->afc_m[1]);
    pr = d * z.re;
    pi = -d * z.im;
    s->afc_p[0][0] = s->afc_p[0][0] + a * (pr - s->afc_p[0][0]);
    s->afc_p[0][1] = s->afc_p[0][1] + a * (pi - s->afc_p[0][1]);
    s->afc_p[1][0] = s->afc_p[1][0] + a * (s->afc_p[0][0] - s->afc_p[1][0]);
    s->afc_p[1][1] = s->afc_p[1][1] + a * (s->afc_p[0][1] - s->afc_p[1][1]);
    V->re = s->afc_p[1][0];
    V->im = s->afc_p[1][1];
    va = (1.0 - AFC_OVER) * sqrt(cabs2(*V));
    hi = (s->afc_m[1] + va) - R(m, u_v_max);
    lo = R(m, u_v_min) - (s->afc_m[1] - va);
    return hi > lo ? hi : lo;
}

/* The fundamental's adaptive feed-forward, one per-tick Newton step (controller.cancellation, 8):
 * U_1 -= gs E / kappa, kappa the identified dE/dU_1 (with windows) or the design's G_1 / |q|, |E| at
 * most 1, |U_1| at most the valve's range; with the total command out of the headroom (ex > 0),
 * the step's part that would grow |U_1| is dropped (no windup). Returns 1 if it
 * was bounded there. */
static int afc_step(ModelState *s, int windows, double gs, double E_re, double E_im, double qa, double g_re, double g_im,
                    double rad, double ex) {
    cplx kap, E, st;
    double E2 = E_re * E_re + E_im * E_im, u2, v2;
    if (windows && s->id_kknown[0]) {
        kap.re = s->id_kap[0][0];
        kap.im = s->id_kap[0][1];
    } else {
        kap = bounded_response(g_re, g_im);
        kap.re = kap.re / qa;
        kap.im = kap.im / qa;
    }
    E.re = E_re;
    E.im = E_im;
    if (E2 > 1.0) { /* |E| > 1 is a transient */
        double fe = 1.0 / sqrt(E2);
        E.re = E.re * fe;
        E.im = E.im * fe;
    }
    st = cdiv(E, kap);
    st.re = -gs * st.re;
    st.im = -gs * st.im;
    v2 = s->harm_u[0][0] * s->harm_u[0][0] + s->harm_u[0][1] * s->harm_u[0][1];
    if (ex > 0.0 && v2 > 0.0) { /* out of the headroom: no step that grows |U_1| */
        double dot = st.re * s->harm_u[0][0] + st.im * s->harm_u[0][1];
        if (dot > 0.0) {
            st.re = st.re - (dot / v2) * s->harm_u[0][0];
            st.im = st.im - (dot / v2) * s->harm_u[0][1];
        }
    }
    s->harm_u[0][0] = s->harm_u[0][0] + st.re;
    s->harm_u[0][1] = s->harm_u[0][1] + st.im;
    u2 = s->harm_u[0][0] * s->harm_u[0][0] + s->harm_u[0][1] * s->harm_u[0][1];
    if (u2 > rad * rad) {
        double f2 = rad / sqrt(u2);
        s->harm_u[0][0] = s->harm_u[0][0] * f2;
        s->harm_u[0][1] = s->harm_u[0][1] * f2;
        return 1;
    }
    return 0;
}

/* The AFC's window after a move that the headroom limited, no better point known (id_point held x = U_1;
 * controller.cancellation, 8, *stuck at the headroom after a speed move*): the step -lam E / kappa, lam the
 * failed steps' halvings, without its part that would grow |U_1|, as the per-tick step out of the headroom;
 * a hold there kept a U_1 off the cancelling one for good. */
static void afc_limited_step(const ModelState *s, cplx E, double x[2]) {
    cplx kap, st;
    double lam = ldexp(1.0, -s->id_fails[0]), v2 = x[0] * x[0] + x[1] * x[1], dot;
    kap.re = s->id_kap[0][0];
    kap.im = s->id_kap[0][1];
    if (v2 <= 0.0 || cabs2(kap) <= 0.0) return;
    st = cdiv(E, kap);
    st.re = -lam * st.re;
    st.im = -lam * st.im;
    dot = st.re * x[0] + st.im * x[1];
    if (dot > 0.0) {
        st.re = st.re - (dot / v2) * x[0];
        st.im = st.im - (dot / v2) * x[1];
    }
    x[0] = x[0] + st.re;
    x[1] = x[1] + st.im;
}

/* The guard's level monitor (controller.cancellation, 7) on a fresh tick with a residual e = p_c - r
 * (MPa). Its level is the mean square of e about its least-squares line over a window: whole w2
 * periods, at least LEVEL_DWELL, one after the other, the first after ID_SETTLE tracking-filter time
 * constants (LEVEL_SETTLE for the one with the cancellation off: mode 1's residual builds up); none while the operating point settles (hold_t < hold) or the cancellation is not
 * fully on (sg < 1) but for the measuring one. LV_WATCH: the cancellation searches; LEVEL_RISES
 * windows in a row each above LEVEL_STEP^2 times the one before, the last above LEVEL_GROW^2 times
 * the lowest level at this operating point and above LEVEL_FLOOR^2, say the residual grows on and
 * on (a transient dips and settles): LV_MEASURE, one window with the cancellation off, measures
 * mode 1's level there. Rises across the step back from a failed identification step the valve limited (lv_back, in the last
 * LEVEL_BACK windows), the last below LEVEL_GROW^4 times the level before them (lv_start), wait for the
 * window after: below LEVEL_GROW^2 times lv_start forgets them (the step's own measurement), else LV_MEASURE. A last window above LEVEL_FRAC^2 times it trips the guard (growing and half
 * of mode 1's already: the cancellation loses); else LV_ARMED, where LEVEL_WORSE windows in a row
 * above LEVEL_MARGIN^2 times mode 1's level trip it. With the AFC (w2_afc) by per-tick steps alone (no
 * identification windows, which measure mode 1's residual themselves) a level that does not grow is
 * judged too: LEVEL_AFC_FLAT windows in a row at this operating point none below LEVEL_STEP^-2 times the
 * lowest before it (the first is), the last above LEVEL_FLOOR^2, say the AFC does not bring it down:
 * LV_MEASURE, and the last window above mode 1's level trips the guard, else LV_ARMED. A window with the
 * cancellation on in which the valve command (u_v_raw) reached both u_v_min and u_v_max counts; the
 * LEVEL_RAILS-th at this operating point trips the guard too (GUARD_WHY_RAILS: the loop swings rail to
 * rail, a limit cycle of mode 1's loop or a cancellation that drives it there; no headroom is left to
 * cancel in, and no window of it judges c). A move of the operating point by guard_rearm starts afresh.
 * Returns GUARD_WHY_LEVEL or GUARD_WHY_RAILS: trip; 0: none. */
static int level_monitor(ModelInstance *m, double e, double omega, double r_ref, double sg, double hold, double u_v_raw) {
    ModelState *s = &m->v.model;
    double rearm = R(m, guard_rearm), n, mj, sjj, sje, level;
    long settle_n;
    int rise, flat, back;
    if (fabs(omega - s->lv_op[0]) > rearm * s->lv_op[0] || fabs(r_ref - s->lv_op[1]) > rearm * fabs(s->lv_op[1])) {
        s->lv_state = LV_WATCH; /* a new operating point */
        s->lv_op[0] = omega;
        s->lv_op[1] = r_ref;
        s->lv_n = 0;
        s->lv_worse = 0;
        s->lv_count = 0;
        s->lv_rails = 0;
        s->lv_best = HUGE_VAL;
        s->lv_wait = s->lv_stepped = 0;
    }
    if (s->hold_t < hold || (s->lv_state != LV_MEASURE && sg != 1.0)) {
        s->lv_n = 0; /* settling, or the cancellation is not fully on: no window */
        return 0;
    }
    settle_n = R(m, track_sigma) > 0.0 ? (long)floor((s->lv_state == LV_MEASURE ? LEVEL_SETTLE : ID_SETTLE) /
                                                     R(m, track_sigma) / R(m, Ts) + 0.5) : 0;
    s->lv_n = s->lv_n + 1;
    if (s->lv_n <= settle_n) return 0; /* settling */
    if (s->lv_n == settle_n + 1) { /* a window's first measuring tick */
        double periods = ceil(LEVEL_DWELL * omega / (TWO_PI)), len;
        if (periods < 1.0) periods = 1.0;
        len = floor(periods * TWO_PI / (omega * R(m, Ts)) + 0.5);
        if (len < 1.0) len = 1.0;
        s->lv_len = len < ID_MAX_LEN ? (long)len : (long)ID_MAX_LEN;
        s->lv_sum[0] = s->lv_sum[1] = s->lv_sum[2] = 0.0;
        s->lv_rail = 0;
    }
    if (u_v_raw <= R(m, u_v_min)) s->lv_rail = s->lv_rail | 1;
    if (u_v_raw >= R(m, u_v_max)) s->lv_rail = s->lv_rail | 2;
    n = (double)(s->lv_n - settle_n - 1);
    s->lv_sum[0] = s->lv_sum[0] + e;
    s->lv_sum[1] = s->lv_sum[1] + n * e;
    s->lv_sum[2] = s->lv_sum[2] + e * e;
    if (s->lv_n < settle_n + s->lv_len) return 0;
    n = (double)s->lv_len;
    mj = 0.5 * (n - 1.0);
    sjj = n * (n * n - 1.0) / 12.0;
    sje = s->lv_sum[1] - mj * s->lv_sum[0];
    level = (s->lv_sum[2] - s->lv_sum[0] * s->lv_sum[0] / n) - (sjj > 0.0 ? sje * sje / sjj : 0.0);
    level = level > 0.0 ? level / n : 0.0;
    s->lv_n = settle_n; /* the next window measures on at once */
    if (s->lv_state == LV_MEASURE) { /* mode 1's level: the cancellation goes on again, and settles */
        s->lv_ref = level;
        s->lv_state = LV_ARMED;
        s->lv_n = 0;
        s->lv_worse = 0;
        /* a level that stopped falling trips above mode 1's, one that grew above half of it */
        return s->lv_last > (s->lv_flat ? LEVEL_MARGIN * LEVEL_MARGIN : LEVEL_FRAC * LEVEL_FRAC) * level ? GUARD_WHY_LEVEL : 0;
    }
    if (s->lv_rail == 3 && I(m, w2_afc) == 0) { /* the command reached both limits in this window (the AFC's may clip: AFC_OVER) */
        s->lv_rails = s->lv_rails + 1;
        if (s->lv_rails >= LEVEL_RAILS) return GUARD_WHY_RAILS;
    }
    rise = s->lv_best < HUGE_VAL && level > (LEVEL_STEP * LEVEL_STEP) * s->lv_last; /* above the last at this point */
    flat = level * (LEVEL_STEP * LEVEL_STEP) >= s->lv_best; /* not LEVEL_STEP below the lowest level at this point */
    back = s->lv_back; /* the identification stepped back from a failed step during this window */
    s->lv_back = 0;
    s->lv_since = back ? 0 : (s->lv_since < LEVEL_BACK ? s->lv_since + 1 : LEVEL_BACK);
    if (level < s->lv_best) s->lv_best = level;
    if (s->lv_state == LV_ARMED) {
        s->lv_last = level;
        s->lv_worse = level > (LEVEL_MARGIN * LEVEL_MARGIN) * s->lv_ref ? s->lv_worse + 1 : 0;
        return s->lv_worse >= LEVEL_WORSE ? GUARD_WHY_LEVEL : 0;
    }
    if (s->lv_wait) { /* a growth across a step back, judged by the window after it */
        s->lv_last = level;
        s->lv_wait = 0;
        if (level < (LEVEL_GROW * LEVEL_GROW) * s->lv_start) {
            s->lv_worse = s->lv_stepped = 0; /* down again: the rises were the failed step's own */
            return 0;
        }
        s->lv_stepped = 0; /* up there: it grows */
        s->lv_state = LV_MEASURE;
        s->lv_n = 0;
        s->lv_flat = 0;
        return 0;
    }
    s->lv_worse = rise ? s->lv_worse + 1 : 0;
    if (s->lv_worse == 1) {
        s->lv_start = s->lv_last;
        s->lv_stepped = 0;
    }
    s->lv_last = level;
    if (back && s->lv_worse > 0) s->lv_stepped = 1;
    if (s->lv_worse >= LEVEL_RISES && level > (LEVEL_GROW * LEVEL_GROW) * s->lv_best && level > LEVEL_FLOOR * LEVEL_FLOOR &&
        s->lv_stepped && s->lv_since < LEVEL_BACK && level < (LEVEL_GROW * LEVEL_GROW) * (LEVEL_GROW * LEVEL_GROW) * s->lv_start) {
        s->lv_wait = 1; /* rises across a failed step's step back, within LEVEL_GROW^2 of their start: the window after says */
    } else if (s->lv_worse >= LEVEL_RISES && level > (LEVEL_GROW * LEVEL_GROW) * s->lv_best && level > LEVEL_FLOOR * LEVEL_FLOOR) {
        /* the residual grows on and on: measure mode 1's level */
        s->lv_state = LV_MEASURE;
        s->lv_n = 0;
        s->lv_flat = 0;
    } else if (I(m, w2_afc) != 0 && !(R(m, adapt_id_dwell) > 0.0 && R(m, adapt_gain) > 0.0)) {
        s->lv_count = flat ? s->lv_count + 1 : 0;
        if (s->lv_count >= LEVEL_AFC_FLAT && level > LEVEL_FLOOR * LEVEL_FLOOR) {
            /* the AFC's level does not fall, above the floor: the growth rule might never measure mode 1's */
            s->lv_state = LV_MEASURE;
            s->lv_n = 0;
            s->lv_flat = 1;
        }
    }
    return 0;
}

static void tick(ModelInstance *m) {
    ModelState *s = &m->v.model;
    double y[NY], u, u_v, u_applied;
    int mode = I(m, mode), fresh;
    y[0] = R(m, p_c) / MPA;
    y[1] = R(m, p_o) / MPA;
    /* the arithmetic order is controller.reference's, so the two agree to the last bit; a stale
     * measurement (older than feedback_age_max) is not corrected with, as in mode 2 */
    fresh = R(m, feedback_age) <= R(m, feedback_age_max); /* false for a NaN age */
    estimate(m, (const double(*)[NXA])s->phi, (const double(*)[NY])s->lc, y, fresh, s->x_hat, s->u_prev);
    R(m, w1_filtered) = filter_w1(m, s->z, s->x_hat[2]);
    if (mode == 0) {
        u_v = R(m, u_v_open_loop);
        R(m, u_unsaturated) = u_v;
    } else {
        u = lqr_law(m, R(m, p_ref) / MPA, s->x_hat, R(m, w1_filtered));
        R(m, u_unsaturated) = u + R(m, u_zero);
        u_v = clamp(u + R(m, u_zero), R(m, u_v_min), R(m, u_v_max));
    }
    R(m, u_v) = u_v;
    u_applied = u_v - R(m, u_zero); /* in mode 1 u_v >= u_v_min; the valve ignores u < 0 */
    if (mode == 0 && u_applied < 0.0) u_applied = 0.0;
    s->u_prev = store_input(m, u_applied, B(m, delay_estimator_input));
    R(m, u_ff) = 0.0;
    R(m, feedback_fresh) = fresh ? 1.0 : 0.0;
    s->ticks++;
}

/* One mode-2 tick, in controller.reference_mode2.Mode2Reference's order of operations. */
static void tick_mode2(ModelInstance *m) {
    ModelState *s = &m->v.model;
    const double *om = &m->v.r[VR_sched_omega];
    double y[NY], phi[NXA][NXA], lc[NXA][NY], S[2][2], SD[2][2];
    double omega, t, sf, J0, J1, wc0, wc1, jc0, jc1, wd0, wd1, jd0, jd1, Pi0, Pi1, L0, L1, k_re, k_im;
    double r_ref, u, u_ff, u_tr, u_L, u_q, u_La, u_base, v_base, h, A, u_v_raw, u_v, u_applied, u_slow, sg, w1_m1;
    double u_h[MAX_HARM], u_hsum, A_h, scale, q_re, q_im, q2, qa;
    cplx kinv_d, kap_now;
    double om_min = R(m, adapt_omega_min), gain = R(m, adapt_gain);
    double lv_on = s->lv_state == LV_MEASURE ? 0.0 : 1.0; /* off while the level monitor measures mode 1 */
    int i = 0, r, c, saturated, limited, k, n_h = I(m, adapt_harmonics);
    int fresh = R(m, feedback_age) <= R(m, feedback_age_max); /* false for a NaN age */
    int afc = I(m, w2_afc) != 0; /* the fundamental by U_1 (AFC, c = 0), not by the model-based c */
    int afc_shaft = I(m, w2_afc) == 2; /* ... its phase reference the integrated w2 frequency, not the estimated w2 */
    double afc_ex = 0.0;         /* by how much the total command leaves the AFC's headroom (V) */
    cplx zh[MAX_HARM], afc_V, za;
    if (n_h < 1) n_h = 1;
    if (n_h > MAX_HARM) n_h = MAX_HARM;
    r_ref = R(m, p_ref) / MPA;
    y[0] = R(m, p_c) / MPA;
    y[1] = R(m, p_o) / MPA;
    omega = R(m, w2_order) * fabs(R(m, shaft_speed));
    if (omega <= om[0]) omega = om[0];
    if (omega >= om[SCHED_N - 1]) omega = om[SCHED_N - 1];
    while (i < SCHED_N - 2 && om[i + 1] <= omega) i++;
    t = (omega - om[i]) / (om[i + 1] - om[i]);
#define SCHED(name, stride, j) \
    (m->v.r[VR_##name + i * (stride) + (j)] + \
     t * (m->v.r[VR_##name + (i + 1) * (stride) + (j)] - m->v.r[VR_##name + i * (stride) + (j)]))
    for (r = 0; r < NXA; r++)
        for (c = 0; c < NXA; c++) phi[r][c] = s->phi[r][c];
    for (r = 0; r < 2; r++)
        for (c = 0; c < 2; c++) phi[r][3 + c] = SCHED(sched_Phi_w2, 4, 2 * r + c);
    oscillator(omega, R(m, Ts), S);
    for (r = 0; r < 2; r++)
        for (c = 0; c < 2; c++) phi[3 + r][3 + c] = S[r][c];
    for (r = 0; r < NXA; r++)
        for (c = 0; c < NY; c++) lc[r][c] = SCHED(sched_L_c, 10, 2 * r + c);
    estimate(m, (const double(*)[NXA])phi, (const double(*)[NY])lc, y, fresh, s->x_hat, s->u_prev);
    R(m, w1_filtered) = filter_w1(m, s->z, s->x_hat[2]);
    /* mode 1's estimator and w1 filter beside it, as mode 1 runs them, but prediction only on stale feedback:
     * mode 2's command, faded to mode 1's law after a trip, never uses a stale measurement */
    estimate(m, (const double(*)[NXA])s->phi, (const double(*)[NY])s->lc, y, fresh, s->m1_x_hat, s->m1_u_prev);
    w1_m1 = filter_w1(m, s->m1_z, s->m1_x_hat[2]);
    { /* the tracking filter: a narrow observer of the oscillator at omega, input x_hat[3]
       * (prediction only on stale feedback) */
        double rho = exp(-R(m, track_sigma) * R(m, Ts));
        double l0 = 1.0 - rho * rho, l1 = S[0][0] * ((1.0 - rho) * (1.0 - rho)) / S[0][1];
        double v0 = S[0][0] * s->wf[0] + S[0][1] * s->wf[1], v1 = S[1][0] * s->wf[0] + S[1][1] * s->wf[1];
        double d = fresh ? s->x_hat[3] - v0 : 0.0;
        s->wf[0] = v0 + l0 * d;
        s->wf[1] = v1 + l1 * d;
    }
    /* cancellation: the fade of the correction near standstill */
    if (om_min > 0.0) {
        if (omega <= om_min) sf = 0.0;
        else if (omega >= 2.0 * om_min) sf = 1.0;
        else sf = (omega - om_min) / om_min;
    } else {
        sf = omega > 0.0 ? 1.0 : 0.0;
    }
    J0 = omega > 0.0 ? s->wf[1] / omega : 0.0;
    J1 = -omega * s->wf[0];
    wc0 = s->c_re * s->wf[0] + s->c_im * J0;
    wc1 = s->c_re * s->wf[1] + s->c_im * J1;
    jc0 = omega > 0.0 ? wc1 / omega : 0.0;
    jc1 = -omega * wc0;
    oscillator(omega, (double)s->delay_ticks * R(m, Ts), SD);
    Pi0 = SCHED(sched_Pi_po, 2, 0);
    Pi1 = SCHED(sched_Pi_po, 2, 1);
    L0 = SCHED(sched_L, 2, 0);
    L1 = SCHED(sched_L, 2, 1);
    wd0 = SD[0][0] * wc0 + SD[0][1] * wc1;
    wd1 = SD[1][0] * wc0 + SD[1][1] * wc1;
    jd0 = SD[0][0] * jc0 + SD[0][1] * jc1;
    jd1 = SD[1][0] * jc0 + SD[1][1] * jc1;
    sg = (sf * s->guard) * lv_on;
    u_tr = sg * (m->v.r[VR_K + 1] * (Pi0 * wc0 + Pi1 * wc1));
    u_L = sg * (L0 * wd0 + L1 * wd1);
    u_q = sg * (L0 * jd0 + L1 * jd1);
    /* the phasor of the estimated w2, q = dw2/omega + j w2, and its harmonics' unit phasors */
    q_re = omega > 0.0 ? s->wf[1] / omega : 0.0;
    q_im = s->wf[0];
    q2 = q_re * q_re + q_im * q_im;
    qa = sqrt(q2);
    zh[0].re = qa > 0.0 ? q_re / qa : 1.0;
    zh[0].im = qa > 0.0 ? q_im / qa : 0.0;
    u_hsum = 0.0;
    A_h = 0.0;
    /* the fundamental's adaptive feed-forward (c = 0): u_1 = Re(U_1 z), outside the headroom's shrink
     * (the command it acts against oscillates: mode 1's feedback fights it); the valve's limits bound it */
    za = zh[0];
    if (afc_shaft) {
        za.re = cos(s->afc_th);
        za.im = sin(s->afc_th);
    }
    u_h[0] = afc ? sg * (s->harm_u[0][0] * za.re - s->harm_u[0][1] * za.im) : 0.0;
    for (k = 1; k < MAX_HARM; k++) {
        zh[k] = cmul(zh[k - 1], zh[0]);
        u_h[k] = 0.0;
        if (k < n_h) {
            u_h[k] = sg * (s->harm_u[k][0] * zh[k].re - s->harm_u[k][1] * zh[k].im);
            A_h = A_h + sg * sqrt(s->harm_u[k][0] * s->harm_u[k][0] + s->harm_u[k][1] * s->harm_u[k][1]);
        }
        u_hsum = u_hsum + u_h[k];
    }
    u_base = lqr_law(m, r_ref, s->x_hat, R(m, w1_filtered));
    if (s->guard < 1.0) { /* the guard fades the feedback over to mode 1's (its estimator, not the scheduled one) */
        double u_m1 = lqr_law(m, r_ref, s->m1_x_hat, w1_m1);
        u_base = s->guard * u_base + (1.0 - s->guard) * u_m1;
    }
    v_base = (u_base + u_tr) + R(m, u_zero);
    h = R(m, u_v_max) - v_base;
    if (v_base - R(m, u_v_min) < h) h = v_base - R(m, u_v_min);
    A = sqrt(u_L * u_L + u_q * u_q) + A_h;
    u_ff = (u_tr + u_L) + u_hsum;
    limited = 0;
    u_La = u_L + u_hsum;
    scale = 1.0;
    if (h <= 0.0) { /* no headroom: no cancellation */
        limited = u_ff != 0.0;
        u_ff = 0.0;
        u_La = 0.0;
        scale = 0.0;
    } else if (A > h) { /* shrink the cancelling signal to the headroom instead of clipping it */
        scale = h / A;
        u_ff = u_ff * scale;
        u_La = u_La * scale;
        limited = 1;
    }
    u_ff = u_ff + u_h[0];
    u_La = u_La + u_h[0];
    u = u_base + u_ff;
    u_v_raw = u + R(m, u_zero);
    u_v = clamp(u_v_raw, R(m, u_v_min), R(m, u_v_max));
    saturated = limited || u_v != u_v_raw;
    afc_V.re = afc_V.im = 0.0;
    if (afc) { /* the headroom on the total command: out of it, |U_1| shrinks by the excess */
        double va;
        afc_ex = afc_headroom(m, omega, za, u_v_raw, &afc_V);
        va = sqrt(s->harm_u[0][0] * s->harm_u[0][0] + s->harm_u[0][1] * s->harm_u[0][1]);
        if (afc_ex > 0.0 && va > 0.0 && sg > 0.0) { /* |U_1| shrinks by the excess at a rate: mode 1 without headroom */
            double rate = omega > 0.0 ? omega / AFC_LP_DIV : R(m, track_sigma);
            double pull = ((rate / AFC_PULL_DIV) * R(m, Ts)) * (afc_ex < va ? afc_ex : va) / va;
            s->harm_u[0][0] = s->harm_u[0][0] * (1.0 - pull);
            s->harm_u[0][1] = s->harm_u[0][1] * (1.0 - pull);
        }
    }
    /* the estimator's next input: this tick's applied input, its cancelling part D ticks older */
    u_applied = u_v - R(m, u_zero);
    u_slow = u_applied - u_La;
    s->m1_u_prev = u_applied; /* mode 1's estimator: mode 1's input (delay_estimator_input: the whole of it delayed) */
    if (B(m, delay_estimator_input) && s->delay_ticks > 0) {
        s->m1_u_prev = s->m1_hist[s->hist_pos];
        s->m1_hist[s->hist_pos] = u_applied;
    }
    s->u_prev = u_slow + store_input(m, u_La, 1);
    if (fresh) { /* monitors of the saturation and of the residual phasor; the adaptation of c and
                  * U_h (per-tick Newton steps on the demodulated p_c residual, frozen while
                  * saturated, or the identification's windows); all frozen on stale feedback */
        double alpha = 1.0 - exp(-R(m, guard_sigma) * R(m, Ts));
        double P0 = s->p_f[0], P1 = s->p_f[1], Q = s->p_f[2];
        int windows = R(m, adapt_id_dwell) > 0.0 && gain > 0.0;
        double e_ok = R(m, adapt_id_e_ok);
        double settle = R(m, guard_sigma) > 0.0 ? GUARD_SETTLE / R(m, guard_sigma) : HUGE_VAL;
        double hold = R(m, track_sigma) > 0.0 ? ADAPT_HOLD / R(m, track_sigma) : 0.0;
        s->sat_f = s->sat_f + alpha * ((saturated ? 1.0 : 0.0) - s->sat_f);
        if (s->mon_t < settle) s->mon_t = s->mon_t + R(m, Ts);
        { /* the operating point low-passed at the tracking filter's rate: while (omega, r) is
           * further from it than guard_rearm (a step, a fast ramp) the filter re-locks, and c
           * and U_h adapt only from hold after that */
            double rearm = R(m, guard_rearm), lp = 1.0 - exp(-R(m, track_sigma) * R(m, Ts));
            int far_w, far_r;
            s->hold_op[0] = s->hold_op[0] + lp * (omega - s->hold_op[0]);
            s->hold_op[1] = s->hold_op[1] + lp * (r_ref - s->hold_op[1]);
            far_w = fabs(omega - s->hold_op[0]) > rearm * s->hold_op[0];
            far_r = fabs(r_ref - s->hold_op[1]) > rearm * fabs(s->hold_op[1]);
            /* the AFC on the integrated w2 frequency holds after a move of the reference, and after a move of
             * the w2 frequency that does not start from a settled point (the start, a move during a hold) */
            if (far_r || (far_w && s->hold_t < hold && s->hold_r < hold))
                s->hold_r = 0.0;
            else if (s->hold_r < hold)
                s->hold_r = s->hold_r + R(m, Ts);
            if (far_w || far_r) {
                if (s->hold_t >= hold && s->mon_t >= settle && Q > 0.0) { /* a move from a settled point */
                    s->mv_e = sqrt(P0 * P0 + P1 * P1) / Q;
                    s->mv_on = 1;
                }
                s->hold_t = 0.0;
            }
            else if (s->hold_t < hold)
                s->hold_t = s->hold_t + R(m, Ts);
        }
        if (sf > 0.0 && q2 > R(m, adapt_q2_min)) {
            double e = y[0] - r_ref, f = 2.0 * e / q2, E_re = f * q_re, E_im = -f * q_im;
            double Ea_re = afc_shaft ? ((2.0 * e) * za.re) / qa : E_re; /* the AFC's residual phasor, relative to its reference */
            double Ea_im = afc_shaft ? (-(2.0 * e) * za.im) / qa : E_im;
            double pr = (2.0 * e) * q_re, pi = -(2.0 * e) * q_im, Em = E_re * E_re + E_im * E_im;
            if (Em > GUARD_E_CLIP * GUARD_E_CLIP) { /* a transient (the start, a step) does not trip the guard */
                double fm = GUARD_E_CLIP / sqrt(Em);
                pr = pr * fm;
                pi = pi * fm;
            }
            P0 = P0 + alpha * (pr - P0);
            P1 = P1 + alpha * (pi - P1);
            Q = Q + alpha * (q2 - Q);
            /* c and U_h wait while the tracking filter re-locks (their E is demodulated by its phasor); the AFC on
             * the integrated w2 frequency (w2_afc = 2) has its own phase reference and after a move of the w2
             * frequency alone adapts at once: its residual there is the disturbance it has not cancelled yet
             * (controller.cancellation, 8, *after a speed move*) */
            int held = s->hold_t < hold, afc_free = afc_shaft && s->hold_r >= hold;
            if (!saturated && gain > 0.0 && (!held || afc_free)) { /* c per tick without windows, U_h always */
                double gs = ((gain * sf) * s->guard) * lv_on, a, b, d_re, d2, c_max = R(m, adapt_c_max);
                double E2;
                cplx kinv, step;
                if (afc && (!windows || s->id_pt)) {
                    if (afc_step(s, windows, gs, Ea_re, Ea_im, qa, SCHED(sched_afc_G, 2, 0), SCHED(sched_afc_G, 2, 1),
                                 R(m, u_v_max) - R(m, u_v_min), afc_ex) &&
                        windows)
                        id_to_windows(s); /* U_1 ran to its bound: the per-tick step does not help */
                } else if (!windows || s->id_pt) { /* per tick: without windows, or the hybrid's per-tick phase */
                double rad = windows ? ID_BOUND * c_max : c_max;
                k_re = SCHED(sched_kappa_inv, 2, 0);
                k_im = SCHED(sched_kappa_inv, 2, 1);
                kinv.re = k_re;
                kinv.im = k_im;
                if (windows && s->id_kknown[0]) { /* the identified kappa, else the design's */
                    cplx one1, kap0;
                    one1.re = 1.0;
                    one1.im = 0.0;
                    kap0.re = s->id_kap[0][0];
                    kap0.im = s->id_kap[0][1];
                    kinv = cdiv(one1, kap0);
                }
                E2 = E_re * E_re + E_im * E_im;
                if (E2 > 1.0) { /* a Newton step of at most the rate: |E| > 1 is a transient */
                    double fe = 1.0 / sqrt(E2);
                    E_re = E_re * fe;
                    E_im = E_im * fe;
                }
                /* c -= gs E kinv, |c - 1| at most rad */
                step.re = E_re * kinv.re - E_im * kinv.im;
                step.im = E_re * kinv.im + E_im * kinv.re;
                a = s->c_re - gs * step.re;
                b = s->c_im - gs * step.im;
                d_re = a - 1.0;
                d2 = d_re * d_re + b * b;
                if (d2 > rad * rad) {
                    double f2 = rad / sqrt(d2);
                    a = 1.0 + d_re * f2;
                    b = b * f2;
                }
                s->c_re = a;
                s->c_im = b;
                if (windows && d2 > rad * rad) id_to_windows(s); /* c ran to its bound: the per-tick step does not help */
                }
                for (k = 1; k < (held ? 1 : n_h); k++) { /* the harmonics: U_h -= gs |q| eps_h / G_h (sched_harm_G) */
                    cplx G, eps, st;
                    double ue, u_max = R(m, adapt_harm_u_max), e2;
                    if (windows && (s->id_e0known[k] != 1 || s->id_fails[k] != 0))
                        continue; /* measuring E0_h at U_h = 0, or off: it made E_h worse */
                    /* a small response: the step bounded */
                    G = bounded_response(SCHED(sched_harm_G, 4, 2 * (k - 1)), SCHED(sched_harm_G, 4, 2 * (k - 1) + 1));
                    eps.re = ((2.0 * e) * zh[k].re) / qa;
                    eps.im = (-(2.0 * e) * zh[k].im) / qa;
                    e2 = eps.re * eps.re + eps.im * eps.im;
                    if (e2 > 1.0) {
                        double fe = 1.0 / sqrt(e2);
                        eps.re = eps.re * fe;
                        eps.im = eps.im * fe;
                    }
                    st = cdiv(eps, G);
                    s->harm_u[k][0] = s->harm_u[k][0] - (gs * qa) * st.re;
                    s->harm_u[k][1] = s->harm_u[k][1] - (gs * qa) * st.im;
                    ue = s->harm_u[k][0] * s->harm_u[k][0] + s->harm_u[k][1] * s->harm_u[k][1];
                    if (ue > u_max * u_max) {
                        double f2 = u_max / sqrt(ue);
                        s->harm_u[k][0] = s->harm_u[k][0] * f2;
                        s->harm_u[k][1] = s->harm_u[k][1] * f2;
                    }
                }
            }
            if (windows) { /* the identification: windows at a constant x (c, U_h), every tick with a residual */
                double rearm = R(m, guard_rearm);
                if (fabs(omega - s->id_op[0]) > rearm * s->id_op[0] || fabs(r_ref - s->id_op[1]) > rearm * fabs(s->id_op[1])) {
                    if (afc && s->id_op[0] > 0.0) { /* warm start: U_1 moves with the model's cancelling phasor */
                        cplx Mo = afc_model(m, s->id_op[0]), Mn = afc_model(m, omega), rot, Un;
                        if (cabs2(Mo) > 0.0) {
                            rot = cdiv(Mn, Mo);
                            Un.re = s->harm_u[0][0];
                            Un.im = s->harm_u[0][1];
                            Un = cmul(Un, rot);
                            s->harm_u[0][0] = Un.re;
                            s->harm_u[0][1] = Un.im;
                        }
                    }
                    {
                        int far_away = fabs(omega - s->id_op[0]) > ID_MOVED * s->id_op[0];
                        id_restart(s, far_away, !far_away); /* a near move (the reference) keeps the harmonics' trials */
                        if (far_away && !afc && s->id_op[0] > 0.0) /* c carried to the new frequency */
                            id_carry(s, omega / s->id_op[0], ID_BOUND * R(m, adapt_c_max));
                    }
                    s->id_pt = afc; /* the AFC starts per tick, the windows watch it */
                    s->id_moved = s->id_op[0] > 0.0; /* a move, not the start */
                    s->id_op[0] = omega;
                    s->id_op[1] = r_ref;
                }
                if (sg != 1.0 || s->hold_t < hold) {
                    s->id_n = 0; /* faded, or the tracking filter re-locks: no window */
                } else {
                    long settle_n = R(m, track_sigma) > 0.0 ? (long)floor(ID_SETTLE / R(m, track_sigma) / R(m, Ts) + 0.5) : 0;
                    if (s->id_n == 0) { /* a new window: whole w2 periods, at least adapt_id_dwell */
                        double periods = ceil(R(m, adapt_id_dwell) * omega / (TWO_PI));
                        if (periods < 1.0) periods = 1.0;
                        double len = floor(periods * TWO_PI / (omega * R(m, Ts)) + 0.5);
                        s->id_len = len < ID_MAX_LEN ? (long)len : (long)ID_MAX_LEN;
                        s->id_sat = 0;
                        s->id_sq = 0.0;
                        for (k = 0; k < MAX_HARM; k++) s->id_sum[k][0] = s->id_sum[k][1] = 0.0;
                    }
                    s->id_n = s->id_n + 1;
                    if (s->id_n > settle_n) {
                        s->id_sum[0][0] = s->id_sum[0][0] + (afc_shaft ? Ea_re : f * q_re);
                        s->id_sq = s->id_sq + e * e;
                        s->id_sum[0][1] = s->id_sum[0][1] + (afc_shaft ? Ea_im : -f * q_im);
                        for (k = 1; k < n_h; k++) {
                            s->id_sum[k][0] = s->id_sum[k][0] + ((2.0 * e) * zh[k].re) / qa;
                            s->id_sum[k][1] = s->id_sum[k][1] + (-(2.0 * e) * zh[k].im) / qa;
                        }
                        if (limited || afc_ex > 0.0) s->id_sat = s->id_sat + 1; /* the cancellation shrunk to the headroom, or the AFC out of it */
                    }
                    if (s->id_n >= settle_n + s->id_len) {
                        { /* a window whose cancellation the valve limited more than guard_sat_max of the time holds x */
                            int lim = (double)s->id_sat > R(m, guard_sat_max) * (double)s->id_len, c_settled, trial_failed = 0, trial = 0;
                            int fails0;
                            double x[2], ctr[2], e_max = R(m, guard_e_max), pw = s->id_sq / (double)s->id_len, mag;
                            cplx Ew, prior, one;
                            one.re = 1.0;
                            one.im = 0.0;
                            Ew.re = s->id_sum[0][0] / (double)s->id_len;
                            Ew.im = s->id_sum[0][1] / (double)s->id_len;
                            c_settled = cabs2(Ew) < HARM_C_SETTLED * HARM_C_SETTLED;
                            kinv_d.re = SCHED(sched_kappa_inv, 2, 0); /* kappa of c: the design's 1 / kappa_inv */
                            kinv_d.im = SCHED(sched_kappa_inv, 2, 1);
                            prior = cdiv(one, kinv_d);
                            mag = sqrt(cabs2(Ew));
                            for (k = 1; k < n_h; k++) { /* the harmonics on trial: adapting since their p0 was measured */
                                if (s->id_e0known[k] == 1 && s->id_fails[k] == 0) {
                                    if (pw > (ID_MARGIN * ID_MARGIN) * s->id_p0[k]) { /* worse than U_h = 0: off until the operating point moves */
                                        s->id_fails[k] = 1;
                                        s->harm_u[k][0] = s->harm_u[k][1] = 0.0;
                                        trial_failed = afc;
                                    } else { /* on trial: what the AFC's E does is the trial's, U_1 follows it per tick */
                                        trial = afc;
                                    }
                                }
                            }
                            if (trial_failed) { /* the AFC: the window is the trial's, no point of U_1's, which goes back to where it began */
                                s->harm_u[0][0] = s->id_hx[0];
                                s->harm_u[0][1] = s->id_hx[1];
                                s->id_plast = HUGE_VAL;
                            } else if (s->id_pt) { /* per tick: c moved over the window, so it is no point; it helps while |E| falls */
                                if ((lim && (!afc || s->id_moved)) || (!afc && mag > e_max) ||
                                    (mag > e_ok && mag >= s->id_plast && !trial)) { /* (U_h on trial moves the AFC's E) */
                                    double low[2];
                                    low[0] = s->id_bx[0][0];
                                    low[1] = s->id_bx[0][1];
                                    id_to_windows(s);
                                    if (afc) { /* the windows' fall-back: U_1 at the per-tick AFC's lowest window, not mode 1 */
                                        s->id_bx[0][0] = low[0];
                                        s->id_bx[0][1] = low[1];
                                    }
                                } else {
                                    if (afc && s->id_best[0] == HUGE_VAL) {
                                        s->id_best[0] = mag; /* the AFC's first window: the fall-back stays (mode 1, or the best point) */
                                    } else if (afc && mag < s->id_best[0]) { /* a lower one: the fall-back is its U_1 */
                                        s->id_best[0] = mag;
                                        s->id_bx[0][0] = s->harm_u[0][0];
                                        s->id_bx[0][1] = s->harm_u[0][1];
                                        s->id_blim[0] = 0;
                                    }
                                    s->id_plast = mag;
                                }
                            } else if (afc) { /* x = U_1 (V), kappa = dE/dU_1 = G_1 / |q| */
                                cplx G1 = bounded_response(SCHED(sched_afc_G, 2, 0), SCHED(sched_afc_G, 2, 1));
                                prior.re = G1.re / qa;
                                prior.im = G1.im / qa;
                                x[0] = s->harm_u[0][0];
                                x[1] = s->harm_u[0][1];
                                ctr[0] = ctr[1] = 0.0;
                                fails0 = s->id_fails[0];
                                id_point(s, 0, Ew, prior, e_ok, e_max, lim, ctr, R(m, u_v_max) - R(m, u_v_min), x);
                                if (lim && s->id_moved && s->id_best[0] == HUGE_VAL && s->id_fails[0] < ID_FAILS && x[0] == s->harm_u[0][0] &&
                                    x[1] == s->harm_u[0][1])
                                    afc_limited_step(s, Ew, x); /* held at a limited window after a move: the step not growing |U_1| */
                                if (lim && s->id_fails[0] > fails0 && (x[0] != s->harm_u[0][0] || x[1] != s->harm_u[0][1]))
                                    s->lv_back = 1; /* a failed step the valve limited, U_1 back from it (the level monitor) */
                                s->harm_u[0][0] = x[0];
                                s->harm_u[0][1] = x[1];
                                if (s->id_best[0] <= e_ok) {
                                    s->id_pt = 1;
                                    s->id_plast = HUGE_VAL;
                                }
                            } else {
                                x[0] = s->c_re;
                                x[1] = s->c_im;
                                ctr[0] = 1.0;
                                ctr[1] = 0.0;
                                fails0 = s->id_fails[0];
                                id_point(s, 0, Ew, prior, e_ok, e_max, lim, ctr, ID_BOUND * R(m, adapt_c_max), x);
                                if (lim && s->id_fails[0] > fails0 && (x[0] != s->c_re || x[1] != s->c_im))
                                    s->lv_back = 1; /* a failed step the valve limited, c back from it (the level monitor) */
                                s->c_re = x[0];
                                s->c_im = x[1];
                                if (s->id_best[0] <= e_ok) { /* a good point: per tick from it, the identified kappa */
                                    s->id_pt = 1;
                                    s->id_plast = HUGE_VAL;
                                }
                            }
                            kap_now.re = s->id_kap[0][0];
                            kap_now.im = s->id_kap[0][1];
                            kap_now = cmul(kap_now, kinv_d);
                            s->id_rho[0] = kap_now.re;
                            s->id_rho[1] = kap_now.im;
                            for (k = 1; k < n_h; k++) { /* U_h's guard: the residual's power with U_h = 0 (each window against it above) */
                                if (s->id_e0known[k] != 1 && c_settled && !lim) { /* measured once c cancels, the valve not limited */
                                    s->id_p0[k] = pw;
                                    s->id_e0known[k] = 1;
                                    s->id_hx[0] = s->harm_u[0][0]; /* where the trial begins (the AFC's U_1) */
                                    s->id_hx[1] = s->harm_u[0][1];
                                }
                            }
                        }
                        s->id_n = 0;
                    }
                }
            }
            int why = R(m, guard_fade_out) > 0.0 ? level_monitor(m, e, omega, r_ref, sg, hold, u_v_raw) : 0;
            if (why && !s->tripped) {
                guard_trip(s, omega, r_ref, why); /* worse than mode 1: the cancellation off at once, until the operating point moves */
                s->guard = 0.0;
                s->lv_state = LV_ARMED;
            }
        } else {
            P0 = P0 - alpha * P0;
            P1 = P1 - alpha * P1;
            Q = Q - alpha * Q;
        }
        s->p_f[0] = P0;
        s->p_f[1] = P1;
        s->p_f[2] = Q;
        /* the guard: fade the cancellation out while the adaptation cannot reduce the residual
         * (c at its bound, or the valve saturated and the residual phasor above guard_e_max),
         * hold it off once faded out until the operating point moves by guard_rearm */
        if (R(m, guard_fade_out) > 0.0) {
            double c_max = R(m, adapt_c_max), e_max = R(m, guard_e_max), rearm = R(m, guard_rearm);
            double d_re = s->c_re - 1.0, gd, x[2];
            int at_bound, trouble, moved = afc && !windows && s->mv_on && GUARD_MOVE_E * s->mv_e < e_max;
            if (s->tripped && (fabs(omega - s->trip_omega) > rearm * s->trip_omega ||
                               fabs(r_ref - s->trip_ref) > rearm * fabs(s->trip_ref))) {
                s->tripped = 0; /* a new operating point: the monitors start afresh */
                if (fabs(omega - s->trip_omega) > rearm * s->trip_omega) s->mem_on = 0; /* another kappa */
                s->sat_f = 0.0;
                P0 = P1 = Q = 0.0;
                s->p_f[0] = s->p_f[1] = s->p_f[2] = 0.0;
                s->mon_t = 0.0;
                s->trip_why = 0;
                id_restart(s, 0, 0);
                s->id_pt = afc;
            }
            at_bound = !afc && c_max > 0.0 && d_re * d_re + s->c_im * s->c_im >= 0.999 * (c_max * c_max);
            x[0] = afc ? s->harm_u[0][0] : d_re; /* what the memory keeps */
            x[1] = afc ? s->harm_u[0][1] : s->c_im;
            if (!s->tripped && s->mem_on && !windows) { /* the fixed kappa that failed here: the same way again */
                if (x[0] * s->mem_x[0] + x[1] * s->mem_x[1] >
                    GUARD_MEMORY * (s->mem_x[0] * s->mem_x[0] + s->mem_x[1] * s->mem_x[1])) {
                    guard_trip(s, omega, r_ref, s->mem_why);
                    s->guard = 0.0;
                }
            }
            /* the per-tick steps of c at the full rate: a residual that grows as they move c is a kappa the wrong way */
            if (!s->tripped && !afc && !windows && sg == 1.0 && s->hold_t >= hold && Q > 0.0) {
                double pe = sqrt(P0 * P0 + P1 * P1) / Q, dc0 = s->c_re - s->gw_c[0], dc1 = s->c_im - s->gw_c[1];
                if (pe < s->gw_min) {
                    s->gw_min = pe;
                    s->gw_c[0] = s->c_re;
                    s->gw_c[1] = s->c_im;
                } else if (pe > GUARD_GROW * s->gw_min && pe > GUARD_GROW_E * e_max && s->sat_f > R(m, guard_sat_max) &&
                           dc0 * dc0 + dc1 * dc1 >= GUARD_GROW_DC * GUARD_GROW_DC) {
                    guard_trip(s, omega, r_ref, GUARD_WHY_GROWTH);
                    guard_remember(s, 1, x); /* as the saturation trip (no AFC: x is c - 1) */
                    s->guard = 0.0; /* cut at once: each step made it worse */
                }
            } else {
                s->gw_min = HUGE_VAL;
            }
            /* the saturation monitors judge once settled: a start or a step is a transient */
            if (moved) e_max = GUARD_MOVE_E * s->mv_e; /* judged against the evidence before the move */
            trouble = at_bound || (!windows && s->mon_t >= settle && s->sat_f > R(m, guard_sat_max) &&
                                   P0 * P0 + P1 * P1 > (e_max * e_max) * (Q * Q));
            if (trouble && !s->tripped) {
                guard_trip(s, omega, r_ref, at_bound ? GUARD_WHY_BOUND : GUARD_WHY_SATURATED);
                guard_remember(s, !windows, x); /* across a reference move, with the per-tick steps */
                if (moved) s->guard = 0.0; /* cut at once: the change already made it worse */
            }
            if (s->tripped) {
                gd = s->guard - R(m, Ts) / R(m, guard_fade_out);
                s->guard = gd > 0.0 ? gd : 0.0;
                if (s->guard == 0.0) {
                    s->c_re = afc ? 0.0 : 1.0;
                    s->c_im = 0.0;
                    for (k = 0; k < MAX_HARM; k++) s->harm_u[k][0] = s->harm_u[k][1] = 0.0;
                }
            } else {
                gd = s->guard + (R(m, guard_fade_in) > 0.0 ? R(m, Ts) / R(m, guard_fade_in) : 1.0);
                s->guard = gd < 1.0 ? gd : 1.0;
            }
        }
    }
#undef SCHED
    if (afc_shaft) { /* the AFC's phase reference: the w2 frequency integrated, within [0, 2 pi) */
        s->afc_th = s->afc_th + omega * R(m, Ts);
        if (s->afc_th >= TWO_PI) s->afc_th = s->afc_th - TWO_PI * floor(s->afc_th / TWO_PI);
    }
    R(m, u_ff) = u_ff;
    R(m, u_unsaturated) = u_v_raw;
    R(m, u_v) = u_v;
    R(m, w2_omega) = omega;
    R(m, feedback_fresh) = fresh ? 1.0 : 0.0;
    s->ticks++;
}

/* ---------------------------------------------------------------- model callbacks */

/* The identification starts with the design's kappa and no points; the harmonics' phasors at 0. */
static void init_identification(ModelInstance *m) {
    ModelState *s = &m->v.model;
    int k;
    id_restart(s, 1, 0);
    s->id_pt = I(m, w2_afc) != 0; /* the AFC starts per tick, the windows watch it */
    for (k = 0; k < MAX_HARM; k++) {
        s->id_sum[k][0] = s->id_sum[k][1] = 0.0;
        s->id_kap[k][0] = s->id_kap[k][1] = 0.0;
        s->id_e0[k][0] = s->id_e0[k][1] = 0.0;
        s->id_px[k][0] = s->id_px[k][1] = s->id_pe[k][0] = s->id_pe[k][1] = 0.0;
        s->id_bx[k][0] = s->id_bx[k][1] = s->id_be[k][0] = s->id_be[k][1] = 0.0;
        s->id_blim[k] = 0;
        s->harm_u[k][0] = s->harm_u[k][1] = 0.0;
    }
    s->id_len = s->id_sat = 0;
    s->id_moved = 0;
    s->id_sq = 0.0;
    for (k = 0; k < MAX_HARM; k++) s->id_p0[k] = 0.0;
    s->id_hx[0] = s->id_hx[1] = 0.0;
    s->id_op[0] = s->id_op[1] = 0.0;
    s->id_rho[0] = 1.0;
    s->id_rho[1] = 0.0;
}

/* Mode 2's adaptation as it starts: nothing cancelled yet, the guard on, its monitors and the
 * identification empty. At initialization, and on each entry into mode 2 by a tunable mode change:
 * what mode 2 had learned when it was left belongs to an operating point and a phase reference
 * (afc_th) that did not follow the shaft while mode 1 ran. */
static void mode2_afresh(ModelInstance *m) {
    ModelState *s = &m->v.model;
    s->c_re = I(m, w2_afc) ? 0.0 : 1.0; /* the AFC cancels the fundamental by U_1: c = 0 */
    s->afc_init = 0;
    s->afc_th = 0.0;
    s->c_im = 0.0;
    s->wf[0] = s->wf[1] = 0.0;
    s->guard = 1.0;
    s->sat_f = 0.0;
    s->p_f[0] = s->p_f[1] = s->p_f[2] = 0.0;
    s->mon_t = 0.0;
    s->hold_op[0] = s->hold_op[1] = 0.0;
    s->hold_t = s->hold_r = 0.0;
    s->trip_omega = s->trip_ref = 0.0;
    s->tripped = 0;
    s->trip_why = s->trip_event = 0;
    s->mem_x[0] = s->mem_x[1] = 0.0;
    s->mem_on = s->mem_why = 0;
    s->mv_e = 0.0;
    s->mv_on = 0;
    s->gw_min = HUGE_VAL;
    s->gw_c[0] = 1.0;
    s->gw_c[1] = 0.0;
    s->lv_state = LV_WATCH;
    s->lv_best = HUGE_VAL;
    s->lv_n = s->lv_len = 0;
    s->lv_sum[0] = s->lv_sum[1] = s->lv_sum[2] = 0.0;
    s->lv_ref = s->lv_last = 0.0;
    s->lv_worse = s->lv_count = s->lv_flat = 0;
    s->lv_rail = s->lv_rails = 0;
    s->lv_op[0] = s->lv_op[1] = 0.0;
    s->lv_back = s->lv_stepped = s->lv_wait = 0;
    s->lv_since = LEVEL_BACK;
    s->lv_start = 0.0;
    init_identification(m);
}

void model_reset(ModelInstance *m) {
    (void)m; /* the layer zeroes ModelState; initialization fills it */
}

fmi2Status model_initialize(ModelInstance *m) {
    ModelState *s = &m->v.model;
    double delay;
    int k;
    if (R(m, u_v_min) > R(m, u_v_max)) {
        fmu_log_error(m, "u_v_min = %g V is above u_v_max = %g V", R(m, u_v_min), R(m, u_v_max));
        return fmi2Error;
    }
    for (k = 0; k < NSOS; k++)
        if (m->v.r[VR_filter_sos + 6 * k + 3] == 0.0) {
            fmu_log_error(m, "filter_sos[%d,4] (a0) must not be zero", k + 1);
            return fmi2Error;
        }
    delay = R(m, dead_time) / R(m, Ts);
    s->delay_ticks = (int)floor(delay + 0.5);
    if ((B(m, delay_estimator_input) || I(m, mode) == 2) && s->delay_ticks > MAX_DELAY) {
        fmu_log_error(m, "dead_time / Ts = %d ticks exceeds the %d ticks the FMU can delay", s->delay_ticks, MAX_DELAY);
        return fmi2Error;
    }
    if (I(m, mode) == 2 && schedule_problem(m)) {
        fmu_log_error(m, "mode 2: %s", schedule_problem(m));
        return fmi2Error;
    }
    if (s->delay_ticks > MAX_DELAY) s->delay_ticks = 0; /* no history: modes 0/1 without the delay */
    if (design_set_explicitly(m)) {
        design_from_parameters(m);
        fmu_log_info(m, "using the Phi, Gamma and L_c parameters as set");
    } else if (R(m, design_speed) * R(m, w2_order) != 0.0) {
        design_from_grid(s, R(m, design_speed) * R(m, w2_order));
        fmu_log_info(m, "design interpolated at design_speed = %g rad/s", R(m, design_speed));
    } else {
        design_from_parameters(m);
    }
    for (k = 0; k < NXA; k++) s->x_hat[k] = 0.0;
    s->u_prev = 0.0;
    s->hist_pos = 0;
    s->ticks = 0;
    for (k = 0; k < MAX_DELAY; k++) s->u_hist[k] = s->m1_hist[k] = 0.0;
    for (k = 0; k < NSOS; k++) s->z[k][0] = s->z[k][1] = s->m1_z[k][0] = s->m1_z[k][1] = 0.0;
    for (k = 0; k < NXA; k++) s->m1_x_hat[k] = 0.0;
    s->m1_u_prev = 0.0;
    s->mode_run = I(m, mode);
    mode2_afresh(m);
    R(m, u_ff) = 0.0;
    R(m, w2_omega) = 0.0;
    R(m, u_v) = I(m, mode) == 0 ? R(m, u_v_open_loop) : clamp(R(m, u_zero), R(m, u_v_min), R(m, u_v_max));
    R(m, u_unsaturated) = R(m, u_v);
    R(m, w1_filtered) = 0.0;
    R(m, feedback_fresh) = 1.0;
    publish(m);
    return fmi2OK;
}

/* A tunable change of mode between steps hands the estimator over without a bump. Into mode 2 the
 * running estimate becomes mode 1's beside the scheduled one (m1_*), which goes on from the same
 * estimate, and the history of cancelling inputs starts empty (mode 1's history holds whole inputs);
 * out of mode 2, mode 1 goes on from its own estimator beside it. Modes 0 and 1 share one estimator. */
static void hand_over(ModelInstance *m, int from, int to) {
    ModelState *s = &m->v.model;
    if (to == 2 && from != 2) {
        mode2_afresh(m);
        memcpy(s->m1_x_hat, s->x_hat, sizeof s->m1_x_hat);
        memcpy(s->m1_z, s->z, sizeof s->m1_z);
        memcpy(s->m1_hist, s->u_hist, sizeof s->m1_hist);
        memset(s->u_hist, 0, sizeof s->u_hist);
        s->m1_u_prev = s->u_prev;
    } else if (from == 2 && to != 2) {
        memcpy(s->x_hat, s->m1_x_hat, sizeof s->x_hat);
        memcpy(s->z, s->m1_z, sizeof s->z);
        memcpy(s->u_hist, s->m1_hist, sizeof s->u_hist);
        s->u_prev = s->m1_u_prev;
    }
    if (from != to) fmu_log_info(m, "mode %d -> %d: the estimator handed over", from, to);
}

void model_update(ModelInstance *m) {
    (void)m; /* outputs change only in ticks */
}

void model_inputs_changed(ModelInstance *m) {
    const char *why;
    if (I(m, mode) == 2 && !(m->v.call_state & (ST_INSTANTIATED | ST_INIT)) && (why = schedule_problem(m)) != 0) {
        fmu_log_warning(m, "mode 2 is not available (%s); switching to mode 1", why);
        I(m, mode) = 1;
    }
}

fmi2Status model_do_step(ModelInstance *m, double t, double h) {
    double n_real = h / R(m, Ts);
    long n, k;
    (void)t;
    if (!(n_real <= MAX_TICKS_PER_STEP)) {
        fmu_log_error(m, "fmi2DoStep: communication step %g s is more than %g ticks of Ts = %g s", h,
                      (double)MAX_TICKS_PER_STEP, R(m, Ts));
        return fmi2Error;
    }
    n = (long)floor(n_real + 0.5);
    /* a multiple of Ts within rounding (a float sum of Ts steps) is n ticks; a step shorter
     * than the rounding tolerance (OMSimulator ends a run with one of 2e-13 s) is none */
    if (fabs(n_real - (double)n) > STEP_TOLERANCE * (n_real > 1.0 ? n_real : 1.0)) {
        fmu_log_error(m, "fmi2DoStep: communication step %g s is not a whole multiple of Ts = %g s", h, R(m, Ts));
        return fmi2Error;
    }
    if (n == 0) {
        fmu_log_info(m, "fmi2DoStep: a step of %g s is below the rounding of Ts = %g s: no tick", h, R(m, Ts));
        return fmi2OK;
    }
    if (I(m, mode) != m->v.model.mode_run) {
        hand_over(m, m->v.model.mode_run, I(m, mode));
        m->v.model.mode_run = I(m, mode);
    }
    for (k = 0; k < n; k++) {
        if (I(m, mode) == 2) tick_mode2(m);
        else tick(m);
    }
    if (m->v.model.trip_event) { /* the guard tripped in this step: say so once */
        const ModelState *s = &m->v.model;
        m->v.model.trip_event = 0;
        if (s->trip_why == GUARD_WHY_LEVEL)
            fmu_log_warning(m, "mode 2 fell back to mode 1 at %g rad/s, %g MPa: the residual p_c (RMS %.3g kPa) %s mode 1's "
                               "(%.3g kPa, measured there with the cancellation off); mode 1 holds until the w2 frequency "
                               "or the reference moves by guard_rearm", s->trip_omega, s->trip_ref,
                            sqrt(s->lv_last) * MPA / 1e3,
                            s->lv_worse >= LEVEL_WORSE ? "was above, in windows in a row,"
                            : s->lv_flat           ? "stopped falling above"
                                                   : "grew on and on to above half of",
                            sqrt(s->lv_ref) * MPA / 1e3);
        else
            fmu_log_warning(m, "mode 2 fell back to mode 1 at %g rad/s, %g MPa: %s; mode 1 holds until the w2 frequency "
                               "or the reference moves by guard_rearm", s->trip_omega, s->trip_ref,
                            s->trip_why == GUARD_WHY_BOUND ? "the correction c reached its bound adapt_c_max"
                            : s->trip_why == GUARD_WHY_RAILS ? "the valve command swung from u_v_min to u_v_max, window after window"
                            : s->trip_why == GUARD_WHY_GROWTH ? "the per-tick steps of c grew the residual, the valve saturated"
                                                             : "the valve saturated with the residual above guard_e_max");
    }
    publish(m);
    return fmi2OK;
}
