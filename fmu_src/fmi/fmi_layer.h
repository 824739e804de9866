/* The shared FMI 2.0 layer of every smartbrake FMU.
 *
 * fmi_layer.c implements every fmi2 function once: the call-state machine, argument
 * checks, logging through the importer's logger, variable access through the generated
 * variable table (model_vars.h), FMU-state copy and value-only serialization.
 * A model supplies only the callbacks declared at the end of this file (model.c) and the
 * plain-value struct ModelState (model.h).
 */
#ifndef FMI_LAYER_H
#define FMI_LAYER_H

#include <stddef.h>
#include "fmi2Functions.h"

/* The layer's and the models' internal functions stay hidden even when an importer
 * compiles sources/ without -fvisibility=hidden (fmpy's CMake source-FMU path does):
 * the binary exports the fmi2 API and nothing else. */
#if defined(__GNUC__) && !defined(_WIN32)
#define FMU_INTERNAL __attribute__((visibility("hidden")))
#else
#define FMU_INTERNAL
#endif

typedef enum {
    CAUS_PARAMETER, CAUS_CALCULATED_PARAMETER, CAUS_INPUT, CAUS_OUTPUT, CAUS_LOCAL
} Causality;

typedef enum {
    VAR_CONSTANT, VAR_FIXED, VAR_TUNABLE, VAR_DISCRETE, VAR_CONTINUOUS
} Variability;

typedef struct {
    const char *name;
    Causality causality;
    Variability variability;
    int has_min;
    double min;
    int has_max;
    double max;
    double start;
} VarInfo;

/* The call states of FMI 2.0 (ME and CS), one bit each so a function's legal states are a mask. */
typedef enum {
    ST_START_END = 1 << 0,
    ST_INSTANTIATED = 1 << 1,
    ST_INIT = 1 << 2,
    ST_EVENT = 1 << 3,
    ST_CONT = 1 << 4,
    ST_STEP_COMPLETE = 1 << 5,
    ST_STEP_FAILED = 1 << 6,
    ST_TERMINATED = 1 << 7,
    ST_ERROR = 1 << 8
} CallState;

#include "model_vars.h"
#include "model.h"

/* Everything that describes the instance's simulation state, values only (no pointers):
 * an FMU state is a copy of it, and serialization writes it as bytes behind a header. */
typedef struct {
    fmi2Real r[NR > 0 ? NR : 1];
    fmi2Integer i[NI > 0 ? NI : 1];
    fmi2Boolean b[NB > 0 ? NB : 1];
    unsigned char set_by_user[NVARS > 0 ? NVARS : 1];
    fmi2Real time;
    int call_state;
    int dirty;
    ModelState model;
} InstanceValues;

typedef struct {
    InstanceValues v;
    fmi2Type type;
    char *instance_name;
    fmi2CallbackFunctions cb;
    int logging_on;
    int log_calls;
} ModelInstance;

/* Access by variable name: R(m, p_c), I(m, mode), B(m, supply_limit). */
#define R(m, name) ((m)->v.r[VR_##name])
#define I(m, name) ((m)->v.i[VR_##name - VR_INT_BASE])
#define B(m, name) ((m)->v.b[VR_##name - VR_BOOL_BASE])

/* Logging for models: errors and warnings always go to the logger, info only with debug logging. */
FMU_INTERNAL void fmu_log_error(ModelInstance *m, const char *fmt, ...);
FMU_INTERNAL void fmu_log_warning(ModelInstance *m, const char *fmt, ...);
FMU_INTERNAL void fmu_log_info(ModelInstance *m, const char *fmt, ...);

/* ---- callbacks that every model.c implements ---- */

/* Reset the model's own state after the start values were (re)applied: fmi2Instantiate, fmi2Reset. */
FMU_INTERNAL void model_reset(ModelInstance *m);

/* Check the parameters and compute initial states and outputs: fmi2ExitInitializationMode. */
FMU_INTERNAL fmi2Status model_initialize(ModelInstance *m);

/* Compute outputs and (ME) derivatives from the current states, inputs and time. */
FMU_INTERNAL void model_update(ModelInstance *m);

/* After an input or parameter was set, at the instance's current time. */
FMU_INTERNAL void model_inputs_changed(ModelInstance *m);

/* CS: advance from t to t + h; the layer sets the time afterwards. */
FMU_INTERNAL fmi2Status model_do_step(ModelInstance *m, double t, double h);

/* ME: the discrete update in event mode, and the next time event. */
FMU_INTERNAL void model_event_update(ModelInstance *m, fmi2EventInfo *info);

/* ME: after a completed integrator step, at the instance's current time. */
FMU_INTERNAL void model_completed_step(ModelInstance *m);

/* The exact partial derivative d(unknown)/d(known) at the current point; 0 where independent. */
FMU_INTERNAL double model_partial(ModelInstance *m, unsigned unknown_vr, unsigned known_vr);

#endif
