/* BrakeSupervisor: the brake-torque layer above the pressure loop of an emergency stop.
 * It turns the stop demand at trip_time into BrakeController's pressure reference:
 *
 *   full  (strategy 1): p_ref = p_max from the trip;
 *   soft  (strategy 2): a ramp to soft_first_stage p_max, a hold, a ramp to p_max;
 *   smart (strategy 3): the torque T, p_ref = T / torque_gain, with
 *       T = stop_torque rise(s) landing(w_g) - damping_gain (w_r - w_g / N)   while the disc turns,
 *       rise = (1 - cos(pi min(s / rise_time, 1))) / 2,  s = t - trip_time,
 *       landing = min(1, max(landing_floor, sqrt(|w_g| / landing_speed))),
 *       T = hold_torque - damping_gain w_r            from the first instant the disc is stuck
 *                                                      (disc_speed exactly 0) for settle_time,
 *       then a ramp over park_ramp from hold_torque to the full torque (parking).
 *     The shaped landing (a posicast of the torsional mode) comes between: from the instant
 *     the landing reaches its floor L = landing_floor stop_torque, the disc's deceleration a
 *     is measured, a = (w_landed - |w_g|) / (t - t_landed); once the floor has lasted
 *     2 shaper_half_period and |w_g| <= a (shaper_delay + shaper_ratio shaper_half_period),
 *     the torque steps to T = shaper_ratio L with no damping term (phase 4): the shaft,
 *     twisted by L, swings freely to the twist of (2 shaper_ratio - 1) L, zero for a ratio of
 *     1/2, in half a period, when the disc, braked at shaper_ratio a from shaper_delay later
 *     (the pressure loop's delay), stops.
 * The smart brake closes a slow loop on the torque it gets: the command is corrected by the
 * integral of (T - torque_gain p_c) / torque_feedback_time, frozen while p_ref is clipped.
 * p_ref is clipped to [0, p_max]. The output at the end of a step uses the inputs set before
 * it (the measurements of the last communication point); the state is the integral and the
 * instants of the floor, the shaping step and the stop. Everything else is the shared FMI
 * layer (fmi_layer.c). */
#include <math.h>
#include "fmi_layer.h"

#define PI 3.14159265358979323846
#define STRATEGY_FULL 1
#define STRATEGY_SOFT 2
#define STRATEGY_SMART 3

static double soft_pressure(const ModelInstance *m, double s) {
    double p = R(m, p_max), first = R(m, soft_first_stage), ramp1 = R(m, soft_first_ramp);
    if (s < ramp1) return p * first * s / ramp1;
    s -= ramp1 + R(m, soft_hold);
    if (s < 0.0) return p * first;
    s = first + (1.0 - first) * s / R(m, soft_second_ramp);
    return p * (s < 1.0 ? s : 1.0);
}

/* On the landing's floor: note when it began, and step down for the last half period once
 * the disc's speed is what the measured deceleration takes off in that time. */
static void landed(ModelInstance *m, double t, double w) {
    ModelState *st = &m->v.model;
    double half = R(m, shaper_half_period), a;
    if (!st->landed) {
        st->landed = 1;
        st->landed_at = t;
        st->landed_speed = w;
        return;
    }
    if (!(R(m, shaper_ratio) < 1.0) || t - st->landed_at < 2.0 * half) return;
    a = (st->landed_speed - w) / (t - st->landed_at);
    if (a > 0.0 && w <= a * (R(m, shaper_delay) + R(m, shaper_ratio) * half)) {
        st->shaping = 1;
        st->shaped_at = t;
        fmu_log_info(m, "t = %g s: disc at %g rad/s, decelerating at %g rad/s2: the last half period", t, w, a);
    }
}

