/* A minimal non-Python FMI 3.0 co-simulation host for the tests: loads an extracted FMU's binary with
 * dlopen and runs it alone. No Python involved (the FMU binary finds a Python, or its own runtime, by
 * itself).
 *
 *   native_host3 [--event-mode] FMU_DIR STEP N VR [VR ...]
 *
 * FMU_DIR is the extracted FMU: its modelDescription.xml gives modelIdentifier and instantiationToken
 * (read as a host reads them), the binary is FMU_DIR/binaries/x86_64-linux/MODELIDENTIFIER.so and the
 * resource path FMU_DIR/resources/ (absolute, trailing slash, as FMI 3.0 wants it).
 *
 * The sequence: fmi3InstantiateCoSimulation("host", token, resources, visible and logging off,
 * eventModeUsed with --event-mode, no early return, no intermediate variables); fmi3EnterInitializationMode
 * (no tolerance, start 0, no stop time); fmi3ExitInitializationMode; with --event-mode, fmi3UpdateDiscreteStates
 * until no update is needed, then fmi3EnterStepMode. Then for k = 0..N, t = k*STEP (k an integer counter):
 * fmi3GetFloat64 of the VRs, a CSV row "t,v1,v2,..." (every number %.17g, like fmusim17's rows); unless
 * k = N, fmi3DoStep(t, STEP, noSetFMUStatePriorToCurrentPoint true) (an early return is an error).
 * Finally fmi3Terminate and fmi3FreeInstance. No header row.
 *
 * Exit status 0; 1 when an FMI call fails (the failing call on stdout, the FMU's messages on stderr);
 * 2 on bad arguments, an unreadable model description or a binary that cannot be loaded. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"

#define MAX_VRS 256

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d] %s: %s\n", (int)status, category ? category : "", message ? message : "");
}

/* The value of attribute NAME (e.g. " instantiationToken=\"") in TEXT, into OUT; 0 if not found. */
static int attribute(const char *text, const char *name, char *out, size_t size)
{
    const char *a = strstr(text, name);
    if (!a) return 0;
    a += strlen(name);
    const char *e = strchr(a, '"');
    if (!e || (size_t)(e - a) >= size) return 0;
    memcpy(out, a, (size_t)(e - a));
    out[e - a] = 0;
    return 1;
}

#define LOAD(T, name)                                   \
    T *name = (T *)dlsym(h, #name);                     \
    if (!name) {                                        \
        printf("missing %s\n", #name);                  \
        return 2;                                       \
    }
#define CHECK(call)                                     \
    if ((call) != fmi3OK) {                             \
        printf("%s failed\n", #call);                   \
        return 1;                                       \
    }

int main(int argc, char **argv)
{
    int event_mode = 0, a = 1;
    if (argc > 1 && strcmp(argv[1], "--event-mode") == 0) event_mode = 1, a = 2;
    if (argc - a < 4) {
        fprintf(stderr, "usage: native_host3 [--event-mode] FMU_DIR STEP N VR [VR ...]\n");
        return 2;
    }
    const char *dir = argv[a];
    double step = atof(argv[a + 1]);
    long n = atol(argv[a + 2]);
    size_t nv = 0;
    fmi3ValueReference vr[MAX_VRS];
    fmi3Float64 v[MAX_VRS];
    for (int i = a + 3; i < argc && nv < MAX_VRS; ++i) vr[nv++] = (fmi3ValueReference)strtoul(argv[i], NULL, 10);

    static char text[1 << 20], path[4096], resources[4096], mid[256], token[256];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    FILE *f = fopen(path, "rb");
    if (!f) { printf("cannot read %s\n", path); return 2; }
    size_t k = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[k] = 0;
    if (!attribute(text, " modelIdentifier=\"", mid, sizeof mid) ||
        !attribute(text, " instantiationToken=\"", token, sizeof token)) {
        printf("%s: no modelIdentifier or instantiationToken\n", path);
        return 2;
    }
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", dir, mid);
    snprintf(resources, sizeof resources, "%s/resources/", dir);

    void *h = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("dlopen failed: %s\n", dlerror()); return 2; }
    LOAD(fmi3InstantiateCoSimulationTYPE, fmi3InstantiateCoSimulation)
    LOAD(fmi3EnterInitializationModeTYPE, fmi3EnterInitializationMode)
    LOAD(fmi3ExitInitializationModeTYPE, fmi3ExitInitializationMode)
    LOAD(fmi3UpdateDiscreteStatesTYPE, fmi3UpdateDiscreteStates)
    LOAD(fmi3EnterStepModeTYPE, fmi3EnterStepMode)
    LOAD(fmi3DoStepTYPE, fmi3DoStep)
    LOAD(fmi3GetFloat64TYPE, fmi3GetFloat64)
    LOAD(fmi3TerminateTYPE, fmi3Terminate)
    LOAD(fmi3FreeInstanceTYPE, fmi3FreeInstance)

    fmi3Instance c = fmi3InstantiateCoSimulation("host", token, resources, fmi3False, fmi3False,
                                                 event_mode ? fmi3True : fmi3False, fmi3False, NULL, 0, NULL,
                                                 logger, NULL);
    if (!c) { printf("instantiate failed\n"); return 1; }
    CHECK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0))
    CHECK(fmi3ExitInitializationMode(c))
    if (event_mode) {
        fmi3Boolean update = fmi3True, terminate = fmi3False, nominals, values, next_defined;
        fmi3Float64 next_time;
        while (update) {
            CHECK(fmi3UpdateDiscreteStates(c, &update, &terminate, &nominals, &values, &next_defined, &next_time))
            if (terminate) { printf("the FMU asked to terminate\n"); return 1; }
        }
        CHECK(fmi3EnterStepMode(c))
    }
    for (long i = 0; i <= n; ++i) {
        double t = (double)i * step;
        CHECK(fmi3GetFloat64(c, vr, nv, v, nv))
        printf("%.17g", t);
        for (size_t j = 0; j < nv; ++j) printf(",%.17g", v[j]);
        printf("\n");
        if (i == n) break;
        fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
        fmi3Float64 last = 0.0;
        CHECK(fmi3DoStep(c, t, step, fmi3True, &event, &terminate, &early, &last))
        if (early || terminate) { printf("fmi3DoStep returned early or asked to terminate\n"); return 1; }
    }
    CHECK(fmi3Terminate(c))
    fmi3FreeInstance(c);
    return 0;
}
