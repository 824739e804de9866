/* The model-facing API shared by the FMI layers of every smartbrake FMU (FMI 2.0 in
 * fmu_src/fmi/, FMI 3.0 in fmu_src/fmi3/): the variable-info table, the call states, the
 * plain-value instance state and the callbacks that every model.c implements.
 *
 * Included by the layer's fmi_layer.h after it has defined
 *   FmuStatus       the status type of the callbacks (fmi2Status, or fmi3Status under the
 *                   FMI 2 names fmi2OK ... fmi2Fatal, which model.c uses),
 *   FmuEventInfo    what model_event_update fills (fmi2EventInfo's fields),
 *   FMU_LAYER_FIELDS the layer's own members of ModelInstance (callbacks, interface type).
 * One model.c thus compiles against either layer: no copy of the model.
 */
#ifndef FMU_MODEL_H
#define FMU_MODEL_H

#include <stddef.h>

/* Old glibc: glibc 2.29 added new versions of exp, exp2, log, log2 and pow, so a binary
 * linked against a newer glibc would need exp@GLIBC_2.29 and not load on RHEL 8 or Ubuntu
 * 18.04. Binding the references to the original versions (the same functions, without the
 * new errno-free wrappers) keeps the binaries at the plant's GLIBC_2.14 on x86_64 and at
 * the GLIBC_2.17 baseline on aarch64. smartbrake's build of the shipped binaries defines
 * FMU_GLIBC_COMPAT; a rebuild from sources/ links against the glibc it runs on and needs
 * none of this (and binding a version needs libm on the link line). */
#if defined(FMU_GLIBC_COMPAT) && defined(__linux__) && defined(__GLIBC__)
#if defined(__x86_64__)
#define FMU_GLIBC_BASE "GLIBC_2.2.5"
#elif defined(__aarch64__)
#define FMU_GLIBC_BASE "GLIBC_2.17"
#endif
#ifdef FMU_GLIBC_BASE
__asm__(".symver exp,exp@" FMU_GLIBC_BASE);
__asm__(".symver exp2,exp2@" FMU_GLIBC_BASE);
__asm__(".symver log,log@" FMU_GLIBC_BASE);
__asm__(".symver log2,log2@" FMU_GLIBC_BASE);
__asm__(".symver pow,pow@" FMU_GLIBC_BASE);
#endif
#endif

/* The layer's and the models' internal functions stay hidden even when an importer
 * compiles sources/ without -fvisibility=hidden (fmpy's CMake source-FMU path does):
 * the binary exports the fmi2 API and nothing else. */
#if defined(__GNUC__) && !defined(_WIN32)
#define FMU_INTERNAL __attribute__((visibility("hidden")))
#else
#define FMU_INTERNAL
#endif

/* What every message an instance logs begins with: its model time in s (in a step, the step's
 * communication point); smartbrake.master.fmu_log reads it back. */
#define TIME_PREFIX "t = %.9g s: "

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
    double r[NR > 0 ? NR : 1];
    int i[NI > 0 ? NI : 1];
    int b[NB > 0 ? NB : 1];
    unsigned char set_by_user[NVARS > 0 ? NVARS : 1];
    double time;
    int call_state;
    int dirty;
    ModelState model;
} InstanceValues;

/* The instance: the values, then what the layer of one FMI version keeps (FMU_LAYER_FIELDS,
 * defined by that layer's fmi_layer.h before it includes this file). */
typedef struct {
    InstanceValues v;
    char *instance_name;
    int logging_on;
    int log_calls;
    FMU_LAYER_FIELDS
} ModelInstance;

/* Access by variable name: R(m, p_c), I(m, mode), B(m, supply_limit). */
#define R(m, name) ((m)->v.r[VR_##name])
#define I(m, name) ((m)->v.i[VR_##name - VR_INT_BASE])
#define B(m, name) ((m)->v.b[VR_##name - VR_BOOL_BASE])

/* Logging for models: errors and warnings always go to the logger, info only with debug logging. */
FMU_INTERNAL void fmu_log_error(ModelInstance *m, const char *fmt, ...);
FMU_INTERNAL void fmu_log_warning(ModelInstance *m, const char *fmt, ...);
FMU_INTERNAL void fmu_log_info(ModelInstance *m, const char *fmt, ...);

/* ---- callbacks that every model.c implements (those of Model Exchange only with an ME
 * interface, model_partial only with directional derivatives) ---- */

/* Reset the model's own state after the start values were (re)applied: fmi2Instantiate, fmi2Reset. */
FMU_INTERNAL void model_reset(ModelInstance *m);

/* Check the parameters and compute initial states and outputs: fmi2ExitInitializationMode. */
FMU_INTERNAL FmuStatus model_initialize(ModelInstance *m);

/* Compute outputs and (ME) derivatives from the current states, inputs and time. */
FMU_INTERNAL void model_update(ModelInstance *m);

/* After an input or parameter was set, at the instance's current time. */
FMU_INTERNAL void model_inputs_changed(ModelInstance *m);

/* CS: advance from t to t + h; the layer sets the time afterwards. */
FMU_INTERNAL FmuStatus model_do_step(ModelInstance *m, double t, double h);

#if HAS_ME
/* ME: the discrete update in event mode, and the next time event. */
FMU_INTERNAL void model_event_update(ModelInstance *m, FmuEventInfo *info);

/* ME: after a completed integrator step, at the instance's current time. */
FMU_INTERNAL void model_completed_step(ModelInstance *m);
#endif

#if NZ > 0
/* ME: the NZ event indicators at the current point (a model with capabilities.event_indicators). */
FMU_INTERNAL void model_event_indicators(ModelInstance *m, double z[]);
#endif

#if HAS_DIRECTIONAL_DERIVATIVE
/* The exact partial derivative d(unknown)/d(known) at the current point; 0 where independent.
 * A model without directional derivatives (capabilities.directional_derivative = false)
 * has none: the layers take every partial as 0. */
FMU_INTERNAL double model_partial(ModelInstance *m, unsigned unknown_vr, unsigned known_vr);
#endif

#endif
