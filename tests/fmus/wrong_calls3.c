/* The FMU-boundary battery for FMI 3.0: a C host that calls the FMU binary's FMI 3.0 functions wrongly, one
 * case per process (tests/fmus/test_wrong_calls3.py runs every case and lists them); the FMI 3.0 twin of
 * wrong_calls.c.
 *
 *   wrong_calls3 BINARY FMU_DIR CASE [OTHER_FMU_DIR]
 *
 * FMU_DIR is the extracted FMI 3.0 plant FMU (its modelDescription.xml gives the instantiationToken, as a
 * host reads it); OTHER_FMU_DIR another extracted FMI 3.0 FMU (a foreign state, a model that fails). The
 * value references come from the environment: VR_PARAM (a fixed Float64 parameter), VR_INT (an Int32
 * parameter), VR_INPUT (a Float64 input), VR_OUTPUT (a Float64 output), VR_TIME (the independent variable
 * time, the last value reference).
 *
 * Every call of a case is checked with EXPECT(call, status, text): the status it must return and a text
 * its log lines must contain (NULL: any). Each check prints "call -> status (expected ...)"; the first
 * mismatch prints "MISMATCH" and exits 1 (with KEEP_GOING set, the case goes on, to list every status).
 * Exit 0: the case held. A crash or a hang is the test's to see. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include "fmi2Functions.h"
#include "fmi3FunctionTypes.h"

static char logbuf[1 << 16];
static int failures = 0;
static int env_tag, env_tag2; /* the instance environments the host passes: the logger must get one of them */
static int wrong_env = 0;

static void logger(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m)
{
    if (e != &env_tag && e != &env_tag2) wrong_env = 1;
    printf("  log [%d] %s: %s\n", (int)s, c ? c : "(no category)", m ? m : "(no message)");
    size_t k = strlen(logbuf);
    snprintf(logbuf + k, sizeof logbuf - k, "%s\n", m ? m : "");
}

/* the FMI 2.0 logger, for the FMI 2.0 instances of the cross-standard cases */
static void logger2(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...)
{
    (void)e;
    printf("  log2 [%d] %s %s: %s\n", (int)s, n ? n : "", c ? c : "", m ? m : "");
    size_t k = strlen(logbuf);
    snprintf(logbuf + k, sizeof logbuf - k, "%s\n", m ? m : "");
}

static void expect(const char *what, int got, int want, const char *text)
{
    printf("%s -> %d (expected %d)\n", what, got, want);
    int bad = got != want;
    if (!bad && text && !strstr(logbuf, text)) {
        printf("MISMATCH: the log lacks \"%s\"\n", text);
        bad = 1;
    } else if (bad) {
        printf("MISMATCH: status %d, expected %d\n", got, want);
    }
    if (!bad && wrong_env) {
        printf("MISMATCH: the logger got an instance environment the host never passed\n");
        bad = 1;
    }
    fflush(stdout);
    logbuf[0] = 0;
    if (bad) {
        ++failures;
        if (!getenv("KEEP_GOING")) exit(1);
    }
}
#define EXPECT(call, want, text) expect(#call, (int)(call), want, text)
#define EXPECT_NULL(call, text) expect(#call, (call) != NULL, 0, text)
#define OK fmi3OK
#define ERR fmi3Error

/* the binary's functions */
static void *lib;
static fmi3InstantiateCoSimulationTYPE *Instantiate;
static fmi3InstantiateModelExchangeTYPE *InstantiateME;
static fmi3InstantiateScheduledExecutionTYPE *InstantiateSE;
static fmi3FreeInstanceTYPE *FreeInstance;
static fmi3EnterInitializationModeTYPE *Enter;
static fmi3ExitInitializationModeTYPE *Exit;
static fmi3EnterEventModeTYPE *EnterEvent;
static fmi3UpdateDiscreteStatesTYPE *UpdateDiscrete;
static fmi3EnterStepModeTYPE *EnterStep;
static fmi3TerminateTYPE *Terminate;
static fmi3ResetTYPE *Reset;
static fmi3SetDebugLoggingTYPE *SetDebugLogging;
static fmi3GetFloat64TYPE *GetFloat64;
static fmi3SetFloat64TYPE *SetFloat64;
static fmi3GetInt32TYPE *GetInt32;
static fmi3SetInt32TYPE *SetInt32;
static fmi3GetBooleanTYPE *GetBoolean;
static fmi3GetFloat32TYPE *GetFloat32;
static fmi3SetFloat32TYPE *SetFloat32;
static fmi3GetUInt64TYPE *GetUInt64;
static fmi3SetInt8TYPE *SetInt8;
static fmi3GetStringTYPE *GetString;
static fmi3GetBinaryTYPE *GetBinary;
static fmi3SetBinaryTYPE *SetBinary;
static fmi3GetClockTYPE *GetClock;
static fmi3DoStepTYPE *DoStep;
static fmi3GetFMUStateTYPE *GetState;
static fmi3SetFMUStateTYPE *SetState;
static fmi3FreeFMUStateTYPE *FreeState;
static fmi3SerializedFMUStateSizeTYPE *StateSize;
static fmi3SerializeFMUStateTYPE *Serialize;
static fmi3DeserializeFMUStateTYPE *Deserialize;
static fmi3GetDirectionalDerivativeTYPE *GetDirDer;
static fmi3EnterConfigurationModeTYPE *EnterConfig;
static fmi3GetIntervalDecimalTYPE *GetIntervalDecimal;
static fmi3GetOutputDerivativesTYPE *GetOutputDer;
static fmi3SetTimeTYPE *SetTime;
static fmi3GetNumberOfContinuousStatesTYPE *GetNumberOfStates;
static fmi3GetVersionTYPE *GetVersion;
/* FMI 2.0, for the cross-standard cases */
static fmi2InstantiateTYPE *Instantiate2;
static fmi2FreeInstanceTYPE *FreeInstance2;
static fmi2SetupExperimentTYPE *Setup2;
static fmi2EnterInitializationModeTYPE *Enter2;
static fmi2ExitInitializationModeTYPE *Exit2;
static fmi2DoStepTYPE *DoStep2;
static fmi2GetRealTYPE *GetReal2;

#define SYM(var, name)                                        \
    var = (void *)dlsym(lib, #name);                          \
    if (!var) {                                               \
        printf("the binary does not export %s\n", #name);    \
        exit(2);                                              \
    }

static void load(const char *binary)
{
    lib = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        printf("dlopen failed: %s\n", dlerror());
        exit(2);
    }
    SYM(Instantiate, fmi3InstantiateCoSimulation) SYM(InstantiateME, fmi3InstantiateModelExchange)
    SYM(InstantiateSE, fmi3InstantiateScheduledExecution) SYM(FreeInstance, fmi3FreeInstance)
    SYM(Enter, fmi3EnterInitializationMode) SYM(Exit, fmi3ExitInitializationMode) SYM(EnterEvent, fmi3EnterEventMode)
    SYM(UpdateDiscrete, fmi3UpdateDiscreteStates) SYM(EnterStep, fmi3EnterStepMode) SYM(Terminate, fmi3Terminate)
    SYM(Reset, fmi3Reset) SYM(SetDebugLogging, fmi3SetDebugLogging) SYM(GetFloat64, fmi3GetFloat64)
    SYM(SetFloat64, fmi3SetFloat64) SYM(GetInt32, fmi3GetInt32) SYM(SetInt32, fmi3SetInt32)
    SYM(GetBoolean, fmi3GetBoolean) SYM(GetFloat32, fmi3GetFloat32) SYM(SetFloat32, fmi3SetFloat32)
    SYM(GetUInt64, fmi3GetUInt64) SYM(SetInt8, fmi3SetInt8) SYM(GetString, fmi3GetString)
    SYM(GetBinary, fmi3GetBinary) SYM(SetBinary, fmi3SetBinary) SYM(GetClock, fmi3GetClock) SYM(DoStep, fmi3DoStep)
    SYM(GetState, fmi3GetFMUState) SYM(SetState, fmi3SetFMUState) SYM(FreeState, fmi3FreeFMUState)
    SYM(StateSize, fmi3SerializedFMUStateSize) SYM(Serialize, fmi3SerializeFMUState)
    SYM(Deserialize, fmi3DeserializeFMUState) SYM(GetDirDer, fmi3GetDirectionalDerivative)
    SYM(EnterConfig, fmi3EnterConfigurationMode) SYM(GetIntervalDecimal, fmi3GetIntervalDecimal)
    SYM(GetOutputDer, fmi3GetOutputDerivatives) SYM(SetTime, fmi3SetTime)
    SYM(GetNumberOfStates, fmi3GetNumberOfContinuousStates) SYM(GetVersion, fmi3GetVersion)
    SYM(Instantiate2, fmi2Instantiate) SYM(FreeInstance2, fmi2FreeInstance) SYM(Setup2, fmi2SetupExperiment)
    SYM(Enter2, fmi2EnterInitializationMode) SYM(Exit2, fmi2ExitInitializationMode) SYM(DoStep2, fmi2DoStep)
    SYM(GetReal2, fmi2GetReal)
}

/* The instantiationToken of an extracted FMU, read from its modelDescription.xml as a host does. */
static const char *host_token(const char *fmu_dir, char *out, size_t outlen)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/modelDescription.xml", fmu_dir);
    out[0] = 0;
    FILE *f = fopen(path, "rb");
    if (!f) return out;
    static char text[1 << 17];
    size_t k = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[k] = 0;
    const char *g = strstr(text, " instantiationToken=\"");
    if (g) {
        g += 21;
        const char *e = strchr(g, '"');
        if (e && (size_t)(e - g) < outlen) {
            memcpy(out, g, (size_t)(e - g));
            out[e - g] = 0;
        }
    }
    return out;
}

