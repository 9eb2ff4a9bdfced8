/* A minimal non-Python FMI 2.0 host for the tests: loads extracted FMUs' binaries with dlopen and
 * runs them. No Python involved (the FMU binaries find a Python, or their own runtime, by themselves).
 *
 * Two modes:
 *
 *   native_host BINARY RESOURCE_URI STEP N VR [VR ...]
 *       one FMU alone, no inputs: prints the Real outputs VR, one line per communication point
 *       (N + 1 lines, space-separated, %.17g).
 *
 *   native_host --system DESCRIPTION
 *       a closed loop of several FMUs described by a text file (tests/fmus/hosts.py writes it and
 *       runs exactly the same sequence through fmpy, so the two can be compared bit for bit).
 *       One directive a line, tokens separated by blanks, '#' starts a comment line:
 *
 *         fmu NAME                          declare a component (instantiated in this order)
 *         guid NAME GUID
 *         binary NAME PATH                  the shared library (PATH: the rest of the line)
 *         resources NAME URI                the resources folder as a file: URI
 *         real|integer|boolean NAME VR VALUE   a value set before initialisation
 *         connect TYPE SRC VR DST VR        output VR of SRC -> input VR of DST (TYPE real, integer or
 *                                           boolean); connections of one (SRC, DST, TYPE) are
 *                                           exchanged with one get and one set, in the order of
 *                                           their first appearance
 *         order NAME [NAME ...]             the Gauss-Seidel order (default: declaration order)
 *         step H                            the communication step
 *         steps N                           the number of steps
 *         start T0                          start time (default 0); t_k = T0 + k*H
 *         output TYPE NAME VR LABEL         a value to print
 *
 *       The sequence: instantiate every FMU (declaration order, visible and logging off);
 *       fmi2SetupExperiment(no tolerance, T0, stop T0 + N*H) each; the values in file order; enter
 *       and exit initialisation mode each; then for k = 0..N, t = T0 + k*H (k an integer counter):
 *       for each component in order, its inputs from its sources' current outputs (the values at
 *       t_k, the ones already updated in this pass); print a CSV row "t,outputs..." (%.17g; a
 *       header row "time,LABEL,..." first); unless k = N, for each component in order, its inputs
 *       from the sources already stepped in this macro step (their outputs at t_k+1), then
 *       fmi2DoStep(t, H). Finally fmi2Terminate and fmi2FreeInstance each.
 *       Exit status 0; 1 when an FMI call fails (the failing call on stderr); 2 on a bad
 *       description or a binary that cannot be loaded. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "host_guid.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...)
{
    (void)e;
    va_list ap;
    fprintf(stderr, "[%d] %s %s: ", s, n ? n : "", c ? c : "");
    va_start(ap, m);
    vfprintf(stderr, m ? m : "", ap);
    va_end(ap);
    fprintf(stderr, "\n");
}

#define LOAD(T, name) T *name = (T *)dlsym(h, #name); if (!name) { printf("missing %s\n", #name); return 2; }

static int single(int argc, char **argv)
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
    fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, host_guid(argv[2]), argv[2], &cb, fmi2False, fmi2False);
    if (!c) { printf("instantiate failed\n"); return 1; }
    double h_step = atof(argv[3]);
    int n = atoi(argv[4]);
    int nv = argc - 5;
    fmi2ValueReference vr[64];
    double v[64];
    if (nv > 64) nv = 64;
    for (int i = 0; i < nv; ++i) vr[i] = (fmi2ValueReference)atoi(argv[5 + i]);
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

/* ---- closed-loop mode ------------------------------------------------------------------------ */
#define MAX_FMUS 32
#define MAX_GROUPS 256
#define MAX_GROUP_VARS 256
#define MAX_VALUES 1024
#define MAX_OUTPUTS 1024

enum { T_REAL, T_INTEGER, T_BOOLEAN };

typedef struct {
    char *name, *guid, *binary, *uri;
    void *h;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    fmi2GetIntegerTYPE *get_integer;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2TerminateTYPE *terminate;
    fmi2FreeInstanceTYPE *free_instance;
} Fmu;

typedef struct {
    int type, src, dst;
    size_t n;
    fmi2ValueReference svr[MAX_GROUP_VARS], dvr[MAX_GROUP_VARS];
} Group;

typedef struct {
    int type, fmu;
    fmi2ValueReference vr;
    double r;
    long i;
    char *label;
} Value;

