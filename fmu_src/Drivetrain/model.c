/* Drivetrain: the torsional two-mass drivetrain of a wind turbine with a friction brake on
 * the high-speed shaft (the reference paper, section I and fig. 1).
 *
 *   twist  = theta_r - theta_g / N,      T_lss = k twist + c d(twist)/dt
 *   J_r dw_r/dt = T_aero + K_s (w_r0 - w_r) - T_lss                 (rotor, low-speed shaft)
 *   J_g dw_g/dt = T_lss / N - T_gen - T_f                           (generator + disc, HSS)
 *
 * K_s = speed_hold_gain is a speed-controlled drive on the rotor side (the rig's servo motor
 * holding rotor_speed_start, w_r0, with T_aero its feed-forward); 0 for a turbine.
 * Friction is Coulomb friction with a static limit. Tb = max(brake_torque, 0) is the brake's
 * torque at the nominal friction coefficient; the coefficient scales with the disc
 * temperature and the slip speed, f = max(0, 1 + a_T (T - T_ref)) max(0, 1 + a_w |w_g|).
 *   slipping (dir = +-1):  T_f = dir Tb f
 *   stuck (dir = 0):       w_g = 0 and T_f = T_lss / N - T_gen (the holding torque), as long
 *                          as |T_f| <= static_friction_ratio Tb f(T, 0)
 * The disc sticks when its speed crosses zero and the holding torque is within the static
 * limit; it breaks loose when the holding torque leaves it. Model Exchange reports both as
 * state events through two event indicators and switches in event mode; Co-Simulation
 * locates them inside its RK4 step by bisection and switches there.
 *
 *   dE_disc/dt = T_f w_g (slipping, 0 stuck),  dE_damp/dt = c (d twist/dt)^2
 *   C dT/dt = dE_disc/dt - G (T - T_amb)
 * Everything else is the shared FMI layer (fmi_layer.c). */
#include <limits.h>
#include <math.h>
#include "fmi_layer.h"

/* Stick/slip events one internal step may hold before the step is refused (chattering). */
#define MAX_EVENTS_PER_STEP 16
/* Bisection halvings that locate an event inside an internal step (2^-60 of the step). */
#define BISECTIONS 60

/* ---------------------------------------------------------------- the equations */

#define MODEL_STATES(X)                                                                             \
    X(th_r, rotor_angle) X(w_r, rotor_speed) X(th_g, disc_angle) X(w_g, disc_speed) X(e_disc, disc_energy) \
    X(e_damp, damping_energy) X(temp, disc_temperature)
#include "fmu_states.h"

/* Everything that follows from the states, the inputs and the friction state. */
typedef struct {
    double twist, twist_rate, t_lss;
    double t_hold;   /* the friction torque that holds the disc: T_lss / N - T_gen */
    double g, h, f;  /* friction factors: temperature, slip speed, both */
    double t_static; /* the static limit, static_friction_ratio Tb g */
    double t_f, power;
} Point;

static double applied_brake(const ModelInstance *m) {
    double tb = R(m, brake_torque);
    return tb > 0.0 ? tb : 0.0;
}

static double temperature_factor(const ModelInstance *m, double temp) {
    double g = 1.0 + R(m, mu_temperature_coefficient) * (temp - R(m, reference_temperature));
    return g > 0.0 ? g : 0.0;
}

static double speed_factor(const ModelInstance *m, double w) {
    double h = 1.0 + R(m, mu_speed_coefficient) * fabs(w);
    return h > 0.0 ? h : 0.0;
}

static Point evaluate(const ModelInstance *m, const States *x, int dir) {
    Point p;
    double n = R(m, gear_ratio), tb = applied_brake(m);
    p.twist = x->th_r - x->th_g / n;
    p.twist_rate = x->w_r - x->w_g / n;
    p.t_lss = R(m, lss_stiffness) * p.twist + R(m, lss_damping) * p.twist_rate;
    p.t_hold = p.t_lss / n - R(m, generator_torque);
    p.g = temperature_factor(m, x->temp);
    p.h = speed_factor(m, x->w_g);
    p.f = p.g * p.h;
    p.t_static = R(m, static_friction_ratio) * tb * p.g;
    if (dir != 0) {
        p.t_f = dir * tb * p.f;
        p.power = p.t_f * x->w_g;
    } else {
        p.t_f = p.t_hold;
        p.power = 0.0;
    }
    return p;
}

