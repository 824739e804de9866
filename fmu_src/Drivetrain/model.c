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
 * state events through two event indicators and switches in event mode. Co-Simulation
 * steps exactly where the model is linear (a constant friction coefficient: exact_advance,
 * below), locating the events on the exact solution; with a friction coefficient that depends
 * on temperature or slip speed it integrates by RK4 at internal_step and locates the events by
 * bisection.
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

/* ---------------------------------------------------------------- the exact step (Co-Simulation) */

/* With a constant friction coefficient (mu_temperature_coefficient and mu_speed_coefficient 0)
 * the drivetrain between two stick/slip events is linear with the inputs held over the step:
 * z = [theta_r, w_r, theta_g, w_g, q, a_r, a_g], dz/dt = A z with the input accelerations
 *   a_r = (T_aero + K_s w_r0) / J_r,  a_g = (T_gen + dir Tb) / J_g
 * as constant states, and q' = w_g - lambda q (lambda = G / C), q(0) = 0, so that
 *   T(tau)      = T_amb + (T(0) - T_amb) exp(-lambda tau) + dir Tb q(tau) / C
 *   E_disc(tau) = E_disc(0) + dir Tb (theta_g(tau) - theta_g(0))
 *   E_damp(tau) = E_damp(0) + c z(0)^T Q(tau) z(0),  Q = int_0^tau exp(A^T s) v v^T exp(A s) ds
 * with v the twist rate's row. A stuck disc has no w_g row (w_g = 0). exp(A tau) and Q come
 * from one exponential of the block matrix [[-A^T, v v^T], [0, A]] (Van Loan 1978), by
 * scaling and squaring with the (6, 6) Pade approximant (Moler and Van Loan), computed once per
 * parameter set, friction state and length (DtHold). The event indicators are affine in the
 * state: they are watched on the internal_step grid, and a crossing is located by regula falsi
 * (Illinois) on the exact solution. */

#define MAXN (2 * DT_DIM)
#define PADE_Q 6

typedef struct {
    double a[MAXN][MAXN];
} Mat;

enum { ZTR, ZWR, ZTG, ZWG, ZQ, ZAR, ZAG };

/* Whether this parameter set takes the exact path. */
static int exact_path(const ModelInstance *m) {
#ifdef SMARTBRAKE_DRIVETRAIN_RK4
    (void)m;
    return 0; /* the benchmark's reference build: RK4 with bisection everywhere */
#else
    return R(m, mu_temperature_coefficient) == 0.0 && R(m, mu_speed_coefficient) == 0.0;
#endif
}

static void mat_mul(int n, const Mat *a, const Mat *b, Mat *c) {
    int i, j, k;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            double s = 0.0;
            for (k = 0; k < n; k++) s += a->a[i][k] * b->a[k][j];
            c->a[i][j] = s;
        }
}

/* Solve d x = b for x in place of b (n right-hand sides), partial pivoting; d is destroyed.
 * Returns 0 for a singular d. */
static int solve(int n, Mat *d, Mat *b) {
    int i, j, k;
    for (k = 0; k < n; k++) {
        int p = k;
        for (i = k + 1; i < n; i++)
            if (fabs(d->a[i][k]) > fabs(d->a[p][k])) p = i;
        if (d->a[p][k] == 0.0) return 0;
        if (p != k)
            for (j = 0; j < n; j++) {
                double t = d->a[k][j];
                d->a[k][j] = d->a[p][j];
                d->a[p][j] = t;
                t = b->a[k][j];
                b->a[k][j] = b->a[p][j];
                b->a[p][j] = t;
            }
        for (i = k + 1; i < n; i++) {
            double f = d->a[i][k] / d->a[k][k];
            if (f == 0.0) continue;
            for (j = k; j < n; j++) d->a[i][j] -= f * d->a[k][j];
            for (j = 0; j < n; j++) b->a[i][j] -= f * b->a[k][j];
        }
    }
    for (k = n - 1; k >= 0; k--)
        for (j = 0; j < n; j++) {
            double s = b->a[k][j];
            for (i = k + 1; i < n; i++) s -= d->a[k][i] * b->a[i][j];
            b->a[k][j] = s / d->a[k][k];
        }
    return 1;
}

/* Balance b in place by a diagonal similarity of powers of 2, d^-1 b d (exact in floating
 * point; the EISPACK balanc iteration, no permutations): the drivetrain's entries span
 * k / J down to 1, and balanced its norm, and with it the squarings, is far smaller. */