static Fmu fmus[MAX_FMUS];
static int n_fmus;
static Group groups[MAX_GROUPS];
static int n_groups;
static Value values[MAX_VALUES], outputs[MAX_OUTPUTS];
static int n_values, n_outputs;
static int order[MAX_FMUS], n_order = -1;
static double step_h = 0.0, start_t = 0.0;
static long n_steps = -1;
static int line_no;

static char *xdup(const char *s)
{
    size_t n = strlen(s);
    char *p = malloc(n + 1);
    if (!p) { fprintf(stderr, "out of memory\n"); exit(2); }
    memcpy(p, s, n + 1);
    return p;
}

static void bad(const char *what, const char *tok)
{
    fprintf(stderr, "description line %d: %s%s%s\n", line_no, what, tok ? ": " : "", tok ? tok : "");
    exit(2);
}

static int fmu_index(const char *name)
{
    if (!name) bad("missing component name", NULL);
    for (int i = 0; i < n_fmus; ++i)
        if (strcmp(fmus[i].name, name) == 0) return i;
    bad("unknown component", name);
    return -1;
}

static int type_of(const char *t)
{
    if (!t) bad("missing type", NULL);
    if (strcmp(t, "real") == 0) return T_REAL;
    if (strcmp(t, "integer") == 0) return T_INTEGER;
    if (strcmp(t, "boolean") == 0) return T_BOOLEAN;
    bad("unknown type (real, integer or boolean)", t);
    return -1;
}

static double real_of(const char *s)
{
    char *end;
    if (!s) bad("missing number", NULL);
    double v = strtod(s, &end);
    if (end == s || *end) bad("not a number", s);
    return v;
}

static long long_of(const char *s)
{
    char *end;
    if (!s) bad("missing integer", NULL);
    long v = strtol(s, &end, 10);
    if (end == s || *end) bad("not an integer", s);
    return v;
}

static fmi2ValueReference vr_of(const char *s)
{
    long v = long_of(s);
    if (v < 0) bad("negative value reference", s);
    return (fmi2ValueReference)v;
}

/* The rest of the line after skipping n blank-separated tokens (trailing blanks removed). */
static char *rest_after(char *line, int n)
{
    char *p = line;
    for (int i = 0; i < n; ++i) {
        while (*p == ' ' || *p == '\t') ++p;
        while (*p && *p != ' ' && *p != '\t') ++p;
    }
    while (*p == ' ' || *p == '\t') ++p;
    size_t len = strlen(p);
    while (len && (p[len - 1] == ' ' || p[len - 1] == '\t')) p[--len] = 0;
    if (!*p) bad("missing value", NULL);
    return p;
}