static States derivatives(const ModelInstance *m, const States *x, int dir) {
    States d;
    Point p = evaluate(m, x, dir);
    d.th_r = x->w_r;
    d.w_r = (R(m, aero_torque) + R(m, speed_hold_gain) * (R(m, rotor_speed_start) - x->w_r) - p.t_lss) /
            R(m, rotor_inertia);
    d.th_g = x->w_g;
    d.w_g = dir != 0 ? (p.t_hold - p.t_f) / R(m, hss_inertia) : 0.0;
    d.e_disc = p.power;
    d.e_damp = R(m, lss_damping) * p.twist_rate * p.twist_rate;
    d.temp = (p.power - R(m, disc_cooling) * (x->temp - R(m, ambient_temperature))) / R(m, disc_heat_capacity);
    return d;
}

/* The event indicators of the friction state: non-negative while it holds. */
static void indicators(const ModelInstance *m, const States *x, int dir, double z[2]) {
    if (dir != 0) {
        z[0] = dir * x->w_g;
        z[1] = 1.0;
    } else {
        Point p = evaluate(m, x, 0);
        z[0] = p.t_static - p.t_hold;
        z[1] = p.t_static + p.t_hold;
    }
}

/* Whether an indicator that was non-negative at a has become negative at b. */
static int crossed(const ModelInstance *m, const States *a, const States *b, int dir) {
    double za[2], zb[2];
    indicators(m, a, dir, za);
    indicators(m, b, dir, zb);
    return (za[0] >= 0.0 && zb[0] < 0.0) || (za[1] >= 0.0 && zb[1] < 0.0);
}

static int sign_of(double v) {
    return v > 0.0 ? 1 : (v < 0.0 ? -1 : 0);
}

/* Settle the friction state at the current point: a disc slipping through zero speed stops
 * (its speed set to exactly zero) and then either sticks or slips on in the direction of
 * the holding torque; a stuck disc whose holding torque exceeds the static limit breaks
 * loose. Returns whether the states changed. */
static int settle(ModelInstance *m, States *x) {
    int dir = m->v.model.dir, before = dir, changed = 0;
    if (dir != 0 && dir * x->w_g <= 0.0) {
        changed = x->w_g != 0.0;
        x->w_g = 0.0;
        dir = 0;
    }
    if (dir == 0) {
        Point p = evaluate(m, x, 0);
        if (fabs(p.t_hold) > p.t_static) dir = sign_of(p.t_hold);
    }
    if (dir != before) {
        m->v.model.events++;
        fmu_log_info(m, "t = %.9g s: disc %s", m->v.time,
                     dir == 0 ? "sticks" : (before == 0 ? "breaks loose" : "reverses"));
    }
    m->v.model.dir = dir;
    return changed;
}

/* One classical Runge-Kutta step with the friction state constant over it. */
static States rk4(const ModelInstance *m, const States *x, double h, int dir) {
    States k1 = derivatives(m, x, dir), y = axpy(x, h / 2, &k1);
    States k2 = derivatives(m, &y, dir), k3, k4;
    y = axpy(x, h / 2, &k2);
    k3 = derivatives(m, &y, dir);
    y = axpy(x, h, &k3);
    k4 = derivatives(m, &y, dir);
    return rk4_sum(x, h, &k1, &k2, &k3, &k4);
}

/* Advance x by len through every stick/slip event inside: an RK4 step to the end, and when
 * an indicator crosses zero, bisection on the step length to the crossing, the switch
 * there, and on with the rest. Returns 0 when the events do not end (chattering). */
static int advance(ModelInstance *m, States *x, double len) {
    int events = 0;
    while (len > 0.0) {
        int dir = m->v.model.dir, k;
        States end = rk4(m, x, len, dir);
        double lo = 0.0, hi = 1.0;
        if (!crossed(m, x, &end, dir)) {
            *x = end;
            return 1;
        }
        if (++events > MAX_EVENTS_PER_STEP) return 0;
        for (k = 0; k < BISECTIONS; k++) {
            double mid = 0.5 * (lo + hi);
            States y = rk4(m, x, mid * len, dir);
            if (crossed(m, x, &y, dir)) hi = mid;
            else lo = mid;
        }
        *x = rk4(m, x, hi * len, dir);
        settle(m, x);
        len -= hi * len;
    }
    return 1;
}

