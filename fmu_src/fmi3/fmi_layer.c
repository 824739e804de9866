/* The shared FMI 3.0 layer: every fmi3 entry point, written once for all smartbrake FMUs,
 * over the model callbacks of fmu_model.h. See fmi_layer.h. C99; no allocation or I/O in
 * the step path. The call-state machine, the argument checks and the escalation to the
 * Error state are those of the FMI 2.0 layer (fmu_src/fmi/fmi_layer.c), written once in
 * fmu_src/fmi/layer_common.h. */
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

/* Format behind the model time (TIME_PREFIX, if there is an instance: a message raised in fmi3DoStep
 * has the step's communication point), and emit. */
static void emit(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, const double *time, fmi3Status status,
                 const char *category, const char *fmt, va_list ap) {
    char buf[1024];
    size_t n = 0;
    if (log == NULL) return;
    if (time != NULL) {
        int k = snprintf(buf, sizeof buf, TIME_PREFIX, *time);
        if (k > 0 && (size_t)k < sizeof buf) n = (size_t)k;
    }
    vsnprintf(buf + n, sizeof buf - n, fmt, ap);
    log(env, status, category, buf); /* FMI 3.0: the message is text, not a format */
}

static void log_v(ModelInstance *m, fmi3Status status, const char *category, const char *fmt, va_list ap) {
    if (m == NULL) return;
    emit(m->log_message, m->environment, &m->v.time, status, category, fmt, ap);
}

static void instantiate_error(fmi3LogMessageCallback log, fmi3InstanceEnvironment env, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    emit(log, env, NULL, fmi3Error, "logStatusError", fmt, ap);
    va_end(ap);
}

/* The logCalls message of one entry point (layer_common.h's guard). */
static void log_call(ModelInstance *m, const char *fn) {
    if (m->log_message) m->log_message(m->environment, fmi3OK, "logCalls", fn);
}

/* FMU-state copies: FMI 3.0 has no memory callbacks. */
static void *layer_alloc(ModelInstance *m, size_t n) {
    (void)m;
    return malloc(n);
}

static void layer_free(ModelInstance *m, void *p) {
    (void)m;
    free(p);
}

typedef fmi3ValueReference FmuValueReference;
typedef fmi3Float64 FmuReal;
typedef fmi3Int32 FmuInteger;
typedef fmi3Boolean FmuBoolean;
#define STATE_MAGIC "SBFMU3S"
#define STEP_STATE_NAME "StepMode"
#define FMUSTATE_ARG "FMUState"
#include "layer_common.h"

/* ---------------------------------------------------------------- common functions */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    GUARD("fmi3SetDebugLogging", ANY_INSTANCE);
    return CHECKED(set_debug_logging(m, "fmi3SetDebugLogging", loggingOn, nCategories, categories));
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
    start_instance(m, "fmi3Instantiate", loggingOn);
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
    if (setup_experiment(m, "fmi3EnterInitializationMode", startTime, stopTimeDefined, stopTime) != fmi3OK)
        return fmi3Error;
    m->v.call_state = ST_INIT;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    GUARD("fmi3ExitInitializationMode", ST_INIT);
    return exit_initialization(m);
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
    restart(m);
    return fmi3OK;
}

/* ---------------------------------------------------------------- variable access */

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
    GUARD("fmi3GetInt32", MASK_GET);
    return get_values(m, "fmi3GetInt32", KIND_INTEGER, vr, nvr, values, nValues);
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    GUARD("fmi3GetBoolean", MASK_GET);
    return get_values(m, "fmi3GetBoolean", KIND_BOOLEAN, vr, nvr, values, nValues);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nValues) {
    GUARD("fmi3SetFloat64", MASK_SET);
    return set_values(m, "fmi3SetFloat64", KIND_REAL, vr, nvr, values, nValues);
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[],
                        size_t nValues) {
    GUARD("fmi3SetInt32", MASK_SET);
    return set_values(m, "fmi3SetInt32", KIND_INTEGER, vr, nvr, values, nValues);
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nValues) {
    GUARD("fmi3SetBoolean", MASK_SET);
    return set_values(m, "fmi3SetBoolean", KIND_BOOLEAN, vr, nvr, values, nValues);
}

/* The types this FMU has no variables of, and clocks: any value reference is refused. */
static fmi3Status no_variables(ModelInstance *m, const char *fn, size_t nvr, const char *what) {
    if (nvr != 0) FAIL("%s: this FMU has no %s", fn, what);
    return fmi3OK;
}

