/* What the FMI layers do alike, whatever the standard's version: the guard and its
 * escalation, logging, start values, the variable get/set checks, the FMU-state copies and
 * bytes, the continuous-state copies, the experiment and step arguments. Each entry point
 * of a layer is its guard and one call of a function here, with the entry point's name as
 * fn (it opens every message). Included once by each layer's fmi_layer.c (fmu_src/fmi/ for
 * FMI 2.0, fmu_src/fmi3/ for FMI 3.0) after it has defined
 *   FmuValueReference, FmuReal, FmuInteger, FmuBoolean
 *                       the standard's types of value references and value arrays,
 *   MASK_FMUSTATE_GET   the states in which an FMU state can be taken,
 *   STATE_MAGIC         the 8 bytes that open its serialized FMU states,
 *   STEP_STATE_NAME     the standard's name of ST_STEP_COMPLETE,
 *   FMUSTATE_ARG        the standard's name of the FMU-state argument (in messages),
 *   log_v(m, status, category, fmt, ap)   one message to the importer's logger,
 *   log_call(m, fn)     the logCalls message of one entry point,
 *   layer_alloc(m, n), layer_free(m, p)   the memory of FMU-state copies.
 * Statuses are FmuStatus under the FMI 2 names (fmi2OK ... fmi2Fatal), as in model.c.
 * Static functions only, but for the models' logging functions: each FMU's layer gets its
 * own copy, so several FMUs link into one program (FMI2_FUNCTION_PREFIX) without a clash. */
#ifndef LAYER_COMMON_H
#define LAYER_COMMON_H

#include <math.h>
#include <stdarg.h>
#include <string.h>

/* ---------------------------------------------------------------- logging */