static char res[4200], res2[4200], uri[4200];
static char token[256], token2[256];
static int have_other = 0;
static fmi3ValueReference vr_param, vr_int, vr_input, vr_output, vr_time;

static fmi3Instance make_with(const char *name, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed)
{
    fmi3Instance c = Instantiate(name, token, res, fmi3False, fmi3True, eventModeUsed, earlyReturnAllowed, NULL, 0,
                                 &env_tag, logger, NULL);
    if (!c) {
        printf("MISMATCH: fmi3InstantiateCoSimulation of %s failed\n", name);
        exit(1);
    }
    logbuf[0] = 0;
    return c;
}

static fmi3Instance make(const char *name) { return make_with(name, fmi3False, fmi3False); }

static fmi3Instance make_initialized(const char *name)
{
    fmi3Instance c = make(name);
    EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
    EXPECT(Exit(c), OK, NULL);
    return c;
}

/* fmi3DoStep with its outputs (set to the wrong answer first), which must all be false on success, and
 * lastSuccessfulTime t + h (t when the step failed) */
static fmi3Status step(fmi3Instance c, double t, double h)
{
    fmi3Boolean event = fmi3True, terminate = fmi3True, early = fmi3True;
    double last = -12345.0;
    fmi3Status st = DoStep(c, t, h, fmi3True, &event, &terminate, &early, &last);
    if (st == OK && (event || terminate || early || last != t + h)) {
        printf("MISMATCH: fmi3DoStep(%g, %g) -> eventHandlingNeeded %d, terminateSimulation %d, earlyReturn %d, "
               "lastSuccessfulTime %.17g\n", t, h, (int)event, (int)terminate, (int)early, last);
        exit(1);
    }
    if (st == ERR && !(last == t || last == -12345.0 || (isnan(t) && isnan(last)))) {
        printf("MISMATCH: a failed fmi3DoStep(%g, %g) -> lastSuccessfulTime %.17g\n", t, h, last);
        exit(1);
    }
    return st;
}

/* n steps of h from 0 with the force input at 1 N, the output after each into out[n] */
static void run(fmi3Instance c, int n, double h, double *out)
{
    double f = 1.0;
    EXPECT(SetFloat64(c, &vr_input, 1, &f, 1), OK, NULL);
    for (int k = 0; k < n; ++k) {
        EXPECT(step(c, k * h, h), OK, NULL);
        EXPECT(GetFloat64(c, &vr_output, 1, &out[k], 1), OK, NULL);
    }
}

/* fmi3UpdateDiscreteStates with every output set to the wrong answer first: all false, no next event */
static void update_discrete(fmi3Instance c)
{
    fmi3Boolean a = fmi3True, b = fmi3True, d = fmi3True, e = fmi3True, f = fmi3True;
    double next = -1.0;
    EXPECT(UpdateDiscrete(c, &a, &b, &d, &e, &f, &next), OK, NULL);
    EXPECT(a || b || d || e || f, 0, NULL);
}

static long rss_kb(void)
{
    FILE *f = fopen("/proc/self/statm", "r");
    long pages = 0, resident = 0;
    if (f) {
        if (fscanf(f, "%ld %ld", &pages, &resident) != 2) resident = 0;
        fclose(f);
    }
    return resident * 4;
}

static void sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

/* two instances stepped at once from two threads */
typedef struct {
    fmi3Instance c;
    double out[20];
    int bad;
} Work;

static void *work(void *arg)
{
    Work *w = arg;
    double f = 1.0;
    fmi3Boolean ev, term, early;
    double last;
    if (SetFloat64(w->c, &vr_input, 1, &f, 1) != OK) w->bad = 1;
    for (int k = 0; k < 20 && !w->bad; ++k)
        if (DoStep(w->c, k * 10.0, 10.0, fmi3True, &ev, &term, &early, &last) != OK ||
            GetFloat64(w->c, &vr_output, 1, &w->out[k], 1) != OK)
            w->bad = 1;
    return NULL;
}

/* one instance, two threads: the stepper retries a call refused because the other thread was in one (a refused
 * call leaves the instance as it was), the reader reads time while the steps run; the stepper goes on until the
 * reader was refused a few times (at least 20 steps, at most MAX_SHARED) */
#define MAX_SHARED 500
#define SHARED_H 1000.0 /* s: a step long enough (milliseconds) that the other thread comes in during one */
typedef struct {
    fmi3Instance c;
    volatile int reader_started, done, reads_refused;
    double out[MAX_SHARED];
    int steps, bad, retries;
    int reads_ok;
} Shared;

static void *stepper(void *arg)
{
    Shared *s = arg;
    double f = 1.0;
    fmi3Boolean ev, term, early;
    double last;
    int tries = 0;
    while (!s->reader_started) sleep_ms(1);
    while (SetFloat64(s->c, &vr_input, 1, &f, 1) != OK && ++tries < 1000) ++s->retries;
    int k = 0;
    for (; k < MAX_SHARED && tries < 1000 && !(k >= 20 && s->reads_refused >= 3); ++k) {
        while (DoStep(s->c, k * SHARED_H, SHARED_H, fmi3True, &ev, &term, &early, &last) != OK && ++tries < 1000)
            ++s->retries;
        while (GetFloat64(s->c, &vr_output, 1, &s->out[k], 1) != OK && ++tries < 1000) ++s->retries;
    }
    s->steps = k;
    if (tries >= 1000) s->bad = 1;
    s->done = 1;
    return NULL;
}

static void *reader(void *arg)
{
    Shared *s = arg;
    double t;
    s->reader_started = 1;
    while (!s->done) {
        if (GetFloat64(s->c, &vr_time, 1, &t, 1) == OK)
            ++s->reads_ok;
        else
            ++s->reads_refused;
        struct timespec ts = {0, 200000L}; /* 0.2 ms */
        nanosleep(&ts, NULL);
    }
    return NULL;
}

/* fmi3FreeInstance while another thread is in a call on the instance: that call ends as it would, the next
 * is refused */
#define LONG_H 1000.0 /* s: a step of milliseconds */
typedef struct {
    fmi3Instance c;
    volatile int started;
    int steps_ok;
    fmi3Status refused;
} Freed;

static void *long_stepper(void *arg)
{
    Freed *f = arg;
    fmi3Boolean ev, term, early;
    double last;
    f->started = 1;
    for (int k = 0; k < 50; ++k) {
        fmi3Status st = DoStep(f->c, k * LONG_H, LONG_H, fmi3True, &ev, &term, &early, &last);
        if (st != OK) {
            f->refused = st;
            break;
        }
        ++f->steps_ok;
    }
    return NULL;
}

