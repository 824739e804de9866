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
 * A communication step of n * Ts runs n ticks on the inputs sampled at its start.
 * The same order of operations is controller.reference.ControllerReference. */
#include <math.h>
#include "fmi_layer.h"
#include "design_grid.h"

#define MPA 1e6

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
}

/* The w1 low-pass: cascaded second-order sections, Direct Form II transposed. */
static double filter_w1(ModelInstance *m, double x) {
    ModelState *s = &m->v.model;
    int k;
    for (k = 0; k < NSOS; k++) {
        const double *c = &m->v.r[VR_filter_sos + 6 * k];
        double b0 = c[0] / c[3], b1 = c[1] / c[3], b2 = c[2] / c[3], a1 = c[4] / c[3], a2 = c[5] / c[3];
        double y = b0 * x + s->z[k][0];
        s->z[k][0] = b1 * x - a1 * y + s->z[k][1];
        s->z[k][1] = b2 * x - a2 * y;
        x = y;
    }
    return x;
}

static void tick(ModelInstance *m) {
    ModelState *s = &m->v.model;
    double y[NY], x_bar[NXA], innov[NY], u, u_v, u_applied, u_est;
    int r, c;
    y[0] = R(m, p_c) / MPA;
    y[1] = R(m, p_o) / MPA;
    /* the arithmetic order is controller.reference's, so the two agree to the last bit */
    for (r = 0; r < NXA; r++) {
        double acc = 0.0;
        for (c = 0; c < NXA; c++) acc = acc + s->phi[r][c] * s->x_hat[c];
        x_bar[r] = acc + s->gamma[r] * s->u_prev;
    }
    for (r = 0; r < NY; r++) {
        double acc = 0.0;
        for (c = 0; c < NXA; c++) acc = acc + m->v.r[VR_H + r * NXA + c] * x_bar[c];
        innov[r] = y[r] - acc;
    }
    for (r = 0; r < NXA; r++) s->x_hat[r] = x_bar[r] + (s->lc[r][0] * innov[0] + s->lc[r][1] * innov[1]);
    R(m, w1_filtered) = filter_w1(m, s->x_hat[2]);
    if (I(m, mode) == 0) {
        u_v = R(m, u_v_open_loop);
        R(m, u_unsaturated) = u_v;
    } else {
        u = (R(m, N_bar) * (R(m, p_ref) / MPA) - (m->v.r[VR_K] * s->x_hat[0] + m->v.r[VR_K + 1] * s->x_hat[1])) -
            R(m, w1_filtered);
        R(m, u_unsaturated) = u + R(m, u_zero);
        u_v = clamp(u + R(m, u_zero), R(m, u_v_min), R(m, u_v_max));
    }
    R(m, u_v) = u_v;
    u_applied = u_v - R(m, u_zero); /* in mode 1 u_v >= u_v_min; the valve ignores u < 0 */
    if (I(m, mode) == 0 && u_applied < 0.0) u_applied = 0.0;
    u_est = u_applied;
    if (B(m, delay_estimator_input) && s->delay_ticks > 0) {
        u_est = s->u_hist[s->hist_pos];
        s->u_hist[s->hist_pos] = u_applied;
        s->hist_pos = (s->hist_pos + 1) % s->delay_ticks;
    }
    s->u_prev = u_est;
    s->ticks++;
}

/* ---------------------------------------------------------------- model callbacks */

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
    if (I(m, mode) == 2) {
        fmu_log_error(m, "mode 2 (w2 cancellation) is not available in this version of BrakeController");
        return fmi2Error;
    }
    delay = R(m, dead_time) / R(m, Ts);
    s->delay_ticks = (int)floor(delay + 0.5);
    if (B(m, delay_estimator_input) && s->delay_ticks > MAX_DELAY) {
        fmu_log_error(m, "dead_time / Ts = %d ticks exceeds the %d ticks the FMU can delay", s->delay_ticks, MAX_DELAY);
        return fmi2Error;
    }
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
    for (k = 0; k < MAX_DELAY; k++) s->u_hist[k] = 0.0;
    for (k = 0; k < NSOS; k++) s->z[k][0] = s->z[k][1] = 0.0;
    R(m, u_v) = I(m, mode) == 0 ? R(m, u_v_open_loop) : clamp(R(m, u_zero), R(m, u_v_min), R(m, u_v_max));
    R(m, u_unsaturated) = R(m, u_v);
    R(m, w1_filtered) = 0.0;
    publish(m);
    return fmi2OK;
}

void model_update(ModelInstance *m) {
    (void)m; /* outputs change only in ticks */
}

void model_inputs_changed(ModelInstance *m) {
    if (I(m, mode) == 2 && !(m->v.call_state & (ST_INSTANTIATED | ST_INIT))) {
        fmu_log_warning(m, "mode 2 (w2 cancellation) is not available; staying in mode 1");
        I(m, mode) = 1;
    }
}

fmi2Status model_do_step(ModelInstance *m, double t, double h) {
    double n_real = h / R(m, Ts);
    long n = (long)floor(n_real + 0.5), k;
    (void)t;
    if (n < 1 || fabs(n_real - (double)n) > 1e-6 * (n_real > 1.0 ? n_real : 1.0)) {
        fmu_log_error(m, "fmi2DoStep: communication step %g s is not a whole multiple of Ts = %g s", h, R(m, Ts));
        return fmi2Error;
    }
    for (k = 0; k < n; k++) tick(m);
    publish(m);
    return fmi2OK;
}

void model_event_update(ModelInstance *m, fmi2EventInfo *info) {
    (void)m;
    (void)info;
}

void model_completed_step(ModelInstance *m) {
    (void)m;
}

double model_partial(ModelInstance *m, unsigned unknown, unsigned known) {
    (void)m;
    (void)unknown;
    (void)known;
    return 0.0;
}
