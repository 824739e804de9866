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

/* Format behind the model time (TIME_PREFIX, if there is an instance: a message raised in fmi2DoStep
 * has the step's communication point), double every '%' (the message is the logger's format string:
 * importers that print it as it is, like fmpy, and importers that format it both show it right), and emit. */
static void emit(const fmi2CallbackFunctions *cb, const char *name, const double *time, fmi2Status status,
                 const char *category, const char *fmt, va_list ap) {
    char buf[512], msg[1024];
    size_t i, j = 0, n = 0;
    if (cb == NULL || cb->logger == NULL) return;
    if (time != NULL) {
        int k = snprintf(buf, sizeof buf, TIME_PREFIX, *time);
        if (k > 0 && (size_t)k < sizeof buf) n = (size_t)k;
    }
    vsnprintf(buf + n, sizeof buf - n, fmt, ap);
    for (i = 0; buf[i] != '\0' && j + 2 < sizeof msg; i++) {
        if (buf[i] == '%') msg[j++] = '%';
        msg[j++] = buf[i];
    }
    msg[j] = '\0';
    cb->logger(cb->componentEnvironment, name ? name : "?", status, category, msg);
}

static void log_v(ModelInstance *m, fmi2Status status, const char *category, const char *fmt, va_list ap) {
    if (m == NULL) return;
    emit(&m->cb, m->instance_name, &m->v.time, status, category, fmt, ap);
}

static void instantiate_error(const fmi2CallbackFunctions *cb, const char *name, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    emit(cb, name, NULL, fmi2Error, "logStatusError", fmt, ap);
    va_end(ap);
}

/* The logCalls message of one entry point (layer_common.h's guard). */
static void log_call(ModelInstance *m, const char *fn) {
    if (m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->instance_name, fmi2OK, "logCalls", fn);
}

/* FMU-state copies live in the importer's memory. */
static void *layer_alloc(ModelInstance *m, size_t n) { return m->cb.allocateMemory(1, n); }

static void layer_free(ModelInstance *m, void *p) { m->cb.freeMemory(p); }

typedef fmi2ValueReference FmuValueReference;
typedef fmi2Real FmuReal;
typedef fmi2Integer FmuInteger;
typedef fmi2Boolean FmuBoolean;
#define STATE_MAGIC "SBFMUST"
#define STEP_STATE_NAME "StepComplete"
#define FMUSTATE_ARG "FMUstate"
#include "layer_common.h"

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    GUARD("fmi2SetDebugLogging", ANY_INSTANCE);
    return CHECKED(set_debug_logging(m, "fmi2SetDebugLogging", loggingOn != fmi2False, nCategories, categories));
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
    start_instance(m, "fmi2Instantiate", loggingOn != fmi2False);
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
    return setup_experiment(m, "fmi2SetupExperiment", startTime, stopTimeDefined, stopTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    GUARD("fmi2EnterInitializationMode", ST_INSTANTIATED);
    m->v.call_state = ST_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GUARD("fmi2ExitInitializationMode", ST_INIT);
    return exit_initialization(m);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    GUARD("fmi2Terminate", MASK_TERMINATE);
    m->v.call_state = ST_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    GUARD("fmi2Reset", ANY_INSTANCE);
    restart(m);
    return fmi2OK;
}

/* ---------------------------------------------------------------- variable access */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    GUARD("fmi2GetReal", MASK_GET);
    return get_values(m, "fmi2GetReal", KIND_REAL, vr, nvr, value, nvr);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    GUARD("fmi2GetInteger", MASK_GET);
    return get_values(m, "fmi2GetInteger", KIND_INTEGER, vr, nvr, value, nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    GUARD("fmi2GetBoolean", MASK_GET);
    return get_values(m, "fmi2GetBoolean", KIND_BOOLEAN, vr, nvr, value, nvr);
}

