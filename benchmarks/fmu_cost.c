/* The FMUs' own cost per step: the closed loop of BrakeController and HydraulicBrake (or one
 * of them alone) stepped by direct calls into their binaries, with nothing else in the loop
 * but a copy of every output into a preallocated record (as the master records).
 *
 * Built as a shared library by benchmarks/bench_master.py and called through ctypes, so the
 * bare loop and the master's loop run in the same process on the same binaries; the time is
 * the process's CPU time (CLOCK_PROCESS_CPUTIME_ID). C99 + POSIX, no allocation in the loop. */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

typedef void *Component;
typedef int (*SetReal)(Component, const unsigned *, size_t, const double *);
typedef int (*GetReal)(Component, const unsigned *, size_t, double *);
typedef int (*SetInteger)(Component, const unsigned *, size_t, const int *);
typedef int (*DoStep)(Component, double, double, int);
typedef int (*Simple)(Component);
typedef int (*Setup)(Component, int, double, double, int, double);
typedef void (*Logger)(void *, const char *, int, const char *, const char *, ...);
typedef struct {
    Logger logger;
    void *(*allocate)(size_t, size_t);
    void (*free_memory)(void *);
    void *step_finished;
    void *environment;
} Callbacks;
typedef Component (*Instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
typedef void (*FreeInstance)(Component);

typedef struct {
    void *lib;
    Component c;
    SetReal set_real;
    GetReal get_real;
    SetInteger set_integer;
    DoStep do_step;
    FreeInstance free_instance;
} Fmu;

static void logger(void *env, const char *name, int status, const char *category, const char *message, ...) {
    (void)env;
    (void)category;
    if (status >= 3) fprintf(stderr, "fmu_cost: %s: %s\n", name, message);
}

static const Callbacks CALLBACKS = {logger, calloc, free, NULL, NULL};

/* Load, instantiate (CS) and initialize at t = 0 with one optional Integer parameter. */
static int open_fmu(Fmu *f, const char *so, const char *guid, const char *name, unsigned int_vr, int int_value,
                    int has_int) {
    Instantiate instantiate;
    Setup setup;
    Simple enter, exit_init;
    memset(f, 0, sizeof *f);
    f->lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) return -1;
    *(void **)&instantiate = dlsym(f->lib, "fmi2Instantiate");
    *(void **)&setup = dlsym(f->lib, "fmi2SetupExperiment");
    *(void **)&enter = dlsym(f->lib, "fmi2EnterInitializationMode");
    *(void **)&exit_init = dlsym(f->lib, "fmi2ExitInitializationMode");
    *(void **)&f->set_real = dlsym(f->lib, "fmi2SetReal");
    *(void **)&f->get_real = dlsym(f->lib, "fmi2GetReal");
    *(void **)&f->set_integer = dlsym(f->lib, "fmi2SetInteger");
    *(void **)&f->do_step = dlsym(f->lib, "fmi2DoStep");
    *(void **)&f->free_instance = dlsym(f->lib, "fmi2FreeInstance");
    if (!instantiate || !setup || !enter || !exit_init || !f->set_real || !f->get_real || !f->do_step) return -2;
    f->c = instantiate(name, 1 /* fmi2CoSimulation */, guid, "", &CALLBACKS, 0, 0);
    if (f->c == NULL) return -3;
    if (setup(f->c, 0, 0.0, 0.0, 0, 0.0) > 1 || enter(f->c) > 1) return -4;
    if (has_int && f->set_integer(f->c, &int_vr, 1, &int_value) > 1) return -5;
    if (exit_init(f->c) > 1) return -6;
    return 0;
}

static void close_fmu(Fmu *f) {
    if (f->c != NULL && f->free_instance != NULL) f->free_instance(f->c);
    if (f->lib != NULL) dlclose(f->lib);
}