static double smart_torque(ModelInstance *m, double t, double s) {
    ModelState *st = &m->v.model;
    double w_g = R(m, disc_speed), w_r = R(m, rotor_speed), d = R(m, damping_gain);
    double twist_rate = w_r - w_g / R(m, gear_ratio);
    if (!st->stopped && w_g == 0.0) { /* Drivetrain reports a stuck disc as exactly 0 */
        st->stopped = 1;
        st->stopped_at = t;
        fmu_log_info(m, "t = %g s: the disc is stuck, holding", t);
    }
    if (st->stopped) {
        double after = t - st->stopped_at, hold = R(m, hold_torque);
        if (after >= R(m, settle_time)) {
            double ramp = (after - R(m, settle_time)) / R(m, park_ramp);
            if (ramp > 1.0) ramp = 1.0;
            I(m, phase) = 3;
            return hold + ramp * (R(m, p_max) * R(m, torque_gain) - hold);
        }
        I(m, phase) = 2;
        return hold - d * twist_rate;
    } else {
        double x = s / R(m, rise_time), rise, landing = sqrt(fabs(w_g) / R(m, landing_speed));
        if (!st->shaping && x >= 1.0 && landing <= R(m, landing_floor)) landed(m, t, fabs(w_g));
        if (st->shaping) {
            I(m, phase) = 4;
            return R(m, shaper_ratio) * R(m, landing_floor) * R(m, stop_torque);
        }
        rise = 0.5 * (1.0 - cos(PI * (x < 1.0 ? x : 1.0)));
        if (landing < R(m, landing_floor)) landing = R(m, landing_floor);
        if (landing > 1.0) landing = 1.0;
        I(m, phase) = 1;
        return R(m, stop_torque) * rise * landing - d * twist_rate;
    }
}

/* The smart brake's pressure: the torque, corrected by the integral of its error against
 * the torque that p_c makes, over h since the last decision (0 at initialization). */
static double smart_pressure(ModelInstance *m, double t, double s, double h) {
    ModelState *st = &m->v.model;
    double gain = R(m, torque_gain), torque = smart_torque(m, t, s), p, ti = R(m, torque_feedback_time);
    p = (torque + st->integral) / gain;
    if (ti > 0.0 && h > 0.0 && I(m, phase) < 3 && p > 0.0 && p < R(m, p_max))
        st->integral += (torque - gain * R(m, p_c)) * h / ti;
    return p;
}

/* The outputs at time t from the inputs as they are, h after the last decision. */
static void decide(ModelInstance *m, double t, double h) {
    double s = t - R(m, trip_time), p = 0.0;
    if (s >= 0.0) {
        switch (I(m, strategy)) {
        case STRATEGY_FULL: p = R(m, p_max); I(m, phase) = 1; break;
        case STRATEGY_SOFT: p = soft_pressure(m, s); I(m, phase) = 1; break;
        default: p = smart_pressure(m, t, s, h); break;
        }
    } else {
        I(m, phase) = 0;
    }
    if (!(p > 0.0)) p = 0.0;
    if (p > R(m, p_max)) p = R(m, p_max);
    R(m, p_ref) = p;
    R(m, torque_command) = R(m, torque_gain) * p;
}

void model_reset(ModelInstance *m) {
    m->v.model.stopped = 0;
    m->v.model.stopped_at = 0.0;
    m->v.model.integral = 0.0;
    m->v.model.landed = 0;
    m->v.model.landed_at = 0.0;
    m->v.model.landed_speed = 0.0;
    m->v.model.shaping = 0;
    m->v.model.shaped_at = 0.0;
}

fmi2Status model_initialize(ModelInstance *m) {
    model_reset(m);
    decide(m, m->v.time, 0.0);
    fmu_log_info(m, "initialized at t = %g s, strategy %d, trip at %g s", m->v.time, (int)I(m, strategy),
                 R(m, trip_time));
    return fmi2OK;
}

void model_update(ModelInstance *m) {
    (void)m; /* outputs change only in steps */
}

void model_inputs_changed(ModelInstance *m) {
    (void)m;
}

fmi2Status model_do_step(ModelInstance *m, double t, double h) {
    decide(m, t + h, h);
    return fmi2OK;
}