/* No String variables: any value reference is refused. */
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    GUARD("fmi2GetString", MASK_GET);
    return CHECKED(check_vrs(m, "fmi2GetString", vr, nvr, value, nvr, 0, 0));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    GUARD("fmi2SetReal", MASK_SET);
    return set_values(m, "fmi2SetReal", KIND_REAL, vr, nvr, value, nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    GUARD("fmi2SetInteger", MASK_SET);
    return set_values(m, "fmi2SetInteger", KIND_INTEGER, vr, nvr, value, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    GUARD("fmi2SetBoolean", MASK_SET);
    return set_values(m, "fmi2SetBoolean", KIND_BOOLEAN, vr, nvr, value, nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    GUARD("fmi2SetString", MASK_SET);
    return CHECKED(check_vrs(m, "fmi2SetString", vr, nvr, value, nvr, 0, 0));
}

/* ---------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GUARD("fmi2GetFMUstate", MASK_FMUSTATE_GET);
    return get_fmu_state(m, "fmi2GetFMUstate", FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    GUARD("fmi2SetFMUstate", MASK_FMUSTATE_SET);
    return set_fmu_state(m, "fmi2SetFMUstate", FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    GUARD("fmi2FreeFMUstate", MASK_FMUSTATE_SET);
    return free_fmu_state(m, "fmi2FreeFMUstate", FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    GUARD("fmi2SerializedFMUstateSize", MASK_FMUSTATE_SET);
    return serialized_size(m, "fmi2SerializedFMUstateSize", FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    GUARD("fmi2SerializeFMUstate", MASK_FMUSTATE_SET);
    return serialize_state(m, "fmi2SerializeFMUstate", FMUstate, (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    GUARD("fmi2DeSerializeFMUstate", MASK_FMUSTATE_SET);
    return deserialize_state(m, "fmi2DeSerializeFMUstate", (const unsigned char *)serializedState, size, FMUstate);
}

/* ---------------------------------------------------------------- directional derivatives */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    GUARD("fmi2GetDirectionalDerivative", MASK_GET & ~ST_ERROR);
    if (!check_vrs(m, "fmi2GetDirectionalDerivative", vUnknown_ref, nUnknown, dvUnknown, nUnknown, 0, NR) ||
        !check_vrs(m, "fmi2GetDirectionalDerivative", vKnown_ref, nKnown, dvKnown, nKnown, 0, NR))
        return escalate(m, fmi2Error);
    directional_derivative(m, vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown);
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
    event_update(m, info);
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
    completed_step(m);
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    GUARD("fmi2SetTime", ST_EVENT | ST_CONT);
    return set_time(m, "fmi2SetTime", time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    GUARD("fmi2SetContinuousStates", ST_CONT);
    return set_continuous_states(m, "fmi2SetContinuousStates", x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    GUARD("fmi2GetDerivatives", MASK_ME_GET);
    return get_continuous(m, "fmi2GetDerivatives", OF_DERIVATIVES, derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    GUARD("fmi2GetEventIndicators", MASK_ME_GET);
    if (ni != NZ) FAIL("fmi2GetEventIndicators: ni = %u, this FMU has %u event indicators", (unsigned)ni, (unsigned)NZ);
    return get_event_indicators(m, "fmi2GetEventIndicators", eventIndicators);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    GUARD("fmi2GetContinuousStates", MASK_ME_GET);
    return get_continuous(m, "fmi2GetContinuousStates", OF_STATES, x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    GUARD("fmi2GetNominalsOfContinuousStates", MASK_ME_GET | ST_INSTANTIATED);
    return get_continuous(m, "fmi2GetNominalsOfContinuousStates", OF_NOMINALS, x_nominal, nx);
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
    s = check_step(m, "fmi2DoStep", t, h);
    if (s != fmi2OK) return s;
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

/* The status functions: value is not NULL, and the kind is the one provided. */
static fmi2Status check_status(ModelInstance *m, const char *fn, const void *value, fmi2StatusKind s,
                               fmi2StatusKind provided) {
    if (value == NULL) FAIL("%s: value is NULL", fn);
    if (s != provided) FAIL("%s: status kind %d is not provided", fn, (int)s);
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    GUARD("fmi2GetStatus", MASK_STATUS);
    if (check_status(m, "fmi2GetStatus", value, s, fmi2DoStepStatus) != fmi2OK) return fmi2Error;
    *value = m->v.call_state == ST_STEP_FAILED ? fmi2Error : fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    GUARD("fmi2GetRealStatus", MASK_STATUS);
    if (check_status(m, "fmi2GetRealStatus", value, s, fmi2LastSuccessfulTime) != fmi2OK) return fmi2Error;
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
    if (check_status(m, "fmi2GetBooleanStatus", value, s, fmi2Terminated) != fmi2OK) return fmi2Error;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    GUARD("fmi2GetStringStatus", MASK_STATUS);
    (void)s;
    (void)value;
    FAIL("fmi2GetStringStatus: no string status is provided");
}
