/* dlopen_check LIB: load LIB with dlopen(RTLD_NOW), as the FMI Compliance Checker and other
 * C importers do, and look up fmi2Instantiate. Built without libm, so every maths symbol the
 * library uses must come from a dependency the library itself declares.
 * Exit 0 and "loaded" on success; 1 and dlerror() otherwise. */
#include <dlfcn.h>
#include <stdio.h>

int main(int argc, char **argv) {
    void *lib;
    if (argc != 2) {
        fprintf(stderr, "usage: dlopen_check LIB\n");
        return 2;
    }
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        fprintf(stderr, "%s\n", dlerror());
        return 1;
    }
    if (dlsym(lib, "fmi2Instantiate") == NULL) {
        fprintf(stderr, "no fmi2Instantiate: %s\n", dlerror());
        return 1;
    }
    printf("loaded %s\n", argv[1]);
    return 0;
}
