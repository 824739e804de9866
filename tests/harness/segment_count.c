/* segment_count: HydraulicBrake linked in statically from a test build
 * (-DSMARTBRAKE_TEST_COUNTERS), 10 s of Co-Simulation at 1 ms with a valve command that
 * changes at every step (7 V + 2 V sin(2 pi t / 1 s)), communication points t = k h as
 * importers compute them. Prints "SEGMENTS SHORTEST": the integration segments of all the
 * steps and the shortest one in s (17 significant digits).
 *
 * Compiled with -DHB_GUID="..." and -DVR_U_V=N from the FMU's variable table. C99. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

#define STEPS 10000
#define H 1e-3

void hydraulicbrake_test_counters(void *instance, long *segments, double *shortest);

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    (void)name;
    if (status >= fmi2Warning) fprintf(stderr, "[%s] %s\n", category, message);
}

int main(void) {
    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    const fmi2ValueReference vr = VR_U_V;
    fmi2Component c = fmi2Instantiate("plant", fmi2CoSimulation, HB_GUID, "", &callbacks, fmi2False, fmi2False);
    long segments = 0;
    double shortest = 0.0;
    int k;
    if (c == NULL || fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) > fmi2Warning ||
        fmi2EnterInitializationMode(c) > fmi2Warning || fmi2ExitInitializationMode(c) > fmi2Warning) {
        fprintf(stderr, "segment_count: initialization failed\n");
        return 1;
    }
    for (k = 0; k < STEPS; k++) {
        double t = k * H, u = 7.0 + 2.0 * sin(2.0 * 3.141592653589793 * t);
        if (fmi2SetReal(c, &vr, 1, &u) > fmi2Warning || fmi2DoStep(c, t, H, fmi2True) > fmi2Warning) {
            fprintf(stderr, "segment_count: step %d failed\n", k);
            return 1;
        }
    }
    hydraulicbrake_test_counters(c, &segments, &shortest);
    printf("%ld %.17g\n", segments, shortest);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