/* ---------------------------------------------------------------- model callbacks */

void model_reset(ModelInstance *m) {
    m->v.model.dir = 0;
    m->v.model.events = 0;
}

static void publish(ModelInstance *m) {
    I(m, slip_state) = m->v.model.dir;
    I(m, stick_slip_events) = m->v.model.events;
}

fmi2Status model_initialize(ModelInstance *m) {
    States x;
    double n = R(m, gear_ratio), jr = R(m, rotor_inertia), jg = R(m, hss_inertia) * n * n;
    x.w_r = R(m, rotor_speed_start);
    x.w_g = n * x.w_r;
    x.th_g = 0.0;
    x.th_r = 0.0;
    x.e_disc = 0.0;
    x.e_damp = 0.0;
    x.temp = R(m, ambient_temperature);
    m->v.model.dir = sign_of(x.w_g);
    m->v.model.events = 0;
    if (B(m, start_in_equilibrium) && R(m, lss_stiffness) > 0.0) {
        /* both inertias accelerate alike: J_r a = T_aero - T_lss, J_g N a = T_lss / N - T_gen - T_f */
        Point p = evaluate(m, &x, m->v.model.dir);
        double t_hss = R(m, generator_torque) + (m->v.model.dir != 0 ? p.t_f : 0.0);
        double t_lss = (jg * R(m, aero_torque) + jr * n * t_hss) / (jr + jg);
        x.th_r = t_lss / R(m, lss_stiffness);
    }
    settle(m, &x);
    m->v.model.events = 0;
    put_states(m, &x);
    publish(m);
    fmu_log_info(m, "initialized at t = %g s, rotor speed %g rad/s, disc %s", m->v.time, x.w_r,
                 m->v.model.dir == 0 ? "stuck" : "slipping");
    return fmi2OK;
}

void model_update(ModelInstance *m) {
    States x = get_states(m), d;
    int dir = m->v.model.dir;
    Point p = evaluate(m, &x, dir);
    d = derivatives(m, &x, dir);
    put_derivatives(m, &d);
    R(m, lss_torque) = p.t_lss;
    R(m, shaft_twist) = p.twist;
    R(m, friction_torque) = p.t_f;
    R(m, disc_power) = p.power;
    R(m, friction_factor) = p.f;
    publish(m);
}

/* A new input may break a stuck disc loose at once: settle between steps (CS) and in event
 * mode (ME); in continuous-time mode the event indicators report it instead. */
void model_inputs_changed(ModelInstance *m) {
    if (m->v.call_state & (ST_STEP_COMPLETE | ST_EVENT)) {
        States x = get_states(m);
        if (settle(m, &x)) put_states(m, &x);
        publish(m);
    }
}

void model_completed_step(ModelInstance *m) {
    (void)m;
}

void model_event_indicators(ModelInstance *m, double z[]) {
    States x = get_states(m);
    indicators(m, &x, m->v.model.dir, z);
}

void model_event_update(ModelInstance *m, fmi2EventInfo *info) {
    States x = get_states(m);
    if (settle(m, &x)) {
        put_states(m, &x);
        info->valuesOfContinuousStatesChanged = fmi2True;
    }
    publish(m);
}

fmi2Status model_do_step(ModelInstance *m, double t, double h) {
    States x = get_states(m);
    double steps = ceil(h / R(m, internal_step) - 1e-9), len;
    int n, j;
    if (steps >= (double)INT_MAX) { /* the internal step count would overflow an int */
        fmu_log_error(m, "fmi2DoStep: communicationStepSize = %g s is too long (at most %g s)", h,
                      (double)INT_MAX * R(m, internal_step));
        return fmi2Error;
    }
    n = steps < 1.0 ? 1 : (int)steps;
    len = h / n;
    settle(m, &x); /* the inputs may have changed since the last step */
    for (j = 0; j < n; j++) {
        if (!advance(m, &x, len)) {
            fmu_log_error(m, "fmi2DoStep: more than %d stick/slip events in one internal step at t = %g s",
                          MAX_EVENTS_PER_STEP, t + j * len);
            return fmi2Error;
        }
    }
    if (!isfinite(x.th_r) || !isfinite(x.w_r) || !isfinite(x.th_g) || !isfinite(x.w_g) ||
        !isfinite(x.e_disc) || !isfinite(x.e_damp) || !isfinite(x.temp)) {
        fmu_log_error(m, "fmi2DoStep: the state is no longer finite at t = %g s", t + h);
        return fmi2Error;
    }
    put_states(m, &x);
    publish(m);
    return fmi2OK;
}

