/* The shared FMI 2.0 layer: every fmi2 entry point, written once for all smartbrake FMUs.
 * See fmi_layer.h. C99; no allocation or I/O in the step path. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#define FMI_LAYER_DEFINE_TABLES
#include "fmi_layer.h"

/* ---------------------------------------------------------------- masks */

#define ANY_INSTANCE (ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_CONT | ST_STEP_COMPLETE | \
                      ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define MASK_GET (ST_INIT | ST_EVENT | ST_CONT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED | ST_ERROR)
#define MASK_SET (ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_CONT | ST_STEP_COMPLETE)
#define MASK_TERMINATE (ST_EVENT | ST_CONT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_ERROR)
#define MASK_FMUSTATE_GET (ST_INIT | ST_EVENT | ST_CONT | ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED)
#define MASK_FMUSTATE_SET (ANY_INSTANCE)
#define MASK_ME_GET (ST_INIT | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)
#define MASK_STATUS (ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED)

/* ---------------------------------------------------------------- logging */

/* Format, double every '%' (the message is the logger's format string: importers that print
 * it as it is, like fmpy, and importers that format it both show it right), and emit. */
static void emit(const fmi2CallbackFunctions *cb, const char *name, fmi2Status status, const char *category,
                 const char *fmt, va_list ap) {
    char buf[512], msg[1024];
    size_t i, j = 0;
    if (cb == NULL || cb->logger == NULL) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    for (i = 0; buf[i] != '\0' && j + 2 < sizeof msg; i++) {
        if (buf[i] == '%') msg[j++] = '%';
        msg[j++] = buf[i];
    }
    msg[j] = '\0';
    cb->logger(cb->componentEnvironment, name ? name : "?", status, category, msg);
}

static void log_v(ModelInstance *m, fmi2Status status, const char *category, const char *fmt, va_list ap) {
    if (m == NULL) return;
    emit(&m->cb, m->instance_name, status, category, fmt, ap);
}

