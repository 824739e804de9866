/* HydraulicBrake: proportional valve, hydraulic line and caliper of a wind-turbine disc
 * brake, with the brake-disc disturbance w2 (the reference paper, eqs. 1-6).
 *
 *   u      = max(u_v - u_zero, 0), delayed by the dead time
 *   dp_c   = k_pc (p_o + w2 - p_c)
 *   dp_o   = k_po (s - p_o) + k_pc (p_c - p_o),   s = min(k_dc (u + w1), p_supply)
 *   w2     = A (1 + m sin(theta - theta_pad0)) sin(n theta + phi),   dtheta = shaft_speed
 *
 * With valve_order = 2 the valve's regulated pressure s is the output of a second-order
 * lag (valve_omega, valve_zeta) of its set point instead of the set point itself; while the
 * command in effect is a fall, the damping is valve_zeta_fall (the paper's rig overshoots on
 * rising steps only, III.A and III.D).
 * With pressure_bounds (on by default) p_o stays at or above the tank pressure p_tank and
 * p_c at or above p_c_min (the tank pressure, or a cavitation limit below it): a state at
 * its bound stays there while its derivative points below it. Above the bounds the model is
 * the paper's linear one.
 *
 * Co-Simulation steps the first-order valve exactly (exact_segment): between two instants at
 * which a delayed command takes effect the system is linear with a constant valve set point
 * and w2 a sum of sinusoids of a linearly growing angle, so the zero-order-hold solution and
 * the forced response to the sinusoids are closed forms in the two modes of the symmetric
 * system matrix. The second-order valve, and a segment in which a pressure bound acts, are
 * integrated by RK4 at INTERNAL_STEP.
 * Everything else is the shared FMI layer (fmi_layer.c). */
#include <limits.h>
#include <math.h>
#include "fmi_layer.h"


#define INTERNAL_STEP 1e-4 /* s, RK4 step of the Co-Simulation integrator (outside the exact path) */

/* Times closer than this count as the same instant: importers place time events on their own
 * grid (fmpy steps to 0.12 for an event at 0.1 + 0.02 = 0.12000000000000001), and a command
 * due a rounding error later must still take effect in that event. */
#ifndef SAME_INSTANT_REL /* a test build sets 0: the rounding before the 1-ulp fix */
#define SAME_INSTANT_REL 1e-12
#endif
#define SAME_INSTANT(t) (SAME_INSTANT_REL * (1.0 + fabs(t)))

/* A test build (-DSMARTBRAKE_TEST_COUNTERS) counts the integration segments of the
 * Co-Simulation steps and keeps the shortest; hydraulicbrake_test_counters reads them. */
#ifdef SMARTBRAKE_TEST_COUNTERS
#define COUNT_SEGMENT(m, len)                                                                      \
    do {                                                                                           \
        (m)->v.model.segments++;                                                                   \
        if ((len) < (m)->v.model.shortest) (m)->v.model.shortest = (len);                          \
    } while (0)
#define RESET_COUNTERS(m) ((m)->v.model.segments = 0, (m)->v.model.shortest = HUGE_VAL)
#else
#define COUNT_SEGMENT(m, len) ((void)0)
#define RESET_COUNTERS(m) ((void)0)
#endif

/* ---------------------------------------------------------------- valve-input history */

/* u_v is within its range [0, 10] V: the FMI layer refuses a value outside its min/max
 * (fmi2Discard, logged with the value and the range) before it reaches the model. */
static double valve_command(const ModelInstance *m) {
    double u = R(m, u_v) - R(m, u_zero);
    return u > 0.0 ? u : 0.0;
}

static HistoryEntry *entry(ModelInstance *m, int k) {
    return &m->v.model.h[(m->v.model.first + k) % HISTORY_LEN];
}

static double delay_for(const ModelInstance *m, double u_new, double u_old) {
    if (B(m, dead_time_asymmetric) && u_new < u_old) return R(m, dead_time_fall);
    return R(m, dead_time);
}

/* Entries older than the command in effect at t can never be selected again (time only
 * moves on from t; fmi2SetFMUstate restores the history with the time), so the one in
 * effect becomes the oldest. This keeps the history as short as the dead time. */
static int in_effect(ModelInstance *m, double t);

static void prune(ModelInstance *m, double t) {
    ModelState *s = &m->v.model;
    int k = in_effect(m, t);
    if (k > 0) {
        s->first = (s->first + k) % HISTORY_LEN;
        s->count -= k;
    }
}

