/* The shared FMI 3.0 layer: every fmi3 entry point, written once for all smartbrake FMUs,
 * over the model callbacks of fmu_model.h. See fmi_layer.h. C99; no allocation or I/O in
 * the step path. The call-state machine, the argument checks and the escalation to the
 * Error state follow the FMI 2.0 layer (fmu_src/fmi/fmi_layer.c) function by function. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define FMI_LAYER_DEFINE_TABLES
#include "fmi_layer.h"

/* ---------------------------------------------------------------- masks */

#define ANY_INSTANCE (ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_CONT | ST_STEP_COMPLETE | ST_TERMINATED | ST_ERROR)
#define MASK_GET (ST_INIT | ST_EVENT | ST_CONT | ST_STEP_COMPLETE | ST_TERMINATED | ST_ERROR)
#define MASK_SET (ST_INSTANTIATED | ST_INIT | ST_EVENT | ST_CONT | ST_STEP_COMPLETE)
#define MASK_TERMINATE (ST_EVENT | ST_CONT | ST_STEP_COMPLETE)
#define MASK_FMUSTATE_GET (ST_INIT | ST_EVENT | ST_CONT | ST_STEP_COMPLETE | ST_TERMINATED)
#define MASK_FMUSTATE_SET (ANY_INSTANCE)
#define MASK_ME_GET (ST_INIT | ST_EVENT | ST_CONT | ST_TERMINATED | ST_ERROR)

/* ---------------------------------------------------------------- logging */

static void emit(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, fmi3Status status, const char *category,
                 const char *fmt, va_list ap) {
    char buf[1024];
    if (log == NULL) return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    log(env, status, category, buf); /* FMI 3.0: the message is text, not a format */
}

static void log_v(ModelInstance *m, fmi3Status status, const char *category, const char *fmt, va_list ap) {
    if (m == NULL) return;
    emit(m->log_message, m->environment, status, category, fmt, ap);
}

static void instantiate_error(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    emit(log, env, fmi3Error, "logStatusError", fmt, ap);
    va_end(ap);
}

void fmu_log_error(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    log_v(m, fmi3Error, "logStatusError", fmt, ap);
    va_end(ap);
}

void fmu_log_warning(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    log_v(m, fmi3Warning, "logStatusWarning", fmt, ap);
    va_end(ap);
}

void fmu_log_info(ModelInstance *m, const char *fmt, ...) {
    va_list ap;
    if (m == NULL || !m->logging_on) return;
    va_start(ap, fmt);
    log_v(m, fmi3OK, "logEvents", fmt, ap);
    va_end(ap);
}

/* ---------------------------------------------------------------- the guard */

/* The logCalls message of one entry point (layer_common.h's guard). */
static void log_call(ModelInstance *m, const char *fn) {
    if (m->log_message) m->log_message(m->environment, fmi3OK, "logCalls", fn);
}

#define STATE_MAGIC "SBFMU3S"
#define STEP_STATE_NAME "StepMode"
#include "layer_common.h"

static fmi3Status escalate(ModelInstance *m, fmi3Status status) {
    if (status == fmi3Error || status == fmi3Fatal) m->v.call_state = ST_ERROR;
    return status;
}

#define GUARD(fn, mask) \
    ModelInstance *m = (ModelInstance *)c; \
    if (m == NULL) return fmi3Error; \
    if (!guard(m, fn, mask)) return fmi3Error

#define FAIL(...) do { fmu_log_error(m, __VA_ARGS__); return escalate(m, fmi3Error); } while (0)