static void read_description(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    char line[16384], copy[16384];
    while (fgets(line, sizeof line, f)) {
        ++line_no;
        line[strcspn(line, "\r\n")] = 0;
        memcpy(copy, line, sizeof line);
        char *key = strtok(line, " \t");
        if (!key || key[0] == '#') continue;
        if (strcmp(key, "fmu") == 0) {
            char *name = strtok(NULL, " \t");
            if (!name) bad("missing component name", NULL);
            if (n_fmus == MAX_FMUS) bad("too many components", NULL);
            for (int i = 0; i < n_fmus; ++i)
                if (strcmp(fmus[i].name, name) == 0) bad("component declared twice", name);
            fmus[n_fmus++].name = xdup(name);
        } else if (strcmp(key, "guid") == 0) {
            fmus[fmu_index(strtok(NULL, " \t"))].guid = xdup(rest_after(copy, 2));
        } else if (strcmp(key, "binary") == 0) {
            fmus[fmu_index(strtok(NULL, " \t"))].binary = xdup(rest_after(copy, 2));
        } else if (strcmp(key, "resources") == 0) {
            fmus[fmu_index(strtok(NULL, " \t"))].uri = xdup(rest_after(copy, 2));
        } else if (strcmp(key, "real") == 0 || strcmp(key, "integer") == 0 || strcmp(key, "boolean") == 0) {
            if (n_values == MAX_VALUES) bad("too many values", NULL);
            Value *v = &values[n_values++];
            v->type = type_of(key);
            v->fmu = fmu_index(strtok(NULL, " \t"));
            v->vr = vr_of(strtok(NULL, " \t"));
            char *s = strtok(NULL, " \t");
            if (v->type == T_REAL) v->r = real_of(s); else v->i = long_of(s);
        } else if (strcmp(key, "connect") == 0) {
            int type = type_of(strtok(NULL, " \t"));
            int src = fmu_index(strtok(NULL, " \t"));
            fmi2ValueReference svr = vr_of(strtok(NULL, " \t"));
            int dst = fmu_index(strtok(NULL, " \t"));
            fmi2ValueReference dvr = vr_of(strtok(NULL, " \t"));
            Group *g = NULL;
            for (int i = 0; i < n_groups; ++i)
                if (groups[i].src == src && groups[i].dst == dst && groups[i].type == type) g = &groups[i];
            if (!g) {
                if (n_groups == MAX_GROUPS) bad("too many connected pairs", NULL);
                g = &groups[n_groups++];
                g->type = type; g->src = src; g->dst = dst; g->n = 0;
            }
            if (g->n == MAX_GROUP_VARS) bad("too many connections between one pair", NULL);
            g->svr[g->n] = svr;
            g->dvr[g->n++] = dvr;
        } else if (strcmp(key, "order") == 0) {
            n_order = 0;
            for (char *t = strtok(NULL, " \t"); t; t = strtok(NULL, " \t")) {
                if (n_order == MAX_FMUS) bad("order too long", NULL);
                order[n_order++] = fmu_index(t);
            }
        } else if (strcmp(key, "step") == 0) {
            step_h = real_of(strtok(NULL, " \t"));
        } else if (strcmp(key, "steps") == 0) {
            n_steps = long_of(strtok(NULL, " \t"));
        } else if (strcmp(key, "start") == 0) {
            start_t = real_of(strtok(NULL, " \t"));
        } else if (strcmp(key, "output") == 0) {
            if (n_outputs == MAX_OUTPUTS) bad("too many outputs", NULL);
            Value *v = &outputs[n_outputs++];
            v->type = type_of(strtok(NULL, " \t"));
            v->fmu = fmu_index(strtok(NULL, " \t"));
            v->vr = vr_of(strtok(NULL, " \t"));
            v->label = xdup(rest_after(copy, 4));
        } else {
            bad("unknown directive", key);
        }
    }
    fclose(f);
    line_no = 0;
    if (n_fmus == 0) bad("no fmu", NULL);
    if (!(step_h > 0.0)) bad("no positive step", NULL);
    if (n_steps < 0) bad("no steps", NULL);
    if (n_order < 0) {
        n_order = n_fmus;
        for (int i = 0; i < n_fmus; ++i) order[i] = i;
    }
    int seen[MAX_FMUS] = {0};
    for (int i = 0; i < n_order; ++i) {
        if (seen[order[i]]++) bad("a component appears twice in the order", fmus[order[i]].name);
    }
    for (int i = 0; i < n_fmus; ++i) {
        if (!seen[i]) bad("a component is missing from the order", fmus[i].name);
        if (!fmus[i].binary || !fmus[i].uri) bad("a component has no binary or resources", fmus[i].name);
        if (!fmus[i].guid) fmus[i].guid = xdup("");
    }
}