/* ---------------------------------------------------------------- partial derivatives */

/* d(twist)/d(known) and d(twist rate)/d(known). */
static double d_twist(const ModelInstance *m, unsigned known) {
    if (known == VR_rotor_angle) return 1.0;
    if (known == VR_disc_angle) return -1.0 / R(m, gear_ratio);
    return 0.0;
}

static double d_twist_rate(const ModelInstance *m, unsigned known) {
    if (known == VR_rotor_speed) return 1.0;
    if (known == VR_disc_speed) return -1.0 / R(m, gear_ratio);
    return 0.0;
}

static double d_lss(const ModelInstance *m, unsigned known) {
    return R(m, lss_stiffness) * d_twist(m, known) + R(m, lss_damping) * d_twist_rate(m, known);
}

static double d_hold(const ModelInstance *m, unsigned known) {
    return d_lss(m, known) / R(m, gear_ratio) - (known == VR_generator_torque ? 1.0 : 0.0);
}

/* d(T_f)/d(known) while slipping. */
static double d_kinetic(const ModelInstance *m, const Point *p, int dir, unsigned known) {
    double tb = applied_brake(m), w = R(m, disc_speed);
    if (known == VR_brake_torque) return R(m, brake_torque) > 0.0 ? dir * p->f : 0.0;
    if (known == VR_disc_temperature)
        return p->g > 0.0 ? dir * tb * p->h * R(m, mu_temperature_coefficient) : 0.0;
    if (known == VR_disc_speed)
        return p->h > 0.0 ? dir * tb * p->g * R(m, mu_speed_coefficient) * sign_of(w) : 0.0;
    return 0.0;
}

static double d_friction(const ModelInstance *m, const Point *p, int dir, unsigned known) {
    return dir != 0 ? d_kinetic(m, p, dir, known) : d_hold(m, known);
}

static double d_power(const ModelInstance *m, const Point *p, int dir, unsigned known) {
    double w = R(m, disc_speed);
    if (dir == 0) return 0.0;
    return d_kinetic(m, p, dir, known) * w + (known == VR_disc_speed ? p->t_f : 0.0);
}

double model_partial(ModelInstance *m, unsigned unknown, unsigned known) {
    States x = get_states(m);
    int dir = m->v.model.dir;
    Point p = evaluate(m, &x, dir);
    switch (unknown) {
    case VR_der_rotor_angle:
        return known == VR_rotor_speed ? 1.0 : 0.0;
    case VR_der_rotor_speed:
        return ((known == VR_aero_torque ? 1.0 : 0.0) - (known == VR_rotor_speed ? R(m, speed_hold_gain) : 0.0) -
                d_lss(m, known)) / R(m, rotor_inertia);
    case VR_der_disc_angle:
        return known == VR_disc_speed ? 1.0 : 0.0;
    case VR_der_disc_speed:
        if (dir == 0) return 0.0;
        return (d_hold(m, known) - d_kinetic(m, &p, dir, known)) / R(m, hss_inertia);
    case VR_der_disc_energy:
    case VR_disc_power:
        return d_power(m, &p, dir, known);
    case VR_der_damping_energy:
        return 2.0 * R(m, lss_damping) * p.twist_rate * d_twist_rate(m, known);
    case VR_der_disc_temperature:
        return (d_power(m, &p, dir, known) - (known == VR_disc_temperature ? R(m, disc_cooling) : 0.0)) /
               R(m, disc_heat_capacity);
    case VR_lss_torque:
        return d_lss(m, known);
    case VR_shaft_twist:
        return d_twist(m, known);
    case VR_friction_torque:
        return d_friction(m, &p, dir, known);
    case VR_rotor_angle:
    case VR_rotor_speed:
    case VR_disc_angle:
    case VR_disc_speed:
    case VR_disc_energy:
    case VR_damping_energy:
    case VR_disc_temperature:
        return known == unknown ? 1.0 : 0.0;
    default:
        return 0.0;
    }
}
