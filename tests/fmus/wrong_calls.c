/* The FMU-boundary battery: a C host that calls an FMU's FMI 2.0 binary wrongly, one case per process
 * (tests/fmus/test_wrong_calls.py runs every case and lists them).
 *
 *   wrong_calls BINARY FMU_DIR CASE [OTHER_FMU_DIR]
 *
 * FMU_DIR is the extracted plant FMU (its modelDescription.xml gives the GUID, as a host reads it);
 * OTHER_FMU_DIR another extracted FMU (a foreign state, a model that fails). The value references come
 * from the environment: VR_PARAM (a fixed Real parameter), VR_INT (an Integer parameter), VR_INPUT (a
 * Real input), VR_OUTPUT (a Real output).
 *
 * Every call of a case is checked with EXPECT(call, status, text): the status it must return and a text
 * its log lines must contain (NULL: any). Each check prints "call -> status (expected ...)"; the first
 * mismatch prints "MISMATCH" and exits 1 (with KEEP_GOING set, the case goes on, to list every status).
 * Exit 0: the case held. A crash or a hang is the test's to see. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "host_guid.h"

static char logbuf[1 << 16];
static int failures = 0;

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...)
{
    (void)e;
    char line[8192];
    va_list ap;
    va_start(ap, m);
    vsnprintf(line, sizeof line, m ? m : "", ap);
    va_end(ap);
    printf("  log [%d] %s %s: %s\n", (int)s, n ? n : "", c ? c : "", line);
    size_t k = strlen(logbuf);
    snprintf(logbuf + k, sizeof logbuf - k, "%s\n", line);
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
    fflush(stdout);
    logbuf[0] = 0;
    if (bad) {
        ++failures;
        if (!getenv("KEEP_GOING")) exit(1);
    }
}
#define EXPECT(call, want, text) expect(#call, (int)(call), want, text)
#define EXPECT_NULL(call, text) expect(#call, (call) != NULL, 0, text)
#define OK fmi2OK
#define ERR fmi2Error

/* the binary's functions */
static void *lib;
static fmi2InstantiateTYPE *Instantiate;
static fmi2FreeInstanceTYPE *FreeInstance;
static fmi2SetupExperimentTYPE *Setup;
static fmi2EnterInitializationModeTYPE *Enter;
static fmi2ExitInitializationModeTYPE *Exit;
static fmi2TerminateTYPE *Terminate;
static fmi2ResetTYPE *Reset;
static fmi2SetDebugLoggingTYPE *SetDebugLogging;
static fmi2GetRealTYPE *GetReal;
static fmi2SetRealTYPE *SetReal;
static fmi2GetIntegerTYPE *GetInteger;
static fmi2SetIntegerTYPE *SetInteger;
static fmi2GetBooleanTYPE *GetBoolean;
static fmi2DoStepTYPE *DoStep;
static fmi2GetFMUstateTYPE *GetState;
static fmi2SetFMUstateTYPE *SetState;
static fmi2FreeFMUstateTYPE *FreeState;
static fmi2SerializedFMUstateSizeTYPE *StateSize;
static fmi2SerializeFMUstateTYPE *Serialize;
static fmi2DeSerializeFMUstateTYPE *DeSerialize;
static fmi2GetDirectionalDerivativeTYPE *GetDirDer;
static fmi2GetBooleanStatusTYPE *GetBooleanStatus;
static fmi2GetStatusTYPE *GetStatus;
static fmi2SetTimeTYPE *SetTime;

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
    SYM(Instantiate, fmi2Instantiate) SYM(FreeInstance, fmi2FreeInstance) SYM(Setup, fmi2SetupExperiment)
    SYM(Enter, fmi2EnterInitializationMode) SYM(Exit, fmi2ExitInitializationMode) SYM(Terminate, fmi2Terminate)
    SYM(Reset, fmi2Reset) SYM(SetDebugLogging, fmi2SetDebugLogging) SYM(GetReal, fmi2GetReal)
    SYM(SetReal, fmi2SetReal) SYM(GetInteger, fmi2GetInteger) SYM(SetInteger, fmi2SetInteger)
    SYM(GetBoolean, fmi2GetBoolean) SYM(DoStep, fmi2DoStep) SYM(GetState, fmi2GetFMUstate)
    SYM(SetState, fmi2SetFMUstate) SYM(FreeState, fmi2FreeFMUstate) SYM(StateSize, fmi2SerializedFMUstateSize)
    SYM(Serialize, fmi2SerializeFMUstate) SYM(DeSerialize, fmi2DeSerializeFMUstate)
    SYM(GetDirDer, fmi2GetDirectionalDerivative) SYM(GetBooleanStatus, fmi2GetBooleanStatus)
    SYM(GetStatus, fmi2GetStatus) SYM(SetTime, fmi2SetTime)
}

