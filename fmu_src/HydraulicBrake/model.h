/* HydraulicBrake: the model's own state, plain values only (serialized as bytes). */
#ifndef MODEL_H
#define MODEL_H

/* Valve-input history for the dead time: enough entries for a command change every
 * 20 us across the longest allowed dead time; older entries are dropped with a warning. */
#define HISTORY_LEN 1024

typedef struct {
    double t;   /* when the command was set, s */
    double u;   /* the command after the dead zone, V above u_zero */
    double eff; /* when it takes effect at the valve: t + dead time, s */
    int falling; /* below the command before it */
} HistoryEntry;

/* The w2 disturbance as a sum of sinusoids of the shaft angle:
 * w2 = sum_j Im(amp_j exp(i (order_j theta + offset_j))), one term without modulation, three with. */
#define W2_TERMS 3

/* What the exact Co-Simulation step of the first-order valve reuses between segments. Every
 * entry records the inputs it was computed from (NaN: not yet), so a cached value is always
 * the value a fresh computation would give, bit for bit. */
typedef struct {
    /* modes of the symmetric 2x2 system matrix of [p_c, p_o]: x = V z, dz = lam z + ... */
    double k_pc, k_po;  /* 1/s, the parameters the modes are for */
    double lam[2];      /* eigenvalues, 1/s */
    double v[2][2];     /* orthonormal eigenvectors as columns */
    /* zero-order hold over a segment of length tau: exp(lam tau), expm1(lam tau) / lam */
    double tau;         /* s */
    double e[2], g[2];  /* 1, s */
    /* forced response to the w2 terms: resp[j][k] = b_k amp_j / (i order_j omega - lam_k) */
    double omega, a, mod, order; /* rad/s, Pa, 1, 1: what resp is for */
    int terms;
    double resp_re[W2_TERMS][2], resp_im[W2_TERMS][2]; /* Pa */
    /* the last phase of each term and its sine and cosine: the end of one segment is the
     * start of the next, so each segment costs one sincos per term */
    double arg[W2_TERMS], sin_arg[W2_TERMS], cos_arg[W2_TERMS]; /* rad, 1, 1 */
} ExactCache;

typedef struct {
    HistoryEntry h[HISTORY_LEN]; /* ring buffer, oldest at 'first' */
    int first;
    int count;
    int overflow_warned;
    ExactCache exact;
#ifdef SMARTBRAKE_TEST_COUNTERS
    long segments;   /* integration segments of the Co-Simulation steps since the reset */
    double shortest; /* the shortest of them, s */
#endif
} ModelState;

#endif