/* ---------------------------------------------------------------- common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    size_t k;
    GUARD("fmi3SetDebugLogging", ANY_INSTANCE);
    if (nCategories > 0 && categories == NULL) FAIL("fmi3SetDebugLogging: categories is NULL");
    m->logging_on = loggingOn ? 1 : 0;
    m->log_calls = 0;
    for (k = 0; k < nCategories; k++) {
        if (categories[k] == NULL) FAIL("fmi3SetDebugLogging: category %u is NULL", (unsigned)k);
        if (strcmp(categories[k], "logCalls") == 0) m->log_calls = 1;
        else if (strcmp(categories[k], "logStatusError") != 0 && strcmp(categories[k], "logStatusWarning") != 0 &&
                 strcmp(categories[k], "logEvents") != 0)
            FAIL("fmi3SetDebugLogging: unknown log category \"%s\"", categories[k]);
    }
    return fmi3OK;
}

static ModelInstance *instantiate(fmi3String name, fmi3String token, Interface type, int supported,
                                  fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    ModelInstance *m;
    size_t len;
    if (name == NULL || name[0] == '\0') {
        instantiate_error(log, env, "fmi3Instantiate: missing instance name");
        return NULL;
    }
    if (token == NULL || strcmp(token, MODEL_GUID) != 0) {
        instantiate_error(log, env, "fmi3Instantiate: wrong instantiation token %s, expected %s",
                          token ? token : "(null)", MODEL_GUID);
        return NULL;
    }
    if (!supported) {
        instantiate_error(log, env, "fmi3Instantiate: %s does not support this interface type", MODEL_IDENTIFIER_STR);
        return NULL;
    }
    m = (ModelInstance *)calloc(1, sizeof(ModelInstance));
    if (m == NULL) return NULL;
    len = strlen(name);
    m->instance_name = (char *)malloc(len + 1);
    if (m->instance_name == NULL) {
        free(m);
        return NULL;
    }
    memcpy(m->instance_name, name, len + 1);
    m->type = type;
    m->environment = env;
    m->log_message = log;
    m->logging_on = loggingOn ? 1 : 0;
    apply_start_values(m);
    m->v.call_state = ST_INSTANTIATED;
    fmu_log_info(m, "fmi3Instantiate: %s instantiated", MODEL_IDENTIFIER_STR);
    return m;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath;
    (void)visible;
    return instantiate(instanceName, instantiationToken, IF_MODEL_EXCHANGE, HAS_ME, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* never returns early */
    (void)requiredIntermediateVariables;
    (void)intermediateUpdate;
    if (eventModeUsed) {
        instantiate_error(logMessage, instanceEnvironment,
                          "fmi3InstantiateCoSimulation: event mode is not provided (hasEventMode is false)");
        return NULL;
    }
    if (nRequiredIntermediateVariables != 0) {
        instantiate_error(logMessage, instanceEnvironment,
                          "fmi3InstantiateCoSimulation: no intermediate variables are provided");
        return NULL;
    }
    return instantiate(instanceName, instantiationToken, IF_CO_SIMULATION, HAS_CS, loggingOn, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    instantiate_error(logMessage, instanceEnvironment, "fmi3InstantiateScheduledExecution: %s does not provide "
                      "Scheduled Execution", MODEL_IDENTIFIER_STR);
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c) {
    ModelInstance *m = (ModelInstance *)c;
    if (m == NULL) return;
    free(m->instance_name);
    free(m);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    GUARD("fmi3EnterInitializationMode", ST_INSTANTIATED);
    (void)toleranceDefined;
    (void)tolerance;
    if (!isfinite(startTime)) FAIL("fmi3EnterInitializationMode: startTime is not finite");
    if (stopTimeDefined && (!isfinite(stopTime) || stopTime < startTime))
        FAIL("fmi3EnterInitializationMode: stopTime %g is before startTime %g", stopTime, startTime);
    m->v.time = startTime;
    m->v.call_state = ST_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    fmi3Status s;
    GUARD("fmi3ExitInitializationMode", ST_INIT);
    s = model_initialize(m);
    if (s > fmi3Warning) return escalate(m, s);
    m->v.dirty = 1;
    update_if_dirty(m);
    m->v.call_state = m->type == IF_MODEL_EXCHANGE ? ST_EVENT : ST_STEP_COMPLETE;
    return s;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    GUARD("fmi3EnterEventMode", m->type == IF_MODEL_EXCHANGE ? (ST_EVENT | ST_CONT) : 0);
    m->v.call_state = ST_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    GUARD("fmi3Terminate", MASK_TERMINATE);
    m->v.call_state = ST_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    GUARD("fmi3Reset", ANY_INSTANCE);
    apply_start_values(m);
    m->v.call_state = ST_INSTANTIATED;
    return fmi3OK;
}

/* ---------------------------------------------------------------- variable access */