static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
static char uri[4200], uri2[4200];
static const char *guid, *guid2;
static fmi2ValueReference vr_param, vr_int, vr_input, vr_output;

static fmi2Component make(const char *name)
{
    fmi2Component c = Instantiate(name, fmi2CoSimulation, guid, uri, &cb, fmi2False, fmi2True);
    if (!c) {
        printf("MISMATCH: fmi2Instantiate of %s failed\n", name);
        exit(1);
    }
    logbuf[0] = 0;
    return c;
}

static fmi2Component make_initialized(const char *name)
{
    fmi2Component c = make(name);
    EXPECT(Setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), OK, NULL);
    EXPECT(Enter(c), OK, NULL);
    EXPECT(Exit(c), OK, NULL);
    return c;
}

/* n steps of h from 0 with the force input at 1 N, the output after each into out[n] */
static void run(fmi2Component c, int n, double h, double *out)
{
    double f = 1.0;
    EXPECT(SetReal(c, &vr_input, 1, &f), OK, NULL);
    for (int k = 0; k < n; ++k) {
        EXPECT(DoStep(c, k * h, h, fmi2True), OK, NULL);
        EXPECT(GetReal(c, &vr_output, 1, &out[k]), OK, NULL);
    }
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

/* two instances stepped at once from two threads */
typedef struct {
    fmi2Component c;
    double out[20];
    int bad;
} Work;

static void *work(void *arg)
{
    Work *w = arg;
    double f = 1.0;
    if (SetReal(w->c, &vr_input, 1, &f) != OK) w->bad = 1;
    for (int k = 0; k < 20 && !w->bad; ++k)
        if (DoStep(w->c, k * 10.0, 10.0, fmi2True) != OK || GetReal(w->c, &vr_output, 1, &w->out[k]) != OK) w->bad = 1;
    return NULL;
}

int main(int argc, char **argv)
{
    if (argc < 4) {
        printf("usage: wrong_calls BINARY FMU_DIR CASE [OTHER_FMU_DIR]\n");
        return 2;
    }
    const char *cs = argv[3];
    load(argv[1]);
    snprintf(uri, sizeof uri, "file://%s/resources", argv[2]);
    guid = host_guid(uri);
    static char g1[256];
    snprintf(g1, sizeof g1, "%s", guid);
    guid = g1;
    if (argc > 4) {
        snprintf(uri2, sizeof uri2, "file://%s/resources", argv[4]);
        guid2 = host_guid(uri2);
    }
    vr_param = (fmi2ValueReference)atol(getenv("VR_PARAM") ? getenv("VR_PARAM") : "0");
    vr_int = (fmi2ValueReference)atol(getenv("VR_INT") ? getenv("VR_INT") : "0");
    vr_input = (fmi2ValueReference)atol(getenv("VR_INPUT") ? getenv("VR_INPUT") : "0");
    vr_output = (fmi2ValueReference)atol(getenv("VR_OUTPUT") ? getenv("VR_OUTPUT") : "0");
    double x = 0.0, y[4] = {0};
    fmi2Integer ix = 0;
    fmi2Boolean bx = 0;
    fmi2Component c = NULL;
    fmi2FMUstate s = NULL;
    size_t size = 0;

#define CASE(name) else if (strcmp(cs, name) == 0)
    if (0) {
    }
    /* -- fmi2Instantiate's arguments ---------------------------------------------------------------- */
    CASE("instantiate_wrong_guid") {
        EXPECT_NULL(Instantiate("p", fmi2CoSimulation, "{00000000-0000-0000-0000-000000000000}", uri, &cb, 0, 0),
                    "{00000000-0000-0000-0000-000000000000}, is not this FMU's GUID");
    }
    CASE("instantiate_null_guid") { EXPECT_NULL(Instantiate("p", fmi2CoSimulation, NULL, uri, &cb, 0, 0), "fmuGUID is NULL"); }
    CASE("instantiate_null_name") { EXPECT_NULL(Instantiate(NULL, fmi2CoSimulation, guid, uri, &cb, 0, 0), "instanceName is NULL"); }
    CASE("instantiate_model_exchange") {
        EXPECT_NULL(Instantiate("p", fmi2ModelExchange, guid, uri, &cb, 0, 0), "co-simulation only");
    }
    CASE("instantiate_null_resources") {
        EXPECT_NULL(Instantiate("p", fmi2CoSimulation, guid, NULL, &cb, 0, 0), "fmuResourceLocation is NULL");
    }
    CASE("instantiate_wrong_resources") {
        EXPECT_NULL(Instantiate("p", fmi2CoSimulation, guid, "file:///nonexistent/resources", &cb, 0, 0), "guid.txt is missing");
    }
    CASE("instantiate_null_functions") { EXPECT_NULL(Instantiate("p", fmi2CoSimulation, guid, uri, NULL, 0, 0), NULL); }
    CASE("null_logger") { /* the lines go to stderr (the test reads it) */
        fmi2CallbackFunctions quiet = {NULL, calloc, free, NULL, NULL};
        c = Instantiate("p", fmi2CoSimulation, guid, uri, &quiet, 0, 1);
        EXPECT(c != NULL, 1, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, NULL);
        FreeInstance(c);
    }
    /* -- the state machine ------------------------------------------------------------------------- */
    CASE("dostep_before_init") {
        c = make("p");
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, "fmi2DoStep is not allowed before initialization (call "
               "fmi2EnterInitializationMode and fmi2ExitInitializationMode first)");
        FreeInstance(c);
    }
    CASE("dostep_in_init_mode") {
        c = make("p");
        EXPECT(Enter(c), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, "call fmi2ExitInitializationMode first");
        FreeInstance(c);
    }
    CASE("dostep_after_terminate") {
        c = make_initialized("p");
        EXPECT(Terminate(c), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, "fmi2DoStep is not allowed after fmi2Terminate");
        FreeInstance(c);
    }
    CASE("enter_init_twice") {
        c = make("p");
        EXPECT(Enter(c), OK, NULL);
        EXPECT(Enter(c), ERR, "fmi2EnterInitializationMode is not allowed in initialization mode");
        FreeInstance(c);
    }
    CASE("enter_init_after_init") {
        c = make_initialized("p");
        EXPECT(Enter(c), ERR, "fmi2EnterInitializationMode is not allowed after initialization");
        FreeInstance(c);
    }
    CASE("exit_init_before_enter") {
        c = make("p");
        EXPECT(Exit(c), ERR, "call fmi2EnterInitializationMode first");
        FreeInstance(c);
    }
    CASE("setup_after_enter") {
        c = make("p");
        EXPECT(Enter(c), OK, NULL);
        EXPECT(Setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), ERR, "fmi2SetupExperiment is not allowed in initialization mode");
        FreeInstance(c);
    }
    CASE("setup_stop_before_start") {
        c = make("p");
        EXPECT(Setup(c, fmi2False, 0.0, 10.0, fmi2True, 5.0), ERR, "not before it");
        FreeInstance(c);
    }
    CASE("terminate_before_init") {
        c = make("p");
        EXPECT(Terminate(c), ERR, "fmi2Terminate is not allowed before initialization");
        FreeInstance(c);
    }
    CASE("terminate_twice") {
        c = make_initialized("p");
        EXPECT(Terminate(c), OK, NULL);
        EXPECT(Terminate(c), ERR, "fmi2Terminate is not allowed after fmi2Terminate");
        FreeInstance(c);
    }
    CASE("get_before_init") {
        c = make("p");
        EXPECT(GetReal(c, &vr_output, 1, &x), ERR, "fmi2GetReal is not allowed before initialization");
        FreeInstance(c);
    }
    CASE("error_state_allows_reads_restore_and_reset") {
        c = make("p");
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, "not allowed before initialization");
        EXPECT(Enter(c), ERR, "fmi2EnterInitializationMode is not allowed after an fmi2Error");
        EXPECT(SetReal(c, &vr_input, 1, &x), ERR, "only fmi2GetXXX");
        EXPECT(GetReal(c, &vr_param, 1, &x), OK, NULL);
        EXPECT(GetState(c, &s), OK, NULL); /* taken in the error state: restoring it gives the error state */
        EXPECT(SetState(c, s), OK, NULL);
        EXPECT(Enter(c), ERR, "not allowed after an fmi2Error");
        EXPECT(FreeState(c, &s), OK, NULL);
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), OK, NULL);
        EXPECT(Enter(c), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), OK, NULL);
        FreeInstance(c);
    }
    CASE("error_after_a_step_restores_a_stored_state") { /* FMI 2.0.4, 2.1.3: restart from a stored state */
        double a[3], b[3];
        c = make_initialized("p");
        EXPECT(GetState(c, &s), OK, NULL);
        run(c, 3, 10.0, a);
        EXPECT(SetState(c, s), OK, NULL);
        x = NAN;
        EXPECT(SetReal(c, &vr_input, 1, &x), OK, NULL);
        EXPECT(DoStep(c, 0.0, 10.0, fmi2True), ERR, "is not finite");
        EXPECT(DoStep(c, 0.0, 10.0, fmi2True), ERR, "fmi2DoStep is not allowed after an fmi2Error");
        EXPECT(SetState(c, s), OK, NULL); /* back to step complete, with the inputs of then */
        run(c, 3, 10.0, b);
        EXPECT(memcmp(a, b, sizeof a), 0, NULL);
        FreeInstance(c);
    }
    CASE("failed_step_allows_reads_and_reset_only") {
        c = make_initialized("p");
        x = NAN;
        EXPECT(SetReal(c, &vr_input, 1, &x), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, "is not finite");
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, "fmi2DoStep is not allowed after an fmi2Error");
        EXPECT(Terminate(c), ERR, "not allowed after an fmi2Error");
        EXPECT(GetReal(c, &vr_output, 1, &x), OK, NULL);
        EXPECT(Reset(c), OK, NULL);
        FreeInstance(c);
    }
    CASE("reset_gives_the_same_run") {
        double a[10], b[10];
        c = make_initialized("p");
        run(c, 10, 10.0, a);
        EXPECT(Reset(c), OK, NULL);
        EXPECT(DoStep(c, 0.0, 10.0, fmi2True), ERR, "fmi2DoStep is not allowed before initialization");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), OK, NULL);
        EXPECT(Enter(c), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        run(c, 10, 10.0, b);
        EXPECT(memcmp(a, b, sizeof a), 0, NULL);
        FreeInstance(c);
    }
    /* -- setters by causality and variability -------------------------------------------------------- */
    CASE("set_fixed_parameter_after_init") {
        c = make_initialized("p");
        x = 3.9e14;
        EXPECT(SetReal(c, &vr_param, 1, &x), ERR, "is a fixed parameter: it can be set only before fmi2ExitInitializationMode");
        FreeInstance(c);
    }
    CASE("set_fixed_parameter_before_and_in_init") {
        c = make("p");
        EXPECT(GetReal(c, &vr_param, 1, &x), ERR, "not allowed before initialization"); /* reading: not yet */
        EXPECT(Reset(c), OK, NULL);
        x = 3.986004418e14;
        EXPECT(SetReal(c, &vr_param, 1, &x), OK, NULL);
        EXPECT(Enter(c), OK, NULL);
        EXPECT(SetReal(c, &vr_param, 1, &x), OK, NULL);
        ix = 0;
        EXPECT(SetInteger(c, &vr_int, 1, &ix), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        EXPECT(SetReal(c, &vr_input, 1, &x), OK, NULL); /* an input: settable in step complete */
        FreeInstance(c);
    }
    CASE("set_output") {
        c = make("p");
        EXPECT(Enter(c), OK, NULL);
        EXPECT(SetReal(c, &vr_output, 1, &x), ERR, "is an output");
        FreeInstance(c);
    }
    CASE("set_after_terminate") {
        c = make_initialized("p");
        EXPECT(Terminate(c), OK, NULL);
        EXPECT(SetReal(c, &vr_input, 1, &x), ERR, "fmi2SetReal is not allowed after fmi2Terminate");
        FreeInstance(c);
    }
    CASE("set_wrong_type") {
        c = make("p");
        EXPECT(SetInteger(c, &vr_param, 1, &ix), ERR, "is a Real variable, not an Integer one");
        FreeInstance(c);
    }
    CASE("get_wrong_type") {
        c = make_initialized("p");
        EXPECT(GetBoolean(c, &vr_output, 1, &bx), ERR, "is a Real variable, not a Boolean one");
        FreeInstance(c);
    }
    CASE("get_unknown_value_reference") {
        c = make_initialized("p");
        fmi2ValueReference bad[2] = {vr_output, 0xFFFFFFFFu};
        EXPECT(GetReal(c, bad, 2, y), ERR, "value reference 4294967295 is not a variable of this FMU");
        FreeInstance(c);
    }
    CASE("set_unknown_value_reference") {
        c = make("p");
        fmi2ValueReference bad = 99999;
        EXPECT(SetReal(c, &bad, 1, &x), ERR, "value reference 99999 is not a variable of this FMU");
        FreeInstance(c);
    }
    /* -- NULL arrays and pointers -------------------------------------------------------------------- */
    CASE("get_null_vr_array") {
        c = make_initialized("p");
        EXPECT(GetReal(c, NULL, 3, y), ERR, "fmi2GetReal: the value reference array vr is NULL");
        FreeInstance(c);
    }
    CASE("get_null_value_array") {
        c = make_initialized("p");
        EXPECT(GetReal(c, &vr_output, 1, NULL), ERR, "fmi2GetReal: the value array value is NULL");
        FreeInstance(c);
    }
    CASE("set_null_arrays") {
        c = make("p");
        EXPECT(SetReal(c, NULL, 1, &x), ERR, "fmi2SetReal: the value reference array vr is NULL");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(SetInteger(c, &vr_int, 1, NULL), ERR, "fmi2SetInteger: the value array value is NULL");
        FreeInstance(c);
    }
    CASE("null_arrays_with_no_values") {
        c = make_initialized("p");
        EXPECT(GetReal(c, NULL, 0, NULL), OK, NULL);
        EXPECT(SetReal(c, NULL, 0, NULL), OK, NULL);
        EXPECT(GetBoolean(c, NULL, 0, NULL), OK, NULL);
        FreeInstance(c);
    }
    CASE("debug_logging_arguments") {
        c = make("p");
        EXPECT(SetDebugLogging(c, fmi2True, 0, NULL), OK, NULL);
        const char *unknown[] = {"logEvents"};
        EXPECT(SetDebugLogging(c, fmi2True, 1, unknown), fmi2Warning, "unknown log category 'logEvents'");
        EXPECT(SetDebugLogging(c, fmi2True, 2, NULL), ERR, "the category array categories is NULL");
        FreeInstance(c);
    }
    CASE("status_queries") {
        c = make_initialized("p");
        bx = fmi2True;
        EXPECT(GetBooleanStatus(c, fmi2Terminated, &bx), OK, NULL);
        EXPECT(bx, fmi2False, NULL);
        fmi2Status ss;
        EXPECT(GetStatus(c, fmi2DoStepStatus, &ss), fmi2Discard, "not available");
        EXPECT(GetBooleanStatus(c, fmi2Terminated, NULL), ERR, "value is NULL");
        FreeInstance(c);
    }
    /* -- fmi2DoStep's arguments ---------------------------------------------------------------------- */
    CASE("dostep_nan_step") {
        c = make_initialized("p");
        EXPECT(DoStep(c, 0.0, NAN, fmi2True), ERR, "must be finite and the step > 0");
        FreeInstance(c);
    }
    CASE("dostep_negative_step") {
        c = make_initialized("p");
        EXPECT(DoStep(c, 0.0, -1.0, fmi2True), ERR, "must be finite and the step > 0");
        FreeInstance(c);
    }
    CASE("dostep_zero_step") {
        c = make_initialized("p");
        EXPECT(DoStep(c, 0.0, 0.0, fmi2True), ERR, "must be finite and the step > 0");
        FreeInstance(c);
    }
    CASE("dostep_infinite_time") {
        c = make_initialized("p");
        EXPECT(DoStep(c, INFINITY, 1.0, fmi2True), ERR, "must be finite");
        FreeInstance(c);
    }
    CASE("dostep_wrong_time") {
        c = make_initialized("p");
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), OK, NULL);
        EXPECT(DoStep(c, 5.0, 1.0, fmi2True), ERR, "communication point 5.0 is not the FMU's time 1.0");
        FreeInstance(c);
    }
    CASE("dostep_nan_input") {
        c = make_initialized("p");
        x = NAN;
        EXPECT(SetReal(c, &vr_input, 1, &x), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, "= nan is not finite");
        FreeInstance(c);
    }
    CASE("dostep_huge_input") {
        c = make_initialized("p");
        x = 1e300;
        EXPECT(SetReal(c, &vr_input, 1, &x), OK, NULL);
        EXPECT(DoStep(c, 0.0, 100.0, fmi2True), ERR, "doStep at t = 0.0");
        FreeInstance(c);
    }
    /* -- FMU states ---------------------------------------------------------------------------------- */
    CASE("get_state_null") {
        c = make_initialized("p");
        EXPECT(GetState(c, NULL), ERR, "fmi2GetFMUstate: FMUstate (where the state's pointer goes) is NULL");
        FreeInstance(c);
    }
    CASE("state_size_null") {
        c = make_initialized("p");
        EXPECT(GetState(c, &s), OK, NULL);
        EXPECT(StateSize(c, s, NULL), ERR, "fmi2SerializedFMUstateSize: size is NULL");
        FreeInstance(c);
    }
    CASE("serialize_small_and_null_buffer") {
        c = make_initialized("p");
        EXPECT(GetState(c, &s), OK, NULL);
        EXPECT(StateSize(c, s, &size), OK, NULL);
        char small[8];
        EXPECT(Serialize(c, s, small, sizeof small), ERR, "the buffer has 8 bytes");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(Serialize(c, s, NULL, size), ERR, "serializedState is NULL");
        FreeInstance(c);
    }
    CASE("deserialize_null_arguments") {
        c = make_initialized("p");
        EXPECT(DeSerialize(c, NULL, 10, &s), ERR, "serializedState is NULL");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(DeSerialize(c, "abc", 3, NULL), ERR, "FMUstate (where the state's pointer goes) is NULL");
        FreeInstance(c);
    }
    CASE("state_garbage") {
        c = make_initialized("p");
        char junk[256];
        for (int i = 0; i < 256; ++i) junk[i] = (char)(i * 37 + 11);
        EXPECT(DeSerialize(c, junk, sizeof junk, &s), ERR, "the 256 bytes are not a state serialised by this FMU");
        FreeInstance(c);
    }
    CASE("state_truncated") {
        c = make_initialized("p");
        EXPECT(GetState(c, &s), OK, NULL);
        EXPECT(StateSize(c, s, &size), OK, NULL);
        char *buf = malloc(size);
        EXPECT(Serialize(c, s, buf, size), OK, NULL);
        fmi2FMUstate t = NULL;
        EXPECT(DeSerialize(c, buf, size / 2, &t), OK, NULL);
        EXPECT(SetState(c, t), ERR, "set_state");
        free(buf);
        FreeInstance(c);
    }
    CASE("state_empty") {
        c = make_initialized("p");
        EXPECT(DeSerialize(c, NULL, 0, &s), ERR, "the 0 bytes are not a state serialised by this FMU");
        FreeInstance(c);
    }
    CASE("state_of_another_fmu") {
        if (!guid2) return 2;
        fmi2Component o = Instantiate("other", fmi2CoSimulation, guid2, uri2, &cb, 0, 0);
        EXPECT(o != NULL, 1, NULL);
        EXPECT(Setup(o, fmi2False, 0.0, 0.0, fmi2False, 0.0), OK, NULL);
        EXPECT(Enter(o), OK, NULL);
        EXPECT(Exit(o), OK, NULL);
        fmi2FMUstate os = NULL;
        EXPECT(GetState(o, &os), OK, NULL);
        EXPECT(StateSize(o, os, &size), OK, NULL);
        char *buf = malloc(size);
        EXPECT(Serialize(o, os, buf, size), OK, NULL);
        c = make_initialized("p");
        EXPECT(SetState(c, os), ERR, "is not an FMU state of this instance"); /* the pointer: refused */
        EXPECT(Reset(c), OK, NULL);
        EXPECT(DeSerialize(c, buf, size, &s), OK, NULL); /* the bytes: they are another model's */
        EXPECT(SetState(c, s), ERR, "it cannot be restored here"); /* "the FMU state was taken from X, not Y" */
        free(buf);
        FreeInstance(c);
        FreeInstance(o);
    }
    CASE("state_of_another_instance") {
        fmi2Component a = make_initialized("a");
        c = make_initialized("b");
        EXPECT(GetState(a, &s), OK, NULL);
        EXPECT(SetState(c, s), ERR, "is not an FMU state of this instance");
        FreeInstance(c);
        FreeInstance(a);
    }
    CASE("state_freed") {
        c = make_initialized("p");
        EXPECT(GetState(c, &s), OK, NULL);
        fmi2FMUstate kept = s;
        EXPECT(FreeState(c, &s), OK, NULL);
        EXPECT(s == NULL, 1, NULL);
        EXPECT(SetState(c, kept), ERR, "is not an FMU state of this instance");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(FreeState(c, &kept), ERR, "is not an FMU state of this instance");
        FreeInstance(c);
    }
    CASE("state_made_up_pointer") {
        c = make_initialized("p");
        s = (fmi2FMUstate)(uintptr_t)0x1234;
        EXPECT(SetState(c, s), ERR, "is not an FMU state of this instance");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(StateSize(c, s, &size), ERR, "is not an FMU state of this instance");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(GetState(c, &s), ERR, "is not an FMU state of this instance"); /* *state must be one of ours */
        FreeInstance(c);
    }
    CASE("state_restores_a_run") {
        double a[10], b[10];
        c = make_initialized("p");
        run(c, 5, 10.0, a);
        EXPECT(GetState(c, &s), OK, NULL);
        EXPECT(StateSize(c, s, &size), OK, NULL);
        char *buf = malloc(size);
        EXPECT(Serialize(c, s, buf, size), OK, NULL);
        for (int k = 5; k < 10; ++k) {
            EXPECT(DoStep(c, k * 10.0, 10.0, fmi2True), OK, NULL);
            EXPECT(GetReal(c, &vr_output, 1, &a[k]), OK, NULL);
        }
        fmi2FMUstate t = NULL;
        EXPECT(DeSerialize(c, buf, size, &t), OK, NULL);
        EXPECT(SetState(c, t), OK, NULL);
        for (int k = 5; k < 10; ++k) {
            EXPECT(DoStep(c, k * 10.0, 10.0, fmi2True), OK, NULL);
            EXPECT(GetReal(c, &vr_output, 1, &b[k]), OK, NULL);
        }
        EXPECT(memcmp(a + 5, b + 5, 5 * sizeof *a), 0, NULL);
        free(buf);
        EXPECT(FreeState(c, &s), OK, NULL);
        FreeInstance(c); /* t is freed with the instance */
    }
    /* -- instances that are not ---------------------------------------------------------------------- */
    CASE("calls_after_free") {
        c = make_initialized("p");
        FreeInstance(c);
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), ERR, NULL);
        EXPECT(GetReal(c, &vr_output, 1, &x), ERR, NULL);
        FreeInstance(c); /* a second free: ignored */
    }
    CASE("made_up_instance") {
        fmi2Component a = make("a"); /* Python is up: the pointer is looked up, never dereferenced */
        fmi2Component bogus = (fmi2Component)(uintptr_t)0xdeadbeef;
        EXPECT(DoStep(bogus, 0.0, 1.0, fmi2True), ERR, NULL);
        EXPECT(SetReal(bogus, &vr_input, 1, &x), ERR, NULL);
        FreeInstance(bogus);
        FreeInstance(a);
    }
    CASE("null_instance") {
        EXPECT(DoStep(NULL, 0.0, 1.0, fmi2True), ERR, NULL);
        EXPECT(GetReal(NULL, &vr_output, 1, &x), ERR, NULL);
        EXPECT(Setup(NULL, fmi2False, 0.0, 0.0, fmi2False, 0.0), ERR, NULL);
        EXPECT(GetState(NULL, &s), ERR, NULL);
        EXPECT(Reset(NULL), ERR, NULL);
        FreeInstance(NULL);
    }
    CASE("unsupported_functions") {
        c = make_initialized("p");
        EXPECT(GetDirDer(c, &vr_output, 1, &vr_input, 1, &x, y), ERR, "fmi2GetDirectionalDerivative is not supported");
        EXPECT(Reset(c), OK, NULL);
        EXPECT(SetTime(c, 1.0), ERR, "(Model Exchange)");
        FreeInstance(c);
    }
    CASE("fatal_allows_free_only") { /* OTHER_FMU_DIR: a plant whose step raises SystemExit */
        if (!guid2) return 2;
        c = Instantiate("f", fmi2CoSimulation, guid2, uri2, &cb, 0, 0);
        EXPECT(c != NULL, 1, NULL);
        EXPECT(Setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), OK, NULL);
        EXPECT(Enter(c), OK, NULL);
        EXPECT(Exit(c), OK, NULL);
        EXPECT(DoStep(c, 0.0, 1.0, fmi2True), fmi2Fatal, "raised SystemExit");
        EXPECT(GetReal(c, &vr_output, 1, &x), ERR, "only fmi2FreeInstance is allowed");
        EXPECT(Reset(c), ERR, "only fmi2FreeInstance is allowed");
        EXPECT(GetState(c, &s), ERR, "only fmi2FreeInstance is allowed");
        FreeInstance(c);
        printf("the host lives on\n");
    }
    /* -- lifetime ------------------------------------------------------------------------------------ */
    CASE("instantiate_free_cycles") {
        /* CYCLES: fewer out of process, where every cycle starts a model process (0.4 s), and under the
           sanitizers (no memory bound there, and each cycle is slower); WARM: the cycles before the first
           reading of the memory (the allocator's and the interpreter's one-time growth) */
        int cycles = getenv("CYCLES") ? atoi(getenv("CYCLES")) : 350;
        int warm = getenv("WARM") ? atoi(getenv("WARM")) : 20;
        for (int i = 0; i < warm && i < cycles; ++i) FreeInstance(make("warm"));
        long before = rss_kb();
        for (int i = 0; i < cycles; ++i) {
            c = make("cycle");
            EXPECT(Setup(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), OK, NULL);
            EXPECT(Enter(c), OK, NULL);
            EXPECT(Exit(c), OK, NULL);
            EXPECT(GetState(c, &s), OK, NULL); /* left to fmi2FreeInstance */
            s = NULL;
            FreeInstance(c);
        }
        long grown = rss_kb() - before;
        printf("rss grew by %ld kB over %d cycles\n", grown, cycles);
        /* under AddressSanitizer freed memory is held in quarantine: no bound there (RSS_UNBOUNDED) */
        EXPECT(grown < 8192 || getenv("RSS_UNBOUNDED") != NULL, 1, NULL);
    }
    CASE("two_threads") {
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