/* Record the command if it changed; an entry at the same instant is replaced. */
static void record_command(ModelInstance *m) {
    ModelState *s = &m->v.model;
    double u = valve_command(m), t = m->v.time;
    HistoryEntry *last = entry(m, s->count - 1);
    if (s->count > 1 && last->t >= t) {
        HistoryEntry *prev = entry(m, s->count - 2);
        if (u == prev->u) {
            s->count--; /* the change was taken back at the same instant */
            return;
        }
        last->u = u;
        last->eff = t + delay_for(m, u, prev->u);
        last->falling = u < prev->u;
        return;
    }
    if (u == last->u) return;
    prune(m, t);
    if (s->count == HISTORY_LEN) {
        if (!s->overflow_warned)
            fmu_log_warning(m, "valve command changes faster than the dead-time history holds; "
                               "the oldest entries are dropped");
        s->overflow_warned = 1;
        s->first = (s->first + 1) % HISTORY_LEN;
        s->count--;
    }
    last = entry(m, s->count);
    last->t = t;
    last->u = u;
    last->eff = t + delay_for(m, u, entry(m, s->count - 1)->u);
    last->falling = u < entry(m, s->count - 1)->u;
    s->count++;
}

/* With one dead time for every command the entries take effect in the order they were set,
 * so the history is sorted by eff and a search stops at the first entry past t: the entry
 * in effect is then at the front (the history is pruned to it), the next one behind it. */
static int sorted_history(const ModelInstance *m) {
    return !B(m, dead_time_asymmetric);
}

/* The index of the entry in effect at time t: the latest one whose dead time has passed. */
static int in_effect(ModelInstance *m, double t) {
    int k, n = m->v.model.count;
    if (sorted_history(m)) {
        for (k = 0; k + 1 < n && entry(m, k + 1)->eff <= t; k++) {}
        return k;
    }
    for (k = n - 1; k > 0; k--)
        if (entry(m, k)->eff <= t) break;
    return k;
}

/* The first instant in (lo, hi) at which a command takes effect; hi if there is none. */
static double next_breakpoint(ModelInstance *m, double lo, double hi) {
    double next = hi;
    int k;
    for (k = 1; k < m->v.model.count; k++) {
        double e = entry(m, k)->eff;
        if (e > lo && e < next) {
            next = e;
            if (sorted_history(m)) break;
        } else if (e >= hi && sorted_history(m)) {
            break;
        }
    }
    return next;
}

/* The command in effect at the valve at time t (an instant a rounding error early counts). */
static double delayed_command(ModelInstance *m, double t) {
    return entry(m, in_effect(m, t + SAME_INSTANT(t)))->u;
}

/* Whether the command in effect at time t fell relative to the one before it. */
static int falling_at(ModelInstance *m, double t) {
    return entry(m, in_effect(m, t))->falling;
}

/* Before the start the valve was at its zero (u_v at u_zero or below): a u_v set before
 * initialisation is recorded at the start (model_initialize) and acts one dead time later. */
static void reset_history(ModelInstance *m) {
    ModelState *s = &m->v.model;
    s->first = 0;
    s->count = 1;
    s->overflow_warned = 0;
    s->h[0].t = -HUGE_VAL;
    s->h[0].eff = -HUGE_VAL;
    s->h[0].u = 0.0;
    s->h[0].falling = 0;
}

/* ---------------------------------------------------------------- the equations */

#define MODEL_STATES(X) X(p_c, p_c) X(p_o, p_o) X(theta, theta) X(vp, valve_pressure) X(vr, valve_rate)
#include "fmu_states.h"

/* The terms of w2 = A (1 + m sin(theta - pad)) sin(n theta + phi):
 *   A sin(n theta + phi) + (A m / 2) cos((1 - n) theta - pad - phi) - (A m / 2) cos((1 + n) theta + phi - pad),
 * each Im(amp exp(i (order theta + offset))) with a complex amp. Returns the number of terms. */