#define NO_VARIABLES(T, CT)                                                                             \
    fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, CT values[],       \
                          size_t nValues) {                                                             \
        GUARD("fmi3Get" #T, MASK_GET);                                                                  \
        (void)vr;                                                                                       \
        (void)values;                                                                                   \
        (void)nValues;                                                                                  \
        return no_variables(m, "fmi3Get" #T, nvr, #T " variables");                                     \
    }                                                                                                   \
    fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const CT values[], \
                          size_t nValues) {                                                             \
        GUARD("fmi3Set" #T, MASK_SET);                                                                  \
        (void)vr;                                                                                       \
        (void)values;                                                                                   \
        (void)nValues;                                                                                  \
        return no_variables(m, "fmi3Set" #T, nvr, #T " variables");                                     \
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
    return no_variables(m, "fmi3GetBinary", nvr, "Binary variables");
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
                         const fmi3Binary values[], size_t nValues) {
    GUARD("fmi3SetBinary", MASK_SET);
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return no_variables(m, "fmi3SetBinary", nvr, "Binary variables");
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    GUARD("fmi3GetClock", MASK_GET);
    (void)vr;
    (void)values;
    return no_variables(m, "fmi3GetClock", nvr, "clocks");
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    GUARD("fmi3SetClock", MASK_SET);
    (void)vr;
    (void)values;
    return no_variables(m, "fmi3SetClock", nvr, "clocks");
}

/* ---------------------------------------------------------------- dependencies */

#define NO_DEPENDENCIES "not provided (providesPerElementDependencies is false; the dependencies are in " \
                        "modelDescription.xml)"

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    GUARD("fmi3GetNumberOfVariableDependencies", ANY_INSTANCE & ~ST_ERROR);
    (void)valueReference;
    (void)nDependencies;
    FAIL("fmi3GetNumberOfVariableDependencies: " NO_DEPENDENCIES);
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
    FAIL("fmi3GetVariableDependencies: " NO_DEPENDENCIES);
}

/* ---------------------------------------------------------------- FMU state */

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    GUARD("fmi3GetFMUState", MASK_FMUSTATE_GET);
    return get_fmu_state(m, "fmi3GetFMUState", FMUState);
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState) {
    GUARD("fmi3SetFMUState", MASK_FMUSTATE_SET);
    return set_fmu_state(m, "fmi3SetFMUState", FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState) {
    GUARD("fmi3FreeFMUState", MASK_FMUSTATE_SET);
    return free_fmu_state(m, "fmi3FreeFMUState", FMUState);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size) {
    GUARD("fmi3SerializedFMUStateSize", MASK_FMUSTATE_SET);
    return serialized_size(m, "fmi3SerializedFMUStateSize", FMUState, size);
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size) {
    GUARD("fmi3SerializeFMUState", MASK_FMUSTATE_SET);
    return serialize_state(m, "fmi3SerializeFMUState", FMUState, (unsigned char *)serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    GUARD("fmi3DeserializeFMUState", MASK_FMUSTATE_SET);
    return deserialize_state(m, "fmi3DeserializeFMUState", (const unsigned char *)serializedState, size, FMUState);
}

/* ---------------------------------------------------------------- directional and adjoint derivatives */

/* The lengths of seed and sensitivity against those the derivative wants (want_seed,
 * want_sensitivity), then the value references of the unknowns and of the knowns, with the
 * array of one entry per unknown (per_unknown) and per known (per_known). */
static int check_derivative_args(ModelInstance *m, const char *fn, const fmi3ValueReference unknowns[],
                                 size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                 const fmi3Float64 per_unknown[], const fmi3Float64 per_known[], size_t nSeed,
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
    return check_vrs(m, fn, unknowns, nUnknowns, per_unknown, nUnknowns, 0, NR) &&
           check_vrs(m, fn, knowns, nKnowns, per_known, nKnowns, 0, NR);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    GUARD("fmi3GetDirectionalDerivative", MASK_GET & ~ST_ERROR);
    if (!check_derivative_args(m, "fmi3GetDirectionalDerivative", unknowns, nUnknowns, knowns, nKnowns, sensitivity,
                               seed, nSeed, nSensitivity, nKnowns, nUnknowns))
        return escalate(m, fmi3Error);
    directional_derivative(m, unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity);
    return fmi3OK;
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    size_t i, j;
    GUARD("fmi3GetAdjointDerivative", MASK_GET & ~ST_ERROR);
    /* seed has one entry per unknown, sensitivity one per known */
    if (!check_derivative_args(m, "fmi3GetAdjointDerivative", unknowns, nUnknowns, knowns, nKnowns, seed, sensitivity,
                               nSeed, nSensitivity, nUnknowns, nKnowns))
        return escalate(m, fmi3Error);
    update_if_dirty(m);
    for (j = 0; j < nKnowns; j++) { /* sensitivity = seed^T J */
        double sum = 0.0;
        for (i = 0; i < nUnknowns; i++) sum += seed[i] * partial(m, unknowns[i], knowns[j]);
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

#define MASK_CLOCKS (ANY_INSTANCE & ~ST_ERROR)

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    GUARD("fmi3GetIntervalDecimal", MASK_CLOCKS);
    (void)vr;
    (void)intervals;
    (void)qualifiers;
    return no_variables(m, "fmi3GetIntervalDecimal", nvr, "clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                   fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]) {
    GUARD("fmi3GetIntervalFraction", MASK_CLOCKS);
    (void)vr;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return no_variables(m, "fmi3GetIntervalFraction", nvr, "clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]) {
    GUARD("fmi3GetShiftDecimal", MASK_CLOCKS);
    (void)vr;
    (void)shifts;
    return no_variables(m, "fmi3GetShiftDecimal", nvr, "clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
                                fmi3UInt64 resolutions[]) {
    GUARD("fmi3GetShiftFraction", MASK_CLOCKS);
    (void)vr;
    (void)counters;
    (void)resolutions;
    return no_variables(m, "fmi3GetShiftFraction", nvr, "clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    GUARD("fmi3SetIntervalDecimal", MASK_CLOCKS);
    (void)vr;
    (void)intervals;
    return no_variables(m, "fmi3SetIntervalDecimal", nvr, "clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    GUARD("fmi3SetIntervalFraction", MASK_CLOCKS);
    (void)vr;
    (void)counters;
    (void)resolutions;
    return no_variables(m, "fmi3SetIntervalFraction", nvr, "clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]) {
    GUARD("fmi3SetShiftDecimal", MASK_CLOCKS);
    (void)vr;
    (void)shifts;
    return no_variables(m, "fmi3SetShiftDecimal", nvr, "clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    GUARD("fmi3SetShiftFraction", MASK_CLOCKS);
    (void)vr;
    (void)counters;
    (void)resolutions;
    return no_variables(m, "fmi3SetShiftFraction", nvr, "clocks");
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
    event_update(m, &info);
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
    completed_step(m);
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) {
    GUARD("fmi3SetTime", ST_EVENT | ST_CONT);
    return set_time(m, "fmi3SetTime", time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx) {
    GUARD("fmi3SetContinuousStates", ST_CONT);
    return set_continuous_states(m, "fmi3SetContinuousStates", x, nx);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 derivatives[], size_t nx) {
    GUARD("fmi3GetContinuousStateDerivatives", MASK_ME_GET);
    return get_continuous(m, "fmi3GetContinuousStateDerivatives", OF_DERIVATIVES, derivatives, nx);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 eventIndicators[], size_t ni) {
    GUARD("fmi3GetEventIndicators", MASK_ME_GET);
    if (ni != NZ) FAIL("fmi3GetEventIndicators: nEventIndicators = %u, this FMU has %u", (unsigned)ni, (unsigned)NZ);
    return get_event_indicators(m, "fmi3GetEventIndicators", eventIndicators);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx) {
    GUARD("fmi3GetContinuousStates", MASK_ME_GET);
    return get_continuous(m, "fmi3GetContinuousStates", OF_STATES, x, nx);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx) {
    GUARD("fmi3GetNominalsOfContinuousStates", MASK_ME_GET | ST_INSTANTIATED);
    return get_continuous(m, "fmi3GetNominalsOfContinuousStates", OF_NOMINALS, nominals, nx);
}

/* The number of event indicators or of continuous states. */
static fmi3Status get_count(ModelInstance *m, const char *fn, size_t *out, size_t n) {
    if (out == NULL) FAIL("%s: NULL argument", fn);
    *out = n;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nEventIndicators) {
    GUARD("fmi3GetNumberOfEventIndicators", ANY_INSTANCE & ~ST_ERROR);
    return get_count(m, "fmi3GetNumberOfEventIndicators", nEventIndicators, NZ);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nContinuousStates) {
    GUARD("fmi3GetNumberOfContinuousStates", ANY_INSTANCE & ~ST_ERROR);
    return get_count(m, "fmi3GetNumberOfContinuousStates", nContinuousStates, NX);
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
    s = check_step(m, "fmi3DoStep", t, h);
    if (s != fmi3OK) return s;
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
