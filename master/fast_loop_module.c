/* The Python extension module that carries fast_loop.c: nothing but its init function, so
 * that the package build (setup.py) compiles the step loop for the wheel's platform. The
 * master binds sb_run in the same library through ctypes (master/fast_loop.py); nothing is
 * compiled at run time. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>

#ifndef SB_FAST_LOOP_SHA256
#define SB_FAST_LOOP_SHA256 ""
#endif

/* The SHA-256 of the fast_loop.c this library was compiled from (setup.py defines it), so
 * that the master can tell a library left over from an older source. */
const char sb_fast_loop_sha256[] = SB_FAST_LOOP_SHA256;

static struct PyModuleDef fast_loop_module = {
    PyModuleDef_HEAD_INIT, "_fast_loop",
    "The master's C step loop (sb_run), bound through ctypes by smartbrake.master.fast_loop.",
    -1, NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__fast_loop(void) { return PyModule_Create(&fast_loop_module); }
