/* A model's continuous states as a struct of named doubles, and what the models do with
 * them field by field, written once from one list. model.c defines, after including
 * fmi_layer.h,
 *   MODEL_STATES(X)   X(field, variable) for each continuous state: field its name in
 *                     States, variable the FMU variable (whose derivative is der_<variable>),
 * then includes this file and has
 *   States                          the struct,
 *   get_states(m), put_states(m, x) the states from and into the variables,
 *   put_derivatives(m, d)           der_<variable> = d.field,
 *   axpy(x, h, d)                   x + h d,
 *   rk4_sum(x, h, k1, k2, k3, k4)   x + h / 6 (k1 + 2 k2 + 2 k3 + k4), the classical
 *                                   Runge-Kutta step from its four stages. */
#ifndef FMU_STATES_H
#define FMU_STATES_H

#define FMU_STATE_FIELD_(f, v) double f;
typedef struct {
    MODEL_STATES(FMU_STATE_FIELD_)
} States;

static States get_states(const ModelInstance *m) {
    States x;
#define FMU_GET_(f, v) x.f = R(m, v);
    MODEL_STATES(FMU_GET_)
#undef FMU_GET_
    return x;
}

static void put_states(ModelInstance *m, const States *x) {
#define FMU_PUT_(f, v) R(m, v) = x->f;
    MODEL_STATES(FMU_PUT_)
#undef FMU_PUT_
}

static void put_derivatives(ModelInstance *m, const States *d) {
#define FMU_PUT_DER_(f, v) R(m, der_##v) = d->f;
    MODEL_STATES(FMU_PUT_DER_)
#undef FMU_PUT_DER_
}

static States axpy(const States *x, double h, const States *d) {
    States y;
#define FMU_AXPY_(f, v) y.f = x->f + h * d->f;
    MODEL_STATES(FMU_AXPY_)
#undef FMU_AXPY_
    return y;
}

static States rk4_sum(const States *x, double h, const States *k1, const States *k2, const States *k3,
                      const States *k4) {
    States y;
#define FMU_RK4_(f, v) y.f = x->f + h / 6 * (k1->f + 2 * k2->f + 2 * k3->f + k4->f);
    MODEL_STATES(FMU_RK4_)
#undef FMU_RK4_
    return y;
}

#endif