static void balance(int n, Mat *b, double d[MAXN]) {
    int i, j, converged = 0;
    for (i = 0; i < n; i++) d[i] = 1.0;
    while (!converged) {
        converged = 1;
        for (i = 0; i < n; i++) {
            double c = 0.0, r = 0.0, f = 1.0, g, sum;
            for (j = 0; j < n; j++)
                if (j != i) {
                    c += fabs(b->a[j][i]);
                    r += fabs(b->a[i][j]);
                }
            if (c == 0.0 || r == 0.0) continue;
            sum = c + r;
            for (g = r / 2.0; c < g; c *= 4.0) f *= 2.0;
            for (g = r * 2.0; c >= g; c /= 4.0) f /= 2.0;
            if ((c + r) / f < 0.95 * sum) {
                converged = 0;
                d[i] *= f;
                for (j = 0; j < n; j++) {
                    b->a[i][j] /= f;
                    b->a[j][i] *= f;
                }
            }
        }
    }
}

/* out = exp(a tau): balanced, scaled to a 1-norm of at most 1/2, where the (6, 6) Pade
 * approximant's relative error is below 2e-17, then squared back. Returns 0 when a tau is
 * not finite. */
static int expm(int n, const Mat *a, double tau, Mat *out) {
    Mat b, p, num, den;
    double norm = 0.0, c = 1.0, scale, d[MAXN];
    int i, j, k, s = 0;
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            b.a[i][j] = a->a[i][j] * tau;
            if (!isfinite(b.a[i][j])) return 0;
        }
    balance(n, &b, d);
    for (j = 0; j < n; j++) {
        double col = 0.0;
        for (i = 0; i < n; i++) col += fabs(b.a[i][j]);
        if (col > norm) norm = col;
    }
    if (!isfinite(norm)) return 0;
    if (norm > 0.5) {
        frexp(norm, &s); /* norm < 2^s */
        s += 1;
    }
    scale = ldexp(1.0, -s);
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            b.a[i][j] *= scale;
            p.a[i][j] = i == j ? 1.0 : 0.0;
            num.a[i][j] = p.a[i][j];
            den.a[i][j] = p.a[i][j];
        }
    for (k = 1; k <= PADE_Q; k++) {
        Mat next;
        c *= (double)(PADE_Q - k + 1) / (double)(k * (2 * PADE_Q - k + 1));
        mat_mul(n, &p, &b, &next);
        p = next;
        for (i = 0; i < n; i++)
            for (j = 0; j < n; j++) {
                num.a[i][j] += c * p.a[i][j];
                den.a[i][j] += (k % 2 ? -c : c) * p.a[i][j];
            }
    }
    if (!solve(n, &den, &num)) return 0;
    for (k = 0; k < s; k++) {
        mat_mul(n, &num, &num, &p);
        num = p;
    }
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) out->a[i][j] = num.a[i][j] * d[i] / d[j];
    return 1;
}

static double decay_rate(const ModelInstance *m) {
    return R(m, disc_cooling) / R(m, disc_heat_capacity);
}

/* A of z for a slipping (slipping = 1) or stuck disc. */
static void system_matrix(const ModelInstance *m, int slipping, Mat *a) {
    double jr = R(m, rotor_inertia), jg = R(m, hss_inertia), n = R(m, gear_ratio);
    double k = R(m, lss_stiffness), c = R(m, lss_damping);
    int i, j;
    for (i = 0; i < MAXN; i++)
        for (j = 0; j < MAXN; j++) a->a[i][j] = 0.0;
    a->a[ZTR][ZWR] = 1.0;
    a->a[ZWR][ZTR] = -k / jr;
    a->a[ZWR][ZWR] = -(R(m, speed_hold_gain) + c) / jr;
    a->a[ZWR][ZTG] = k / (n * jr);
    a->a[ZWR][ZWG] = c / (n * jr);
    a->a[ZWR][ZAR] = 1.0;
    if (slipping) {
        a->a[ZTG][ZWG] = 1.0;
        a->a[ZWG][ZTR] = k / (n * jg);
        a->a[ZWG][ZWR] = c / (n * jg);
        a->a[ZWG][ZTG] = -k / (n * n * jg);
        a->a[ZWG][ZWG] = -c / (n * n * jg);
        a->a[ZWG][ZAG] = -1.0;
        a->a[ZQ][ZWG] = 1.0;
    }
    a->a[ZQ][ZQ] = -decay_rate(m);
}

