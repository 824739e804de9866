/* A minimal FMI 2.0 (or, built with -DFMU_LOOP_FMI3, FMI 3.0) Co-Simulation importer in C99,
 * for the portability tests.
 *
 *   fmu_loop plant PLANT_LIB            the plant alone: u_v = 7 V, 9 V from 0.1 s, 10 rad/s
 *   fmu_loop loop PLANT_LIB CTRL_LIB    the closed loop: p_ref = 1 MPa from 0.1 s
 *
 * Each run takes 2000 steps of 1 ms and prints one line per communication point,
 * "t p_c p_o u_v" in s, Pa, Pa, V with 17 significant digits. The libraries are loaded with
 * LoadLibrary on Windows (run under wine) and dlopen(RTLD_NOW) elsewhere (run natively or
 * under qemu-user). Built with -DFMU_LOOP_STATIC, the two FMUs are linked into this program
 * statically, compiled with FMI2_FUNCTION_PREFIX=HydraulicBrake_ and BrakeController_, and
 * the library arguments are ignored.
 *
 * The GUIDs and value references come from loop_config.h, which the test writes from the
 * FMUs' modelDescription.xml: PLANT_GUID, CTRL_GUID, VR_PLANT_U_V, VR_PLANT_SHAFT_SPEED,
 * VR_PLANT_P_C, VR_PLANT_P_O, VR_CTRL_P_REF, VR_CTRL_P_C, VR_CTRL_P_O, VR_CTRL_SHAFT_SPEED,
 * VR_CTRL_U_V. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef FMU_LOOP_FMI3
#include "fmi3FunctionTypes.h"
#define PREFIX "fmi3"
#else
#include "fmi2FunctionTypes.h"
#define PREFIX "fmi2"
#endif
#include "loop_config.h"

#if defined(FMU_LOOP_STATIC) && defined(FMU_LOOP_FMI3)
#error "the static link is FMI 2.0 only (FMI2_FUNCTION_PREFIX)"
#endif

#ifdef FMU_LOOP_STATIC
#elif defined(_WIN32)
#include <windows.h>
#else
#include <dlfcn.h>
#endif

#define STEPS 2000
#define H 1e-3

typedef void *Instance; /* fmi2Component, fmi3Instance */

#ifdef FMU_LOOP_FMI3
typedef struct {
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3SetFloat64TYPE *set_real;
    fmi3GetFloat64TYPE *get_real;
    fmi3DoStepTYPE *do_step;
    fmi3TerminateTYPE *terminate;
    fmi3FreeInstanceTYPE *free_instance;
} Api;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    if (status >= fmi3Warning) fprintf(stderr, "[%s] %s\n", category, message);
}
#define OK_STATUS(s) ((s) <= fmi3Warning)
#else
typedef struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Api;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    if (status >= fmi2Warning) fprintf(stderr, "[%s] %s: %s\n", category, name, message);
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};
#define OK_STATUS(s) ((s) <= fmi2Warning)
#endif

static void die(const char *what, const char *detail) {
    fprintf(stderr, "fmu_loop: %s%s%s\n", what, detail ? ": " : "", detail ? detail : "");
    exit(1);
}

#ifdef FMU_LOOP_STATIC

#define DECLARE(P)                                          \
    fmi2InstantiateTYPE P##fmi2Instantiate;                 \
    fmi2SetupExperimentTYPE P##fmi2SetupExperiment;         \
    fmi2EnterInitializationModeTYPE P##fmi2EnterInitializationMode; \
    fmi2ExitInitializationModeTYPE P##fmi2ExitInitializationMode; \
    fmi2SetRealTYPE P##fmi2SetReal;                         \
    fmi2GetRealTYPE P##fmi2GetReal;                         \
    fmi2DoStepTYPE P##fmi2DoStep;                           \
    fmi2TerminateTYPE P##fmi2Terminate;                     \
    fmi2FreeInstanceTYPE P##fmi2FreeInstance;