#define SYM(field, name)                                                                    \
    do {                                                                                    \
        *(void **)(&u->field) = dlsym(u->h, #name);                                         \
        if (!u->field) { fprintf(stderr, "%s: missing %s\n", u->binary, #name); exit(2); } \
    } while (0)

static void load(Fmu *u)
{
    u->h = dlopen(u->binary, RTLD_NOW | RTLD_LOCAL);
    if (!u->h) { fprintf(stderr, "dlopen failed: %s\n", dlerror()); exit(2); }
    SYM(instantiate, fmi2Instantiate); SYM(setup, fmi2SetupExperiment);
    SYM(enter, fmi2EnterInitializationMode); SYM(exit_init, fmi2ExitInitializationMode);
    SYM(do_step, fmi2DoStep); SYM(get_real, fmi2GetReal); SYM(get_integer, fmi2GetInteger);
    SYM(get_boolean, fmi2GetBoolean); SYM(set_real, fmi2SetReal); SYM(set_integer, fmi2SetInteger);
    SYM(set_boolean, fmi2SetBoolean); SYM(terminate, fmi2Terminate); SYM(free_instance, fmi2FreeInstance);
}

static void check(fmi2Status st, const char *call, const Fmu *u, double t)
{
    if (st > fmi2Warning) {
        fprintf(stderr, "%s of %s failed (status %d) at t = %.17g\n", call, u->name, (int)st, t);
        exit(1);
    }
}

static void transfer(const Group *g, double t)
{
    Fmu *a = &fmus[g->src], *b = &fmus[g->dst];
    if (g->type == T_REAL) {
        fmi2Real v[MAX_GROUP_VARS];
        check(a->get_real(a->c, g->svr, g->n, v), "fmi2GetReal", a, t);
        check(b->set_real(b->c, g->dvr, g->n, v), "fmi2SetReal", b, t);
    } else if (g->type == T_INTEGER) {
        fmi2Integer v[MAX_GROUP_VARS];
        check(a->get_integer(a->c, g->svr, g->n, v), "fmi2GetInteger", a, t);
        check(b->set_integer(b->c, g->dvr, g->n, v), "fmi2SetInteger", b, t);
    } else {
        fmi2Boolean v[MAX_GROUP_VARS];
        check(a->get_boolean(a->c, g->svr, g->n, v), "fmi2GetBoolean", a, t);
        check(b->set_boolean(b->c, g->dvr, g->n, v), "fmi2SetBoolean", b, t);
    }
}

static void print_row(double t)
{
    printf("%.17g", t);
    for (int i = 0; i < n_outputs; ++i) {
        const Value *o = &outputs[i];
        Fmu *u = &fmus[o->fmu];
        if (o->type == T_REAL) {
            fmi2Real v;
            check(u->get_real(u->c, &o->vr, 1, &v), "fmi2GetReal", u, t);
            printf(",%.17g", v);
        } else if (o->type == T_INTEGER) {
            fmi2Integer v;
            check(u->get_integer(u->c, &o->vr, 1, &v), "fmi2GetInteger", u, t);
            printf(",%d", (int)v);
        } else {
            fmi2Boolean v;
            check(u->get_boolean(u->c, &o->vr, 1, &v), "fmi2GetBoolean", u, t);
            printf(",%d", v ? 1 : 0);
        }
    }
    printf("\n");
}

static int closed_loop(const char *path)
{
    read_description(path);
    static fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    for (int i = 0; i < n_fmus; ++i) load(&fmus[i]);
    for (int i = 0; i < n_fmus; ++i) {
        Fmu *u = &fmus[i];
        u->c = u->instantiate(u->name, fmi2CoSimulation, u->guid, u->uri, &cb, fmi2False, fmi2False);
        if (!u->c) { fprintf(stderr, "fmi2Instantiate of %s failed\n", u->name); return 1; }
    }
    double stop = start_t + (double)n_steps * step_h;
    for (int i = 0; i < n_fmus; ++i)
        check(fmus[i].setup(fmus[i].c, fmi2False, 0.0, start_t, fmi2True, stop), "fmi2SetupExperiment", &fmus[i],
              start_t);
    for (int i = 0; i < n_values; ++i) {
        const Value *v = &values[i];
        Fmu *u = &fmus[v->fmu];
        if (v->type == T_REAL) {
            fmi2Real x = v->r;
            check(u->set_real(u->c, &v->vr, 1, &x), "fmi2SetReal", u, start_t);
        } else if (v->type == T_INTEGER) {
            fmi2Integer x = (fmi2Integer)v->i;
            check(u->set_integer(u->c, &v->vr, 1, &x), "fmi2SetInteger", u, start_t);
        } else {
            fmi2Boolean x = v->i ? fmi2True : fmi2False;
            check(u->set_boolean(u->c, &v->vr, 1, &x), "fmi2SetBoolean", u, start_t);
        }
    }
    for (int i = 0; i < n_fmus; ++i)
        check(fmus[i].enter(fmus[i].c), "fmi2EnterInitializationMode", &fmus[i], start_t);
    for (int i = 0; i < n_fmus; ++i)
        check(fmus[i].exit_init(fmus[i].c), "fmi2ExitInitializationMode", &fmus[i], start_t);
    printf("time");
    for (int i = 0; i < n_outputs; ++i) printf(",%s", outputs[i].label);
    printf("\n");
    for (long k = 0; k <= n_steps; ++k) {
        double t = start_t + (double)k * step_h;
        for (int j = 0; j < n_order; ++j)
            for (int g = 0; g < n_groups; ++g)
                if (groups[g].dst == order[j]) transfer(&groups[g], t);
        print_row(t);
        if (k == n_steps) break;
        int stepped[MAX_FMUS] = {0};
        for (int j = 0; j < n_order; ++j) {
            Fmu *u = &fmus[order[j]];
            for (int g = 0; g < n_groups; ++g)
                if (groups[g].dst == order[j] && stepped[groups[g].src]) transfer(&groups[g], t);
            check(u->do_step(u->c, t, step_h, fmi2True), "fmi2DoStep", u, t);
            stepped[order[j]] = 1;
        }
    }
    fflush(stdout);
    for (int i = 0; i < n_fmus; ++i) check(fmus[i].terminate(fmus[i].c), "fmi2Terminate", &fmus[i], stop);
    for (int i = 0; i < n_fmus; ++i) fmus[i].free_instance(fmus[i].c);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc == 3 && strcmp(argv[1], "--system") == 0) return closed_loop(argv[2]);
    return single(argc, argv);
}
