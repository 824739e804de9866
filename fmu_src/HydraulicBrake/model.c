/* HydraulicBrake: proportional valve, hydraulic line and caliper of a wind-turbine disc
 * brake, with the brake-disc disturbance w2 (the reference paper, eqs. 1-6).
 *
 *   u      = max(clip(u_v, 0, 10) - u_zero, 0), delayed by the dead time
 *   dp_c   = k_pc (p_o + w2 - p_c)
 *   dp_o   = k_po (s - p_o) + k_pc (p_c - p_o),   s = min(k_dc (u + w1), p_supply)
 *   w2     = A (1 + m sin(theta - theta_pad0)) sin(n theta + phi),   dtheta = shaft_speed
 *
 * With valve_order = 2 the valve's regulated pressure s is the output of a second-order
 * lag (valve_omega, valve_zeta) of its set point instead of the set point itself; while the
 * command in effect is a fall, the damping is valve_zeta_fall (the paper's rig overshoots on
 * rising steps only, III.A and III.D).
 * Everything else is the shared FMI layer (fmi_layer.c). */
#include <limits.h>
#include <math.h>
#include "fmi_layer.h"


#define INTERNAL_STEP 1e-4 /* s, RK4 step of the Co-Simulation integrator */

/* Times closer than this count as the same instant: importers place time events on their own
 * grid (fmpy steps to 0.12 for an event at 0.1 + 0.02 = 0.12000000000000001), and a command
 * due a rounding error later must still take effect in that event. */
#define SAME_INSTANT(t) (1e-12 * (1.0 + fabs(t)))

/* ---------------------------------------------------------------- valve-input history */

static double valve_command(const ModelInstance *m) {
    double u = R(m, u_v);
    if (u < 0.0) u = 0.0;
    if (u > 10.0) u = 10.0;
    u -= R(m, u_zero);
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
static void prune(ModelInstance *m, double t) {
    ModelState *s = &m->v.model;
    int k;
    for (k = s->count - 1; k > 0; k--)
        if (entry(m, k)->eff <= t) break;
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

/* The command in effect at the valve at time t: the latest one whose dead time has passed. */
static double delayed_command(ModelInstance *m, double t) {
    int k;
    for (k = m->v.model.count - 1; k > 0; k--) {
        const HistoryEntry *e = entry(m, k);
        if (e->eff <= t + SAME_INSTANT(t)) return e->u;
    }
    return entry(m, 0)->u;
}

/* Whether the command in effect at time t fell relative to the one before it. */
static int falling_at(ModelInstance *m, double t) {
    int k;
    for (k = m->v.model.count - 1; k > 0; k--) {
        const HistoryEntry *e = entry(m, k);
        if (e->eff <= t) return e->falling;
    }
    return entry(m, 0)->falling;
}

static void reset_history(ModelInstance *m) {
    ModelState *s = &m->v.model;
    s->first = 0;
    s->count = 1;
    s->overflow_warned = 0;
    s->h[0].t = -HUGE_VAL;
    s->h[0].eff = -HUGE_VAL;
    s->h[0].u = valve_command(m);
    s->h[0].falling = 0;
}

/* ---------------------------------------------------------------- the equations */

typedef struct {
    double p_c, p_o, theta, vp, vr;
} States;

static double w2_at(const ModelInstance *m, double theta) {
    double a = R(m, w2_amplitude), mod = R(m, w2_modulation);
    if (a == 0.0) return 0.0;
    if (mod != 0.0) a *= 1.0 + mod * sin(theta - R(m, w2_pad_angle));
    return a * sin(R(m, w2_order) * theta + R(m, w2_phase));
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

static States derivatives(const ModelInstance *m, const States *x, double u, int falling) {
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

static States get_states(const ModelInstance *m) {
    States x;
    x.p_c = R(m, p_c);
    x.p_o = R(m, p_o);
    x.theta = R(m, theta);
    x.vp = R(m, valve_pressure);
    x.vr = R(m, valve_rate);
    return x;
}

static void put_states(ModelInstance *m, const States *x) {
    R(m, p_c) = x->p_c;
    R(m, p_o) = x->p_o;
    R(m, theta) = x->theta;
    R(m, valve_pressure) = x->vp;
    R(m, valve_rate) = x->vr;
}

static States axpy(const States *x, double h, const States *d) {
    States y;
    y.p_c = x->p_c + h * d->p_c;
    y.p_o = x->p_o + h * d->p_o;
    y.theta = x->theta + h * d->theta;
    y.vp = x->vp + h * d->vp;
    y.vr = x->vr + h * d->vr;
    return y;
}

/* One classical Runge-Kutta step with the delayed command constant over it. */
static void rk4(const ModelInstance *m, States *x, double h, double u, int falling) {
    States k1 = derivatives(m, x, u, falling), y = axpy(x, h / 2, &k1);
    States k2 = derivatives(m, &y, u, falling), k3, k4;
    y = axpy(x, h / 2, &k2);
    k3 = derivatives(m, &y, u, falling);
    y = axpy(x, h, &k3);
    k4 = derivatives(m, &y, u, falling);
    x->p_c += h / 6 * (k1.p_c + 2 * k2.p_c + 2 * k3.p_c + k4.p_c);
    x->p_o += h / 6 * (k1.p_o + 2 * k2.p_o + 2 * k3.p_o + k4.p_o);
    x->theta += h / 6 * (k1.theta + 2 * k2.theta + 2 * k3.theta + k4.theta);
    x->vp += h / 6 * (k1.vp + 2 * k2.vp + 2 * k3.vp + k4.vp);
    x->vr += h / 6 * (k1.vr + 2 * k2.vr + 2 * k3.vr + k4.vr);
}

/* ---------------------------------------------------------------- model callbacks */

void model_reset(ModelInstance *m) {
    reset_history(m);
}

fmi2Status model_initialize(ModelInstance *m) {
    double u;
    if (I(m, valve_order) != 1 && I(m, valve_order) != 2) {
        fmu_log_error(m, "valve_order = %d must be 1 or 2", (int)I(m, valve_order));
        return fmi2Error;
    }
    reset_history(m);
    u = valve_command(m);
    R(m, p_c) = R(m, p_c_start);
    R(m, p_o) = R(m, p_o_start);
    R(m, theta) = 0.0;
    R(m, valve_pressure) = valve_setpoint(m, u); /* the valve starts at rest */
    R(m, valve_rate) = 0.0;
    fmu_log_info(m, "initialized at t = %g s with u_v = %g V", m->v.time, R(m, u_v));
    return fmi2OK;
}

void model_update(ModelInstance *m) {
    States x = get_states(m), d;
    double u = delayed_command(m, m->v.time);
    d = derivatives(m, &x, u, falling_at(m, m->v.time));
    R(m, der_p_c) = d.p_c;
    R(m, der_p_o) = d.p_o;
    R(m, der_theta) = d.theta;
    R(m, der_valve_pressure) = d.vp;
    R(m, der_valve_rate) = d.vr;
    R(m, u_eff) = u;
    R(m, w2) = w2_at(m, x.theta);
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
        /* integrate up to the next instant at which a delayed command takes effect */
        double seg_end = t_end, len;
        int k, n, j;
        for (k = 1; k < m->v.model.count; k++) {
            double e = entry(m, k)->eff;
            if (e > now && e < seg_end) seg_end = e;
        }
        len = seg_end - now;
        n = (int)ceil(len / INTERNAL_STEP - 1e-9);
        if (n < 1) n = 1;
        {
            double u = delayed_command(m, now + 0.5 * len);
            int falling = falling_at(m, now + 0.5 * len);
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
