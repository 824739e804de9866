/* Drivetrain: the model's own state, plain values only (serialized as bytes). */
#ifndef MODEL_H
#define MODEL_H

/* The exact Co-Simulation step's augmented state, z = [theta_r, w_r, theta_g, w_g, q, a_r, a_g]:
 * the four mechanical states, q the disc power's filtered integral (for the temperature) and
 * the two accelerations of the inputs held over the step (constant: dz/dt = A z). */
#define DT_DIM 7
/* The parameters a hold is for: J_r, J_g, N, k, c, K_s, G, C, and its length tau. */
#define DT_KEY 9
/* Grid points inside one exact piece at which the event indicators are watched; a step with
 * more internal_step intervals is cut into equal pieces of at most DT_GRID + 1 intervals. */
#define DT_GRID 31

/* exp(A tau) and the damper's quadratic form over [0, tau] for one friction state (slipping or
 * stuck). It records what it was computed from (NaN: not yet), so a cached value is always
 * the value a fresh computation would give, bit for bit. */
typedef struct {
    double key[DT_KEY];
    double e[DT_DIM][DT_DIM];    /* exp(A tau) */
    double q[DT_DIM][DT_DIM];    /* integral of exp(A^T s) v v^T exp(A s) ds, v the twist rate's row */
    double decay;                /* exp(-G tau / C) */
    /* the watched quantity at the grid points j tau / (grid + 1), j = 1..grid: w_g slipping,
     * T_lss / N stuck, as rows[j - 1] . z(0) */
    int grid;
    double rows[DT_GRID][DT_DIM];
} DtHold;

typedef struct {
    int dir;    /* +1 slipping forward, -1 slipping backward, 0 stuck */
    int events; /* stick/slip transitions since initialization */
    /* [0] stuck, [1] slipping: over one piece of a step */
    DtHold piece[2];
} ModelState;

#endif