static int w2_terms(const ModelInstance *m, double order[], double offset[], double amp_re[], double amp_im[]) {
    double a = R(m, w2_amplitude), mod = R(m, w2_modulation), n = R(m, w2_order);
    double phi = R(m, w2_phase), pad = R(m, w2_pad_angle);
    if (a == 0.0) return 0;
    order[0] = n;
    offset[0] = phi;
    amp_re[0] = a;
    amp_im[0] = 0.0;
    if (mod == 0.0) return 1;
    order[1] = 1.0 - n;
    offset[1] = -pad - phi;
    amp_re[1] = 0.0;
    amp_im[1] = 0.5 * a * mod;
    order[2] = 1.0 + n;
    offset[2] = phi - pad;
    amp_re[2] = 0.0;
    amp_im[2] = -0.5 * a * mod;
    return W2_TERMS;
}

/* sin and cos of term j's phase, computed once per phase (the cache holds the last one). */
static void phase(ModelInstance *m, int j, double arg, double *sn, double *cs) {
    ExactCache *c = &m->v.model.exact;
    if (c->arg[j] != arg) {
        c->arg[j] = arg;
        c->sin_arg[j] = sin(arg); /* with cos of the same argument: one sincos */
        c->cos_arg[j] = cos(arg);
    }
    *sn = c->sin_arg[j];
    *cs = c->cos_arg[j];
}

static double w2_at(ModelInstance *m, double theta) {
    double order[W2_TERMS], offset[W2_TERMS], re[W2_TERMS], im[W2_TERMS], w = 0.0, sn, cs;
    int j, terms = w2_terms(m, order, offset, re, im);
    for (j = 0; j < terms; j++) {
        phase(m, j, order[j] * theta + offset[j], &sn, &cs);
        w += re[j] * sn + im[j] * cs;
    }
    return w;
}

static double dw2_dtheta(const ModelInstance *m, double theta) {
    double a = R(m, w2_amplitude), mod = R(m, w2_modulation), n = R(m, w2_order);
    double pad = theta - R(m, w2_pad_angle), arg = n * theta + R(m, w2_phase);
    return a * (mod * cos(pad) * sin(arg) + (1.0 + mod * sin(pad)) * n * cos(arg));
}

static double valve_setpoint(const ModelInstance *m, double u) {
    double s = R(m, k_dc) * (u + R(m, w1));
    if (B(m, supply_limit) && s > R(m, p_supply)) s = R(m, p_supply);
    return s;
}

static double valve_damping(const ModelInstance *m, int falling) {
    return falling ? R(m, valve_zeta_fall) : R(m, valve_zeta);
}

/* With pressure_bounds, a pressure at its bound whose derivative points below it stays. */
static double bounded_rate(double p, double p_min, double rate) {
    return p <= p_min && rate < 0.0 ? 0.0 : rate;
}

static States linear_derivatives(ModelInstance *m, const States *x, double u, int falling) {
    States d;
    double k_pc = R(m, k_pc), k_po = R(m, k_po), target = valve_setpoint(m, u);
    double s = I(m, valve_order) == 2 ? x->vp : target;
    d.p_c = k_pc * (x->p_o + w2_at(m, x->theta) - x->p_c);
    d.p_o = k_po * (s - x->p_o) + k_pc * (x->p_c - x->p_o);
    d.theta = R(m, shaft_speed);
    if (I(m, valve_order) == 2) {
        double w = R(m, valve_omega);
        d.vp = x->vr;
        d.vr = w * w * (target - x->vp) - 2.0 * valve_damping(m, falling) * w * x->vr;
    } else {
        d.vp = 0.0;
        d.vr = 0.0;
    }
    return d;
}

static States derivatives(ModelInstance *m, const States *x, double u, int falling) {
    States d = linear_derivatives(m, x, u, falling);
    if (B(m, pressure_bounds)) {
        d.p_c = bounded_rate(x->p_c, R(m, p_c_min), d.p_c);
        d.p_o = bounded_rate(x->p_o, R(m, p_tank), d.p_o);
    }
    return d;
}

/* One classical Runge-Kutta step with the delayed command constant over it; with
 * pressure_bounds the pressures end at or above their bounds. */
static void rk4(ModelInstance *m, States *x, double h, double u, int falling) {
    States k1 = derivatives(m, x, u, falling), y = axpy(x, h / 2, &k1);
    States k2 = derivatives(m, &y, u, falling), k3, k4;
    y = axpy(x, h / 2, &k2);
    k3 = derivatives(m, &y, u, falling);
    y = axpy(x, h, &k3);
    k4 = derivatives(m, &y, u, falling);
    *x = rk4_sum(x, h, &k1, &k2, &k3, &k4);
    if (B(m, pressure_bounds)) {
        x->p_c = fmax(x->p_c, R(m, p_c_min));
        x->p_o = fmax(x->p_o, R(m, p_tank));
    }
}

