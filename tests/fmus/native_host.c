/* A minimal non-Python FMI 2.0 host for the tests: loads an extracted FMU's binary with dlopen,
 * runs it for N steps and prints the named outputs, one line per step. No Python involved.
 * usage: native_host BINARY RESOURCE_URI STEP N VR [VR ...] */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...)
{
    (void)e;
    fprintf(stderr, "[%d] %s %s: %s\n", s, n, c, m);
}

#define LOAD(T, name) T *name = (T *)dlsym(h, #name); if (!name) { printf("missing %s\n", #name); return 2; }

int main(int argc, char **argv)
{
    if (argc < 6) return 2;
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("dlopen failed: %s\n", dlerror()); return 2; }
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    LOAD(fmi2DoStepTYPE, fmi2DoStep)
    LOAD(fmi2GetRealTYPE, fmi2GetReal)
    LOAD(fmi2TerminateTYPE, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE, fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, "", argv[2], &cb, fmi2False, fmi2False);
    if (!c) { printf("instantiate failed\n"); return 1; }
    double h_step = atof(argv[3]);
    int n = atoi(argv[4]);
    int nv = argc - 5;
    fmi2ValueReference vr[64];
    double v[64];
    for (int i = 0; i < nv && i < 64; ++i) vr[i] = (fmi2ValueReference)atoi(argv[5 + i]);
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) ||
        fmi2EnterInitializationMode(c) || fmi2ExitInitializationMode(c)) { printf("init failed\n"); return 1; }
    for (int k = 0; k <= n; ++k) {
        if (fmi2GetReal(c, vr, (size_t)nv, v)) { printf("get failed\n"); return 1; }
        for (int i = 0; i < nv; ++i) printf(i ? " %.17g" : "%.17g", v[i]);
        printf("\n");
        if (k < n && fmi2DoStep(c, k * h_step, h_step, fmi2True)) { printf("step failed\n"); return 1; }
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