#define TABLE(P)                                                                               \
    {P##fmi2Instantiate, P##fmi2SetupExperiment, P##fmi2EnterInitializationMode,               \
     P##fmi2ExitInitializationMode, P##fmi2SetReal, P##fmi2GetReal, P##fmi2DoStep, P##fmi2Terminate, \
     P##fmi2FreeInstance}

DECLARE(HydraulicBrake_)
DECLARE(BrakeController_)

static Api load(const char *path, int is_controller) {
    static const Api plant = TABLE(HydraulicBrake_), ctrl = TABLE(BrakeController_);
    (void)path;
    return is_controller ? ctrl : plant;
}

#else

/* The pointers are copied with memcpy: C99 has no conversion between object and function
 * pointers (dlsym), nor between function pointer types without a warning (GetProcAddress). */
#ifdef _WIN32
typedef HMODULE Library;
#define OPEN(path) LoadLibraryA(path)
#define OPEN_ERROR() "LoadLibrary failed"
typedef FARPROC Symbol;
#define SYMBOL(lib, name) GetProcAddress(lib, name)
#else
typedef void *Library;
#define OPEN(path) dlopen(path, RTLD_NOW | RTLD_LOCAL)
#define OPEN_ERROR() dlerror()
typedef void *Symbol;
#define SYMBOL(lib, name) dlsym(lib, name)
#endif

static Api load(const char *path, int is_controller) {
    Api a;
    Library lib = OPEN(path);
    (void)is_controller;
    if (lib == NULL) die(OPEN_ERROR(), path);
#define GET(field, name)                              \
    do {                                              \
        Symbol p_ = SYMBOL(lib, name);                \
        if (p_ == NULL) die("missing symbol", name);  \
        memcpy(&a.field, &p_, sizeof a.field);        \
    } while (0)
#ifdef FMU_LOOP_FMI3
    GET(instantiate, "fmi3InstantiateCoSimulation");
    GET(set_real, "fmi3SetFloat64");
    GET(get_real, "fmi3GetFloat64");
#else
    GET(instantiate, "fmi2Instantiate");
    GET(setup_experiment, "fmi2SetupExperiment");
    GET(set_real, "fmi2SetReal");
    GET(get_real, "fmi2GetReal");
#endif
    GET(enter_init, PREFIX "EnterInitializationMode");
    GET(exit_init, PREFIX "ExitInitializationMode");
    GET(do_step, PREFIX "DoStep");
    GET(terminate, PREFIX "Terminate");
    GET(free_instance, PREFIX "FreeInstance");
#undef GET
    return a;
}

#endif

static void check(int ok, const char *what) {
    if (!ok) die("call failed", what);
}

#ifdef FMU_LOOP_FMI3
static Instance start(const Api *a, const char *name, const char *guid) {
    Instance c = a->instantiate(name, guid, NULL, false, false, false, false, NULL, 0, NULL, logger, NULL);
    if (c == NULL) die("fmi3InstantiateCoSimulation failed", name);
    check(OK_STATUS(a->enter_init(c, false, 0.0, 0.0, true, STEPS * H)), "fmi3EnterInitializationMode");
    return c;
}

static void set1(const Api *a, Instance c, unsigned vr, double v) {
    fmi3ValueReference r = vr;
    check(OK_STATUS(a->set_real(c, &r, 1, &v, 1)), "fmi3SetFloat64");
}

static double get1(const Api *a, Instance c, unsigned vr) {
    fmi3ValueReference r = vr;
    double v;
    check(OK_STATUS(a->get_real(c, &r, 1, &v, 1)), "fmi3GetFloat64");
    return v;
}

static void step(const Api *a, Instance c, double t, const char *what) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    check(OK_STATUS(a->do_step(c, t, H, true, &event, &terminate, &early, &last)) && last == t + H, what);
}
#else
static Instance start(const Api *a, const char *name, const char *guid) {
    Instance c = a->instantiate(name, fmi2CoSimulation, guid, "file:///", &CALLBACKS, fmi2False, fmi2False);
    if (c == NULL) die("fmi2Instantiate failed", name);
    check(OK_STATUS(a->setup_experiment(c, fmi2False, 0.0, 0.0, fmi2True, STEPS * H)), "fmi2SetupExperiment");
    check(OK_STATUS(a->enter_init(c)), "fmi2EnterInitializationMode");
    return c;
}

static void set1(const Api *a, Instance c, unsigned vr, double v) {
    fmi2ValueReference r = vr;
    check(OK_STATUS(a->set_real(c, &r, 1, &v)), "fmi2SetReal");
}

static double get1(const Api *a, Instance c, unsigned vr) {
    fmi2ValueReference r = vr;
    double v;
    check(OK_STATUS(a->get_real(c, &r, 1, &v)), "fmi2GetReal");
    return v;
}

static void step(const Api *a, Instance c, double t, const char *what) {
    check(OK_STATUS(a->do_step(c, t, H, fmi2True)), what);
}
#endif

int main(int argc, char **argv) {
    Api plant, ctrl;
    Instance p, c = NULL;
    int closed, k;
    double u_v = 7.0;
    if (argc < 3 || (strcmp(argv[1], "plant") != 0 && strcmp(argv[1], "loop") != 0) ||
        (strcmp(argv[1], "loop") == 0 && argc < 4)) {
        fprintf(stderr, "usage: fmu_loop plant PLANT_LIB | fmu_loop loop PLANT_LIB CTRL_LIB\n");
        return 2;
    }
    closed = strcmp(argv[1], "loop") == 0;
    plant = load(argv[2], 0);
    p = start(&plant, "plant", PLANT_GUID);
    set1(&plant, p, VR_PLANT_SHAFT_SPEED, 10.0);
    set1(&plant, p, VR_PLANT_U_V, u_v);
    check(OK_STATUS(plant.exit_init(p)), "plant ExitInitializationMode");
    if (closed) {
        ctrl = load(argv[3], 1);
        c = start(&ctrl, "controller", CTRL_GUID);
        check(OK_STATUS(ctrl.exit_init(c)), "controller ExitInitializationMode");
    }
    for (k = 0; k < STEPS; k++) {
        double t = k * H, p_c = get1(&plant, p, VR_PLANT_P_C), p_o = get1(&plant, p, VR_PLANT_P_O);
        if (closed) {
            set1(&ctrl, c, VR_CTRL_P_REF, t >= 0.1 - 1e-12 ? 1e6 : 0.0);
            set1(&ctrl, c, VR_CTRL_P_C, p_c);
            set1(&ctrl, c, VR_CTRL_P_O, p_o);
            set1(&ctrl, c, VR_CTRL_SHAFT_SPEED, 10.0);
            step(&ctrl, c, t, "controller DoStep");
            u_v = get1(&ctrl, c, VR_CTRL_U_V);
        } else {
            u_v = t >= 0.1 - 1e-12 ? 9.0 : 7.0;
        }
        printf("%.17g %.17g %.17g %.17g\n", t, p_c, p_o, u_v);
        set1(&plant, p, VR_PLANT_U_V, u_v);
        step(&plant, p, t, "plant DoStep");
    }
    printf("%.17g %.17g %.17g %.17g\n", STEPS * H, get1(&plant, p, VR_PLANT_P_C), get1(&plant, p, VR_PLANT_P_O), u_v);
    check(OK_STATUS(plant.terminate(p)), "plant Terminate");
    plant.free_instance(p);
    if (closed) {
        check(OK_STATUS(ctrl.terminate(c)), "controller Terminate");
        ctrl.free_instance(c);
    }
    return 0;
}
