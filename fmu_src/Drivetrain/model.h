/* Drivetrain: the model's own state, plain values only (serialized as bytes). */
#ifndef MODEL_H
#define MODEL_H

/* The exact Co-Simulation step's augmented state, z = [theta_r, w_r, theta_g, w_g, q, a_r, a_g]:
 * the four mechanical states, q the disc power's filtered integral (for the temperature) and
 * the two accelerations of the inputs held over the step (constant: dz/dt = A z). */
#define DT_DIM 7
/* The parameters a hold is for: J_r, J_g, N, k, c, K_s, G, C, and its length tau. */
#define DT_KEY 9

/* exp(A tau) and the damper's quadratic form over [0, tau] for one friction state (slipping or
 * stuck). It records what it was computed from (NaN: not yet), so a cached value is always
 * the value a fresh computation would give, bit for bit. */
typedef struct {
    double key[DT_KEY];
    double e[DT_DIM][DT_DIM];    /* exp(A tau) */
    double q[DT_DIM][DT_DIM];    /* integral of exp(A^T s) v v^T exp(A s) ds, v the twist rate's row */
    double decay;                /* exp(-G tau / C) */
} DtHold;

typedef struct {
    int dir;    /* +1 slipping forward, -1 slipping backward, 0 stuck */
    int events; /* stick/slip transitions since initialization */
    /* [0] stuck, [1] slipping: over the event-detection grid and over a whole step */
    DtHold grid[2], step[2];
} ModelState;

#endif
