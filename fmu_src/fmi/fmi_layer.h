/* The shared FMI 2.0 layer of every smartbrake FMU.
 *
 * fmi_layer.c implements every fmi2 function once: the call-state machine, argument
 * checks, logging through the importer's logger, variable access through the generated
 * variable table (model_vars.h), FMU-state copy and value-only serialization.
 * A model supplies only the callbacks declared in fmu_model.h (model.c) and the
 * plain-value struct ModelState (model.h); the FMI 3.0 layer (fmu_src/fmi3/) takes the same.
 */
#ifndef FMI_LAYER_H
#define FMI_LAYER_H

#include <stddef.h>
#include "fmi2Functions.h"

/* FMI2_FUNCTION_PREFIX (FMI 2.0, section 2.1.1): compiled with -DFMI2_FUNCTION_PREFIX=Name_,
 * every fmi2 function is named Name_fmi2Xxx and so are the layer's and the model's external
 * functions, so several FMUs link statically into one binary. fmpy's copy of fmi2Functions.h
 * defines fmi2FullName without the prefix; the standard's definition is restored here (the
 * fmi2Xxx macros of the header expand fmi2FullName where they are used, so this applies). */
#ifdef FMI2_FUNCTION_PREFIX
#undef fmi2FullName
#define FMU_PASTE_(a, b) a##b
#define FMU_PASTE(a, b) FMU_PASTE_(a, b)
#define fmi2FullName(name) FMU_PASTE(FMI2_FUNCTION_PREFIX, name)
#define fmu_log_error fmi2FullName(fmu_log_error)
#define fmu_log_warning fmi2FullName(fmu_log_warning)
#define fmu_log_info fmi2FullName(fmu_log_info)
#define model_reset fmi2FullName(model_reset)
#define model_initialize fmi2FullName(model_initialize)
#define model_update fmi2FullName(model_update)
#define model_inputs_changed fmi2FullName(model_inputs_changed)
#define model_do_step fmi2FullName(model_do_step)
#define model_event_update fmi2FullName(model_event_update)
#define model_completed_step fmi2FullName(model_completed_step)
#define model_event_indicators fmi2FullName(model_event_indicators)
#define model_partial fmi2FullName(model_partial)
#endif

typedef fmi2Status FmuStatus;
typedef fmi2EventInfo FmuEventInfo;
#define FMU_LAYER_FIELDS \
    fmi2Type type;       \
    fmi2CallbackFunctions cb;

#include "fmu_model.h"

#endif