static int check_vrs(ModelInstance *m, const char *fn, const fmi3ValueReference vr[], size_t nvr, const void *values,
                     size_t nValues, unsigned lo, unsigned hi) {
    size_t k;
    if (nvr == 0) return 1;
    if (vr == NULL || values == NULL) {
        fmu_log_error(m, "%s: NULL value-reference or value array", fn);
        return 0;
    }
    if (nValues != nvr) { /* every variable is a scalar */
        fmu_log_error(m, "%s: nValues = %u, expected %u (one per scalar variable)", fn, (unsigned)nValues,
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

/* A Float64 by value reference: a variable of the table, the independent time (VR_TIME)
 * or an event indicator (VR_Z_BASE ...); 0 for any other value reference. */
static int float64_value(ModelInstance *m, fmi3ValueReference vr, double *out) {
    if (vr < NR) {
        *out = m->v.r[vr];
        return 1;
    }
    if (vr == VR_TIME) {
        *out = m->v.time;
        return 1;
    }
#if NZ > 0
    if (vr >= VR_Z_BASE && vr < VR_Z_BASE + NZ) {
        double z[NZ];
        model_event_indicators(m, z);
        *out = z[vr - VR_Z_BASE];
        return 1;
    }
#endif
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[],
                          size_t nValues) {
    size_t k;
    double unused;
    GUARD("fmi3GetFloat64", MASK_GET);
    if (!check_vrs(m, "fmi3GetFloat64", vr, nvr, values, nValues, 0, (unsigned)-1)) return escalate(m, fmi3Error);
    for (k = 0; k < nvr; k++)
        if (!float64_value(m, vr[k], &unused)) FAIL("fmi3GetFloat64: bad value reference %u for this type", (unsigned)vr[k]);
    if (m->v.call_state != ST_ERROR) update_if_dirty(m);
    for (k = 0; k < nvr; k++) float64_value(m, vr[k], &values[k]);
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[],
                        size_t nValues) {
    size_t k;
    GUARD("fmi3GetInt32", MASK_GET);
    if (!check_vrs(m, "fmi3GetInt32", vr, nvr, values, nValues, VR_INT_BASE, VR_INT_BASE + NI))
        return escalate(m, fmi3Error);
    for (k = 0; k < nvr; k++) values[k] = (fmi3Int32)m->v.i[vr[k] - VR_INT_BASE];
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    size_t k;
    GUARD("fmi3GetBoolean", MASK_GET);
    if (!check_vrs(m, "fmi3GetBoolean", vr, nvr, values, nValues, VR_BOOL_BASE, VR_BOOL_BASE + NB))
        return escalate(m, fmi3Error);
    for (k = 0; k < nvr; k++) values[k] = m->v.b[vr[k] - VR_BOOL_BASE] ? fmi3True : fmi3False;
    return fmi3OK;
}

enum { KIND_FLOAT64, KIND_INT32, KIND_BOOLEAN };

/* All or nothing: every value is checked before any is stored. */
static fmi3Status set_values(ModelInstance *m, const char *fn, int kind, const fmi3ValueReference vr[], size_t nvr,
                             const void *values, size_t nValues) {
    static const unsigned lo[] = {0, VR_INT_BASE, VR_BOOL_BASE};
    static const unsigned hi[] = {NR, VR_INT_BASE + NI, VR_BOOL_BASE + NB};
    const fmi3Float64 *r = (const fmi3Float64 *)values;
    const fmi3Int32 *i = (const fmi3Int32 *)values;
    const fmi3Boolean *b = (const fmi3Boolean *)values;
    size_t k;
    if (!check_vrs(m, fn, vr, nvr, values, nValues, lo[kind], hi[kind])) return escalate(m, fmi3Error);
    for (k = 0; k < nvr; k++) {
        if (!settable(m, fn, vr[k])) return escalate(m, fmi3Error);
        if (kind == KIND_FLOAT64 && !in_range(m, fn, vr[k], r[k])) return escalate(m, fmi3Error);
        if (kind == KIND_INT32 && !in_range(m, fn, vr[k], (double)i[k])) return escalate(m, fmi3Error);
    }
    for (k = 0; k < nvr; k++) {
        if (kind == KIND_FLOAT64) m->v.r[vr[k]] = r[k];
        else if (kind == KIND_INT32) m->v.i[vr[k] - VR_INT_BASE] = (int)i[k];
        else m->v.b[vr[k] - VR_BOOL_BASE] = b[k] ? 1 : 0;
        m->v.set_by_user[vr[k]] = 1;
    }
    if (nvr > 0) {
        m->v.dirty = 1;
        model_inputs_changed(m);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    GUARD("fmi3SetFloat64", MASK_SET);
    return set_values(m, "fmi3SetFloat64", KIND_FLOAT64, vr, nvr, values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    GUARD("fmi3SetInt32", MASK_SET);
    return set_values(m, "fmi3SetInt32", KIND_INT32, vr, nvr, values, nValues);
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nValues) {
    GUARD("fmi3SetBoolean", MASK_SET);
    return set_values(m, "fmi3SetBoolean", KIND_BOOLEAN, vr, nvr, values, nValues);
}

/* The types this FMU has no variables of: any value reference is refused. */
#define NO_VARIABLES(T, CT)                                                                                   \
    fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, CT values[],             \
                          size_t nValues) {                                                                   \
        GUARD("fmi3Get" #T, MASK_GET);                                                                        \
        (void)vr;                                                                                             \
        (void)values;                                                                                         \
        (void)nValues;                                                                                        \
        if (nvr != 0) FAIL("fmi3Get" #T ": this FMU has no " #T " variables");                                \
        return fmi3OK;                                                                                        \
    }                                                                                                         \
    fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const CT values[],       \
                          size_t nValues) {                                                                   \
        GUARD("fmi3Set" #T, MASK_SET);                                                                        \
        (void)vr;                                                                                             \
        (void)values;                                                                                         \
        (void)nValues;                                                                                        \
        if (nvr != 0) FAIL("fmi3Set" #T ": this FMU has no " #T " variables");                                \
        return fmi3OK;                                                                                        \
    }

NO_VARIABLES(Float32, fmi3Float32)
NO_VARIABLES(Int8, fmi3Int8)
NO_VARIABLES(UInt8, fmi3UInt8)
NO_VARIABLES(Int16, fmi3Int16)
NO_VARIABLES(UInt16, fmi3UInt16)
NO_VARIABLES(UInt32, fmi3UInt32)
NO_VARIABLES(Int64, fmi3Int64)
NO_VARIABLES(UInt64, fmi3UInt64)
NO_VARIABLES(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    GUARD("fmi3GetBinary", MASK_GET);
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    if (nvr != 0) FAIL("fmi3GetBinary: this FMU has no Binary variables");
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    GUARD("fmi3SetBinary", MASK_SET);
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    if (nvr != 0) FAIL("fmi3SetBinary: this FMU has no Binary variables");
    return fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    GUARD("fmi3GetClock", MASK_GET);
    (void)vr;
    (void)values;
    if (nvr != 0) FAIL("fmi3GetClock: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    GUARD("fmi3SetClock", MASK_SET);
    (void)vr;
    (void)values;
    if (nvr != 0) FAIL("fmi3SetClock: this FMU has no clocks");
    return fmi3OK;
}

/* ---------------------------------------------------------------- dependencies */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    GUARD("fmi3GetNumberOfVariableDependencies", ANY_INSTANCE & ~ST_ERROR);
    (void)valueReference;
    (void)nDependencies;
    FAIL("fmi3GetNumberOfVariableDependencies: not provided (providesPerElementDependencies is false; "
         "the dependencies are in modelDescription.xml)");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    GUARD("fmi3GetVariableDependencies", ANY_INSTANCE & ~ST_ERROR);
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    FAIL("fmi3GetVariableDependencies: not provided (providesPerElementDependencies is false; "
         "the dependencies are in modelDescription.xml)");
}

/* ---------------------------------------------------------------- FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    InstanceValues *copy;
    GUARD("fmi3GetFMUState", MASK_FMUSTATE_GET);
    if (FMUState == NULL) FAIL("fmi3GetFMUState: FMUState is NULL");
    copy = (InstanceValues *)*FMUState;
    if (copy == NULL) {
        copy = (InstanceValues *)malloc(sizeof(InstanceValues));
        if (copy == NULL) FAIL("fmi3GetFMUState: out of memory");
    }
    *copy = m->v;
    *FMUState = copy;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    const InstanceValues *copy = (const InstanceValues *)FMUState;
    GUARD("fmi3SetFMUState", MASK_FMUSTATE_SET);
    if (copy == NULL) FAIL("fmi3SetFMUState: FMUState is NULL");
    if (!valid_saved_state(copy->call_state)) FAIL("fmi3SetFMUState: not a state of this FMU");
    m->v = *copy;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    GUARD("fmi3FreeFMUState", MASK_FMUSTATE_SET);
    if (FMUState == NULL) FAIL("fmi3FreeFMUState: FMUState is NULL");
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    GUARD("fmi3SerializedFMUStateSize", MASK_FMUSTATE_SET);
    if (FMUState == NULL || size == NULL) FAIL("fmi3SerializedFMUStateSize: NULL argument");
    *size = SERIALIZED_SIZE;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    GUARD("fmi3SerializeFMUState", MASK_FMUSTATE_SET);
    if (FMUState == NULL || serializedState == NULL) FAIL("fmi3SerializeFMUState: NULL argument");
    if (size < SERIALIZED_SIZE)
        FAIL("fmi3SerializeFMUState: buffer of %u bytes is too small, need %u", (unsigned)size, (unsigned)SERIALIZED_SIZE);
    serialize_values((const InstanceValues *)FMUState, serializedState);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    InstanceValues *copy;
    const char *problem;
    GUARD("fmi3DeserializeFMUState", MASK_FMUSTATE_SET);
    if (serializedState == NULL || FMUState == NULL) FAIL("fmi3DeserializeFMUState: NULL argument");
    problem = deserialize_problem(serializedState, size);
    if (problem != NULL) FAIL("fmi3DeserializeFMUState: %s", problem);
    copy = (InstanceValues *)*FMUState;
    if (copy == NULL) {
        copy = (InstanceValues *)malloc(sizeof(InstanceValues));
        if (copy == NULL) FAIL("fmi3DeserializeFMUState: out of memory");
    }
    memcpy(copy, serializedState + sizeof(StateHeader), sizeof(InstanceValues));
    *FMUState = copy;
    return fmi3OK;
}

/* ---------------------------------------------------------------- directional and adjoint derivatives */

static int check_derivative_args(ModelInstance *m, const char *fn, const fmi3ValueReference unknowns[],
                                 size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                 const fmi3Float64 seed[], size_t nSeed, const fmi3Float64 sensitivity[],
                                 size_t nSensitivity, size_t want_seed, size_t want_sensitivity) {
    if (!HAS_DIRECTIONAL_DERIVATIVE) {
        fmu_log_error(m, "%s: not provided by %s", fn, MODEL_IDENTIFIER_STR);
        return 0;
    }
    if (nSeed != want_seed || nSensitivity != want_sensitivity) {
        fmu_log_error(m, "%s: nSeed = %u and nSensitivity = %u, expected %u and %u", fn, (unsigned)nSeed,
                      (unsigned)nSensitivity, (unsigned)want_seed, (unsigned)want_sensitivity);
        return 0;
    }
    return check_vrs(m, fn, unknowns, nUnknowns, sensitivity, nUnknowns, 0, NR) &&
           check_vrs(m, fn, knowns, nKnowns, seed, nKnowns, 0, NR);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    size_t i, j;
    GUARD("fmi3GetDirectionalDerivative", MASK_GET & ~ST_ERROR);
    if (!check_derivative_args(m, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns, nKnowns, seed, nSeed,
                               sensitivity, nSensitivity, nKnowns, nUnknowns))
        return escalate(m, fmi3Error);
    update_if_dirty(m);
    for (i = 0; i < nUnknowns; i++) { /* sensitivity = J seed */
        double sum = 0.0;
        for (j = 0; j < nKnowns; j++) sum += model_partial(m, unknowns[i], knowns[j]) * seed[j];
        sensitivity[i] = sum;
    }
    return fmi3OK;
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    size_t i, j;
    GUARD("fmi3GetAdjointDerivative", MASK_GET & ~ST_ERROR);
    /* seed has one entry per unknown, sensitivity one per known: the check of check_derivative_args
     * with the roles of the arrays' lengths swapped */
    if (!HAS_DIRECTIONAL_DERIVATIVE) FAIL("fmi3GetAdjointDerivative: not provided by %s", MODEL_IDENTIFIER_STR);
    if (nSeed != nUnknowns || nSensitivity != nKnowns)
        FAIL("fmi3GetAdjointDerivative: nSeed = %u and nSensitivity = %u, expected %u and %u", (unsigned)nSeed,
             (unsigned)nSensitivity, (unsigned)nUnknowns, (unsigned)nKnowns);
    if (!check_vrs(m, "fmi3GetAdjointDerivative", unknowns, nUnknowns, seed, nUnknowns, 0, NR) ||
        !check_vrs(m, "fmi3GetAdjointDerivative", knowns, nKnowns, sensitivity, nKnowns, 0, NR))
        return escalate(m, fmi3Error);
    update_if_dirty(m);
    for (j = 0; j < nKnowns; j++) { /* sensitivity = seed^T J */
        double sum = 0.0;
        for (i = 0; i < nUnknowns; i++) sum += seed[i] * model_partial(m, unknowns[i], knowns[j]);
        sensitivity[j] = sum;
    }
    return fmi3OK;
}

/* ---------------------------------------------------------------- configuration mode and clocks */

/* No structural parameters: configuration mode is never legal. */
fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    GUARD("fmi3EnterConfigurationMode", 0);
    return fmi3Error;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    GUARD("fmi3ExitConfigurationMode", 0);
    return fmi3Error;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    GUARD("fmi3GetIntervalDecimal", ANY_INSTANCE & ~ST_ERROR);
    (void)vr;
    (void)intervals;
    (void)qualifiers;
    if (nvr != 0) FAIL("fmi3GetIntervalDecimal: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    GUARD("fmi3GetIntervalFraction", ANY_INSTANCE & ~ST_ERROR);
    (void)vr;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    if (nvr != 0) FAIL("fmi3GetIntervalFraction: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    GUARD("fmi3GetShiftDecimal", ANY_INSTANCE & ~ST_ERROR);
    (void)vr;
    (void)shifts;
    if (nvr != 0) FAIL("fmi3GetShiftDecimal: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    GUARD("fmi3GetShiftFraction", ANY_INSTANCE & ~ST_ERROR);
    (void)vr;
    (void)counters;
    (void)resolutions;
    if (nvr != 0) FAIL("fmi3GetShiftFraction: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    GUARD("fmi3SetIntervalDecimal", ANY_INSTANCE & ~ST_ERROR);
    (void)vr;
    (void)intervals;
    if (nvr != 0) FAIL("fmi3SetIntervalDecimal: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    GUARD("fmi3SetIntervalFraction", ANY_INSTANCE & ~ST_ERROR);
    (void)vr;
    (void)counters;
    (void)resolutions;
    if (nvr != 0) FAIL("fmi3SetIntervalFraction: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]) {
    GUARD("fmi3SetShiftDecimal", ANY_INSTANCE & ~ST_ERROR);
    (void)vr;
    (void)shifts;
    if (nvr != 0) FAIL("fmi3SetShiftDecimal: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    GUARD("fmi3SetShiftFraction", ANY_INSTANCE & ~ST_ERROR);
    (void)vr;
    (void)counters;
    (void)resolutions;
    if (nvr != 0) FAIL("fmi3SetShiftFraction: this FMU has no clocks");
    return fmi3OK;
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) {
    GUARD("fmi3EvaluateDiscreteStates", ST_EVENT);
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    FmuEventInfo info;
    GUARD("fmi3UpdateDiscreteStates", ST_EVENT);
    if (discreteStatesNeedUpdate == NULL || terminateSimulation == NULL || nominalsOfContinuousStatesChanged == NULL ||
        valuesOfContinuousStatesChanged == NULL || nextEventTimeDefined == NULL || nextEventTime == NULL)
        FAIL("fmi3UpdateDiscreteStates: NULL argument");
    memset(&info, 0, sizeof info);
    model_event_update(m, &info);
    m->v.dirty = 1;
    *discreteStatesNeedUpdate = info.newDiscreteStatesNeeded ? fmi3True : fmi3False;
    *terminateSimulation = info.terminateSimulation ? fmi3True : fmi3False;
    *nominalsOfContinuousStatesChanged = info.nominalsOfContinuousStatesChanged ? fmi3True : fmi3False;
    *valuesOfContinuousStatesChanged = info.valuesOfContinuousStatesChanged ? fmi3True : fmi3False;
    *nextEventTimeDefined = info.nextEventTimeDefined ? fmi3True : fmi3False;
    *nextEventTime = info.nextEventTime;
    return fmi3OK;
}

/* ---------------------------------------------------------------- Model Exchange */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    GUARD("fmi3EnterContinuousTimeMode", m->type == IF_MODEL_EXCHANGE ? ST_EVENT : 0);
    m->v.call_state = ST_CONT;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    GUARD("fmi3CompletedIntegratorStep", ST_CONT);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode == NULL || terminateSimulation == NULL) FAIL("fmi3CompletedIntegratorStep: NULL argument");
    model_completed_step(m);
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    GUARD("fmi3SetTime", ST_EVENT | ST_CONT);
    if (!isfinite(time)) FAIL("fmi3SetTime: time is not finite");
    m->v.time = time;
    m->v.dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    size_t k;
    GUARD("fmi3SetContinuousStates", ST_CONT);
    if (!check_states(m, "fmi3SetContinuousStates", x, nx, 1)) return escalate(m, fmi3Error);
    for (k = 0; k < nx; k++) m->v.r[STATE_VRS[k]] = x[k];
    m->v.dirty = 1;
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx) {
    size_t k;
    GUARD("fmi3GetContinuousStateDerivatives", MASK_ME_GET);
    if (!check_states(m, "fmi3GetContinuousStateDerivatives", derivatives, nx, 0)) return escalate(m, fmi3Error);
    update_if_dirty(m);
    for (k = 0; k < nx; k++) derivatives[k] = m->v.r[DER_VRS[k]];
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni) {
    GUARD("fmi3GetEventIndicators", MASK_ME_GET);
    if (ni != NZ) FAIL("fmi3GetEventIndicators: nEventIndicators = %u, this FMU has %u", (unsigned)ni, (unsigned)NZ);
#if NZ > 0
    if (eventIndicators == NULL) FAIL("fmi3GetEventIndicators: eventIndicators is NULL");
    if (m->v.call_state != ST_ERROR) update_if_dirty(m);
    model_event_indicators(m, eventIndicators);
#else
    (void)eventIndicators;
#endif
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    size_t k;
    GUARD("fmi3GetContinuousStates", MASK_ME_GET);
    if (!check_states(m, "fmi3GetContinuousStates", x, nx, 0)) return escalate(m, fmi3Error);
    for (k = 0; k < nx; k++) x[k] = m->v.r[STATE_VRS[k]];
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    size_t k;
    GUARD("fmi3GetNominalsOfContinuousStates", MASK_ME_GET | ST_INSTANTIATED);
    if (!check_states(m, "fmi3GetNominalsOfContinuousStates", nominals, nx, 0)) return escalate(m, fmi3Error);
    for (k = 0; k < nx; k++) nominals[k] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators) {
    GUARD("fmi3GetNumberOfEventIndicators", ANY_INSTANCE & ~ST_ERROR);
    if (nEventIndicators == NULL) FAIL("fmi3GetNumberOfEventIndicators: NULL argument");
    *nEventIndicators = NZ;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates) {
    GUARD("fmi3GetNumberOfContinuousStates", ANY_INSTANCE & ~ST_ERROR);
    if (nContinuousStates == NULL) FAIL("fmi3GetNumberOfContinuousStates: NULL argument");
    *nContinuousStates = NX;
    return fmi3OK;
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    GUARD("fmi3EnterStepMode", 0); /* only after event mode, which is not provided */
    return fmi3Error;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[],
                                    fmi3Float64 values[], size_t nValues) {
    GUARD("fmi3GetOutputDerivatives", ST_STEP_COMPLETE | ST_TERMINATED);
    (void)vr;
    (void)orders;
    (void)values;
    (void)nValues;
    if (nvr != 0) FAIL("fmi3GetOutputDerivatives: not provided (maxOutputDerivativeOrder is 0)");
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    fmi3Status s;
    double t = currentCommunicationPoint, h = communicationStepSize;
    GUARD("fmi3DoStep", m->type == IF_CO_SIMULATION ? ST_STEP_COMPLETE : 0);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL || lastSuccessfulTime == NULL)
        FAIL("fmi3DoStep: NULL argument");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = m->v.time;
    if (!isfinite(t) || !isfinite(h)) FAIL("fmi3DoStep: communication point or step size is not finite");
    if (h <= 0.0) FAIL("fmi3DoStep: communicationStepSize = %g must be positive", h);
    if (fabs(t - m->v.time) > 1e-9 * (1.0 + fabs(t)))
        FAIL("fmi3DoStep: currentCommunicationPoint = %.17g, but the FMU is at time %.17g", t, m->v.time);
    s = model_do_step(m, t, h);
    if (s > fmi3Warning) return escalate(m, s);
    m->v.time = t + h;
    m->v.dirty = 1;
    *lastSuccessfulTime = m->v.time;
    return s;
}

/* ---------------------------------------------------------------- Scheduled Execution */

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    GUARD("fmi3ActivateModelPartition", 0); /* no instance is ever Scheduled Execution */
    (void)clockReference;
    (void)activationTime;
    return fmi3Error;
}