static void instantiate_error(const fmi2CallbackFunctions *cb, const char *name, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    emit(cb, name, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}

void fmu_log_error(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    log_v(m, fmi2Error, "logStatusError", fmt, ap);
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

/* ---------------------------------------------------------------- the guard */

/* The logCalls message of one entry point (layer_common.h's guard). */
static void log_call(ModelInstance *m, const char *fn) {
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->instance_name, fmi2OK, "logCalls", fn);
}

#define STATE_MAGIC "SBFMUST"
#define STEP_STATE_NAME "StepComplete"
#include "layer_common.h"

/* One place that escalates: Error puts the instance into the Error state. */
static fmi2Status escalate(ModelInstance *m, fmi2Status status) {
    if (status == fmi2Error || status == fmi2Fatal) m->v.call_state = ST_ERROR;
    return status;
}

#define GUARD(fn, mask) \
    ModelInstance *m = (ModelInstance *)c; \
    if (m == NULL) return fmi2Error; \
    if (!guard(m, fn, mask)) return fmi2Error

#define FAIL(...) do { fmu_log_error(m, __VA_ARGS__); return escalate(m, fmi2Error); } while (0)

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    size_t k;
    GUARD("fmi2SetDebugLogging", ANY_INSTANCE);
    if (nCategories > 0 && categories == NULL) FAIL("fmi2SetDebugLogging: categories is NULL");
    m->logging_on = loggingOn != fmi2False;
    m->log_calls = 0;
    for (k = 0; k < nCategories; k++) {
        if (categories[k] == NULL) FAIL("fmi2SetDebugLogging: category %u is NULL", (unsigned)k);
        if (strcmp(categories[k], "logCalls") == 0) m->log_calls = 1;
        else if (strcmp(categories[k], "logStatusError") != 0 && strcmp(categories[k], "logStatusWarning") != 0 &&
                 strcmp(categories[k], "logEvents") != 0)
            FAIL("fmi2SetDebugLogging: unknown log category \"%s\"", categories[k]);
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    ModelInstance *m;
    size_t len;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->allocateMemory == NULL || functions->freeMemory == NULL) return NULL;
    if (instanceName == NULL || instanceName[0] == '\0') {
        instantiate_error(functions, "?", "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: wrong GUID %s, expected %s",
                          fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    if ((fmuType == fmi2ModelExchange && !HAS_ME) || (fmuType == fmi2CoSimulation && !HAS_CS) ||
        (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation)) {
        instantiate_error(functions, instanceName, "fmi2Instantiate: %s does not support this interface type",
                          MODEL_IDENTIFIER_STR);
        return NULL;
    }
    m = (ModelInstance *)functions->allocateMemory(1, sizeof(ModelInstance));
    if (m == NULL) return NULL;
    memset(m, 0, sizeof *m);
    len = strlen(instanceName);
    m->instance_name = (char *)functions->allocateMemory(len + 1, 1);
    if (m->instance_name == NULL) {
        functions->freeMemory(m);
        return NULL;
    }
    memcpy(m->instance_name, instanceName, len + 1);
    m->cb = *functions;
    m->type = fmuType;
    m->logging_on = loggingOn != fmi2False;
    apply_start_values(m);
    m->v.call_state = ST_INSTANTIATED;
    fmu_log_info(m, "fmi2Instantiate: %s instantiated", MODEL_IDENTIFIER_STR);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *m = (ModelInstance *)c;
    fmi2CallbackFreeMemory free_memory;
    if (m == NULL) return;
    free_memory = m->cb.freeMemory;
    free_memory(m->instance_name);
    free_memory(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    GUARD("fmi2SetupExperiment", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime)) FAIL("fmi2SetupExperiment: startTime is not finite");
    if (stopTimeDefined && (!isfinite(stopTime) || stopTime < startTime))
        FAIL("fmi2SetupExperiment: stopTime %g is before startTime %g", stopTime, startTime);
    m->v.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    GUARD("fmi2EnterInitializationMode", ST_INSTANTIATED);
    m->v.call_state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    fmi2Status s;
    GUARD("fmi2ExitInitializationMode", ST_INIT);
    s = model_initialize(m);
    if (s > fmi2Warning) return escalate(m, s);
    m->v.dirty = 1;
    update_if_dirty(m);
    m->v.call_state = m->type == fmi2ModelExchange ? ST_EVENT : ST_STEP_COMPLETE;
    return s;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    GUARD("fmi2Terminate", MASK_TERMINATE);
    m->v.call_state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    GUARD("fmi2Reset", ANY_INSTANCE);
    apply_start_values(m);
    m->v.call_state = ST_INSTANTIATED;
    return fmi2OK;
}

/* ---------------------------------------------------------------- variable access */

static int check_vrs(ModelInstance *m, const char *fn, const fmi2ValueReference vr[], size_t nvr,
                     const void *values, unsigned lo, unsigned hi) {
    size_t k;
    if (nvr == 0) return 1;
    if (vr == NULL || values == NULL) {
        fmu_log_error(m, "%s: NULL value-reference or value array", fn);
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

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t k;
    GUARD("fmi2GetReal", MASK_GET);
    if (!check_vrs(m, "fmi2GetReal", vr, nvr, value, 0, NR)) return escalate(m, fmi2Error);
    if (m->v.call_state != ST_ERROR) update_if_dirty(m);
    for (k = 0; k < nvr; k++) value[k] = m->v.r[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    size_t k;
    GUARD("fmi2GetInteger", MASK_GET);
    if (!check_vrs(m, "fmi2GetInteger", vr, nvr, value, VR_INT_BASE, VR_INT_BASE + NI)) return escalate(m, fmi2Error);
    for (k = 0; k < nvr; k++) value[k] = m->v.i[vr[k] - VR_INT_BASE];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    size_t k;
    GUARD("fmi2GetBoolean", MASK_GET);
    if (!check_vrs(m, "fmi2GetBoolean", vr, nvr, value, VR_BOOL_BASE, VR_BOOL_BASE + NB)) return escalate(m, fmi2Error);
    for (k = 0; k < nvr; k++) value[k] = m->v.b[vr[k] - VR_BOOL_BASE];
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    GUARD("fmi2GetString", MASK_GET);
    if (!check_vrs(m, "fmi2GetString", vr, nvr, value, 0, 0)) return escalate(m, fmi2Error);
    return fmi2OK;
}

typedef enum { KIND_REAL, KIND_INTEGER, KIND_BOOLEAN } ValueKind;

/* Every setter: check every value reference, the call state of each variable and every
 * value first, and write nothing unless all are acceptable. */
static fmi2Status set_values(ModelInstance *m, const char *fn, ValueKind kind, const fmi2ValueReference vr[],
                             size_t nvr, const void *values) {
    static const unsigned lo[] = {0, VR_INT_BASE, VR_BOOL_BASE};
    static const unsigned hi[] = {NR, VR_INT_BASE + NI, VR_BOOL_BASE + NB};
    const fmi2Real *r = (const fmi2Real *)values;
    const fmi2Integer *i = (const fmi2Integer *)values;
    const fmi2Boolean *b = (const fmi2Boolean *)values;
    size_t k;
    if (!check_vrs(m, fn, vr, nvr, values, lo[kind], hi[kind])) return escalate(m, fmi2Error);
    for (k = 0; k < nvr; k++) {
        if (!settable(m, fn, vr[k])) return escalate(m, fmi2Error);
        if (kind == KIND_REAL && !in_range(m, fn, vr[k], r[k])) return escalate(m, fmi2Error);
        if (kind == KIND_INTEGER && !in_range(m, fn, vr[k], (double)i[k])) return escalate(m, fmi2Error);
    }
    for (k = 0; k < nvr; k++) {
        if (kind == KIND_REAL) m->v.r[vr[k]] = r[k];
        else if (kind == KIND_INTEGER) m->v.i[vr[k] - VR_INT_BASE] = i[k];
        else m->v.b[vr[k] - VR_BOOL_BASE] = b[k] != fmi2False;
        m->v.set_by_user[vr[k]] = 1;
    }
    if (nvr > 0) {
        m->v.dirty = 1;
        model_inputs_changed(m);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    GUARD("fmi2SetReal", MASK_SET);
    return set_values(m, "fmi2SetReal", KIND_REAL, vr, nvr, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    GUARD("fmi2SetInteger", MASK_SET);
    return set_values(m, "fmi2SetInteger", KIND_INTEGER, vr, nvr, value);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    GUARD("fmi2SetBoolean", MASK_SET);
    return set_values(m, "fmi2SetBoolean", KIND_BOOLEAN, vr, nvr, value);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    GUARD("fmi2SetString", MASK_SET);
    if (!check_vrs(m, "fmi2SetString", vr, nvr, value, 0, 0)) return escalate(m, fmi2Error);
    return fmi2OK;
}

/* ---------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    InstanceValues *copy;
    GUARD("fmi2GetFMUstate", MASK_FMUSTATE_GET);
    if (FMUstate == NULL) FAIL("fmi2GetFMUstate: FMUstate is NULL");
    copy = (InstanceValues *)*FMUstate;
    if (copy == NULL) {
        copy = (InstanceValues *)m->cb.allocateMemory(1, sizeof(InstanceValues));
        if (copy == NULL) FAIL("fmi2GetFMUstate: out of memory");
    }
    *copy = m->v;
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    const InstanceValues *copy = (const InstanceValues *)FMUstate;
    GUARD("fmi2SetFMUstate", MASK_FMUSTATE_SET);
    if (copy == NULL) FAIL("fmi2SetFMUstate: FMUstate is NULL");
    if (!valid_saved_state(copy->call_state)) FAIL("fmi2SetFMUstate: not a state of this FMU");
    m->v = *copy;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GUARD("fmi2FreeFMUstate", MASK_FMUSTATE_SET);
    if (FMUstate == NULL) FAIL("fmi2FreeFMUstate: FMUstate is NULL");
    if (*FMUstate != NULL) m->cb.freeMemory(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    GUARD("fmi2SerializedFMUstateSize", MASK_FMUSTATE_SET);
    if (FMUstate == NULL || size == NULL) FAIL("fmi2SerializedFMUstateSize: NULL argument");
    *size = SERIALIZED_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    GUARD("fmi2SerializeFMUstate", MASK_FMUSTATE_SET);
    if (FMUstate == NULL || serializedState == NULL) FAIL("fmi2SerializeFMUstate: NULL argument");
    if (size < SERIALIZED_SIZE)
        FAIL("fmi2SerializeFMUstate: buffer of %u bytes is too small, need %u", (unsigned)size, (unsigned)SERIALIZED_SIZE);
    serialize_values((const InstanceValues *)FMUstate, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    InstanceValues *copy;
    const char *problem;
    GUARD("fmi2DeSerializeFMUstate", MASK_FMUSTATE_SET);
    if (serializedState == NULL || FMUstate == NULL) FAIL("fmi2DeSerializeFMUstate: NULL argument");
    problem = deserialize_problem((const unsigned char *)serializedState, size);
    if (problem != NULL) FAIL("fmi2DeSerializeFMUstate: %s", problem);
    copy = (InstanceValues *)*FMUstate;
    if (copy == NULL) {
        copy = (InstanceValues *)m->cb.allocateMemory(1, sizeof(InstanceValues));
        if (copy == NULL) FAIL("fmi2DeSerializeFMUstate: out of memory");
    }
    memcpy(copy, (const unsigned char *)serializedState + sizeof(StateHeader), sizeof(InstanceValues));
    *FMUstate = copy;
    return fmi2OK;
}

/* ---------------------------------------------------------------- directional derivatives */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    size_t i, j;
    GUARD("fmi2GetDirectionalDerivative", MASK_GET & ~ST_ERROR);
    if (!check_vrs(m, "fmi2GetDirectionalDerivative", vUnknown_ref, nUnknown, dvUnknown, 0, NR) ||
        !check_vrs(m, "fmi2GetDirectionalDerivative", vKnown_ref, nKnown, dvKnown, 0, NR))
        return escalate(m, fmi2Error);
    update_if_dirty(m);
    for (i = 0; i < nUnknown; i++) {
        double sum = 0.0;
        for (j = 0; j < nKnown; j++) sum += model_partial(m, vUnknown_ref[i], vKnown_ref[j]) * dvKnown[j];
        dvUnknown[i] = sum;
    }
    return fmi2OK;
}

/* ---------------------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    GUARD("fmi2EnterEventMode", ST_EVENT | ST_CONT);
    m->v.call_state = ST_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    GUARD("fmi2NewDiscreteStates", ST_EVENT);
    if (info == NULL) FAIL("fmi2NewDiscreteStates: eventInfo is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    model_event_update(m, info);
    m->v.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    GUARD("fmi2EnterContinuousTimeMode", ST_EVENT);
    m->v.call_state = ST_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    GUARD("fmi2CompletedIntegratorStep", ST_CONT);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode == NULL || terminateSimulation == NULL) FAIL("fmi2CompletedIntegratorStep: NULL argument");
    model_completed_step(m);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    GUARD("fmi2SetTime", ST_EVENT | ST_CONT);
    if (!isfinite(time)) FAIL("fmi2SetTime: time is not finite");
    m->v.time = time;
    m->v.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    size_t k;
    GUARD("fmi2SetContinuousStates", ST_CONT);
    if (!check_states(m, "fmi2SetContinuousStates", x, nx, 1)) return escalate(m, fmi2Error);
    for (k = 0; k < nx; k++) m->v.r[STATE_VRS[k]] = x[k];
    m->v.dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    size_t k;
    GUARD("fmi2GetDerivatives", MASK_ME_GET);
    if (!check_states(m, "fmi2GetDerivatives", derivatives, nx, 0)) return escalate(m, fmi2Error);
    update_if_dirty(m);
    for (k = 0; k < nx; k++) derivatives[k] = m->v.r[DER_VRS[k]];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    GUARD("fmi2GetEventIndicators", MASK_ME_GET);
    if (ni != NZ) FAIL("fmi2GetEventIndicators: ni = %u, this FMU has %u event indicators", (unsigned)ni, (unsigned)NZ);
#if NZ > 0
    if (eventIndicators == NULL) FAIL("fmi2GetEventIndicators: eventIndicators is NULL");
    if (m->v.call_state != ST_ERROR) update_if_dirty(m);
    model_event_indicators(m, eventIndicators);
#else
    (void)eventIndicators;
#endif
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    size_t k;
    GUARD("fmi2GetContinuousStates", MASK_ME_GET);
    if (!check_states(m, "fmi2GetContinuousStates", x, nx, 0)) return escalate(m, fmi2Error);
    for (k = 0; k < nx; k++) x[k] = m->v.r[STATE_VRS[k]];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    size_t k;
    GUARD("fmi2GetNominalsOfContinuousStates", MASK_ME_GET | ST_INSTANTIATED);
    if (!check_states(m, "fmi2GetNominalsOfContinuousStates", x_nominal, nx, 0)) return escalate(m, fmi2Error);
    for (k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    GUARD("fmi2SetRealInputDerivatives", ST_INSTANTIATED | ST_INIT | ST_STEP_COMPLETE);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr != 0) FAIL("fmi2SetRealInputDerivatives: not supported (canInterpolateInputs is false)");
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    GUARD("fmi2GetRealOutputDerivatives", ST_STEP_COMPLETE | ST_STEP_FAILED | ST_TERMINATED);
    (void)vr;
    (void)order;
    (void)value;
    if (nvr != 0) FAIL("fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder is 0)");
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    fmi2Status s;
    double t = currentCommunicationPoint, h = communicationStepSize;
    GUARD("fmi2DoStep", ST_STEP_COMPLETE);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!isfinite(t) || !isfinite(h)) FAIL("fmi2DoStep: communication point or step size is not finite");
    if (h <= 0.0) FAIL("fmi2DoStep: communicationStepSize = %g must be positive", h);
    if (fabs(t - m->v.time) > 1e-9 * (1.0 + fabs(t)))
        FAIL("fmi2DoStep: currentCommunicationPoint = %.17g, but the FMU is at time %.17g", t, m->v.time);
    s = model_do_step(m, t, h);
    if (s > fmi2Warning) {
        m->v.call_state = ST_STEP_FAILED;
        return s;
    }
    m->v.time = t + h;
    m->v.dirty = 1;
    return s;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    GUARD("fmi2CancelStep", 0);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    GUARD("fmi2GetStatus", MASK_STATUS);
    if (value == NULL) FAIL("fmi2GetStatus: value is NULL");
    if (s != fmi2DoStepStatus) FAIL("fmi2GetStatus: status kind %d is not provided", (int)s);
    *value = m->v.call_state == ST_STEP_FAILED ? fmi2Error : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    GUARD("fmi2GetRealStatus", MASK_STATUS);
    if (value == NULL) FAIL("fmi2GetRealStatus: value is NULL");
    if (s != fmi2LastSuccessfulTime) FAIL("fmi2GetRealStatus: status kind %d is not provided", (int)s);
    *value = m->v.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    GUARD("fmi2GetIntegerStatus", MASK_STATUS);
    (void)s;
    (void)value;
    FAIL("fmi2GetIntegerStatus: no integer status is provided");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    GUARD("fmi2GetBooleanStatus", MASK_STATUS);
    if (value == NULL) FAIL("fmi2GetBooleanStatus: value is NULL");
    if (s != fmi2Terminated) FAIL("fmi2GetBooleanStatus: status kind %d is not provided", (int)s);
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    GUARD("fmi2GetStringStatus", MASK_STATUS);
    (void)s;
    (void)value;
    FAIL("fmi2GetStringStatus: no string status is provided");
}