int main(int argc, char **argv)
{
    if (argc < 4) {
        printf("usage: wrong_calls3 BINARY FMU_DIR CASE [OTHER_FMU_DIR]\n");
        return 2;
    }
    const char *cs = argv[3];
    load(argv[1]);
    snprintf(res, sizeof res, "%s/resources/", argv[2]); /* FMI 3.0: an absolute path, a trailing separator */
    snprintf(uri, sizeof uri, "file://%s/resources", argv[2]);
    host_token(argv[2], token, sizeof token);
    if (argc > 4) {
        snprintf(res2, sizeof res2, "%s/resources/", argv[4]);
        host_token(argv[4], token2, sizeof token2);
        have_other = 1;
    }
    vr_param = (fmi3ValueReference)atol(getenv("VR_PARAM") ? getenv("VR_PARAM") : "0");
    vr_int = (fmi3ValueReference)atol(getenv("VR_INT") ? getenv("VR_INT") : "0");
    vr_input = (fmi3ValueReference)atol(getenv("VR_INPUT") ? getenv("VR_INPUT") : "0");
    vr_output = (fmi3ValueReference)atol(getenv("VR_OUTPUT") ? getenv("VR_OUTPUT") : "0");
    vr_time = (fmi3ValueReference)atol(getenv("VR_TIME") ? getenv("VR_TIME") : "0");
    double x = 0.0, y[4] = {0};
    fmi3Int32 ix = 0;
    fmi3Boolean bx = 0;
    fmi3Instance c = NULL;
    fmi3FMUState s = NULL;
    size_t size = 0;
    char text[1024];
    fmi3Boolean ev = 0, term = 0, early = 0;
    double last = 0.0;

#define CASE(name) else if (strcmp(cs, name) == 0)
    if (0) {
    }
    /* -- fmi3InstantiateCoSimulation's arguments ------------------------------------------------------ */
    CASE("instantiate_wrong_token") { /* the log names both tokens */
        snprintf(text, sizeof text, "the instantiationToken given, {00000000-0000-0000-0000-000000000000}, is not "
                 "this FMU's instantiationToken, %s", token);
        EXPECT_NULL(Instantiate("p", "{00000000-0000-0000-0000-000000000000}", res, 0, 0, 0, 0, NULL, 0, &env_tag,
                                logger, NULL), text);
        EXPECT(strcmp(GetVersion(), "3.0"), 0, NULL);
    }
    CASE("instantiate_null_token") {
        EXPECT_NULL(Instantiate("p", NULL, res, 0, 0, 0, 0, NULL, 0, &env_tag, logger, NULL),
                    "instantiationToken is NULL");
    }
    CASE("instantiate_null_name") {
        EXPECT_NULL(Instantiate(NULL, token, res, 0, 0, 0, 0, NULL, 0, &env_tag, logger, NULL), "instanceName is NULL");
    }
    CASE("instantiate_null_resource_path") {
        EXPECT_NULL(Instantiate("p", token, NULL, 0, 0, 0, 0, NULL, 0, &env_tag, logger, NULL), "resourcePath is NULL");
    }
    CASE("instantiate_wrong_resource_path") {
        EXPECT_NULL(Instantiate("p", token, "/nonexistent/resources/", 0, 0, 0, 0, NULL, 0, &env_tag, logger, NULL),
                    "/nonexistent/resources/guid.txt is missing");
    }
    CASE("instantiate_required_intermediate_variables") {
        fmi3ValueReference req[1] = {vr_output};
        EXPECT_NULL(Instantiate("p", token, res, 0, 0, 0, 0, req, 1, &env_tag, logger, NULL),
                    "requiredIntermediateVariables is not empty");
    }
    CASE("instantiate_model_exchange") {
        EXPECT_NULL(InstantiateME("p", token, res, 0, 0, &env_tag, logger),
                    "Model Exchange is not supported: this FMU supports co-simulation only");
    }
    CASE("instantiate_scheduled_execution") {
        EXPECT_NULL(InstantiateSE("p", token, res, 0, 0, &env_tag, logger, NULL, NULL, NULL),
                    "Scheduled Execution is not supported");
    }
    CASE("instantiate_resource_path_forms") { /* with or without the trailing separator, or as a file: URI */
        char bare[4200];
        snprintf(bare, sizeof bare, "%s/resources", argv[2]);
        const char *forms[3] = {res, bare, uri};
        for (int i = 0; i < 3; ++i) {
            c = Instantiate("p", token, forms[i], 0, 0, 0, 0, NULL, 0, &env_tag, logger, NULL);
            EXPECT(c != NULL, 1, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(Exit(c), OK, NULL);
            EXPECT(step(c, 0.0, 1.0), OK, NULL);
            FreeInstance(c);
        }
    }
    CASE("null_logger") { /* the lines go to stderr (the test reads it) */
        c = Instantiate("p", token, res, 0, 1, 0, 0, NULL, 0, NULL, NULL, NULL);
        EXPECT(c != NULL, 1, NULL);
        EXPECT(step(c, 0.0, 1.0), ERR, NULL);
        FreeInstance(c);
        EXPECT_NULL(Instantiate("q", "{wrong}", res, 0, 0, 0, 0, NULL, 0, NULL, NULL, NULL), NULL);
    }
    /* -- the state machine ------------------------------------------------------------------------- */
    CASE("calls_out_of_order") {
        { /* dostep out of order */
            c = make("p");
            EXPECT(step(c, 0.0, 1.0), ERR, "fmi3DoStep is not allowed before initialization (call "
                   "fmi3EnterInitializationMode and fmi3ExitInitializationMode first)");
            FreeInstance(c);
            c = make("p");
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(step(c, 0.0, 1.0), ERR, "fmi3DoStep is not allowed in initialization mode (call "
                   "fmi3ExitInitializationMode first)");
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(Terminate(c), OK, NULL);
            EXPECT(step(c, 0.0, 1.0), ERR, "fmi3DoStep is not allowed after fmi3Terminate (call fmi3Reset to simulate "
                   "again, or fmi3FreeInstance)");
            FreeInstance(c);
        }
        { /* initialization out of order */
            c = make("p");
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), ERR,
                   "fmi3EnterInitializationMode is not allowed in initialization mode (it is allowed only once, before "
                   "initialization ends; call fmi3Reset to start again)");
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), ERR,
                   "fmi3EnterInitializationMode is not allowed after initialization");
            FreeInstance(c);
            c = make("p");
            EXPECT(Exit(c), ERR, "fmi3ExitInitializationMode is not allowed before initialization (call "
                   "fmi3EnterInitializationMode first)");
            FreeInstance(c);
        }
        { /* terminate out of order */
            c = make("p");
            EXPECT(Terminate(c), ERR, "fmi3Terminate is not allowed before initialization");
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(Terminate(c), OK, NULL);
            EXPECT(GetFloat64(c, &vr_output, 1, &x, 1), OK, NULL); /* reading after fmi3Terminate: allowed */
            EXPECT(Terminate(c), ERR, "fmi3Terminate is not allowed after fmi3Terminate");
            FreeInstance(c);
        }
        { /* get before init */
            c = make("p");
            EXPECT(GetFloat64(c, &vr_output, 1, &x, 1), ERR, "fmi3GetFloat64 is not allowed before initialization");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(GetFloat64(c, &vr_time, 1, &x, 1), ERR, "fmi3GetFloat64 is not allowed before initialization");
            FreeInstance(c);
        }
    }
    CASE("enter_init_bad_times") {
        c = make("p");
        EXPECT(Enter(c, fmi3False, 0.0, 10.0, fmi3True, 5.0), ERR, "fmi3EnterInitializationMode: startTime 10, "
               "stopTime 5: the start must be finite and the stop time, when defined, finite and not before it");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, NAN, fmi3False, 0.0), ERR,
               "fmi3EnterInitializationMode: startTime nan: the start must be finite"); /* no stop time in the line */
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3True, 1e-6, 10.0, fmi3True, 10.0), OK, NULL); /* stop = start: allowed */
        EXPECT(Exit(c), OK, NULL);
        EXPECT(GetFloat64(c, &vr_time, 1, &x, 1), OK, NULL);
        EXPECT(x == 10.0, 1, NULL);
        FreeInstance(c);
    }
    CASE("error_state") {
        { /* error state allows reads restore and reset */
            c = make("p");
            EXPECT(step(c, 0.0, 1.0), ERR, "not allowed before initialization");
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), ERR,
                   "fmi3EnterInitializationMode is not allowed after an fmi3Error (an earlier call failed: only "
                   "fmi3GetXXX, fmi3GetFMUState and its serialization, fmi3SetFMUState (back to a state stored "
                   "before), fmi3Reset and fmi3FreeInstance are allowed)");
            EXPECT(SetFloat64(c, &vr_input, 1, &x, 1), ERR, "fmi3SetFloat64 is not allowed after an fmi3Error");
            EXPECT(Terminate(c), ERR, "fmi3Terminate is not allowed after an fmi3Error");
            EXPECT(EnterStep(c), ERR, "fmi3EnterStepMode is not allowed after an fmi3Error");
            EXPECT(GetFloat64(c, &vr_param, 1, &x, 1), OK, NULL);
            EXPECT(SetDebugLogging(c, fmi3True, 0, NULL), OK, NULL);
            EXPECT(GetState(c, &s), OK, NULL); /* taken in the error state: restoring it gives the error state */
            EXPECT(StateSize(c, s, &size), OK, NULL);
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), ERR, "not allowed after an fmi3Error");
            EXPECT(FreeState(c, &s), OK, NULL);
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(Exit(c), OK, NULL);
            EXPECT(step(c, 0.0, 1.0), OK, NULL);
            FreeInstance(c);
        }
        { /* error after a step restores a stored state: restore a stored state after fmi3Error */
            double a[3], b[3];
            c = make_initialized("p");
            EXPECT(GetState(c, &s), OK, NULL);
            run(c, 3, 10.0, a);
            EXPECT(SetState(c, s), OK, NULL);
            x = NAN;
            EXPECT(SetFloat64(c, &vr_input, 1, &x, 1), OK, NULL);
            EXPECT(step(c, 0.0, 10.0), ERR, "is not finite");
            EXPECT(step(c, 0.0, 10.0), ERR, "fmi3DoStep is not allowed after an fmi3Error");
            EXPECT(SetState(c, s), OK, NULL); /* back to step mode, with the inputs of then */
            run(c, 3, 10.0, b);
            EXPECT(memcmp(a, b, sizeof a), 0, NULL);
            FreeInstance(c);
        }
    }
    CASE("failed_step_keeps_the_state") { /* a step that fails is fmi3Error, and the FMU is as before it */
        double before[4], after[4];
        fmi3ValueReference vrs[4] = {vr_output, vr_output + 1, vr_output + 2, vr_time};
        c = make_initialized("p");
        EXPECT(step(c, 0.0, 10.0), OK, NULL);
        EXPECT(GetFloat64(c, vrs, 4, before, 4), OK, NULL);
        EXPECT(before[3] == 10.0, 1, NULL);
        x = 1e300;
        EXPECT(SetFloat64(c, &vr_input, 1, &x, 1), OK, NULL);
        EXPECT(DoStep(c, 10.0, 100.0, fmi3True, &ev, &term, &early, &last), ERR, "doStep at t = 10.0");
        EXPECT(last == 10.0 && !early, 1, NULL); /* no progress */
        EXPECT(GetFloat64(c, vrs, 4, after, 4), OK, NULL);
        EXPECT(memcmp(before, after, sizeof before), 0, NULL);
        EXPECT(Reset(c), OK, NULL); /* a NaN input: the same */
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        EXPECT(step(c, 0.0, 10.0), OK, NULL);
        EXPECT(GetFloat64(c, vrs, 4, before, 4), OK, NULL);
        x = NAN;
        EXPECT(SetFloat64(c, &vr_input, 1, &x, 1), OK, NULL);
        EXPECT(DoStep(c, 10.0, 1.0, fmi3True, &ev, &term, &early, &last), ERR, "= nan is not finite");
        EXPECT(last == 10.0 && !early, 1, NULL);
        EXPECT(step(c, 10.0, 1.0), ERR, "fmi3DoStep is not allowed after an fmi3Error");
        EXPECT(Terminate(c), ERR, "not allowed after an fmi3Error");
        EXPECT(GetFloat64(c, vrs, 4, after, 4), OK, NULL);
        EXPECT(memcmp(before, after, sizeof before), 0, NULL);
        EXPECT(after[3] == 10.0, 1, NULL);
        EXPECT(Reset(c), OK, NULL);
        FreeInstance(c);
    }
    CASE("reset_gives_the_same_run") {
        double a[10], b[10];
        c = make_initialized("p");
        run(c, 10, 10.0, a);
        EXPECT(Reset(c), OK, NULL);
        EXPECT(step(c, 0.0, 10.0), ERR, "fmi3DoStep is not allowed before initialization");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        run(c, 10, 10.0, b);
        EXPECT(memcmp(a, b, sizeof a), 0, NULL);
        FreeInstance(c);
    }
    /* -- event mode (eventModeUsed) and early return ---------------------------------------------------- */
    CASE("event_mode_used") {
        double a[5], b[5], f = 1.0;
        fmi3Instance p = make_initialized("plain");
        run(p, 5, 10.0, a);
        FreeInstance(p);
        c = make_with("p", fmi3True, fmi3False);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(c), OK, NULL); /* -> event mode */
        update_discrete(c);
        EXPECT(SetFloat64(c, &vr_input, 1, &f, 1), OK, NULL); /* inputs: settable in event mode */
        EXPECT(SetFloat64(c, &vr_param, 1, &f, 1), ERR, "is a fixed parameter");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        EXPECT(GetFloat64(c, &vr_output, 1, &x, 1), OK, NULL);
        EXPECT(SetFloat64(c, &vr_input, 1, &f, 1), OK, NULL);
        EXPECT(EnterStep(c), OK, NULL);
        for (int k = 0; k < 5; ++k) {
            EXPECT(step(c, k * 10.0, 10.0), OK, NULL);
            EXPECT(GetFloat64(c, &vr_output, 1, &b[k], 1), OK, NULL);
            EXPECT(EnterEvent(c), OK, NULL);
            update_discrete(c);
            EXPECT(EnterStep(c), OK, NULL);
        }
        EXPECT(memcmp(a, b, sizeof a), 0, NULL); /* the event mode changes nothing */
        EXPECT(EnterEvent(c), OK, NULL);
        EXPECT(Terminate(c), OK, NULL); /* from event mode */
        FreeInstance(c);
    }
    CASE("event_mode_refusals") {
        { /* event mode refusals */
            c = make_with("p", fmi3True, fmi3False);
            EXPECT(EnterEvent(c), ERR, "fmi3EnterEventMode is not allowed before initialization");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(EnterStep(c), ERR, "fmi3EnterStepMode is not allowed in initialization mode (it is allowed in event "
                   "mode only");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(Exit(c), OK, NULL);
            EXPECT(GetState(c, &s), OK, NULL); /* in event mode */
            EXPECT(step(c, 0.0, 1.0), ERR, "fmi3DoStep is not allowed in event mode (call fmi3EnterStepMode first)");
            EXPECT(SetState(c, s), OK, NULL); /* back to event mode */
            EXPECT(EnterEvent(c), ERR, "fmi3EnterEventMode is not allowed in event mode");
            EXPECT(SetState(c, s), OK, NULL);
            fmi3Boolean a, b, d, e, f;
            double next;
            EXPECT(UpdateDiscrete(c, NULL, &b, &d, &e, &f, &next), ERR,
                   "fmi3UpdateDiscreteStates: discreteStatesNeedUpdate is NULL");
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(UpdateDiscrete(c, &a, &b, &d, &e, &f, NULL), ERR, "fmi3UpdateDiscreteStates: nextEventTime is NULL");
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(EnterStep(c), OK, NULL);
            EXPECT(UpdateDiscrete(c, &a, &b, &d, &e, &f, &next), ERR,
                   "fmi3UpdateDiscreteStates is not allowed after initialization (it is allowed in event mode only");
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(EnterStep(c), OK, NULL);
            EXPECT(EnterStep(c), ERR, "fmi3EnterStepMode is not allowed after initialization");
            FreeInstance(c);
        }
        { /* event mode not used */
            c = make_initialized("p"); /* eventModeUsed = false: fmi3ExitInitializationMode enters step mode */
            EXPECT(step(c, 0.0, 1.0), OK, NULL);
            EXPECT(EnterEvent(c), ERR, "fmi3EnterEventMode: the instance was created with eventModeUsed = false: it "
                   "has no event mode");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(Exit(c), OK, NULL);
            fmi3Boolean a, b, d, e, f;
            double next;
            EXPECT(UpdateDiscrete(c, &a, &b, &d, &e, &f, &next), ERR, "fmi3UpdateDiscreteStates is not allowed after "
                   "initialization");
            FreeInstance(c);
        }
    }
    CASE("event_state_into_an_instance_without_event_mode") {
        /* a state taken in event mode, serialised, and deserialised by an instance without eventModeUsed */
        fmi3Instance a = make_with("a", fmi3True, fmi3False);
        EXPECT(Enter(a, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(a), OK, NULL);
        EXPECT(GetState(a, &s), OK, NULL);
        EXPECT(StateSize(a, s, &size), OK, NULL);
        unsigned char *buf = malloc(size);
        EXPECT(Serialize(a, s, buf, size), OK, NULL);
        c = make_initialized("b");
        fmi3FMUState t = NULL;
        EXPECT(Deserialize(c, buf, size, &t), ERR, "fmi3DeserializeFMUState: the state was taken in event mode, and "
               "this instance was created with eventModeUsed = false: it has no event mode");
        EXPECT(Reset(c), OK, NULL);
        fmi3Instance d = make_with("d", fmi3True, fmi3False); /* with event mode: accepted */
        EXPECT(Deserialize(d, buf, size, &t), OK, NULL);
        EXPECT(SetState(d, t), OK, NULL);
        EXPECT(EnterStep(d), OK, NULL);
        EXPECT(step(d, 0.0, 1.0), OK, NULL);
        free(buf);
        FreeInstance(d);
        FreeInstance(c);
        FreeInstance(a);
    }
    CASE("early_return_allowed") { /* accepted; fmi3DoStep never returns early */
        c = make_with("p", fmi3False, fmi3True);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        for (int k = 0; k < 3; ++k) {
            ev = term = early = fmi3True;
            last = -1.0;
            EXPECT(DoStep(c, k * 100.0, 100.0, fmi3False, &ev, &term, &early, &last), OK, NULL);
            EXPECT(ev || term || early, 0, NULL);
            EXPECT(last == k * 100.0 + 100.0, 1, NULL); /* lastSuccessfulTime: the end of the step */
            EXPECT(GetFloat64(c, &vr_time, 1, &x, 1), OK, NULL);
            EXPECT(x == last, 1, NULL);
        }
        FreeInstance(c);
        /* with logging on, the instantiation says so */
        c = Instantiate("q", token, res, 0, 1, 0, 1, NULL, 0, &env_tag, logger, NULL);
        EXPECT(c != NULL, 1, "earlyReturnAllowed: this FMU never returns early from fmi3DoStep");
        FreeInstance(c);
    }
    /* -- setters by causality and variability -------------------------------------------------------- */
    CASE("set_fixed_parameter") {
        { /* set fixed parameter after init */
            c = make_initialized("p");
            x = 3.9e14;
            snprintf(text, sizeof text, "fmi3SetFloat64: mu (value reference %u) is a fixed parameter: it can be set "
                     "only before fmi3ExitInitializationMode", (unsigned)vr_param);
            EXPECT(SetFloat64(c, &vr_param, 1, &x, 1), ERR, text);
            FreeInstance(c);
        }
        { /* set fixed parameter before and in init */
            c = make("p");
            x = 3.986004418e14;
            EXPECT(SetFloat64(c, &vr_param, 1, &x, 1), OK, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(SetFloat64(c, &vr_param, 1, &x, 1), OK, NULL);
            ix = 0;
            EXPECT(SetInt32(c, &vr_int, 1, &ix, 1), OK, NULL);
            EXPECT(GetInt32(c, &vr_int, 1, &ix, 1), OK, NULL);
            EXPECT(Exit(c), OK, NULL);
            EXPECT(SetFloat64(c, &vr_input, 1, &x, 1), OK, NULL); /* an input: settable in step mode */
            EXPECT(GetFloat64(c, &vr_input, 1, &y[0], 1), OK, NULL);
            EXPECT(y[0] == x, 1, NULL);
            ix = 1;
            EXPECT(SetInt32(c, &vr_int, 1, &ix, 1), ERR, "translation_model");
            FreeInstance(c);
        }
    }
    CASE("set_output_or_after_terminate") {
        c = make("p");
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(SetFloat64(c, &vr_output, 1, &x, 1), ERR, "is an output: the FMU computes it, it cannot be set");
        FreeInstance(c);
        c = make_initialized("p");
        EXPECT(Terminate(c), OK, NULL);
        EXPECT(SetFloat64(c, &vr_input, 1, &x, 1), ERR, "fmi3SetFloat64 is not allowed after fmi3Terminate");
        FreeInstance(c);
    }
    CASE("set_time") { /* the independent variable: read, never set */
        c = make("p");
        x = 5.0;
        snprintf(text, sizeof text, "fmi3SetFloat64: time (value reference %u) is the independent variable: the FMU "
                 "advances it, it cannot be set", (unsigned)vr_time);
        EXPECT(SetFloat64(c, &vr_time, 1, &x, 1), ERR, text);
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 2.5, fmi3False, 0.0), OK, NULL);
        EXPECT(GetFloat64(c, &vr_time, 1, &x, 1), OK, NULL);
        EXPECT(x == 2.5, 1, NULL); /* the start time */
        EXPECT(SetFloat64(c, &vr_time, 1, &x, 1), ERR, text);
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 2.5, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        EXPECT(step(c, 2.5, 10.0), OK, NULL);
        fmi3ValueReference both[2] = {vr_input, vr_time};
        EXPECT(GetFloat64(c, both, 2, y, 2), OK, NULL);
        EXPECT(y[1] == 12.5, 1, NULL);
        EXPECT(SetFloat64(c, both, 2, y, 2), ERR, "is the independent variable");
        FreeInstance(c);
    }
    CASE("value_reference_checks") {
        { /* wrong types */
            c = make("p");
            EXPECT(SetInt32(c, &vr_param, 1, &ix, 1), ERR, "is a Float64 variable, not an Int32 one");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(SetFloat64(c, &vr_int, 1, &x, 1), ERR, "is an Int32 variable, not a Float64 one");
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(GetBoolean(c, &vr_output, 1, &bx, 1), ERR, "is a Float64 variable, not a Boolean one");
            FreeInstance(c);
        }
        { /* get unknown value reference */
            c = make_initialized("p");
            fmi3ValueReference bad[2] = {vr_output, 0xFFFFFFFFu};
            EXPECT(GetFloat64(c, bad, 2, y, 2), ERR, "fmi3GetFloat64: value reference 4294967295 is not a variable of "
                   "this FMU");
            EXPECT(Reset(c), OK, NULL);
            fmi3ValueReference past = vr_time + 1; /* time is the last one */
            EXPECT(SetFloat64(c, &past, 1, &x, 1), ERR, "is not a variable of this FMU");
            FreeInstance(c);
        }
        { /* nvalues not nvalue references: every variable is a scalar: one value per value reference */
            c = make_initialized("p");
            EXPECT(GetFloat64(c, &vr_output, 1, y, 2), ERR, "fmi3GetFloat64: nValues is 2, nValueReferences 1: every "
                   "variable of this FMU is a scalar (one value per value reference)");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(SetFloat64(c, &vr_input, 1, y, 0), ERR, "fmi3SetFloat64: nValues is 0, nValueReferences 1");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(SetInt32(c, NULL, 0, &ix, 1), ERR, "fmi3SetInt32: nValues is 1, nValueReferences 0");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(GetFloat32(c, &vr_output, 1, NULL, 3), ERR, "fmi3GetFloat32: nValues is 3, nValueReferences 1");
            FreeInstance(c);
        }
    }
    /* -- the types no variable has ------------------------------------------------------------------- */
    CASE("types_without_variables") {
        c = make_initialized("p");
        float fx = 0.0f;
        snprintf(text, sizeof text, "fmi3GetFloat32: value reference %u (r[1]) is a Float64 variable, not a Float32 "
                 "one", (unsigned)vr_output);
        EXPECT(GetFloat32(c, NULL, 0, NULL, 0), OK, NULL); /* nothing asked: nothing wrong */
        EXPECT(SetFloat32(c, NULL, 0, NULL, 0), OK, NULL);
        EXPECT(SetInt8(c, NULL, 0, NULL, 0), OK, NULL);
        EXPECT(GetBinary(c, NULL, 0, NULL, NULL, 0), OK, NULL);
        EXPECT(GetClock(c, NULL, 0, NULL), OK, NULL);
        EXPECT(GetFloat32(c, &vr_output, 1, &fx, 1), ERR, text);
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        uint64_t u = 0;
        EXPECT(GetUInt64(c, &vr_int, 1, &u, 1), ERR, "is an Int32 variable, not a UInt64 one");
        EXPECT(Reset(c), OK, NULL);
        fmi3Int8 i8 = 1;
        EXPECT(SetInt8(c, &vr_param, 1, &i8, 1), ERR, "is a Float64 variable, not an Int8 one");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        size_t sizes[1];
        fmi3Binary bin[1];
        EXPECT(GetBinary(c, &vr_output, 1, NULL, bin, 1), ERR, "fmi3GetBinary: valueSizes is NULL");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(GetBinary(c, &vr_output, 1, sizes, bin, 1), ERR, "is a Float64 variable, not a Binary one");
        EXPECT(Reset(c), OK, NULL);
        const fmi3Binary cbin[1] = {(const fmi3Byte *)"x"};
        sizes[0] = 1;
        EXPECT(SetBinary(c, &vr_input, 1, sizes, cbin, 1), ERR, "not a Binary one");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        fmi3Clock clk[1];
        EXPECT(GetClock(c, &vr_output, 1, clk), ERR, "is a Float64 variable, not a Clock one");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        fmi3String str[1];
        EXPECT(GetString(c, &vr_output, 1, str, 1), ERR, "is a Float64 variable, not a String one");
        FreeInstance(c);
    }
    /* -- NULL arrays and pointers -------------------------------------------------------------------- */
    CASE("null_value_arrays") {
        { /* null value arrays */
            c = make_initialized("p");
            EXPECT(GetFloat64(c, NULL, 3, y, 3), ERR, "fmi3GetFloat64: the value reference array vr is NULL");
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(GetFloat64(c, &vr_output, 1, NULL, 1), ERR, "fmi3GetFloat64: the value array value is NULL");
            FreeInstance(c);
            c = make("p");
            EXPECT(SetFloat64(c, NULL, 1, &x, 1), ERR, "fmi3SetFloat64: the value reference array vr is NULL");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(SetInt32(c, &vr_int, 1, NULL, 1), ERR, "fmi3SetInt32: the value array value is NULL");
            FreeInstance(c);
        }
        { /* null arrays with no values */
            c = make_initialized("p");
            EXPECT(GetFloat64(c, NULL, 0, NULL, 0), OK, NULL);
            EXPECT(SetFloat64(c, NULL, 0, NULL, 0), OK, NULL);
            EXPECT(GetBoolean(c, NULL, 0, NULL, 0), OK, NULL);
            EXPECT(GetInt32(c, NULL, 0, NULL, 0), OK, NULL);
            EXPECT(step(c, 0.0, 1.0), OK, NULL); /* none of them changed the state */
            FreeInstance(c);
        }
    }
    CASE("dostep_null_outputs") { /* each output pointer NULL: refused, and nothing stepped */
        c = make_initialized("p");
        EXPECT(GetState(c, &s), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi3True, NULL, &term, &early, &last), ERR,
               "fmi3DoStep: eventHandlingNeeded is NULL");
        EXPECT(SetState(c, s), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi3True, &ev, NULL, &early, &last), ERR, "fmi3DoStep: terminateSimulation is NULL");
        EXPECT(SetState(c, s), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi3True, &ev, &term, NULL, &last), ERR, "fmi3DoStep: earlyReturn is NULL");
        EXPECT(SetState(c, s), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi3True, &ev, &term, &early, NULL), ERR, "fmi3DoStep: lastSuccessfulTime is NULL");
        EXPECT(SetState(c, s), OK, NULL);
        EXPECT(GetFloat64(c, &vr_time, 1, &x, 1), OK, NULL);
        EXPECT(x == 0.0, 1, NULL);
        EXPECT(step(c, 0.0, 1.0), OK, NULL);
        FreeInstance(c);
    }
    CASE("debug_logging_arguments") {
        c = make("p");
        EXPECT(SetDebugLogging(c, fmi3True, 0, NULL), OK, NULL);
        const char *unknown[] = {"logEvents"};
        EXPECT(SetDebugLogging(c, fmi3True, 1, unknown), fmi3Warning,
               "fmi3SetDebugLogging: unknown log category 'logEvents' ignored");
        const char *known[] = {"logStatusError", "logAll"};
        EXPECT(SetDebugLogging(c, fmi3False, 2, known), OK, NULL);
        EXPECT(SetDebugLogging(c, fmi3True, 2, NULL), ERR,
               "fmi3SetDebugLogging: the category array categories is NULL");
        EXPECT(Reset(c), OK, NULL);
        const char *with_null[] = {"logAll", NULL};
        EXPECT(SetDebugLogging(c, fmi3True, 2, with_null), ERR, "fmi3SetDebugLogging: category 1 is NULL");
        FreeInstance(c);
    }
    /* -- fmi3DoStep's arguments ---------------------------------------------------------------------- */
    CASE("dostep_arguments") {
        { /* dostep bad arguments: each refused; the stored state brings the instance back */
            c = make_initialized("p");
            EXPECT(GetState(c, &s), OK, NULL);
            EXPECT(step(c, 0.0, NAN), ERR, "fmi3DoStep: currentCommunicationPoint 0, communicationStepSize nan: both "
                   "must be finite and the step > 0");
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(step(c, 0.0, -1.0), ERR, "must be finite and the step > 0");
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(step(c, 0.0, 0.0), ERR, "must be finite and the step > 0");
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(step(c, INFINITY, 1.0), ERR, "must be finite");
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(step(c, NAN, 1.0), ERR, "must be finite");
            EXPECT(SetState(c, s), OK, NULL);
            EXPECT(step(c, 0.0, 1.0), OK, NULL);
            FreeInstance(c);
        }
        { /* dostep wrong time */
            c = make_initialized("p");
            EXPECT(step(c, 0.0, 1.0), OK, NULL);
            EXPECT(step(c, 5.0, 1.0), ERR, "communication point 5.0 is not the FMU's time 1.0");
            FreeInstance(c);
        }
        { /* dostep last successful time: lastSuccessfulTime = t + h, and the time variable with it */
            c = make_initialized("p");
            double t = 0.0, hs[4] = {0.5, 10.0, 0.25, 100.0};
            for (int k = 0; k < 4; ++k) {
                last = -1.0;
                EXPECT(DoStep(c, t, hs[k], fmi3True, &ev, &term, &early, &last), OK, NULL);
                EXPECT(last == t + hs[k], 1, NULL);
                t = last;
                EXPECT(GetFloat64(c, &vr_time, 1, &x, 1), OK, NULL);
                EXPECT(x == t, 1, NULL);
            }
            FreeInstance(c);
        }
    }
    /* -- FMU states ---------------------------------------------------------------------------------- */
    CASE("state_null_pointers_and_small_buffer") {
        { /* state null pointers */
            c = make_initialized("p");
            EXPECT(GetState(c, NULL), ERR, "fmi3GetFMUState: FMUState (where the state's pointer goes) is NULL");
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(SetState(c, NULL), ERR, "fmi3SetFMUState: the FMU state is NULL");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(FreeState(c, NULL), ERR, "fmi3FreeFMUState: FMUState (the pointer to the state) is NULL");
            EXPECT(Reset(c), OK, NULL);
            s = NULL;
            EXPECT(FreeState(c, &s), OK, NULL); /* a NULL state: nothing to free */
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(GetState(c, &s), OK, NULL);
            EXPECT(StateSize(c, s, NULL), ERR, "fmi3SerializedFMUStateSize: size is NULL");
            FreeInstance(c);
        }
        { /* serialize null and small */
            c = make_initialized("p");
            s = NULL; /* the last one was the freed instance's */
            EXPECT(GetState(c, &s), OK, NULL);
            EXPECT(StateSize(c, s, &size), OK, NULL);
            fmi3Byte small[8];
            EXPECT(Serialize(c, s, small, sizeof small), ERR, "fmi3SerializeFMUState: the buffer has 8 bytes");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Serialize(c, s, NULL, size), ERR, "fmi3SerializeFMUState: serializedState is NULL");
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(Deserialize(c, NULL, 10, &s), ERR, "fmi3DeserializeFMUState: serializedState is NULL");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Deserialize(c, (const fmi3Byte *)"abc", 3, NULL), ERR,
                   "fmi3DeserializeFMUState: FMUState (where the state's pointer goes) is NULL");
            FreeInstance(c);
        }
    }
    CASE("state_bytes_garbage_truncated_empty") {
        { /* state garbage and empty */
            c = make_initialized("p");
            fmi3Byte junk[256];
            for (int i = 0; i < 256; ++i) junk[i] = (fmi3Byte)(i * 37 + 11);
            EXPECT(Deserialize(c, junk, sizeof junk, &s), ERR, "fmi3DeserializeFMUState: the 256 bytes are not a state "
                   "serialised by this FMU (fmi3SerializeFMUState)");
            EXPECT(Reset(c), OK, NULL);
            memcpy(junk, "RDVS\001\377", 6); /* the header, with a machine state that is none */
            EXPECT(Deserialize(c, junk, sizeof junk, &s), ERR, "are not a state serialised by this FMU");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Deserialize(c, junk, 5, &s), ERR, "the 5 bytes are not a state serialised by this FMU");
            FreeInstance(c);
            c = make_initialized("p");
            EXPECT(Deserialize(c, NULL, 0, &s), ERR, "fmi3DeserializeFMUState: the 0 bytes are not a state serialised "
                   "by this FMU");
            FreeInstance(c);
        }
        { /* state truncated */
            c = make_initialized("p");
            EXPECT(GetState(c, &s), OK, NULL);
            EXPECT(StateSize(c, s, &size), OK, NULL);
            fmi3Byte *buf = malloc(size);
            EXPECT(Serialize(c, s, buf, size), OK, NULL);
            fmi3FMUState t = NULL;
            EXPECT(Deserialize(c, buf, size / 2, &t), OK, NULL);
            EXPECT(SetState(c, t), ERR, "set_state");
            EXPECT(SetState(c, s), OK, NULL); /* a good state still restores */
            EXPECT(step(c, 0.0, 1.0), OK, NULL);
            free(buf);
            FreeInstance(c);
        }
    }
    CASE("state_of_another_fmu") {
        if (!have_other) return 2;
        fmi3Instance o = Instantiate("other", token2, res2, 0, 0, 0, 0, NULL, 0, &env_tag2, logger, NULL);
        EXPECT(o != NULL, 1, NULL);
        EXPECT(Enter(o, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(o), OK, NULL);
        fmi3FMUState os = NULL;
        EXPECT(GetState(o, &os), OK, NULL);
        EXPECT(StateSize(o, os, &size), OK, NULL);
        fmi3Byte *buf = malloc(size);
        EXPECT(Serialize(o, os, buf, size), OK, NULL);
        c = make_initialized("p");
        EXPECT(SetState(c, os), ERR, "is not an FMU state of this instance"); /* the pointer: refused */
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Deserialize(c, buf, size, &s), OK, NULL); /* the bytes: they are another model's */
        EXPECT(SetState(c, s), ERR, "set_state");
        free(buf);
        FreeInstance(c);
        FreeInstance(o);
    }
    CASE("state_not_of_this_instance") {
        { /* state of another instance */
            fmi3Instance a = make_initialized("a");
            c = make_initialized("b");
            EXPECT(GetState(a, &s), OK, NULL);
            EXPECT(SetState(c, s), ERR, "fmi3SetFMUState: ");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(FreeState(c, &s), ERR, "is not an FMU state of this instance (freed, made by another instance, or "
                   "never made by fmi3GetFMUState or fmi3DeserializeFMUState)");
            EXPECT(FreeState(a, &s), OK, NULL);
            FreeInstance(c);
            FreeInstance(a);
        }
        { /* state freed or made up */
            c = make_initialized("p");
            EXPECT(GetState(c, &s), OK, NULL);
            fmi3FMUState kept = s;
            EXPECT(FreeState(c, &s), OK, NULL);
            EXPECT(s == NULL, 1, NULL);
            EXPECT(SetState(c, kept), ERR, "is not an FMU state of this instance");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(FreeState(c, &kept), ERR, "is not an FMU state of this instance");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(Serialize(c, kept, (fmi3Byte *)y, sizeof y), ERR, "fmi3SerializeFMUState: ");
            FreeInstance(c);
            c = make_initialized("p");
            s = (fmi3FMUState)(uintptr_t)0x1234;
            EXPECT(SetState(c, s), ERR, "is not an FMU state of this instance");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(StateSize(c, s, &size), ERR, "is not an FMU state of this instance");
            EXPECT(Reset(c), OK, NULL);
            EXPECT(GetState(c, &s), ERR, "is not an FMU state of this instance"); /* *state must be one of ours */
            FreeInstance(c);
        }
    }
    CASE("state_restores_a_run") {
        double a[10], b[10];
        c = make_initialized("p");
        run(c, 5, 10.0, a);
        EXPECT(GetState(c, &s), OK, NULL);
        EXPECT(StateSize(c, s, &size), OK, NULL);
        fmi3Byte *buf = malloc(size);
        EXPECT(Serialize(c, s, buf, size), OK, NULL);
        for (int k = 5; k < 10; ++k) {
            EXPECT(step(c, k * 10.0, 10.0), OK, NULL);
            EXPECT(GetFloat64(c, &vr_output, 1, &a[k], 1), OK, NULL);
        }
        fmi3FMUState t = NULL;
        EXPECT(Deserialize(c, buf, size, &t), OK, NULL);
        EXPECT(SetState(c, t), OK, NULL);
        EXPECT(GetFloat64(c, &vr_time, 1, &x, 1), OK, NULL);
        EXPECT(x == 50.0, 1, NULL);
        for (int k = 5; k < 10; ++k) {
            EXPECT(step(c, k * 10.0, 10.0), OK, NULL);
            EXPECT(GetFloat64(c, &vr_output, 1, &b[k], 1), OK, NULL);
        }
        EXPECT(memcmp(a + 5, b + 5, 5 * sizeof *a), 0, NULL);
        EXPECT(GetState(c, &s), OK, NULL); /* into the same record */
        free(buf);
        EXPECT(FreeState(c, &s), OK, NULL);
        FreeInstance(c); /* t is freed with the instance */
    }
    /* -- instances that are not ---------------------------------------------------------------------- */
    CASE("instances_that_are_not") {
        { /* calls after free */
            c = make_initialized("p");
            FreeInstance(c);
            EXPECT(step(c, 0.0, 1.0), ERR, NULL);
            EXPECT(GetFloat64(c, &vr_output, 1, &x, 1), ERR, NULL);
            EXPECT(GetState(c, &s), ERR, NULL);
            EXPECT(Reset(c), ERR, NULL);
            FreeInstance(c); /* a second free: ignored */
        }
        { /* made up instance */
            fmi3Instance a = make("a"); /* Python is up: the pointer is looked up, never dereferenced */
            fmi3Instance bogus = (fmi3Instance)(uintptr_t)0xdeadbeef;
            EXPECT(step(bogus, 0.0, 1.0), ERR, NULL);
            EXPECT(SetFloat64(bogus, &vr_input, 1, &x, 1), ERR, NULL);
            EXPECT(Deserialize(bogus, (const fmi3Byte *)"abc", 3, &s), ERR, NULL);
            EXPECT(GetDirDer(bogus, &vr_output, 1, &vr_input, 1, &x, 1, y, 1), ERR, NULL);
            FreeInstance(bogus);
            EXPECT(Enter(a, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL); /* the real one: untouched */
            FreeInstance(a);
        }
    }
    CASE("null_instance") {
        EXPECT(step(NULL, 0.0, 1.0), ERR, NULL);
        EXPECT(GetFloat64(NULL, &vr_output, 1, &x, 1), ERR, NULL);
        EXPECT(Enter(NULL, fmi3False, 0.0, 0.0, fmi3False, 0.0), ERR, NULL);
        EXPECT(GetState(NULL, &s), ERR, NULL);
        EXPECT(Reset(NULL), ERR, NULL);
        EXPECT(SetDebugLogging(NULL, fmi3True, 0, NULL), ERR, NULL);
        FreeInstance(NULL);
    }
    CASE("fmi2_instance_refused_by_fmi3_functions") { /* and the other way round */
        fmi2CallbackFunctions cb = {logger2, calloc, free, NULL, NULL};
        fmi2Component c2 = Instantiate2("two", fmi2CoSimulation, token, uri, &cb, fmi2False, fmi2True);
        EXPECT(c2 != NULL, 1, NULL);
        c = make("three");
        EXPECT(step((fmi3Instance)c2, 0.0, 1.0), ERR, NULL);
        EXPECT(Enter((fmi3Instance)c2, fmi3False, 0.0, 0.0, fmi3False, 0.0), ERR, NULL);
        EXPECT(GetState((fmi3Instance)c2, &s), ERR, NULL);
        FreeInstance((fmi3Instance)c2); /* refused: it is not an FMI 3.0 instance */
        EXPECT(DoStep2((fmi2Component)c, 0.0, 1.0, fmi2True), ERR, NULL);
        FreeInstance2((fmi2Component)c); /* refused too */
        /* both still live, in their own states */
        EXPECT(Setup2(c2, fmi2False, 0.0, 0.0, fmi2False, 0.0), fmi2OK, NULL);
        EXPECT(Enter2(c2), fmi2OK, NULL);
        EXPECT(Exit2(c2), fmi2OK, NULL);
        EXPECT(DoStep2(c2, 0.0, 1.0, fmi2True), fmi2OK, NULL);
        EXPECT(GetReal2(c2, &vr_output, 1, &x), fmi2OK, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        EXPECT(step(c, 0.0, 1.0), OK, NULL);
        EXPECT(GetFloat64(c, &vr_output, 1, &y[0], 1), OK, NULL);
        EXPECT(x == y[0], 1, NULL); /* the same model, the same step */
        FreeInstance2(c2);
        FreeInstance(c);
    }
    CASE("unsupported_functions") {
        c = make_initialized("p");
        EXPECT(GetDirDer(c, &vr_output, 1, &vr_input, 1, &x, 1, y, 1), ERR,
               "fmi3GetDirectionalDerivative (providesDirectionalDerivatives=\"false\") is not supported by this FMU");
        EXPECT(step(c, 0.0, 1.0), ERR, "fmi3DoStep is not allowed after an fmi3Error"); /* an fmi3Error like any */
        EXPECT(Reset(c), OK, NULL);
        EXPECT(EnterConfig(c), ERR, "fmi3EnterConfigurationMode (this FMU has no structural parameters) is not "
               "supported by this FMU");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(SetTime(c, 1.0), ERR, "fmi3SetTime (Model Exchange) is not supported by this FMU");
        EXPECT(Reset(c), OK, NULL);
        size_t n = 7;
        EXPECT(GetNumberOfStates(c, &n), ERR, "(Model Exchange) is not supported");
        EXPECT(Reset(c), OK, NULL);
        fmi3IntervalQualifier q[1];
        EXPECT(GetIntervalDecimal(c, &vr_output, 1, y, q), ERR, "(this FMU has no clocks)");
        EXPECT(Reset(c), OK, NULL);
        fmi3Int32 order = 1;
        EXPECT(GetOutputDer(c, &vr_output, 1, &order, y, 1), ERR, "(maxOutputDerivativeOrder=\"0\")");
        FreeInstance(c);
    }
    CASE("fatal_allows_free_only") { /* OTHER_FMU_DIR: a plant whose step raises SystemExit */
        if (!have_other) return 2;
        c = Instantiate("f", token2, res2, 0, 0, 0, 0, NULL, 0, &env_tag2, logger, NULL);
        EXPECT(c != NULL, 1, NULL);
        EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        EXPECT(step(c, 0.0, 1.0), fmi3Fatal, "the model raised SystemExit (sys.exit was called): the instance can no "
               "longer be used");
        EXPECT(GetFloat64(c, &vr_output, 1, &x, 1), ERR, "fmi3GetFloat64 is not allowed after fmi3Fatal (the "
               "instance is unusable: only fmi3FreeInstance is allowed)");
        EXPECT(Reset(c), ERR, "only fmi3FreeInstance is allowed");
        EXPECT(GetState(c, &s), ERR, "only fmi3FreeInstance is allowed");
        EXPECT(SetDebugLogging(c, fmi3True, 0, NULL), ERR, "only fmi3FreeInstance is allowed");
        FreeInstance(c);
        printf("the host lives on\n");
    }
    /* -- lifetime and threads ------------------------------------------------------------------------- */
    CASE("instantiate_free_cycles") {
        /* CYCLES: fewer out of process, where every cycle starts a model process (0.4 s), and under the
           sanitizers (no memory bound there, and each cycle is slower); WARM: the cycles before the first
           reading of the memory (the allocator's and the interpreter's one-time growth) */
        int cycles = getenv("CYCLES") ? atoi(getenv("CYCLES")) : 300;
        int warm = getenv("WARM") ? atoi(getenv("WARM")) : 20;
        for (int i = 0; i < warm && i < cycles; ++i) FreeInstance(make("warm"));
        long before = rss_kb();
        for (int i = 0; i < cycles; ++i) {
            c = make_with("cycle", (fmi3Boolean)(i & 1), fmi3False);
            EXPECT(Enter(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), OK, NULL);
            EXPECT(Exit(c), OK, NULL);
            EXPECT(GetState(c, &s), OK, NULL); /* left to fmi3FreeInstance */
            s = NULL;
            FreeInstance(c);
        }
        long grown = rss_kb() - before;
        printf("rss grew by %ld kB over %d cycles\n", grown, cycles);
        /* under AddressSanitizer freed memory is held in quarantine: no bound there (RSS_UNBOUNDED) */
        EXPECT(grown < 8192 || getenv("RSS_UNBOUNDED") != NULL, 1, NULL);
    }
    CASE("threads") {
        { /* two instances two threads */
            Work w[2] = {{make_initialized("t1"), {0}, 0}, {make_initialized("t2"), {0}, 0}};
            pthread_t t[2];
            for (int i = 0; i < 2; ++i) pthread_create(&t[i], NULL, work, &w[i]);
            for (int i = 0; i < 2; ++i) pthread_join(t[i], NULL);
            Work seq = {make_initialized("seq"), {0}, 0};
            work(&seq);
            EXPECT(w[0].bad | w[1].bad | seq.bad, 0, NULL);
            EXPECT(memcmp(w[0].out, seq.out, sizeof seq.out) | memcmp(w[1].out, seq.out, sizeof seq.out), 0, NULL);
            for (int i = 0; i < 2; ++i) FreeInstance(w[i].c);
            FreeInstance(seq.c);
        }
        { /* one instance two threads: a call while the other thread is in one is refused, nothing breaks */
            static Shared sh;
            sh.c = make_initialized("shared");
            pthread_t t[2];
            pthread_create(&t[0], NULL, stepper, &sh);
            pthread_create(&t[1], NULL, reader, &sh);
            for (int i = 0; i < 2; ++i) pthread_join(t[i], NULL);
            printf("%d steps; reads: %d ok, %d refused; the stepper retried %d calls\n", sh.steps, sh.reads_ok,
                   sh.reads_refused, sh.retries);
            EXPECT(sh.reads_refused > 0, 1, "fmi3GetFloat64: another thread is in a call on this instance");
            EXPECT(sh.bad, 0, NULL);
            /* the same run, alone */
            fmi3Instance alone = make_initialized("alone");
            double f = 1.0;
            static double out[MAX_SHARED];
            EXPECT(SetFloat64(alone, &vr_input, 1, &f, 1), OK, NULL);
            for (int k = 0; k < sh.steps; ++k) {
                if (step(alone, k * SHARED_H, SHARED_H) != OK || GetFloat64(alone, &vr_output, 1, &out[k], 1) != OK) {
                    printf("MISMATCH: the run alone failed at step %d\n", k);
                    return 1;
                }
            }
            EXPECT(memcmp(out, sh.out, (size_t)sh.steps * sizeof *out), 0, NULL);
            EXPECT(step(sh.c, sh.steps * SHARED_H, SHARED_H), OK, NULL); /* the shared instance goes on */
            FreeInstance(alone);
            FreeInstance(sh.c);
        }
    }
    CASE("free_during_a_call") { /* a host error, refused or survived: never a crash or a use after free */
        static Freed fr;
        fr.c = make_initialized("p");
        fr.refused = OK;
        pthread_t t;
        pthread_create(&t, NULL, long_stepper, &fr);
        while (!fr.started) sleep_ms(1);
        int busy = 0;
        for (int i = 0; i < 5000 && !busy; ++i) {
            busy = GetFloat64(fr.c, &vr_time, 1, &x, 1) != OK; /* refused: the step is in progress */
            if (!busy) sleep_ms(1);
        }
        FreeInstance(fr.c); /* during that step: the step frees the instance when it returns */
        pthread_join(t, NULL);
        printf("busy seen: %d; %d steps, then status %d\n", busy, fr.steps_ok, (int)fr.refused);
        EXPECT(busy, 1, "another thread is in a call on this instance");
        EXPECT(fr.steps_ok >= 1 && fr.refused == ERR, 1, NULL);
        EXPECT(step(fr.c, 0.0, 1.0), ERR, NULL); /* freed */
        FreeInstance(fr.c); /* a second free: ignored */
        c = make_initialized("q"); /* the binary goes on */
        EXPECT(step(c, 0.0, 1.0), OK, NULL);
        FreeInstance(c);
    }
    CASE("unload_and_reload") {
        double a[5], b[5];
        c = make_initialized("p");
        run(c, 5, 10.0, a);
        FreeInstance(c);
        dlclose(lib);
        load(argv[1]);
        c = make_initialized("p");
        run(c, 5, 10.0, b);
        EXPECT(memcmp(a, b, sizeof a), 0, NULL);
        FreeInstance(c);
    }
    else {
        printf("unknown case %s\n", cs);
        return 2;
    }
    return failures ? 1 : 0;
}