/* ---------------------------------------------------------------- the exact step (valve_order 1) */

static void invalidate_exact(ExactCache *c) {
    int j;
    c->k_pc = c->k_po = c->tau = c->omega = NAN;
    for (j = 0; j < W2_TERMS; j++) c->arg[j] = NAN;
}

/* The modes of A = [[-k_pc, k_pc], [k_pc, -k_pc - k_po]]: a Jacobi rotation by
 * 0.5 atan2(2 k_pc, k_po) diagonalises it. Computed when k_pc or k_po changed. */
static void update_modes(ModelInstance *m) {
    ExactCache *c = &m->v.model.exact;
    double a = R(m, k_pc), b = R(m, k_po), p = -a, q = a, r = -a - b, rot, cr, sr;
    if (c->k_pc == a && c->k_po == b) return;
    rot = 0.5 * atan2(2.0 * a, b);
    cr = cos(rot);
    sr = sin(rot);
    c->v[0][0] = cr;
    c->v[1][0] = sr;
    c->v[0][1] = -sr;
    c->v[1][1] = cr;
    c->lam[0] = p * cr * cr + 2.0 * q * cr * sr + r * sr * sr;
    c->lam[1] = p * sr * sr - 2.0 * q * cr * sr + r * cr * cr;
    c->k_pc = a;
    c->k_po = b;
    c->tau = NAN;   /* the hold factors and */
    c->omega = NAN; /* the forced responses belong to the old modes */
}

/* exp(lam tau) and expm1(lam tau) / lam for a segment of length tau (4 exp per new tau). */
static void update_hold(ExactCache *c, double tau) {
    int k;
    if (c->tau == tau) return;
    for (k = 0; k < 2; k++) {
        c->e[k] = exp(c->lam[k] * tau);
        c->g[k] = expm1(c->lam[k] * tau) / c->lam[k];
    }
    c->tau = tau;
}

/* The particular solution of mode k for term j: Im(resp[j][k] exp(i phase_j)) with
 * resp = b_k amp_j / (i order_j omega - lam_k), b = V^T [k_pc, 0] (w2 acts on p_c). */
static void update_response(ModelInstance *m, double omega, const double order[], const double re[],
                            const double im[], int terms) {
    ExactCache *c = &m->v.model.exact;
    double a = R(m, w2_amplitude), mod = R(m, w2_modulation), n = R(m, w2_order);
    int j, k;
    if (c->omega == omega && c->a == a && c->mod == mod && c->order == n && c->terms == terms) return;
    for (j = 0; j < terms; j++) {
        double w = order[j] * omega;
        for (k = 0; k < 2; k++) {
            double lam = c->lam[k], b = c->v[0][k] * c->k_pc, den = lam * lam + w * w;
            c->resp_re[j][k] = b * (-re[j] * lam + im[j] * w) / den;
            c->resp_im[j][k] = b * (-re[j] * w - im[j] * lam) / den;
        }
    }
    c->omega = omega;
    c->a = a;
    c->mod = mod;
    c->order = n;
    c->terms = terms;
}

/* Advance [p_c, p_o, theta] by tau under the valve set point of command u, exactly:
 * per mode z_k(tau) = e_k z_k(0) + g_k f_k + zp_k(tau) - e_k zp_k(0). */
static void exact_segment(ModelInstance *m, States *x, double tau, double u) {
    ExactCache *c = &m->v.model.exact;
    double order[W2_TERMS], offset[W2_TERMS], re[W2_TERMS], im[W2_TERMS];
    double omega = R(m, shaft_speed), theta1 = x->theta + omega * tau, z[2], sp = valve_setpoint(m, u);
    int j, k, terms = w2_terms(m, order, offset, re, im);
    update_modes(m);
    update_hold(c, tau);
    update_response(m, omega, order, re, im, terms);
    for (k = 0; k < 2; k++) {
        double f = c->v[1][k] * c->k_po * sp; /* (V^T [0, k_po s])_k */
        z[k] = c->e[k] * (c->v[0][k] * x->p_c + c->v[1][k] * x->p_o) + c->g[k] * f;
    }
    for (j = 0; j < terms; j++) {
        double s0, c0, s1, c1;
        phase(m, j, order[j] * x->theta + offset[j], &s0, &c0);
        phase(m, j, order[j] * theta1 + offset[j], &s1, &c1);
        for (k = 0; k < 2; k++)
            z[k] += c->resp_re[j][k] * s1 + c->resp_im[j][k] * c1 -
                    c->e[k] * (c->resp_re[j][k] * s0 + c->resp_im[j][k] * c0);
    }
    x->p_c = c->v[0][0] * z[0] + c->v[0][1] * z[1];
    x->p_o = c->v[1][0] * z[0] + c->v[1][1] * z[1];
    x->theta = theta1;
}

