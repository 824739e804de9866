/* The parts of the FMI layers that do not depend on the standard's version: the guard and
 * its escalation, start values, the settability and range checks, the FMU-state bytes and
 * the continuous-state copies. Included once by each layer's fmi_layer.c (fmu_src/fmi/ for
 * FMI 2.0, fmu_src/fmi3/ for FMI 3.0) after it has defined
 *   MASK_FMUSTATE_GET   the states in which an FMU state can be taken,
 *   STATE_MAGIC         the 8 bytes that open its serialized FMU states,
 *   STEP_STATE_NAME     the standard's name of ST_STEP_COMPLETE,
 *   log_call(m, fn)     the logCalls message of one entry point.
 * Static functions only: each FMU's layer gets its own copy, so several FMUs link into one
 * program (FMI2_FUNCTION_PREFIX) without a clash. */
#ifndef LAYER_COMMON_H
#define LAYER_COMMON_H

#include <math.h>
#include <string.h>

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

static void update_if_dirty(ModelInstance *m) {
    if (m->v.dirty) {
        model_update(m);
        m->v.dirty = 0;
    }
}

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

static int in_range(ModelInstance *m, const char *fn, unsigned vr, double x) {
    const VarInfo *vi = &VARS[vr];
    if (!isfinite(x)) {
        fmu_log_error(m, "%s: %s = %g is not a finite number", fn, vi->name, x);
        return 0;
    }
    if ((vi->has_min && x < vi->min) || (vi->has_max && x > vi->max)) {
        fmu_log_error(m, "%s: %s = %g is out of range [%g, %g]", fn, vi->name, x,
                      vi->has_min ? vi->min : -HUGE_VAL, vi->has_max ? vi->max : HUGE_VAL);
        return 0;
    }
    return 1;
}

/* ---------------------------------------------------------------- FMU state bytes */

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

/* Write the header and the values into out (SERIALIZED_SIZE bytes). */
static void serialize_values(const InstanceValues *v, unsigned char *out) {
    StateHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, STATE_MAGIC, 8);
    h.layout_size = (unsigned int)sizeof(InstanceValues);
    h.guid_hash = guid_hash();
    h.body_hash = fnv1a((const unsigned char *)v, sizeof(InstanceValues), 2166136261u);
    memcpy(out, &h, sizeof h);
    memcpy(out + sizeof h, v, sizeof(InstanceValues));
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

/* ---------------------------------------------------------------- continuous states */

/* Why nx states at x cannot be set, or NULL; the message names the function. */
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

#endif
