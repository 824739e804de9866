/* The shared FMI 3.0 layer of every smartbrake FMU.
 *
 * fmi_layer.c (this folder) implements every fmi3 function once, over the same model
 * callbacks, variable table and plain-value state as the FMI 2.0 layer (fmu_src/fmi/):
 * the FMU built from here and the FMI 2.0 one share model.c and model_vars.h unchanged.
 * Reals are Float64, Integers Int32, Booleans Boolean; the independent variable "time" has
 * the value reference VR_TIME, after every variable of the table, and the event indicators
 * (Float64 variables event_indicator_1 ...) follow it.
 */
#ifndef FMI_LAYER_H
#define FMI_LAYER_H

#include <stddef.h>
#include "fmi3Functions.h"

/* model.c is written against the FMI 2.0 layer's names of the status and the event info;
 * here they name the FMI 3.0 equivalents (the status values are numbered alike). */
typedef fmi3Status fmi2Status;
#define fmi2OK fmi3OK
#define fmi2Warning fmi3Warning
#define fmi2Discard fmi3Discard
#define fmi2Error fmi3Error
#define fmi2Fatal fmi3Fatal
#define fmi2True 1
#define fmi2False 0
typedef struct {
    int newDiscreteStatesNeeded;
    int terminateSimulation;
    int nominalsOfContinuousStatesChanged;
    int valuesOfContinuousStatesChanged;
    int nextEventTimeDefined;
    double nextEventTime;
} fmi2EventInfo;

typedef fmi3Status FmuStatus;
typedef fmi2EventInfo FmuEventInfo;

/* The interface an instance was created for. */
typedef enum { IF_MODEL_EXCHANGE, IF_CO_SIMULATION } Interface;

/* m->type, under the FMI 2 layer's names of the interface types (model.c compares them). */
#define fmi2ModelExchange IF_MODEL_EXCHANGE
#define fmi2CoSimulation IF_CO_SIMULATION

#define FMU_LAYER_FIELDS                  \
    Interface type;                       \
    fmi3InstanceEnvironment environment;  \
    fmi3LogMessageCallback log_message;

#include "fmu_model.h"

#define VR_TIME NVARS
#define VR_Z_BASE (NVARS + 1) /* the NZ event indicators, generate.fmi3_event_indicators */

#endif