static int below_bounds(ModelInstance *m, const States *x) {
    return B(m, pressure_bounds) && (x->p_c < R(m, p_c_min) || x->p_o < R(m, p_tank));
}

/* ---------------------------------------------------------------- model callbacks */

void model_reset(ModelInstance *m) {
    reset_history(m);
    invalidate_exact(&m->v.model.exact);
    RESET_COUNTERS(m);
}

#ifdef SMARTBRAKE_TEST_COUNTERS
void hydraulicbrake_test_counters(void *instance, long *segments, double *shortest);
void hydraulicbrake_test_counters(void *instance, long *segments, double *shortest) {
    const ModelInstance *m = instance;
    *segments = m->v.model.segments;
    *shortest = m->v.model.shortest;
}
#endif

fmi2Status model_initialize(ModelInstance *m) {
    if (I(m, valve_order) != 1 && I(m, valve_order) != 2) {
        fmu_log_error(m, "valve_order = %d must be 1 or 2", (int)I(m, valve_order));
        return fmi2Error;
    }
    if (B(m, pressure_bounds) && (R(m, p_c_start) < R(m, p_c_min) || R(m, p_o_start) < R(m, p_tank))) {
        fmu_log_error(m, "p_c_start = %g Pa or p_o_start = %g Pa is below its bound (p_c_min = %g Pa, "
                         "p_tank = %g Pa) with pressure_bounds", R(m, p_c_start), R(m, p_o_start),
                      R(m, p_c_min), R(m, p_tank));
        return fmi2Error;
    }
    reset_history(m);
    R(m, p_c) = R(m, p_c_start);
    R(m, p_o) = R(m, p_o_start);
    R(m, theta) = 0.0;
    R(m, valve_pressure) = valve_setpoint(m, 0.0); /* the valve starts at rest at its zero */
    R(m, valve_rate) = 0.0;
    record_command(m); /* u_v as set before initialisation: acts one dead time after the start */
    fmu_log_info(m, "initialized at t = %g s with u_v = %g V", m->v.time, R(m, u_v));
    return fmi2OK;
}

void model_update(ModelInstance *m) {
    States x = get_states(m);
    double u = delayed_command(m, m->v.time);
    /* Co-Simulation has no use for the derivatives: its step states skip them (the state
     * tells the interface under either FMI layer) */
    if (!(m->v.call_state & (ST_STEP_COMPLETE | ST_STEP_FAILED))) {
        States d = derivatives(m, &x, u, falling_at(m, m->v.time));
        put_derivatives(m, &d);
    }
    R(m, u_eff) = u;
    R(m, w2) = w2_at(m, x.theta);
    R(m, torque_gain) = 2.0 * I(m, calipers) * R(m, friction_coefficient) * R(m, piston_area) * R(m, effective_radius);
    R(m, brake_torque) = R(m, torque_gain) * x.p_c;
}

void model_inputs_changed(ModelInstance *m) {
    if (m->v.call_state & (ST_INSTANTIATED | ST_INIT)) {
        reset_history(m);
        return;
    }
    record_command(m);
}

void model_completed_step(ModelInstance *m) {
    prune(m, m->v.time);
}

/* No time events: a dead-time step is a jump in the derivative only (the states stay
 * continuous), which a variable-step integrator's error control resolves. Reporting it as
 * a time event lands events a rounding error away from output points, which importers
 * such as fmpy refuse ("tout too close to t0"). */
void model_event_update(ModelInstance *m, fmi2EventInfo *info) {
    (void)m;
    (void)info;
}