static void hold_key(const ModelInstance *m, double tau, double key[DT_KEY]) {
    key[0] = R(m, rotor_inertia);
    key[1] = R(m, hss_inertia);
    key[2] = R(m, gear_ratio);
    key[3] = R(m, lss_stiffness);
    key[4] = R(m, lss_damping);
    key[5] = R(m, speed_hold_gain);
    key[6] = R(m, disc_cooling);
    key[7] = R(m, disc_heat_capacity);
    key[8] = tau;
}

static void invalidate_hold(DtHold *h) {
    int k;
    for (k = 0; k < DT_KEY; k++) h->key[k] = NAN;
    h->grid = -1;
}

/* The row of the quantity the indicators watch: w_g slipping, T_lss / N stuck. */
static void watched_row(const ModelInstance *m, int slipping, double w[DT_DIM]) {
    double n = R(m, gear_ratio), k = R(m, lss_stiffness), c = R(m, lss_damping);
    int j;
    for (j = 0; j < DT_DIM; j++) w[j] = 0.0;
    if (slipping) {
        w[ZWG] = 1.0;
        return;
    }
    w[ZTR] = k / n;
    w[ZTG] = -k / (n * n);
    w[ZWR] = c / n;
    w[ZWG] = -c / (n * n);
}

/* Fill h for a length tau from the block exponential [[-A^T, v v^T], [0, A]] tau, and the
 * watched rows at grid interior points (from exp(A tau / (grid + 1)) and its powers).
 * Returns 0 when an exponential cannot be computed (parameters that are not finite). */
static int compute_hold(const ModelInstance *m, int slipping, double tau, int grid, DtHold *h) {
    Mat a, big, f;
    double v[DT_DIM] = {0.0};
    int i, j, k;
    system_matrix(m, slipping, &a);
    v[ZWR] = 1.0;
    v[ZWG] = -1.0 / R(m, gear_ratio);
    for (i = 0; i < MAXN; i++)
        for (j = 0; j < MAXN; j++) big.a[i][j] = 0.0;
    for (i = 0; i < DT_DIM; i++)
        for (j = 0; j < DT_DIM; j++) {
            big.a[i][j] = -a.a[j][i];
            big.a[i][DT_DIM + j] = v[i] * v[j];
            big.a[DT_DIM + i][DT_DIM + j] = a.a[i][j];
        }
    if (!expm(MAXN, &big, tau, &f)) return 0;
    for (i = 0; i < DT_DIM; i++)
        for (j = 0; j < DT_DIM; j++) {
            double s = 0.0;
            h->e[i][j] = f.a[DT_DIM + i][DT_DIM + j];
            for (k = 0; k < DT_DIM; k++) s += f.a[DT_DIM + k][DT_DIM + i] * f.a[k][DT_DIM + j];
            h->q[i][j] = s;
        }
    h->decay = exp(-decay_rate(m) * tau);
    h->grid = grid;
    if (grid > 0) {
        Mat g;
        double w[DT_DIM];
        if (!expm(DT_DIM, &a, tau / (grid + 1), &g)) return 0;
        watched_row(m, slipping, w);
        for (k = 0; k < grid; k++)
            for (j = 0; j < DT_DIM; j++) {
                double s = 0.0;
                for (i = 0; i < DT_DIM; i++) s += (k == 0 ? w[i] : h->rows[k - 1][i]) * g.a[i][j];
                h->rows[k][j] = s;
            }
    }
    hold_key(m, tau, h->key);
    return 1;
}

/* The cached hold for tau and grid, computed first when the parameters, tau or grid changed. */
static const DtHold *hold_for(ModelInstance *m, int slipping, double tau, int grid) {
    DtHold *slot = &m->v.model.piece[slipping];
    double key[DT_KEY];
    int k;
    hold_key(m, tau, key);
    for (k = 0; k < DT_KEY; k++)
        if (!(slot->key[k] == key[k])) break;
    if (k == DT_KEY && slot->grid == grid) return slot;
    if (!compute_hold(m, slipping, tau, grid, slot)) {
        invalidate_hold(slot);
        return NULL;
    }
    return slot;
}