static double cpu_now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* which: 0 the closed loop (controller, then plant: Gauss-Seidel), 1 the plant alone with
 * u_v = 8 V, 2 the controller alone. vr: plant inputs u_v, shaft_speed (2), plant outputs (4),
 * controller inputs p_ref, p_c, p_o, shaft_speed, u_v_open_loop (5), controller outputs, u_v
 * first (7), the controller's mode (1). record: n_steps x 11 doubles. Returns 0 or < 0; the CPU
 * seconds of the n steps in *cpu. */
int sb_fmu_cost(int which, const char *plant_so, const char *plant_guid, const char *ctrl_so, const char *ctrl_guid,
                const unsigned *vr, int mode, long n, double step, double p_ref, double speed, double *record,
                double *cpu) {
    const unsigned *p_in = vr, *p_out = vr + 2, *c_in = vr + 6, *c_out = vr + 11, mode_vr = vr[18];
    Fmu plant, ctrl;
    double pin[2], pout[4] = {0, 0, 0, 0}, cin[5], cout[7] = {8.0, 0, 0, 0, 0, 0, 0}, t0;
    long k;
    int rc = 0;
    memset(&plant, 0, sizeof plant);
    memset(&ctrl, 0, sizeof ctrl);
    if (which != 2 && (rc = open_fmu(&plant, plant_so, plant_guid, "plant", 0, 0, 0)) != 0) goto done;
    if (which != 1 && (rc = open_fmu(&ctrl, ctrl_so, ctrl_guid, "controller", mode_vr, mode, 1)) != 0) {
        rc -= 10;
        goto done;
    }
    if (which != 2) plant.get_real(plant.c, p_out, 4, pout);
    t0 = cpu_now();
    for (k = 0; k < n; k++) {
        double t = (double)k * step;
        if (which != 1) {
            cin[0] = p_ref;
            cin[1] = pout[0];
            cin[2] = pout[1];
            cin[3] = speed;
            cin[4] = 7.0;
            if (ctrl.set_real(ctrl.c, c_in, 5, cin) > 1 || ctrl.do_step(ctrl.c, t, step, 1) > 1 ||
                ctrl.get_real(ctrl.c, c_out, 7, cout) > 1) {
                rc = -20;
                break;
            }
        }
        if (which != 2) {
            pin[0] = cout[0];
            pin[1] = speed;
            if (plant.set_real(plant.c, p_in, 2, pin) > 1 || plant.do_step(plant.c, t, step, 1) > 1 ||
                plant.get_real(plant.c, p_out, 4, pout) > 1) {
                rc = -21;
                break;
            }
        }
        memcpy(record + 11 * k, pout, sizeof pout);
        memcpy(record + 11 * k + 4, cout, sizeof cout);
    }
    *cpu = cpu_now() - t0;
done:
    close_fmu(&ctrl);
    close_fmu(&plant);
    return rc;
}

/* The Drivetrain alone (CS), an NREL 5-MW emergency stop from rated speed with the inputs set
 * at every step: aero and generator torque 0 (grid loss), the brake torque ramped to brake_max
 * over ramp s, as ServoDyn deploys it. vr: aero_torque, generator_torque, brake_torque, then
 * the 4 outputs recorded (n_steps x 4 doubles into record). Returns 0 or < 0; the CPU seconds
 * of the n steps in *cpu. */
int sb_drivetrain_cost(const char *so, const char *guid, const unsigned *vr, long n, double step, double brake_max,
                       double ramp, double *record, double *cpu) {
    Fmu dt;
    double in[3] = {0.0, 0.0, 0.0}, t0;
    long k;
    int rc = open_fmu(&dt, so, guid, "drivetrain", 0, 0, 0);
    if (rc != 0) goto done;
    t0 = cpu_now();
    for (k = 0; k < n; k++) {
        double t = (double)k * step;
        in[2] = t < ramp ? brake_max * t / ramp : brake_max;
        if (dt.set_real(dt.c, vr, 3, in) > 1 || dt.do_step(dt.c, t, step, 1) > 1 ||
            dt.get_real(dt.c, vr + 3, 4, record + 4 * k) > 1) {
            rc = -21;
            break;
        }
    }
    *cpu = cpu_now() - t0;
done:
    close_fmu(&dt);
    return rc;
}