fmi2Status model_do_step(ModelInstance *m, double t, double h) {
    States x = get_states(m);
    double t_end = t + h, now = t;
    if (h / INTERNAL_STEP >= (double)INT_MAX) { /* the internal step count would overflow an int */
        fmu_log_error(m, "fmi2DoStep: communicationStepSize = %g s is too long (at most %g s)", h,
                      (double)INT_MAX * INTERNAL_STEP);
        return fmi2Error;
    }
    while (now < t_end) {
        /* up to the next instant at which a delayed command takes effect; one within a
         * rounding error of the step's start or end is that instant, not a new segment */
        double hi = t_end - SAME_INSTANT(t_end), seg_end = next_breakpoint(m, now + SAME_INSTANT(now), hi), len, mid;
        if (seg_end >= hi) seg_end = t_end;
        len = seg_end - now;
        mid = now + 0.5 * len;
        COUNT_SEGMENT(m, len);
        {
            double u = delayed_command(m, mid);
            int falling = falling_at(m, mid), n, j;
            States x0 = x;
            if (I(m, valve_order) == 1) {
                exact_segment(m, &x, len, u);
                if (!below_bounds(m, &x)) {
                    now = seg_end;
                    continue;
                }
                x = x0; /* a bound acts in this segment: integrate it */
            }
            n = (int)ceil(len / INTERNAL_STEP - 1e-9);
            if (n < 1) n = 1;
            for (j = 0; j < n; j++) rk4(m, &x, len / n, u, falling);
        }
        now = seg_end;
    }
    /* theta is not wrapped: sin(w2_order * theta) with a non-integer order would jump at
     * each wrap, and a double keeps 1e-9 rad resolution up to 10^7 rad (a day at 100 rad/s). */
    if (!isfinite(x.p_c) || !isfinite(x.p_o)) {
        fmu_log_error(m, "fmi2DoStep: the state is no longer finite at t = %g s", t_end);
        return fmi2Error;
    }
    put_states(m, &x);
    prune(m, t_end);
    return fmi2OK;
}

double model_partial(ModelInstance *m, unsigned unknown, unsigned known) {
    double k_pc = R(m, k_pc), k_po = R(m, k_po), w = R(m, valve_omega);
    int second = I(m, valve_order) == 2;
    if ((unknown == VR_der_p_c || unknown == VR_der_p_o) && B(m, pressure_bounds)) {
        /* a pressure held at its bound does not move whatever the others do */
        States x = get_states(m);
        double t = m->v.time;
        States d = linear_derivatives(m, &x, delayed_command(m, t), falling_at(m, t));
        if (unknown == VR_der_p_c && bounded_rate(x.p_c, R(m, p_c_min), d.p_c) != d.p_c) return 0.0;
        if (unknown == VR_der_p_o && bounded_rate(x.p_o, R(m, p_tank), d.p_o) != d.p_o) return 0.0;
    }
    switch (unknown) {
    case VR_der_p_c:
        if (known == VR_p_c) return -k_pc;
        if (known == VR_p_o) return k_pc;
        if (known == VR_theta) return k_pc * dw2_dtheta(m, R(m, theta));
        return 0.0;
    case VR_der_p_o:
        if (known == VR_p_c) return k_pc;
        if (known == VR_p_o) return -k_po - k_pc;
        if (known == VR_valve_pressure && second) return k_po;
        return 0.0;
    case VR_der_theta:
        return known == VR_shaft_speed ? 1.0 : 0.0;
    case VR_der_valve_pressure:
        return known == VR_valve_rate && second ? 1.0 : 0.0;
    case VR_der_valve_rate:
        if (!second) return 0.0;
        if (known == VR_valve_pressure) return -w * w;
        if (known == VR_valve_rate) return -2.0 * valve_damping(m, falling_at(m, m->v.time)) * w;
        return 0.0;
    case VR_p_c:
        return known == VR_p_c ? 1.0 : 0.0;
    case VR_p_o:
        return known == VR_p_o ? 1.0 : 0.0;
    case VR_brake_torque:
        return known == VR_p_c ? R(m, torque_gain) : 0.0;
    case VR_w2:
        return known == VR_theta ? dw2_dtheta(m, R(m, theta)) : 0.0;
    case VR_theta:
        return known == VR_theta ? 1.0 : 0.0;
    case VR_valve_pressure:
        return known == VR_valve_pressure ? 1.0 : 0.0;
    case VR_valve_rate:
        return known == VR_valve_rate ? 1.0 : 0.0;
    default:
        return 0.0;
    }
}
