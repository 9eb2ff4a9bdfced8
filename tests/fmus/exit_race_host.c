/* A C host that ends the process while another of its threads is inside FMI calls, as the JVM does
 * (System.exit, SIGINT, SIGTERM): the FMU's work thread steps it and reads its outputs in a loop,
 * and the main thread calls exit() after DELAY_MS. The process must end with status 0, not a crash
 * (OpenBLAS's destructor, run by exit(), used to pull its kernel table from under the work thread).
 * usage: exit_race_host BINARY RESOURCE_URI DELAY_MS OUT_VR [VR=VALUE ...] */
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"
#include "host_guid.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...)
{
    (void)e; (void)n; (void)s; (void)c; (void)m;
}

static fmi2DoStepTYPE *do_step;
static fmi2GetRealTYPE *get_real;
static fmi2Component comp;
static fmi2ValueReference out_vr;
static volatile long steps = 0;

static void *work(void *arg)
{
    (void)arg;
    double y;
    for (long k = 0;; ++k) {
        if (do_step(comp, k * 1.0, 1.0, fmi2True) > fmi2Warning) break;
        get_real(comp, &out_vr, 1, &y);
        steps = k + 1;
    }
    return NULL;
}

#define LOAD(T, name) T *name = (T *)dlsym(h, #name); if (!name) { printf("missing %s\n", #name); return 2; }

int main(int argc, char **argv)
{
    if (argc < 5) return 2;
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("dlopen failed: %s\n", dlerror()); return 2; }
    LOAD(fmi2InstantiateTYPE, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE, fmi2ExitInitializationMode)
    LOAD(fmi2SetRealTYPE, fmi2SetReal)
    do_step = (fmi2DoStepTYPE *)dlsym(h, "fmi2DoStep");
    get_real = (fmi2GetRealTYPE *)dlsym(h, "fmi2GetReal");
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    comp = fmi2Instantiate("race", fmi2CoSimulation, host_guid(argv[2]), argv[2], &cb, fmi2False, fmi2False);
    if (!comp) { printf("instantiate failed\n"); return 1; }
    int delay_ms = atoi(argv[3]);
    out_vr = (fmi2ValueReference)atoi(argv[4]);
    if (fmi2SetupExperiment(comp, fmi2False, 0.0, 0.0, fmi2False, 0.0) || fmi2EnterInitializationMode(comp) ||
        fmi2ExitInitializationMode(comp)) { printf("init failed\n"); return 1; }
    for (int i = 5; i < argc; ++i) {
        fmi2ValueReference vr = (fmi2ValueReference)atoi(argv[i]);
        double v = atof(strchr(argv[i], '=') + 1);
        fmi2SetReal(comp, &vr, 1, &v);
    }
    pthread_t t;
    pthread_create(&t, NULL, work, NULL);
    struct timespec ts = {delay_ms / 1000, (delay_ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
    printf("exit after %ld steps\n", steps);
    fflush(stdout);
    exit(0); /* the work thread is still inside the FMU */
}
