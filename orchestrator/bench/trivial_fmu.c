/*
 * The bench's trivial FMI 2.0 co-simulation FMUs: one-line models whose FMI calls cost almost nothing,
 * so that a master loop over them measures the master, not the models.
 *
 * Compiled twice by orchestrator/bench/trivial.py, with -DBENCH_INTEGRATOR or -DBENCH_GAIN:
 *
 *   BenchIntegrator  x += h * u over each step (explicit Euler);  u: input, x: output, x0: parameter
 *   BenchGain        y = c - u at every communication point;     u: input, y: output, c: parameter
 *
 * Both have two more parameters for tests of a master's error handling: fail_step_at and fail_get_at
 * (default -1: never); from that time on, fmi2DoStep (or fmi2GetReal) logs an error and returns fmi2Error.
 *
 * Every Real variable lives in one array indexed by its value reference. Every other FMI 2.0
 * co-simulation function exists (fmpy, libcosim and Ecos look them all up) and either does what
 * FMI asks of such a model or returns fmi2Error for a feature the model description does not claim.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

enum { VR_U = 0, VR_OUT = 1, VR_PAR = 2, VR_FAIL_STEP = 3, VR_FAIL_GET = 4, N_REAL = 5 };
#if defined(BENCH_INTEGRATOR)
#define MODEL_GUID "{b3e1c0de-0000-4000-8000-000000000001}"
static const fmi2Real START[N_REAL] = {0.0, 0.0, 0.0, -1.0, -1.0};
#elif defined(BENCH_GAIN)
#define MODEL_GUID "{b3e1c0de-0000-4000-8000-000000000002}"
static const fmi2Real START[N_REAL] = {0.0, 1.0, 1.0, -1.0, -1.0};
#else
#error "define BENCH_INTEGRATOR or BENCH_GAIN"
#endif

typedef struct {
    fmi2Real r[N_REAL];
    fmi2Real time;
    fmi2CallbackFunctions cb;
    char name[64];
} Instance;

static void compute(Instance *m) {
#if defined(BENCH_GAIN)
    m->r[VR_OUT] = m->r[VR_PAR] - m->r[VR_U];
#else
    (void)m;
#endif
}

static void fail(Instance *m, const char *msg) {
    if (m && m->cb.logger) m->cb.logger(m->cb.componentEnvironment, m->name, fmi2Error, "logStatusError", msg);
}

/* the failure a test asked for with fail_step_at or fail_get_at (a time >= 0), if it is due */
static int requested_failure(Instance *m, int vr, const char *call) {
    char msg[128];
    if (m->r[vr] < 0.0 || m->time < m->r[vr]) return 0;
    snprintf(msg, sizeof(msg), "%s: failure requested at t = %.17g", call, m->time);
    fail(m, msg);
    return 1;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    (void)c; (void)on; (void)n; (void)cats;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    (void)resources; (void)visible; (void)logging;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, MODEL_GUID) != 0) return NULL;
    Instance *m = (Instance *)calloc(1, sizeof(Instance));
    if (!m) return NULL;
    memcpy(m->r, START, sizeof(START));
    if (cb) m->cb = *cb;
    strncpy(m->name, name ? name : "", sizeof(m->name) - 1);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    ((Instance *)c)->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Instance *m = (Instance *)c;
#if defined(BENCH_INTEGRATOR)
    m->r[VR_OUT] = m->r[VR_PAR];
#endif
    compute(m);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    Instance *m = (Instance *)c;
    memcpy(m->r, START, sizeof(START));
    m->time = 0.0;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Instance *m = (Instance *)c;
    if (requested_failure(m, VR_FAIL_GET, "fmi2GetReal")) return fmi2Error;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL) { fail(m, "fmi2GetReal: unknown value reference"); return fmi2Error; }
        v[i] = m->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Instance *m = (Instance *)c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REAL || vr[i] == VR_OUT) { fail(m, "fmi2SetReal: not an input or parameter"); return fmi2Error; }
        m->r[vr[i]] = v[i];
    }
    compute(m);
    return fmi2OK;
}

/* no Integer, Boolean or String variables: only empty requests succeed */
#define NO_VARIABLES(NAME, T, CONST)                                                              \
    fmi2Status NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, CONST T v[]) {      \
        (void)vr; (void)v;                                                                        \
        if (n == 0) return fmi2OK;                                                                \
        fail((Instance *)c, #NAME ": the model has no such variable");                            \
        return fmi2Error;                                                                         \
    }
NO_VARIABLES(fmi2GetInteger, fmi2Integer, )
NO_VARIABLES(fmi2GetBoolean, fmi2Boolean, )
NO_VARIABLES(fmi2GetString, fmi2String, )
NO_VARIABLES(fmi2SetInteger, fmi2Integer, const)
NO_VARIABLES(fmi2SetBoolean, fmi2Boolean, const)
NO_VARIABLES(fmi2SetString, fmi2String, const)

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance *m = (Instance *)c;
    (void)noSetPrior;
    if (!(h > 0.0)) { fail(m, "fmi2DoStep: the step must be > 0"); return fmi2Error; }
    if (requested_failure(m, VR_FAIL_STEP, "fmi2DoStep")) return fmi2Error;
#if defined(BENCH_INTEGRATOR)
    m->r[VR_OUT] += h * m->r[VR_U];
#endif
    m->time = t + h;
    compute(m);
    return fmi2OK;
}

/* features the model description does not claim */
#define UNSUPPORTED(NAME, ARGS)                                                                   \
    fmi2Status NAME ARGS {                                                                        \
        fail((Instance *)c, #NAME ": not supported by this FMU");                                 \
        return fmi2Error;                                                                         \
    }
UNSUPPORTED(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s))
UNSUPPORTED(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s))
UNSUPPORTED(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s))
UNSUPPORTED(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n))
UNSUPPORTED(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n))
UNSUPPORTED(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s))
UNSUPPORTED(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                           const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                           fmi2Real dz[]))
UNSUPPORTED(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                          const fmi2Integer order[], const fmi2Real v[]))
UNSUPPORTED(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                           const fmi2Integer order[], fmi2Real v[]))
UNSUPPORTED(fmi2CancelStep, (fmi2Component c))
UNSUPPORTED(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v))
UNSUPPORTED(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v))
UNSUPPORTED(fmi2GetBooleanStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v))
UNSUPPORTED(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v))

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) { fail((Instance *)c, "fmi2GetRealStatus: unsupported kind"); return fmi2Error; }
    *v = ((Instance *)c)->time;
    return fmi2OK;
}