void fmu_log_error(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    log_v(m, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}

static void fmu_log_discard(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    log_v(m, fmi2Discard, "logStatusDiscard", fmt, ap);
    va_end(ap);
}

void fmu_log_warning(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    log_v(m, fmi2Warning, "logStatusWarning", fmt, ap);
    va_end(ap);
}

void fmu_log_info(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    if (m == NULL || !m->logging_on) return;
    va_start(ap, fmt);
    log_v(m, fmi2OK, "logEvents", fmt, ap);
    va_end(ap);
}

/* fmi2SetDebugLogging, fmi3SetDebugLogging: the categories are those of modelDescription.xml. */
static int set_debug_logging(ModelInstance *m, const char *fn, int on, size_t n, const char *const categories[]) {
    size_t k;
    if (n > 0 && categories == NULL) {
        fmu_log_error(m, "%s: categories is NULL", fn);
        return 0;
    }
    m->logging_on = on ? 1 : 0;
    m->log_calls = 0;
    for (k = 0; k < n; k++) {
        if (categories[k] == NULL) {
            fmu_log_error(m, "%s: category %u is NULL", fn, (unsigned)k);
            return 0;
        }
        if (strcmp(categories[k], "logCalls") == 0) {
            m->log_calls = 1;
        } else if (strcmp(categories[k], "logStatusError") != 0 && strcmp(categories[k], "logStatusDiscard") != 0 &&
                   strcmp(categories[k], "logStatusWarning") != 0 && strcmp(categories[k], "logEvents") != 0) {
            fmu_log_error(m, "%s: unknown log category \"%s\"", fn, categories[k]);
            return 0;
        }
    }
    return 1;
}

/* ---------------------------------------------------------------- the guard */

static const char *state_name(int s) {
    switch (s) {
    case ST_START_END: return "StartAndEnd";
    case ST_INSTANTIATED: return "Instantiated";
    case ST_INIT: return "InitializationMode";
    case ST_EVENT: return "EventMode";
    case ST_CONT: return "ContinuousTimeMode";
    case ST_STEP_COMPLETE: return STEP_STATE_NAME;
    case ST_STEP_FAILED: return "StepFailed";
    case ST_TERMINATED: return "Terminated";
    case ST_ERROR: return "Error";
    default: return "unknown";
    }
}

/* Every entry point that takes an instance starts here: a NULL instance, or a call in a
 * state outside the function's mask, is refused with a logged "illegal call sequence" and,
 * as the FMI state machines prescribe (and Reference-FMUs' CALL does), puts the instance
 * into the Error state: only the functions allowed there (getters, terminate in FMI 2.0,
 * reset, free) are accepted until the reset. */
static int guard(ModelInstance *m, const char *fn, int mask) {
    if (m == NULL) return 0;
    if (m->log_calls && m->logging_on) log_call(m, fn);
    if (!(m->v.call_state & mask)) {
        fmu_log_error(m, "%s: illegal call sequence: not allowed in state %s", fn, state_name(m->v.call_state));
        m->v.call_state = ST_ERROR;
        return 0;
    }
    return 1;
}

/* One place that escalates: Error puts the instance into the Error state. Discard does not: the
 * call changed nothing and the instance goes on (a value outside its variable's range). */
static FmuStatus escalate(ModelInstance *m, FmuStatus status) {
    if (status == fmi2Error || status == fmi2Fatal) m->v.call_state = ST_ERROR;
    return status;
}

/* The opening of every entry point on an instance c, and its way out with an error. */
#define GUARD(fn, mask) \
    ModelInstance *m = (ModelInstance *)c; \
    if (m == NULL) return fmi2Error; \
    if (!guard(m, fn, mask)) return fmi2Error

#define FAIL(...) do { fmu_log_error(m, __VA_ARGS__); return escalate(m, fmi2Error); } while (0)

/* The result of a check that logged its own message: OK, or the escalated error. */
#define CHECKED(ok) ((ok) ? fmi2OK : escalate(m, fmi2Error))

/* ---------------------------------------------------------------- instance life */

static void apply_start_values(ModelInstance *m) {
    unsigned k;
    for (k = 0; k < NVARS; k++) {
        if (k < NR) m->v.r[k] = VARS[k].start;
        else if (k < NR + NI) m->v.i[k - VR_INT_BASE] = (int)VARS[k].start;
        else m->v.b[k - VR_BOOL_BASE] = VARS[k].start != 0.0;
        m->v.set_by_user[k] = 0;
    }
    m->v.time = 0.0;
    m->v.dirty = 1;
    memset(&m->v.model, 0, sizeof m->v.model);
    model_reset(m);
}

/* The start values and the Instantiated state: instantiation and reset. */
static void restart(ModelInstance *m) {
    apply_start_values(m);
    m->v.call_state = ST_INSTANTIATED;
}

/* A new instance (zeroed, its name, callbacks and type filled by the layer) set going. */
static void start_instance(ModelInstance *m, const char *fn, int logging_on) {
    m->logging_on = logging_on ? 1 : 0;
    restart(m);
    fmu_log_info(m, "%s: %s instantiated", fn, MODEL_IDENTIFIER_STR);
}

/* fmi2SetupExperiment, fmi3EnterInitializationMode: the start time, checked with the stop time. */
static FmuStatus setup_experiment(ModelInstance *m, const char *fn, double start, int stop_defined, double stop) {
    if (!isfinite(start)) FAIL("%s: startTime is not finite", fn);
    if (stop_defined && (!isfinite(stop) || stop < start))
        FAIL("%s: stopTime %g is before startTime %g", fn, stop, start);
    m->v.time = start;
    return fmi2OK;
}

static void update_if_dirty(ModelInstance *m) {
    if (m->v.dirty) {
        model_update(m);
        m->v.dirty = 0;
    }
}

/* fmi2ExitInitializationMode, fmi3ExitInitializationMode: into event mode (ME) or step mode (CS). */
static FmuStatus exit_initialization(ModelInstance *m) {
    FmuStatus s = model_initialize(m);
    if (s > fmi2Warning) return escalate(m, s);
    m->v.dirty = 1;
    update_if_dirty(m);
    m->v.call_state = m->type == fmi2ModelExchange ? ST_EVENT : ST_STEP_COMPLETE;
    return s;
}

/* ---------------------------------------------------------------- variable access */

/* Whether the variable at vr may be set in the current state (FMI 2.0 tables 2.2.7 and 4.2.4;
 * FMI 3.0 sections 3.2 and 4.2 allow the same in the states this FMU has). */
static int settable(ModelInstance *m, const char *fn, unsigned vr) {
    const VarInfo *vi = &VARS[vr];
    int s = m->v.call_state;
    int ok = 0;
    if (vi->causality == CAUS_PARAMETER) {
        if (vi->variability == VAR_FIXED) ok = (s & (ST_INSTANTIATED | ST_INIT)) != 0;
        else if (vi->variability == VAR_TUNABLE) ok = (s & (ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_STEP_COMPLETE)) != 0;
    } else if (vi->causality == CAUS_INPUT) {
        ok = (s & (ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_STEP_COMPLETE)) != 0 ||
             ((s & ST_CONT) && vi->variability == VAR_CONTINUOUS);
    }
    if (!ok) fmu_log_error(m, "%s: variable %s (vr %u) cannot be set in state %s", fn, vi->name, vr, state_name(s));
    return ok;
}

/* A value within rounding of a bound is taken as the bound: an importer's arithmetic lands a few
 * ulps outside (fmpy's linear interpolation of a 7 -> 10 V input step sets u_v = 10.000000000000002). */
static double range_slack(double bound) { return 1e-12 * fmax(1.0, fabs(bound)); }

static double into_range(unsigned vr, double x) {
    const VarInfo *vi = &VARS[vr];
    if (vi->has_min && x < vi->min) return vi->min;
    if (vi->has_max && x > vi->max) return vi->max;
    return x;
}

/* A number at all: NaN and infinities are illegal arguments (Error). */
static int finite_value(ModelInstance *m, const char *fn, unsigned vr, double x) {
    if (isfinite(x)) return 1;
    fmu_log_error(m, "%s: %s = %g is not a finite number", fn, VARS[vr].name, x);
    return 0;
}

/* Within the variable's [min, max] (up to range_slack). A value outside is discarded, not an
 * error: FMI 2.0 section 2.1.3 lets fmi2SetXXX return fmi2Discard for an argument outside
 * its validity range, and FMI 3.0 section 2.2.3 names "handling of min/max violation" as a
 * use of fmi3Discard ("the FMU is in the same state as before the call"). */
static int in_range(ModelInstance *m, const char *fn, unsigned vr, double x) {
    const VarInfo *vi = &VARS[vr];
    if ((vi->has_min && x < vi->min - range_slack(vi->min)) || (vi->has_max && x > vi->max + range_slack(vi->max))) {
        fmu_log_discard(m, "%s: %s = %g is out of range [%g, %g]", fn, vi->name, x,
                        vi->has_min ? vi->min : -HUGE_VAL, vi->has_max ? vi->max : HUGE_VAL);
        return 0;
    }
    return 1;
}

/* The arrays of a get or set: n_values values (FMI 3.0; FMI 2.0 passes nvr), every value
 * reference in [lo, hi). */
static int check_vrs(ModelInstance *m, const char *fn, const FmuValueReference vr[], size_t nvr, const void *values,
                     size_t n_values, unsigned lo, unsigned hi) {
    size_t k;
    if (nvr == 0) return 1;
    if (vr == NULL || values == NULL) {
        fmu_log_error(m, "%s: NULL value-reference or value array", fn);
        return 0;
    }
    if (n_values != nvr) { /* every variable is a scalar */
        fmu_log_error(m, "%s: nValues = %u, expected %u (one per scalar variable)", fn, (unsigned)n_values,
                      (unsigned)nvr);
        return 0;
    }
    for (k = 0; k < nvr; k++) {
        if (vr[k] < lo || vr[k] >= hi) {
            fmu_log_error(m, "%s: bad value reference %u for this type", fn, (unsigned)vr[k]);
            return 0;
        }
    }
    return 1;
}

/* The value types of the variable table: FMI 2.0 Real, Integer, Boolean; FMI 3.0 Float64,
 * Int32, Boolean. Each has its range of value references. */
typedef enum { KIND_REAL, KIND_INTEGER, KIND_BOOLEAN } ValueKind;
static const unsigned KIND_LO[] = {0, VR_INT_BASE, VR_BOOL_BASE};
static const unsigned KIND_HI[] = {NR, VR_INT_BASE + NI, VR_BOOL_BASE + NB};

/* Every getter of the table's types; reals are brought up to date first (but in Error). */
static FmuStatus get_values(ModelInstance *m, const char *fn, ValueKind kind, const FmuValueReference vr[],
                            size_t nvr, void *values, size_t n_values) {
    FmuReal *r = (FmuReal *)values;
    FmuInteger *i = (FmuInteger *)values;
    FmuBoolean *b = (FmuBoolean *)values;
    size_t k;
    if (!check_vrs(m, fn, vr, nvr, values, n_values, KIND_LO[kind], KIND_HI[kind])) return escalate(m, fmi2Error);
    if (kind == KIND_REAL && m->v.call_state != ST_ERROR) update_if_dirty(m);
    for (k = 0; k < nvr; k++) {
        if (kind == KIND_REAL) r[k] = m->v.r[vr[k]];
        else if (kind == KIND_INTEGER) i[k] = (FmuInteger)m->v.i[vr[k] - VR_INT_BASE];
        else b[k] = m->v.b[vr[k] - VR_BOOL_BASE] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

/* Every setter: check every value reference, the call state of each variable and every
 * value first, and write nothing unless all are acceptable. A bad reference, a variable that
 * cannot be set now or a non-finite value is an Error (the Error state); a value outside its
 * range, with every other argument legal, is a Discard: nothing written, the instance as it was. */
static FmuStatus set_values(ModelInstance *m, const char *fn, ValueKind kind, const FmuValueReference vr[],
                            size_t nvr, const void *values, size_t n_values) {
    const FmuReal *r = (const FmuReal *)values;
    const FmuInteger *i = (const FmuInteger *)values;
    const FmuBoolean *b = (const FmuBoolean *)values;
    size_t k;
    if (!check_vrs(m, fn, vr, nvr, values, n_values, KIND_LO[kind], KIND_HI[kind])) return escalate(m, fmi2Error);
    for (k = 0; k < nvr; k++) {
        if (!settable(m, fn, vr[k])) return escalate(m, fmi2Error);
        if (kind == KIND_REAL && !finite_value(m, fn, vr[k], r[k])) return escalate(m, fmi2Error);
    }
    for (k = 0; k < nvr; k++) {
        if (kind == KIND_REAL && !in_range(m, fn, vr[k], r[k])) return fmi2Discard;
        if (kind == KIND_INTEGER && !in_range(m, fn, vr[k], (double)i[k])) return fmi2Discard;
    }
    for (k = 0; k < nvr; k++) {
        if (kind == KIND_REAL) m->v.r[vr[k]] = into_range(vr[k], r[k]);
        else if (kind == KIND_INTEGER) m->v.i[vr[k] - VR_INT_BASE] = (int)i[k];
        else m->v.b[vr[k] - VR_BOOL_BASE] = b[k] ? 1 : 0;
        m->v.set_by_user[vr[k]] = 1;
    }
    if (nvr > 0) {
        m->v.dirty = 1;
        model_inputs_changed(m);
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- FMU state copies */

/* Serialized layout: header, then the InstanceValues bytes (values only, no pointers). */
typedef struct {
    char magic[8];
    unsigned int layout_size;
    unsigned int guid_hash;
    unsigned int body_hash; /* FNV-1a of the InstanceValues bytes: corrupt bytes are refused */
    unsigned int reserved;
} StateHeader;

#define SERIALIZED_SIZE (sizeof(StateHeader) + sizeof(InstanceValues))

static unsigned int fnv1a(const unsigned char *p, size_t n, unsigned int h) {
    size_t k;
    for (k = 0; k < n; k++) {
        h ^= p[k];
        h *= 16777619u;
    }
    return h;
}

static unsigned int guid_hash(void) {
    return fnv1a((const unsigned char *)MODEL_GUID, strlen(MODEL_GUID), 2166136261u);
}

/* A call state that getting an FMU state can have captured: exactly one bit of its mask. */
static int valid_saved_state(int call_state) {
    return (call_state & MASK_FMUSTATE_GET) != 0 && (call_state & (call_state - 1)) == 0;
}

/* The copy at *state, allocated if *state is NULL; NULL (logged) when out of memory. */
static InstanceValues *state_copy(ModelInstance *m, const char *fn, void **state) {
    InstanceValues *copy = (InstanceValues *)*state;
    if (copy == NULL) {
        copy = (InstanceValues *)layer_alloc(m, sizeof(InstanceValues));
        if (copy == NULL) fmu_log_error(m, "%s: out of memory", fn);
    }
    return copy;
}

static FmuStatus get_fmu_state(ModelInstance *m, const char *fn, void **state) {
    InstanceValues *copy;
    if (state == NULL) FAIL("%s: " FMUSTATE_ARG " is NULL", fn);
    copy = state_copy(m, fn, state);
    if (copy == NULL) return escalate(m, fmi2Error);
    *copy = m->v;
    *state = copy;
    return fmi2OK;
}

static FmuStatus set_fmu_state(ModelInstance *m, const char *fn, const void *state) {
    const InstanceValues *copy = (const InstanceValues *)state;
    if (copy == NULL) FAIL("%s: " FMUSTATE_ARG " is NULL", fn);
    if (!valid_saved_state(copy->call_state)) FAIL("%s: not a state of this FMU", fn);
    m->v = *copy;
    return fmi2OK;
}

static FmuStatus free_fmu_state(ModelInstance *m, const char *fn, void **state) {
    if (state == NULL) FAIL("%s: " FMUSTATE_ARG " is NULL", fn);
    if (*state != NULL) layer_free(m, *state);
    *state = NULL;
    return fmi2OK;
}

static FmuStatus serialized_size(ModelInstance *m, const char *fn, const void *state, size_t *size) {
    if (state == NULL || size == NULL) FAIL("%s: NULL argument", fn);
    *size = SERIALIZED_SIZE;
    return fmi2OK;
}

/* The header and the values of the copy at state, into size bytes at out. */
static FmuStatus serialize_state(ModelInstance *m, const char *fn, const void *state, unsigned char *out,
                                 size_t size) {
    StateHeader h;
    if (state == NULL || out == NULL) FAIL("%s: NULL argument", fn);
    if (size < SERIALIZED_SIZE)
        FAIL("%s: buffer of %u bytes is too small, need %u", fn, (unsigned)size, (unsigned)SERIALIZED_SIZE);
    memset(&h, 0, sizeof h);
    memcpy(h.magic, STATE_MAGIC, 8);
    h.layout_size = (unsigned int)sizeof(InstanceValues);
    h.guid_hash = guid_hash();
    h.body_hash = fnv1a((const unsigned char *)state, sizeof(InstanceValues), 2166136261u);
    memcpy(out, &h, sizeof h);
    memcpy(out + sizeof h, state, sizeof(InstanceValues));
    return fmi2OK;
}

/* Why size bytes at in are not a serialized state of this FMU, or NULL if they are. */
static const char *deserialize_problem(const unsigned char *in, size_t size) {
    StateHeader h;
    int saved_call_state;
    if (size != SERIALIZED_SIZE) return "not a serialized state of this FMU (wrong size)";
    memcpy(&h, in, sizeof h);
    if (memcmp(h.magic, STATE_MAGIC, 8) != 0 || h.layout_size != sizeof(InstanceValues) || h.guid_hash != guid_hash())
        return "the state was serialized by another FMU or version";
    if (h.body_hash != fnv1a(in + sizeof h, sizeof(InstanceValues), 2166136261u))
        return "corrupt state (checksum mismatch)";
    memcpy(&saved_call_state, in + sizeof h + offsetof(InstanceValues, call_state), sizeof saved_call_state);
    if (!valid_saved_state(saved_call_state)) return "corrupt state";
    return NULL;
}

static FmuStatus deserialize_state(ModelInstance *m, const char *fn, const unsigned char *in, size_t size,
                                   void **state) {
    InstanceValues *copy;
    const char *problem;
    if (in == NULL || state == NULL) FAIL("%s: NULL argument", fn);
    problem = deserialize_problem(in, size);
    if (problem != NULL) FAIL("%s: %s", fn, problem);
    copy = state_copy(m, fn, state);
    if (copy == NULL) return escalate(m, fmi2Error);
    memcpy(copy, in + sizeof(StateHeader), sizeof(InstanceValues));
    *state = copy;
    return fmi2OK;
}

/* ---------------------------------------------------------------- derivatives */

/* d(unknown)/d(known): the model's partial, or 0 for a model without directional derivatives. */
static double partial(ModelInstance *m, unsigned unknown_vr, unsigned known_vr) {
#if HAS_DIRECTIONAL_DERIVATIVE
    return model_partial(m, unknown_vr, known_vr);
#else
    (void)m;
    (void)unknown_vr;
    (void)known_vr;
    return 0.0;
#endif
}

/* sensitivity = J seed, J the partials of the unknowns by the knowns (checked arrays). */
static void directional_derivative(ModelInstance *m, const FmuValueReference unknowns[], size_t n_unknowns,
                                   const FmuValueReference knowns[], size_t n_knowns, const double seed[],
                                   double sensitivity[]) {
    size_t i, j;
    update_if_dirty(m);
    for (i = 0; i < n_unknowns; i++) {
        double sum = 0.0;
        for (j = 0; j < n_knowns; j++) sum += partial(m, unknowns[i], knowns[j]) * seed[j];
        sensitivity[i] = sum;
    }
}

/* ---------------------------------------------------------------- Model Exchange */

/* Whether x holds NX states (finite ones, if finite is set); logs why not, naming fn. */
static int check_states(ModelInstance *m, const char *fn, const double x[], size_t nx, int finite) {
    size_t k;
    if (nx != NX) {
        fmu_log_error(m, "%s: %u continuous states, expected %u", fn, (unsigned)nx, (unsigned)NX);
        return 0;
    }
    if (nx > 0 && x == NULL) {
        fmu_log_error(m, "%s: the state array is NULL", fn);
        return 0;
    }
    for (k = 0; finite && k < nx; k++) {
        if (!isfinite(x[k])) {
            fmu_log_error(m, "%s: state %s = %g is not finite", fn, VARS[STATE_VRS[k]].name, x[k]);
            return 0;
        }
    }
    return 1;
}

static FmuStatus set_time(ModelInstance *m, const char *fn, double time) {
    if (!isfinite(time)) FAIL("%s: time is not finite", fn);
    m->v.time = time;
    m->v.dirty = 1;
    return fmi2OK;
}

static FmuStatus set_continuous_states(ModelInstance *m, const char *fn, const double x[], size_t nx) {
    size_t k;
    if (!check_states(m, fn, x, nx, 1)) return escalate(m, fmi2Error);
    for (k = 0; k < nx; k++) m->v.r[STATE_VRS[k]] = x[k];
    m->v.dirty = 1;
    return fmi2OK;
}

/* The states' values, derivatives or nominals into x. */
typedef enum { OF_STATES, OF_DERIVATIVES, OF_NOMINALS } StateQuantity;

static FmuStatus get_continuous(ModelInstance *m, const char *fn, StateQuantity what, double x[], size_t nx) {
    size_t k;
    if (!check_states(m, fn, x, nx, 0)) return escalate(m, fmi2Error);
    if (what == OF_DERIVATIVES) update_if_dirty(m);
    for (k = 0; k < nx; k++)
        x[k] = what == OF_STATES ? m->v.r[STATE_VRS[k]] : what == OF_DERIVATIVES ? m->v.r[DER_VRS[k]] : 1.0;
    return fmi2OK;
}

/* The NZ event indicators into z (its length checked by the layer). */
static FmuStatus get_event_indicators(ModelInstance *m, const char *fn, double z[]) {
#if NZ > 0
    if (z == NULL) FAIL("%s: eventIndicators is NULL", fn);
    if (m->v.call_state != ST_ERROR) update_if_dirty(m);
    model_event_indicators(m, z);
#else
    (void)m;
    (void)fn;
    (void)z;
#endif
    return fmi2OK;
}

/* The discrete update of event mode into info: nothing changes unless the model says so. */
static void event_update(ModelInstance *m, FmuEventInfo *info) {
    memset(info, 0, sizeof *info);
#if HAS_ME
    model_event_update(m, info);
#endif
    m->v.dirty = 1;
}

/* After a completed integrator step; the model never asks for an event or the end here. */
static void completed_step(ModelInstance *m) {
#if HAS_ME
    model_completed_step(m);
#else
    (void)m;
#endif
}

/* ---------------------------------------------------------------- Co-Simulation */

/* The arguments of a step from t by h, against the instance's time. */
static FmuStatus check_step(ModelInstance *m, const char *fn, double t, double h) {
    if (!isfinite(t) || !isfinite(h)) FAIL("%s: communication point or step size is not finite", fn);
    if (h <= 0.0) FAIL("%s: communicationStepSize = %g must be positive", fn, h);
    if (fabs(t - m->v.time) > 1e-9 * (1.0 + fabs(t)))
        FAIL("%s: currentCommunicationPoint = %.17g, but the FMU is at time %.17g", fn, t, m->v.time);
    return fmi2OK;
}

#endif