static void augment(const ModelInstance *m, const States *x, int dir, double z[DT_DIM]) {
    z[ZTR] = x->th_r;
    z[ZWR] = x->w_r;
    z[ZTG] = x->th_g;
    z[ZWG] = x->w_g;
    z[ZQ] = 0.0;
    z[ZAR] = (R(m, aero_torque) + R(m, speed_hold_gain) * R(m, rotor_speed_start)) / R(m, rotor_inertia);
    z[ZAG] = dir != 0 ? (R(m, generator_torque) + dir * applied_brake(m)) / R(m, hss_inertia) : 0.0;
}

static double row_times(const double row[DT_DIM], const double z[DT_DIM]) {
    double s = 0.0;
    int j;
    for (j = 0; j < DT_DIM; j++) s += row[j] * z[j];
    return s;
}

/* The mechanical states after e (energies and temperature kept from x0); a stuck disc stays
 * exactly at rest. */
static States mechanical(const DtHold *h, const double z[DT_DIM], const States *x0, int dir) {
    States x = *x0;
    x.th_r = row_times(h->e[ZTR], z);
    x.w_r = row_times(h->e[ZWR], z);
    x.th_g = row_times(h->e[ZTG], z);
    x.w_g = dir != 0 ? row_times(h->e[ZWG], z) : 0.0;
    return x;
}

/* Every state at the end of a hold from x0 (z its augmented state). */
static States exact_state(const ModelInstance *m, const DtHold *h, const double z[DT_DIM], const States *x0,
                          int dir) {
    States x = mechanical(h, z, x0, dir);
    double u_f = dir * applied_brake(m), qz = 0.0, amb = R(m, ambient_temperature);
    int i;
    for (i = 0; i < DT_DIM; i++) qz += z[i] * row_times(h->q[i], z);
    x.e_disc = x0->e_disc + u_f * (x.th_g - x0->th_g);
    x.e_damp = x0->e_damp + R(m, lss_damping) * qz;
    x.temp = amb + (x0->temp - amb) * h->decay + u_f * row_times(h->e[ZQ], z) / R(m, disc_heat_capacity);
    return x;
}

/* The lower event indicator (indicators() for a constant friction coefficient) from the
 * watched quantity; slipping, without the constant second indicator. */
static double indicator_of(const ModelInstance *m, double watched, int dir) {
    if (dir != 0) return dir * watched;
    return R(m, static_friction_ratio) * applied_brake(m) - fabs(watched - R(m, generator_torque));
}

/* The watched quantity of a stuck disc at z itself. */
static double watched_after_start(const ModelInstance *m, const double z[DT_DIM]) {
    double w[DT_DIM];
    watched_row(m, 0, w);
    return row_times(w, z);
}

/* The watched quantity after e from z. */
static double watched_after(const ModelInstance *m, const DtHold *h, const double z[DT_DIM], int slipping) {
    double w[DT_DIM], s = 0.0;
    int i;
    watched_row(m, slipping, w);
    for (i = 0; i < DT_DIM; i++)
        if (w[i] != 0.0) s += w[i] * row_times(h->e[i], z);
    return s;
}

/* The lower indicator at tau from the start of a piece (z its augmented state), from an
 * exponential of A tau (no cache: event location only). Returns 0 if it cannot be computed. */
static int indicator_at(ModelInstance *m, const double z[DT_DIM], int dir, double tau, double *g) {
    Mat a, e;
    DtHold h;
    int i, j;
    system_matrix(m, dir != 0, &a);
    if (!expm(DT_DIM, &a, tau, &e)) return 0;
    for (i = 0; i < DT_DIM; i++)
        for (j = 0; j < DT_DIM; j++) h.e[i][j] = e.a[i][j];
    *g = indicator_of(m, watched_after(m, &h, z, dir != 0), dir);
    return 1;
}

/* The first tau in (lo, hi] at which the lower indicator is negative, to the last bit: regula
 * falsi with the Illinois halving, g(lo) >= 0 > g(hi). Returns 0 if it cannot be computed. */
static int locate(ModelInstance *m, const double z[DT_DIM], int dir, double lo, double hi, double g_lo,
                  double g_hi, double *tau) {
    int side = 0, k;
    for (k = 0; k < 200; k++) {
        double mid = lo + (hi - lo) * (g_lo / (g_lo - g_hi)), g;
        if (!(mid > lo && mid < hi)) mid = 0.5 * (lo + hi);
        if (!(mid > lo && mid < hi)) break; /* lo and hi are neighbours */
        if (!indicator_at(m, z, dir, mid, &g)) return 0;
        if (g < 0.0) {
            hi = mid;
            g_hi = g;
            if (side == -1) g_lo *= 0.5;
            side = -1;
        } else {
            lo = mid;
            g_lo = g;
            if (side == 1) g_hi *= 0.5;
            side = 1;
        }
    }
    *tau = hi;
    return 1;
}

typedef enum { EXACT_OK, EXACT_CHATTER, EXACT_FAILED } ExactResult;

/* Advance x by h exactly through every stick/slip event. The rest of the step is cut into
 * equal pieces of at most DT_GRID + 1 internal_step intervals; in each, the indicators are
 * watched at the interval ends, a crossing is located on the exact solution and switched,
 * and the step goes on from there. */
static ExactResult exact_advance(ModelInstance *m, States *x, double h, double grid_step) {
    double rest = h, events = 0.0, intervals = ceil(h / grid_step - 1e-9);
    double limit = MAX_EVENTS_PER_STEP * (intervals < 1.0 ? 1.0 : intervals);
    while (rest > 0.0) {
        int dir = m->v.model.dir, slipping = dir != 0, n, j, last;
        double z[DT_DIM], total = ceil(rest / grid_step - 1e-9), pieces, piece, g_prev, g = 0.0, tau;
        const DtHold *hold;
        if (total < 1.0) total = 1.0;
        pieces = ceil(total / (DT_GRID + 1));
        piece = pieces > 1.0 ? rest / pieces : rest;
        n = (int)ceil(total / pieces - 1e-9);
        if (n > DT_GRID + 1) n = DT_GRID + 1;
        hold = hold_for(m, slipping, piece, n - 1);
        if (hold == NULL) return EXACT_FAILED;
        augment(m, x, dir, z);
        g_prev = indicator_of(m, slipping ? z[ZWG] : watched_after_start(m, z), dir);
        for (j = 1; j < n; j++) {
            g = indicator_of(m, row_times(hold->rows[j - 1], z), dir);
            if (g_prev >= 0.0 && g < 0.0) break;
            g_prev = g;
        }
        last = j == n;
        if (last) {
            States end = exact_state(m, hold, z, x, dir);
            g = indicator_of(m, watched_after(m, hold, z, slipping), dir);
            if (!(g_prev >= 0.0 && g < 0.0)) { /* no event in this piece */
                *x = end;
                rest = pieces > 1.0 ? rest - piece : 0.0;
                continue;
            }
        }
        events += 1.0;
        if (events > limit) return EXACT_CHATTER;
        if (!locate(m, z, dir, (j - 1) * (piece / n), last ? piece : j * (piece / n), g_prev, g, &tau))
            return EXACT_FAILED;
        {
            DtHold at;
            if (!compute_hold(m, slipping, tau, 0, &at)) return EXACT_FAILED;
            *x = exact_state(m, &at, z, x, dir);
        }
        settle(m, x);
        rest -= tau;
    }
    return EXACT_OK;
}

/* ---------------------------------------------------------------- model callbacks */

void model_reset(ModelInstance *m) {
    int k;
    m->v.model.dir = 0;
    m->v.model.events = 0;
    for (k = 0; k < 2; k++) invalidate_hold(&m->v.model.piece[k]);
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
    States x = get_states(m);
    int dir = m->v.model.dir;
    Point p = evaluate(m, &x, dir);
    /* Co-Simulation has no use for the derivatives: its step states skip them (as
     * HydraulicBrake's) */
    if (!(m->v.call_state & (ST_STEP_COMPLETE | ST_STEP_FAILED))) {
        States d = derivatives(m, &x, dir);
        put_derivatives(m, &d);
    }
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
    if (exact_path(m)) {
        ExactResult r = exact_advance(m, &x, h, R(m, internal_step));
        if (r == EXACT_FAILED) {
            fmu_log_error(m, "fmi2DoStep: the exact step cannot be computed at t = %g s (parameters not finite)", t);
            return fmi2Error;
        }
        if (r == EXACT_CHATTER) {
            fmu_log_error(m, "fmi2DoStep: more than %d stick/slip events in one internal step at t = %g s",
                          MAX_EVENTS_PER_STEP, t);
            return fmi2Error;
        }
    } else {
        for (j = 0; j < n; j++) {
            if (!advance(m, &x, len)) {
                fmu_log_error(m, "fmi2DoStep: more than %d stick/slip events in one internal step at t = %g s",
                              MAX_EVENTS_PER_STEP, t + j * len);
                return fmi2Error;
            }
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
