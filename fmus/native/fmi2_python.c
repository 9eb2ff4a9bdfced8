/*
 * FMI 2.0 co-simulation entry points for a Python slave (this project's FMU binary).
 *
 * Every fmi2 function forwards to the slave object's ``_fmi(name, args)``
 * method (fmus/slave.py), which returns ``(status, value)`` and never raises;
 * the calls of every step (fmi2GetReal, fmi2SetReal, fmi2GetBoolean,
 * fmi2DoStep) go straight to the slave's methods of their own
 * (``_fmi_get_real``...: the same, without the dispatch on the name), with the
 * value references as a tuple remembered for the next call with the same ones.
 * Log lines the slave queued are passed to the host's logger after each call.
 *
 * Why not pythonfmu's binary: it maps every Python exception to fmi2Fatal
 * (so invalid parameters cannot give fmi2Error), releases a borrowed
 * reference to the module dictionary on each instantiation (a second
 * instance of the same FMU in one process crashes), and links one machine's
 * Python: it needs libpython to be preloaded and PYTHONPATH set in a host that
 * is not Python.
 *
 * Python is reached only through symbols looked up at run time (no Python
 * headers, no link-time dependency). In a Python host they are the host's
 * own. In any other host the binary finds a Python when the first instance is
 * created, in this order (docs/export.md):
 *
 *   1. RENDEZVOUS_FMU_PYTHON: a Python executable, or a virtual environment's
 *      (or an installation's) folder;
 *   2. the FMU's own runtime, resources/python/ (standalone builds);
 *   3. the interpreter recorded at build time (resources/python.txt);
 *   4. the Python found through PATH (python3; on Windows python.exe beside
 *      python3XX.dll).
 *
 * Each candidate interpreter is first run on resources/probe_python.py, which
 * says whether it can import numpy and scipy of versions the models support
 * and where its shared library, home and search paths are; the first one it
 * accepts is loaded. When none is, fmi2Instantiate logs every candidate with
 * the reason it was refused, says how to fix it, and returns NULL.
 */
#ifndef _WIN32
#define _GNU_SOURCE /* dladdr, setenv, strdup, clock_gettime, posix_spawn */
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi3Functions.h"
#include "platform.h"
#ifdef _WIN32
#include "platform_win32.c"
#else
#include "platform_posix.c"
#endif

/* The variable a user sets to choose the Python (step 1 above). */
#define ENV_PYTHON "RENDEZVOUS_FMU_PYTHON"
/* How long a candidate interpreter may take to answer the probe (importing scipy from a cold disk). */
#define PROBE_TIMEOUT_S 120

typedef void PyObject;
typedef int PyGILState_STATE;
/* Python's ssize_t: 64 bits on 64-bit Windows too, where long has 32 (LLP64) */
typedef ptrdiff_t Py_ssize_t;

static struct {
    int (*Py_IsInitialized)(void);
    void (*Py_InitializeEx)(int);
    void *(*PyEval_SaveThread)(void);
    PyGILState_STATE (*PyGILState_Ensure)(void);
    void (*PyGILState_Release)(PyGILState_STATE);
    PyObject *(*PyImport_ImportModule)(const char *);
    PyObject *(*PyObject_GetAttrString)(PyObject *, const char *);
    PyObject *(*PyObject_Call)(PyObject *, PyObject *, PyObject *);
    PyObject *(*PyObject_CallMethod)(PyObject *, const char *, const char *, ...);
    PyObject *(*PyObject_CallMethodObjArgs)(PyObject *, PyObject *, ...);
    PyObject *(*PyUnicode_InternFromString)(const char *);
    PyObject *(*Py_BuildValue)(const char *, ...);
    PyObject *(*PyTuple_New)(Py_ssize_t);
    PyObject *(*PyTuple_GetItem)(PyObject *, Py_ssize_t);
    int (*PyTuple_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    Py_ssize_t (*PyTuple_Size)(PyObject *);
    PyObject *(*PyList_New)(Py_ssize_t);
    int (*PyList_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    PyObject *(*PyList_GetItem)(PyObject *, Py_ssize_t);
    Py_ssize_t (*PyList_Size)(PyObject *);
    int (*PyList_Insert)(PyObject *, Py_ssize_t, PyObject *);
    int (*PyList_Append)(PyObject *, PyObject *);
    int (*PyList_SetSlice)(PyObject *, Py_ssize_t, Py_ssize_t, PyObject *);
    PyObject *(*PyLong_FromUnsignedLong)(unsigned long);
    PyObject *(*PyLong_FromLong)(long);
    long (*PyLong_AsLong)(PyObject *);
    PyObject *(*PyFloat_FromDouble)(double);
    double (*PyFloat_AsDouble)(PyObject *);
    PyObject *(*PyBool_FromLong)(long);
    int (*PyObject_IsTrue)(PyObject *);
    PyObject *(*PyUnicode_FromString)(const char *);
    const char *(*PyUnicode_AsUTF8)(PyObject *);
    PyObject *(*PyBytes_FromStringAndSize)(const char *, Py_ssize_t);
    char *(*PyBytes_AsString)(PyObject *);
    Py_ssize_t (*PyBytes_Size)(PyObject *);
    PyObject *(*PySys_GetObject)(const char *);
    int (*PySys_SetObject)(const char *, PyObject *);
    PyObject *(*PyErr_Occurred)(void);
    void (*PyErr_Print)(void);
    void (*PyErr_Clear)(void);
    int (*PyErr_ExceptionMatches)(PyObject *);
    PyObject **PyExc_KeyboardInterrupt; /* data symbols: the addresses of the exception types */
    PyObject **PyExc_SystemExit;
    void (*Py_IncRef)(PyObject *);
    void (*Py_DecRef)(PyObject *);
} py;

static int py_loaded = 0;

/*
 * A host that is not Python may call exit() while another of its threads is still inside an FMI
 * call. The JVM does (on SIGINT or SIGTERM, System.exit or the end of main it does not stop the
 * threads that are in native code), and FMI4j's shutdown hook frees the instances meanwhile. exit()
 * then runs the loaded libraries' destructors under that thread's Python code: OpenBLAS's
 * (gotoblas_quit) sets its kernel table to NULL, and the thread's next BLAS call dereferences it
 * (SIGSEGV in cblas_dgemv). So when this binary initialised Python itself it registers
 * hold_python_at_exit, which exit() runs before those destructors: it takes the GIL and keeps it,
 * so that no other thread runs Python from then on (they wait for the GIL until the process ends).
 * The handler is this binary's code, so the binary stays loaded until the process ends
 * (plat_pin_self), as does every other copy of it that uses that interpreter (OWNED_MARK): a host
 * may unload a binary while another of its threads is still executing in it.
 */
#define OWNED_MARK "_rendezvous_fmu_owned_python" /* attribute of sys: a binary like this one started it */

static volatile int calls_in_flight = 0; /* FMI calls in progress, in every thread (changed with the GIL held) */

static void hold_python_at_exit(void)
{
    if (!py.Py_IsInitialized()) return;
    py.PyGILState_Ensure(); /* never released */
    /* A thread in a call may be inside numpy or LAPACK with the GIL released: let it leave that
     * (small matrices: microseconds) and block on the GIL before the destructors run. */
    if (calls_in_flight > 0) plat_sleep_ms(200);
}

#define SYM(name)                                                                     \
    do {                                                                              \
        *(void **)(&py.name) = plat_lib_sym(handle, #name);                           \
        if (!py.name) {                                                               \
            snprintf(err, errlen, "its library has no symbol %s (not CPython 3?)", #name); \
            return 0;                                                                 \
        }                                                                             \
    } while (0)

static int load_symbols(plat_lib handle, char *err, size_t errlen)
{
    SYM(Py_IsInitialized); SYM(Py_InitializeEx); SYM(PyEval_SaveThread);
    SYM(PyGILState_Ensure); SYM(PyGILState_Release); SYM(PyImport_ImportModule);
    SYM(PyObject_GetAttrString); SYM(PyObject_Call); SYM(PyObject_CallMethod); SYM(Py_BuildValue);
    SYM(PyObject_CallMethodObjArgs); SYM(PyUnicode_InternFromString);
    SYM(PyTuple_New); SYM(PyTuple_GetItem); SYM(PyTuple_SetItem); SYM(PyTuple_Size); SYM(PyList_New); SYM(PyList_SetItem);
    SYM(PyList_GetItem); SYM(PyList_Size); SYM(PyList_Insert); SYM(PyList_Append); SYM(PyList_SetSlice);
    SYM(PyLong_FromUnsignedLong); SYM(PyLong_FromLong); SYM(PyLong_AsLong); SYM(PyFloat_FromDouble);
    SYM(PyFloat_AsDouble); SYM(PyBool_FromLong); SYM(PyObject_IsTrue); SYM(PyUnicode_FromString);
    SYM(PyUnicode_AsUTF8); SYM(PyBytes_FromStringAndSize); SYM(PyBytes_AsString); SYM(PyBytes_Size);
    SYM(PySys_GetObject); SYM(PySys_SetObject); SYM(PyErr_Occurred); SYM(PyErr_Print); SYM(PyErr_Clear);
    SYM(Py_IncRef); SYM(Py_DecRef); SYM(PyErr_ExceptionMatches); SYM(PyExc_KeyboardInterrupt);
    SYM(PyExc_SystemExit);
    return 1;
}

/*
 * A Python error that reached this binary: printed on stderr, except the host user's interrupt
 * (KeyboardInterrupt, which only a Python host's signal handler raises): cleared without a traceback,
 * the call fails and the host handles its interrupt; and SystemExit, which PyErr_Print would turn into
 * an exit of the host's process: cleared. Returns PYERR_INTERRUPT, PYERR_EXIT or PYERR_OTHER. GIL held.
 */
enum { PYERR_OTHER, PYERR_INTERRUPT, PYERR_EXIT };
static int print_python_error(void)
{
    if (py.PyErr_ExceptionMatches(*py.PyExc_KeyboardInterrupt)) {
        py.PyErr_Clear();
        return PYERR_INTERRUPT;
    }
    if (py.PyErr_ExceptionMatches(*py.PyExc_SystemExit)) {
        py.PyErr_Clear();
        return PYERR_EXIT;
    }
    py.PyErr_Print();
    return PYERR_OTHER;
}

/* The value of "key=value" in text (lines), the n-th such line (0 first), as a malloc'ed string or NULL. */
static char *text_value(const char *text, const char *key, int nth)
{
    size_t kn = strlen(key);
    const char *s = text;
    while (s && *s) {
        const char *e = strchr(s, '\n');
        size_t len = e ? (size_t)(e - s) : strlen(s);
        if (len > kn && strncmp(s, key, kn) == 0 && s[kn] == '=') {
            if (nth-- == 0) {
                size_t vn = len - kn - 1;
                while (vn > 0 && s[kn + vn] == '\r') --vn;
                char *out = malloc(vn + 1);
                if (!out) return NULL;
                memcpy(out, s + kn + 1, vn);
                out[vn] = 0;
                return out;
            }
        }
        s = e ? e + 1 : NULL;
    }
    return NULL;
}

/* The whole of a small text file (at most 64 kB), malloc'ed, or NULL. */
static char *read_text(const char *folder, const char *file)
{
    char path[4096];
    snprintf(path, sizeof path, "%s" PLAT_DIR_SEP "%s", folder, file);
    FILE *f = plat_fopen(path, "rb");
    if (!f) return NULL;
    char *buf = malloc(65536);
    size_t n = buf ? fread(buf, 1, 65535, f) : 0;
    fclose(f);
    if (buf) buf[n] = 0;
    return buf;
}

/* What was tried, for the log line when no candidate is accepted. */
typedef struct {
    char text[8192];
    int count;
} Trail;

static void trail_add(Trail *t, const char *what, const char *reason)
{
    size_t n = strlen(t->text);
    snprintf(t->text + n, sizeof t->text - n, "\n  %d. %s: %s", ++t->count, what, reason);
}

/* Set name=value for the interpreter's initialisation, remembering the old value in *old. */
static void env_push(const char *name, const char *value, char **old)
{
    *old = plat_getenv(name);
    plat_setenv(name, value);
}

static void env_pop(const char *name, char *old)
{
    plat_setenv(name, old);
    free(old);
}

/* Optional parts of the C API, set before initialisation (deprecated from 3.11 on, but present in
 * 3.11 to 3.13; each is skipped where a Python lacks it). */
static void *optional_sym(plat_lib h, const char *name) { return plat_lib_sym(h, name); }

/* name as the wide string Py_SetProgramName and Py_SetPythonHome keep (never freed: Python keeps it). */
static void *wide(plat_lib h, const char *text)
{
#ifdef _WIN32
    (void)h;
    return w_of(text); /* UTF-8 -> UTF-16 (Py_DecodeLocale would take the bytes as the C locale's) */
#else
    void *(*decode)(const char *, size_t *) = (void *(*)(const char *, size_t *))optional_sym(h, "Py_DecodeLocale");
    return decode ? decode(text, NULL) : NULL;
#endif
}

/*
 * Load the library lib and initialise the interpreter as the executable program would be, with
 * home as its PYTHONHOME; when paths is not NULL, make sys.path the probe's "path=" lines (exactly
 * the search path the candidate showed). isolated: a runtime of the FMU's own, which nothing of the
 * host's environment may change (no PYTHONPATH, no PYTHONHOME of the host, no user site-packages,
 * and no Python found through PATH: CPython derives its prefix from the program name, and an
 * embedded interpreter's default name, python3, would otherwise be looked up on PATH).
 */
/* Set when the interpreter found needs a libpython other than the one already in the process, which nobody
 * started: two CPython runtimes cannot share a process (extension modules bind to whichever came first), so the
 * first instantiation runs its model in a process of its own instead (instantiate). */
static char g_conflict[2400] = "";

static int start_python(const char *lib, const char *home, const char *program, const char *paths, int isolated,
                        char *err, size_t errlen)
{
    char why[1024] = "";
#ifndef RENDEZVOUS_MODEL_PROCESS
    plat_lib present = plat_host_python();
    char *have = present ? plat_lib_file(present, "Py_IsInitialized") : NULL;
    if (have && !plat_same_file(have, lib)) {
        snprintf(g_conflict, sizeof g_conflict, "this process already has %s loaded, and the interpreter found needs "
                 "%s: two Python runtimes cannot share one process", have, lib);
        snprintf(err, errlen, "%s", g_conflict);
        free(have);
        return 0;
    }
    free(have);
#endif
    plat_lib h = plat_lib_open(lib, why, sizeof why);
    if (!h) {
        snprintf(err, errlen, "cannot load %s: %s", lib, why);
        return 0;
    }
    if (!load_symbols(h, err, errlen)) return 0;
    if (!py.Py_IsInitialized()) {
        char *old_home, *old_path = NULL, *old_user = NULL;
        env_push("PYTHONHOME", home, &old_home);
        if (isolated) {
            env_push("PYTHONPATH", NULL, &old_path);
            env_push("PYTHONNOUSERSITE", "1", &old_user);
            int *ignore_env = (int *)optional_sym(h, "Py_IgnoreEnvironmentFlag");
            int *no_user_site = (int *)optional_sym(h, "Py_NoUserSiteDirectory");
            void (*set_home)(void *) = (void (*)(void *))optional_sym(h, "Py_SetPythonHome");
            void *whome = wide(h, home);
            if (ignore_env && set_home && whome) {
                *ignore_env = 1;
                set_home(whome);
            }
            if (no_user_site) *no_user_site = 1;
        }
        void (*set_program)(void *) = (void (*)(void *))optional_sym(h, "Py_SetProgramName");
        void *wprogram = program ? wide(h, program) : NULL;
        if (set_program && wprogram) set_program(wprogram);
        /* one BLAS thread unless the host says otherwise: the FMUs' matrices are small and
           OpenBLAS's worker threads only contend for the cores */
        char *blas = plat_getenv("OPENBLAS_NUM_THREADS");
        if (!blas) plat_setenv("OPENBLAS_NUM_THREADS", "1");
        free(blas);
        py.Py_InitializeEx(0);
        env_pop("PYTHONHOME", old_home);
        if (isolated) {
            env_pop("PYTHONPATH", old_path);
            env_pop("PYTHONNOUSERSITE", old_user);
        }
        PyGILState_STATE g = py.PyGILState_Ensure();
        if (paths) {
            PyObject *sys_path = py.PySys_GetObject("path"); /* borrowed */
            py.PyList_SetSlice(sys_path, 0, py.PyList_Size(sys_path), NULL);
            for (int i = 0;; ++i) {
                char *p = text_value(paths, "path", i);
                if (!p) break;
                PyObject *s = py.PyUnicode_FromString(p);
                py.PyList_Append(sys_path, s);
                py.Py_DecRef(s);
                free(p);
            }
        }
        PyObject *mark = py.PyBool_FromLong(1);
        py.PySys_SetObject(OWNED_MARK, mark);
        py.Py_DecRef(mark);
        py.PyGILState_Release(g);
        py.PyEval_SaveThread(); /* the interpreter is ours: release the GIL between calls */
        plat_pin_self();
        atexit(hold_python_at_exit);
    }
    return 1;
}

/* Probe the interpreter exe and start it if it is accepted; else add the reason to the trail.
 * label says where the candidate comes from and names it. */
static int try_interpreter(const char *label, const char *exe, const char *resources, Trail *t)
{
    char reason[2048] = "";
    if (!plat_is_file(exe)) {
        trail_add(t, label, "does not exist");
        return 0;
    }
    char script[4096];
    snprintf(script, sizeof script, "%s" PLAT_DIR_SEP "probe_python.py", resources);
    static char out[65536];
    int rc = plat_run(exe, script, out, sizeof out, PROBE_TIMEOUT_S, reason, sizeof reason);
    if (rc != 0) {
        if (rc > 0) snprintf(reason, sizeof reason, "it failed to run the probe (exit status %d; not Python 3?)", rc);
        trail_add(t, label, reason);
        return 0;
    }
    char *refused = text_value(out, "refused", 0);
    char *ok = text_value(out, "ok", 0);
    char *lib = text_value(out, "libpython", 0);
    char *home = text_value(out, "home", 0);
    int started = 0;
    if (refused) {
        trail_add(t, label, refused);
    } else if (!ok || !lib || !home) {
        trail_add(t, label, "it did not answer the probe (not Python 3?)");
    } else if (start_python(lib, home, exe, out, 0, reason, sizeof reason)) {
        started = 1;
    } else {
        trail_add(t, label, reason);
    }
    free(refused); free(ok); free(lib); free(home);
    return started;
}

/* Step 2: the FMU's own runtime, resources/python/ (a standalone build), if it has one. */
static int try_runtime(const char *resources, Trail *t, int *present)
{
    char home[4096];
    snprintf(home, sizeof home, "%s" PLAT_DIR_SEP "python", resources);
    char *cfg = read_text(home, "runtime.txt");
    *present = cfg != NULL;
    if (!cfg) return 0;
    char *rel = text_value(cfg, "libpython", 0);
    free(cfg);
    char label[4200], reason[2048] = "", lib[8192];
    snprintf(label, sizeof label, "the FMU's own runtime %s", home);
    if (!rel) {
        trail_add(t, label, "runtime.txt names no libpython");
        return 0;
    }
    snprintf(lib, sizeof lib, "%s" PLAT_DIR_SEP "%s", home, rel);
    free(rel);
    if (!plat_is_file(lib)) {
        trail_add(t, label, "its libpython is missing");
        return 0;
    }
    char program[4200];
    snprintf(program, sizeof program, "%s" PLAT_DIR_SEP "bin" PLAT_DIR_SEP "python3", home);
    if (!start_python(lib, home, program, NULL, 1, reason, sizeof reason)) {
        trail_add(t, label, reason);
        return 0;
    }
    return 1;
}

/*
 * Make the Python C API available: the host's own, or the first usable candidate. On failure,
 * msg holds the whole explanation for the host's log.
 */
static int ensure_python(const char *resources, char *msg, size_t msglen)
{
    if (py_loaded) return 1;
    char err[1024] = "";
    plat_lib host = plat_host_python();
    if (host) {
        if (!load_symbols(host, err, sizeof err)) {
            snprintf(msg, msglen, "the host's Python: %s", err);
            return 0;
        }
        if (py.Py_IsInitialized()) { /* a Python host: its interpreter */
            py_loaded = 1;
            return 1;
        }
        /* a libpython in the process that nobody started (LD_PRELOAD, a host that links it): started bare it
           would find neither its standard library nor numpy. Find an interpreter as in any other host: its
           probe gives the home and the search path (the same library is the same handle when it is the one
           in the process). */
    }
    Trail t;
    t.text[0] = 0;
    t.count = 0;
    int ok = 0, runtime = 0;
    char label[8400];
    char *env = plat_getenv(ENV_PYTHON);
    int env_refused = 0;
    if (env && *env) {
        snprintf(label, sizeof label, "%s=%s", ENV_PYTHON, env);
        if (plat_is_dir(env)) {
            char *exe = plat_folder_python(env);
            if (exe) {
                snprintf(label, sizeof label, "%s=%s (%s)", ENV_PYTHON, env, exe);
                ok = try_interpreter(label, exe, resources, &t);
                free(exe);
            } else {
                trail_add(&t, label, "the folder has no Python executable (bin/python3 or Scripts\\python.exe)");
            }
        } else if (plat_is_file(env)) {
            ok = try_interpreter(label, env, resources, &t);
        } else {
            trail_add(&t, label, "no such file or folder");
        }
        env_refused = !ok;
    } else {
        trail_add(&t, ENV_PYTHON, "not set");
    }
    free(env);
    if (!ok) ok = try_runtime(resources, &t, &runtime);
    if (!ok) {
        char *cfg = read_text(resources, "python.txt");
        char *exe = cfg ? text_value(cfg, "python", 0) : NULL;
        free(cfg);
        if (exe) {
            snprintf(label, sizeof label, "the interpreter recorded at build time %s", exe);
            ok = try_interpreter(label, exe, resources, &t);
            free(exe);
        } else if (!runtime) {
            trail_add(&t, "the interpreter recorded at build time", "none recorded (no resources/python.txt)");
        }
    }
    if (!ok) {
        char *exe = plat_path_python();
        if (exe) {
            snprintf(label, sizeof label, "the Python on PATH %s", exe);
            ok = try_interpreter(label, exe, resources, &t);
            free(exe);
        } else {
#ifdef _WIN32
            trail_add(&t, "the Python on PATH", "no python3.dll or python3XX.dll in the PATH folders");
#else
            trail_add(&t, "the Python on PATH", "no python3 in the PATH folders");
#endif
        }
    }
    if (!ok) {
        snprintf(msg, msglen,
                 "no usable Python for this FMU; tried, in order:%s\n"
                 "Fix: set %s to a CPython %d.%d or newer (an executable, or a virtual environment's folder) "
                 "that has numpy and scipy (pip install numpy scipy), or use a standalone FMU "
                 "(rendezvous build --standalone), which carries its own Python.",
                 t.text, ENV_PYTHON, 3, 11);
        return 0;
    }
    /* a Python was found, but not the one the user asked for: say so (a warning, not an error) */
    if (env_refused) snprintf(msg, msglen, "%s was not used:%s", ENV_PYTHON, t.text);
    py_loaded = 1;
    return 1;
}

/* The calls of every step, each straight to a method of its own (see call_fast). */
enum { FAST_GET_REAL, FAST_SET_REAL, FAST_GET_BOOLEAN, FAST_DO_STEP, N_FAST };
static const char *const FAST_METHODS[N_FAST] = {"_fmi_get_real", "_fmi_set_real", "_fmi_get_boolean",
                                                 "_fmi_do_step"};
static const char *const FAST_NAMES[N_FAST] = {"get_real", "set_real", "get_boolean", "do_step"};

/* The value-reference tuples of the last few distinct calls: a master asks for the same references at
 * every step, so the tuple is made once (and the slave finds its plan for it by the same key). */
#define VR_CACHE 8
typedef struct {
    size_t n;
    fmi2ValueReference *vr;
    PyObject *tuple;
} VrTuple;

/*
 * The FMI 2.0 co-simulation state machine (FMI 2.0.4, section 4.2.4), after the Modelica Association's
 * Reference-FMUs: every function first checks the instance's state against the mask of the states in
 * which the standard allows it, and every pointer argument, before any Python is called.
 *
 * Transitions: fmi2Instantiate -> instantiated; fmi2EnterInitializationMode -> initialization mode;
 * fmi2ExitInitializationMode -> step complete; fmi2DoStep -> step complete (fmi2Discard: step failed);
 * fmi2Terminate -> terminated; fmi2Reset -> instantiated; fmi2SetFMUstate -> the state the FMU state was
 * taken in. Any call that returns fmi2Error (a refused call included) leaves the instance in the error
 * state, where only the calls that read (fmi2GetXXX, fmi2GetFMUstate and its serialization),
 * fmi2SetDebugLogging, fmi2SetFMUstate (FMI 2.0.4, section 2.1.3: "it can be tried to restart the
 * simulation from a formerly stored FMU state"), fmi2Reset and fmi2FreeInstance are allowed; after
 * fmi2Fatal only fmi2FreeInstance is. This FMU never runs a step asynchronously, so the states step in
 * progress and step canceled are never entered.
 */
enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_STEP_COMPLETE = 1 << 2,
    S_STEP_FAILED = 1 << 3,
    S_TERMINATED = 1 << 4,
    S_ERROR = 1 << 5,
    S_FATAL = 1 << 6,
    S_EVENT = 1 << 7 /* FMI 3.0 only: event mode, for a host that instantiated with eventModeUsed (fmi3_python.c) */
};
/* every state but fatal: fmi2FreeInstance's mask adds it */
#define M_LIVE (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR | S_EVENT)
#define M_GET (S_INIT | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR | S_EVENT)
#define M_SET (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE | S_EVENT)
#define M_STATUS (S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED)

static const char *state_phrase(int s)
{
    switch (s) {
    case S_INSTANTIATED: return "before initialization";
    case S_INIT: return "in initialization mode";
    case S_STEP_COMPLETE: return "after initialization";
    case S_STEP_FAILED: return "after a failed step";
    case S_TERMINATED: return "after fmi2Terminate";
    case S_ERROR: return "after an fmi2Error";
    case S_EVENT: return "in event mode";
    default: return "after fmi2Fatal";
    }
}

/* What the host can do, for a call of mask refused in state s. */
static const char *state_hint(int s, int mask)
{
    if (s == S_FATAL) return "the instance is unusable: only fmi2FreeInstance is allowed";
    if (s == S_ERROR)
        return "an earlier call failed: only fmi2GetXXX, fmi2GetFMUstate and its serialization, fmi2SetFMUstate "
               "(back to a state stored before), fmi2Reset and fmi2FreeInstance are allowed";
    if (s == S_TERMINATED) return "call fmi2Reset to simulate again, or fmi2FreeInstance";
    if (s == S_INSTANTIATED)
        return (mask & S_INIT) ? "call fmi2EnterInitializationMode first"
                               : "call fmi2EnterInitializationMode and fmi2ExitInitializationMode first";
    if (s == S_INIT && (mask & (S_STEP_COMPLETE | S_STEP_FAILED))) return "call fmi2ExitInitializationMode first";
    if (s == S_EVENT) return "call fmi3EnterStepMode first";
    if (mask == S_EVENT) return "it is allowed in event mode only (fmi3EnterEventMode)"; /* FMI 3.0 only */
    if (s == S_STEP_FAILED) return "the last step failed: call fmi2Terminate, fmi2Reset or fmi2FreeInstance";
    return "it is allowed only once, before initialization ends; call fmi2Reset to start again";
}

/* A variable of the FMU, from the slave's table (_fmi_variables), indexed by value reference. */
enum { C_PARAMETER = 1, C_INPUT, C_OUTPUT, C_INDEPENDENT, C_OTHER };
enum { V_FIXED = 1, V_TUNABLE, V_CONSTANT, V_OTHER };
typedef struct {
    char type; /* 'R', 'I', 'B', 'S'; 0: no variable has this value reference */
    char causality;
    char variability;
    char *name;
} Var;

/* An FMU state handed to the host: the slave's serialised state (its bytes, copied) and the state of the
 * state machine it was taken in (fmi2SetFMUstate goes back to both, as the Reference-FMUs do), in the
 * instance's list. */
typedef struct FmuState {
    struct FmuState *next;
    unsigned char *bytes;
    size_t len;
    int state;
} FmuState;

/* A serialised FMU state: this header (magic, version, the state machine's state), then the slave's bytes. */
#define STATE_MAGIC "RDVS"
#define STATE_HEADER 6

typedef struct Instance {
    struct Instance *next_live; /* the list of live instances (every fmi2Component is looked up in it) */
    PyObject *slave;
    PyObject *fast[N_FAST]; /* the names FAST_METHODS (interned) of methods the slave has, or NULL: _fmi(name, args) */
    VrTuple vrs[VR_CACHE];
    int vrs_next;
    PyObject *queue; /* the slave's log_queue (a list), or NULL: drain_log skips the call when it is empty */
    PyObject *held; /* keeps the strings returned by fmi2GetString alive */
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
    int state;   /* one of the S_ states */
    Var *vars;   /* [nvars], indexed by value reference */
    size_t nvars;
    FmuState *states; /* the FMU states this instance handed out and the host has not freed */
    int v3;    /* an FMI 3.0 instance (fmi3InstantiateCoSimulation): log3, its messages name the fmi3 functions */
    const char *instantiate_fn; /* a refused instantiation's function, when not fmi2Instantiate or
                                   fmi3InstantiateCoSimulation */
    fmi3InstanceEnvironment env3;
    fmi3LogMessageCallback log3;
    int event_mode_used; /* FMI 3.0: the host instantiated with eventModeUsed */
    int busy;  /* a call on this instance is in progress (changed with the lock held) */
    int freed; /* fmi2FreeInstance came during that call: the call frees the instance when it returns */
    unsigned rid;    /* isolated: the instance's number in the model process (remote.c); 0: the slave is here */
    char *held_text; /* isolated: the strings of the last fmi2GetString (copies) */
    const char **held_ptrs;
    int collect; /* in the model process: log lines go to the answer (remote.c), not to a logger */
    unsigned gen; /* isolated: the model process it lives in (remote.c's g_gen when it was created) */
} Instance;

/* Every instance this binary created and the host has not freed (changed with the GIL held). */
static Instance *live_instances = NULL;

static Instance *find_live(const void *c)
{
    for (Instance *i = live_instances; i; i = i->next_live)
        if ((const void *)i == c) return i;
    return NULL;
}

static void unlink_live(Instance *in)
{
    for (Instance **p = &live_instances; *p; p = &(*p)->next_live)
        if (*p == in) {
            *p = in->next_live;
            return;
        }
}

#define PREFIX "rendezvous-fmu: "

/* The message is passed as the format string (with any '%' doubled), so that hosts which do not
 * expand printf arguments (fmpy, for one) see the text itself. Without a logger: on stderr. */
static void collect_log(fmi2Status st, const char *cat, const char *msg);
static void host_log(Instance *in, fmi2Status st, const char *cat, const char *msg)
{
    if (in->collect) { /* the model process: the line goes back to the host's binary with the answer */
        collect_log(st, cat, msg);
        return;
    }
    if (in->v3) { /* FMI 3.0's logger takes the message as it is */
        if (in->log3)
            in->log3(in->env3, (fmi3Status)st, cat, msg);
        else {
            fprintf(stderr, PREFIX "%s [%s]: %s\n", in->name ? in->name : "", cat, msg);
            fflush(stderr);
        }
        return;
    }
    if (!in->cb.logger) {
        fprintf(stderr, PREFIX "%s [%s]: %s\n", in->name ? in->name : "", cat, msg);
        fflush(stderr);
        return;
    }
    size_t n = 0;
    for (const char *p = msg; *p; ++p) n += (*p == '%') ? 2 : 1;
    char *fmt = malloc(n + 1), *o = fmt;
    if (!fmt) return;
    for (const char *p = msg; *p; ++p) {
        *o++ = *p;
        if (*p == '%') *o++ = '%';
    }
    *o = 0;
    in->cb.logger(in->cb.componentEnvironment, in->name, st, cat, fmt);
    free(fmt);
}

/* The binary's own messages for an FMI 3.0 instance: the FMI 2.0 names in them (the state machine's hints)
 * as FMI 3.0 names them: fmi2X -> fmi3X, FMUstate -> FMUState, DeSerialize -> Deserialize, fmi2Instantiate ->
 * fmi3InstantiateCoSimulation. */
static void fmi3_names(char *msg, size_t size)
{
    char out[2048];
    size_t o = 0;
    for (const char *p = msg; *p && o + 32 < sizeof out;) {
        if (strncmp(p, "fmi2Instantiate", 15) == 0) {
            memcpy(out + o, "fmi3InstantiateCoSimulation", 27);
            o += 27;
            p += 15;
        } else if (strncmp(p, "fmi2", 4) == 0) {
            memcpy(out + o, "fmi3", 4);
            o += 4;
            p += 4;
        } else if (strncmp(p, "DeSerialize", 11) == 0) {
            memcpy(out + o, "Deserialize", 11);
            o += 11;
            p += 11;
        } else if (strncmp(p, "FMUstate", 8) == 0) {
            memcpy(out + o, "FMUState", 8);
            o += 8;
            p += 8;
        } else {
            out[o++] = *p++;
        }
    }
    out[o] = 0;
    snprintf(msg, size, "%s", out);
}

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static void host_logf(Instance *in, fmi2Status st, const char *fmt, ...)
{
    char msg[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (in->v3) fmi3_names(msg, sizeof msg);
    host_log(in, st, st == fmi2Fatal ? "logStatusFatal" : st == fmi2Error ? "logStatusError"
                     : st == fmi2Discard ? "logStatusDiscard" : st == fmi2Warning ? "logStatusWarning" : "logAll", msg);
}

/* A call on something that is not a live instance of this binary (NULL, freed, never created): it
 * has no logger, so the line goes to stderr (at most 20 such lines per process). */
static void no_instance(const char *fn, const void *c)
{
    static int told = 0;
    if (told >= 20) return;
    ++told;
    if (c)
        fprintf(stderr, PREFIX "%s: %p is not a live instance of this FMU (freed, or never created by its "
                        "%s); the call is refused\n", fn, c,
                strncmp(fn, "fmi3", 4) == 0 ? "fmi3InstantiateCoSimulation" : "fmi2Instantiate");
    else
        fprintf(stderr, PREFIX "%s: the instance is NULL; the call is refused\n", fn);
    fflush(stderr);
}

/* fmi2Instantiate failed: the line goes to the host's logger and, once per process, to stderr too, where
 * a host that hides FMU log lines below its debug level (Ecos' program) or carries on after a failed
 * instantiation still shows it. */
static void instantiate_failed(Instance *tmp, const char *msg)
{
    static int told = 0;
    int logger = tmp && (tmp->v3 ? tmp->log3 != NULL : tmp->cb.logger != NULL);
    if (logger) host_log(tmp, fmi2Error, "logStatusError", msg);
    if (!told || !logger) {
        told = 1;
        fprintf(stderr, PREFIX "%s of %s failed: %s\n",
                tmp && tmp->instantiate_fn ? tmp->instantiate_fn
                : tmp && tmp->v3 ? "fmi3InstantiateCoSimulation" : "fmi2Instantiate",
                tmp && tmp->name ? tmp->name : "an instance", msg);
        fflush(stderr);
    }
}

/* Pass the slave's queued log lines to the host. Called with the GIL held. */
static void drain_log(Instance *in)
{
    if (in->queue) {
        Py_ssize_t queued = py.PyList_Size(in->queue);
        if (queued == 0) return; /* nothing logged: no call (most FMI calls) */
        if (queued < 0) py.PyErr_Clear();
    }
    PyObject *lst = py.PyObject_CallMethod(in->slave, "_fmi_log", "(i)", in->logging_on);
    if (!lst) {
        py.PyErr_Clear();
        return;
    }
    Py_ssize_t n = py.PyList_Size(lst);
    for (Py_ssize_t i = 0; i < n; ++i) {
        PyObject *t = py.PyList_GetItem(lst, i);
        long st = py.PyLong_AsLong(py.PyTuple_GetItem(t, 0));
        const char *cat = py.PyUnicode_AsUTF8(py.PyTuple_GetItem(t, 1));
        const char *msg = py.PyUnicode_AsUTF8(py.PyTuple_GetItem(t, 2));
        if (py.PyErr_Occurred()) {
            py.PyErr_Clear();
            continue;
        }
        host_log(in, (st >= fmi2OK && st <= fmi2Pending) ? (fmi2Status)st : fmi2Error, cat ? cat : "logAll",
                 msg ? msg : "");
    }
    py.Py_DecRef(lst);
}

/*
 * Call slave._fmi(name, args); store the value (new reference) in *value if wanted.
 * Consumes the reference to args. Called with the GIL held.
 */
static fmi2Status call_result(Instance *in, const char *name, PyObject *res, PyObject **value);

static fmi2Status call(Instance *in, const char *name, PyObject *args, PyObject **value)
{
    if (value) *value = NULL;
    if (!args) {
        py.PyErr_Clear();
        host_log(in, fmi2Error, "logStatusError", "could not build the call's arguments");
        return fmi2Error;
    }
    PyObject *res = py.PyObject_CallMethod(in->slave, "_fmi", "(sO)", name, args);
    py.Py_DecRef(args);
    return call_result(in, name, res, value);
}

/*
 * Call the slave's method FAST_METHODS[k] with the arguments a (and b, if not NULL): the same as
 * call(in, FAST_NAMES[k], (a, b), value), without the name's dispatch. Consumes the references to a and b.
 */
static fmi2Status call_fast(Instance *in, int k, PyObject *a, PyObject *b, int nargs, PyObject **value)
{
    if (!in->fast[k]) {
        PyObject *args = nargs == 1 ? py.Py_BuildValue("(N)", a) : py.Py_BuildValue("(NN)", a, b);
        return call(in, FAST_NAMES[k], args, value);
    }
    if (value) *value = NULL;
    if (!a || (nargs == 2 && !b)) {
        if (a) py.Py_DecRef(a);
        if (b) py.Py_DecRef(b);
        py.PyErr_Clear();
        host_log(in, fmi2Error, "logStatusError", "could not build the call's arguments");
        return fmi2Error;
    }
    PyObject *res = py.PyObject_CallMethodObjArgs(in->slave, in->fast[k], a, nargs == 2 ? b : NULL, NULL);
    py.Py_DecRef(a);
    if (nargs == 2) py.Py_DecRef(b);
    return call_result(in, FAST_NAMES[k], res, value);
}

/* The status and value of a call's result (a new reference, or NULL when Python raised). The slave
 * answers (status, value) with a status of fmi2OK to fmi2Fatal; anything else breaks the protocol
 * between this binary and its slave, and the instance can no longer be trusted: fmi2Fatal. */
static fmi2Status call_result(Instance *in, const char *name, PyObject *res, PyObject **value)
{
    fmi2Status st = fmi2Error;
    if (!res) {
        int why = print_python_error();
        if (why == PYERR_EXIT) {
            host_logf(in, fmi2Fatal, "%s: the model raised SystemExit (sys.exit was called): the instance can no "
                      "longer be used", name);
            st = fmi2Fatal;
        } else {
            host_logf(in, fmi2Error, why == PYERR_INTERRUPT ? "%s: interrupted"
                                                            : "%s: Python raised outside the slave's error handling "
                                                              "(the traceback is on stderr)", name);
        }
    } else {
        PyObject *code = py.PyTuple_Size(res) == 2 ? py.PyTuple_GetItem(res, 0) : NULL;
        long s = code ? py.PyLong_AsLong(code) : -1;
        if (py.PyErr_Occurred() || s < fmi2OK || s > fmi2Fatal) {
            py.PyErr_Clear();
            host_logf(in, fmi2Fatal, "%s: the Python slave answered outside its protocol with this binary (not a "
                      "(status, value) pair): the instance can no longer be used", name);
            st = fmi2Fatal;
        } else {
            st = (fmi2Status)s;
            if (value) {
                *value = py.PyTuple_GetItem(res, 1);
                py.Py_IncRef(*value);
            }
        }
        py.Py_DecRef(res);
    }
    drain_log(in);
    return st;
}

static void free_states(Instance *in)
{
    while (in->states) {
        FmuState *s = in->states;
        in->states = s->next;
        free(s->bytes);
        free(s);
    }
}

/*
 * Where this process's instances run, decided at its first instantiation (decide_mode): MODE_LOCAL, the
 * Python slave in this process's interpreter (the host's own, or one this binary started); MODE_REMOTE, in the
 * model process (remote.c), where this binary forwards every call that reaches the model. Both have the same
 * FMI layer here: the state machine, the argument checks, the log lines and the FMU states.
 */
enum { MODE_NONE, MODE_LOCAL, MODE_REMOTE };
static int g_mode = MODE_NONE;

/* The lock of the live instances, their busy flags and states: the GIL in process (the slave's Python code
 * releases it while it runs: the busy flag keeps one call per instance), a recursive mutex when isolated, which a
 * call releases while it waits for the model process (LOCK_CHANNEL, remote.c, is held meanwhile), so that a call
 * from another thread on the same instance is refused as in process, not kept waiting. */
enum { LOCK_REGISTRY, LOCK_CHANNEL };
static int lock_take(void)
{
    if (g_mode == MODE_REMOTE) {
        plat_mutex_lock(LOCK_REGISTRY);
        return 0;
    }
    return (int)py.PyGILState_Ensure();
}

static void lock_give(int token)
{
    if (g_mode == MODE_REMOTE)
        plat_mutex_unlock(LOCK_REGISTRY);
    else
        py.PyGILState_Release((PyGILState_STATE)token);
}

static void model_release(Instance *in);

/* The slave's free() and the instance's memory. Called with the lock held. */
static void release_instance(Instance *in)
{
    model_release(in);
    free_states(in);
    for (size_t i = 0; i < in->nvars; ++i) free(in->vars[i].name);
    free(in->vars);
    free(in->name);
    free(in->held_text);
    free(in->held_ptrs);
    free(in);
}

static int remote_dead(Instance *in, const char *fn);

/* The start of every call on an instance: the instance looked up among the live ones, one call at a
 * time per instance (the Python code of a call lets other threads run: a call from another thread
 * meanwhile returns fmi2Error without touching the slave), and the state machine. Returns the
 * instance with the lock held, or NULL (the call returns *refused: fmi2Error, or fmi2Fatal when the model
 * process is gone). */
static Instance *enter_call(fmi2Component c, const char *fn, int mask, int *lock, fmi2Status *refused)
{
    *refused = fmi2Error;
    if (!c || g_mode == MODE_NONE) {
        no_instance(fn, c);
        return NULL;
    }
    *lock = lock_take();
    Instance *in = find_live(c);
    if (!in || in->v3 != (strncmp(fn, "fmi3", 4) == 0)) { /* an FMI 2.0 instance is not an FMI 3.0 one */
        lock_give(*lock);
        no_instance(fn, c);
        return NULL;
    }
    if (in->busy) {
        host_logf(in, fmi2Error, "%s: another thread is in a call on this instance", fn);
        lock_give(*lock);
        return NULL;
    }
    if (in->rid && remote_dead(in, fn)) { /* logged: every call is fmi2Fatal from now on, fmi2FreeInstance aside */
        in->state = S_FATAL;
        *refused = fmi2Fatal;
        lock_give(*lock);
        return NULL;
    }
    if (!(in->state & mask)) {
        host_logf(in, fmi2Error, "%s is not allowed %s (%s)", fn, state_phrase(in->state), state_hint(in->state, mask));
        if (in->state != S_FATAL) in->state = S_ERROR;
        lock_give(*lock);
        return NULL;
    }
    in->busy = 1;
    ++calls_in_flight;
    if (g_mode == MODE_REMOTE) plat_mutex_unlock(LOCK_REGISTRY); /* taken again by leave_call */
    return in;
}

/* The end of every call: the state the call leads to (next, when it succeeded; 0: unchanged). */
static fmi2Status leave_call(Instance *in, int lock, fmi2Status st, int next)
{
    if (g_mode == MODE_REMOTE) plat_mutex_lock(LOCK_REGISTRY);
    if (st == fmi2Fatal)
        in->state = S_FATAL;
    else if (st == fmi2Error)
        in->state = in->state == S_FATAL ? S_FATAL : S_ERROR;
    else if (next)
        in->state = next;
    --calls_in_flight;
    in->busy = 0;
    if (in->freed) release_instance(in);
    lock_give(lock);
    return st;
}

/* Every call on an instance is BEGIN(name, mask) ... END; in between, st is the status and next the state
 * it leads to on success (no return in between: END releases the instance and the GIL). */
#define BEGIN(FN, MASK)                                         \
    int lock;                                                   \
    fmi2Status refused;                                         \
    Instance *in = enter_call(c, FN, MASK, &lock, &refused);    \
    if (!in) return refused;                                    \
    fmi2Status st = fmi2OK;                                     \
    int next = 0;
#define END return leave_call(in, lock, st, next);

/* 1 (after logging) when the pointer argument what of fn is NULL. */
static int is_null(Instance *in, const char *fn, const void *p, const char *what)
{
    if (p) return 0;
    host_logf(in, fmi2Error, "%s: %s is NULL", fn, what);
    return 1;
}

/* The name of a type letter: 'R', 'I', 'B', 'S' (FMI 2.0 Real, Integer, Boolean, String; FMI 3.0 Float64,
 * Int32, Boolean, String), and the FMI 3.0 types no variable of this FMU has (fmi3_python.c). */
static const char *type_name(const Instance *in, char t)
{
    switch (t) {
    case 'R': return in->v3 ? "Float64" : "Real";
    case 'I': return in->v3 ? "Int32" : "Integer";
    case 'B': return "Boolean";
    case 'S': return "String";
    case 'f': return "Float32";
    case '1': return "Int8";
    case '2': return "UInt8";
    case '3': return "Int16";
    case '4': return "UInt16";
    case '5': return "UInt32";
    case '6': return "Int64";
    case '7': return "UInt64";
    case 'y': return "Binary";
    case 'k': return "Clock";
    default: return "?";
    }
}

static const char *article(const char *type_name) { return strchr("AEIO", type_name[0]) ? "an" : "a"; }

/* Why the variable v cannot be set in state s, or NULL when it can (FMI 2.0.4, section 4.2.4: in
 * instantiated and initialization mode the parameters and inputs, in step complete the inputs and
 * tunable parameters; outputs, calculated values and constants never). */
static const char *set_refused(int s, const Var *v)
{
    if (v->variability == V_CONSTANT) return "is a constant: it cannot be set";
    if (v->causality == C_INPUT) return NULL;
    if (v->causality == C_OUTPUT) return "is an output: the FMU computes it, it cannot be set";
    if (v->causality == C_PARAMETER) {
        if ((s & (S_INSTANTIATED | S_INIT)) || v->variability == V_TUNABLE) return NULL;
        return "is a fixed parameter: it can be set only before fmi2ExitInitializationMode";
    }
    if (v->causality == C_INDEPENDENT) return "is the independent variable: the FMU advances it, it cannot be set";
    return "is a calculated or local variable: it cannot be set";
}

/* Checks the value references of fn: each a variable of type t (and, when set, one that may be set now). */
static int check_vrs(Instance *in, const char *fn, const fmi2ValueReference vr[], size_t n, char t, int set)
{
    for (size_t i = 0; i < n; ++i) {
        const Var *v = vr[i] < in->nvars ? &in->vars[vr[i]] : NULL;
        if (!v || !v->type) {
            host_logf(in, fmi2Error, "%s: value reference %u is not a variable of this FMU", fn, (unsigned)vr[i]);
            return 0;
        }
        if (v->type != t) {
            host_logf(in, fmi2Error, "%s: value reference %u (%s) is %s %s variable, not %s %s one", fn,
                      (unsigned)vr[i], v->name, article(type_name(in, v->type)), type_name(in, v->type),
                      article(type_name(in, t)), type_name(in, t));
            return 0;
        }
        const char *why = set ? set_refused(in->state, v) : NULL;
        if (why) {
            host_logf(in, fmi2Error, "%s: %s (value reference %u) %s", fn, v->name, (unsigned)vr[i], why);
            return 0;
        }
    }
    return 1;
}

/* The arguments of fmi2GetXXX / fmi2SetXXX: 1 when the call goes on to the slave, 0 when st is its status
 * (nvr = 0: nothing to do, fmi2OK; a NULL array or a wrong value reference: fmi2Error). */
static int values_call(Instance *in, const char *fn, const fmi2ValueReference vr[], size_t n, const void *value,
                       char t, int set, fmi2Status *st)
{
    if (n == 0) return 0;
    if (is_null(in, fn, vr, "the value reference array vr") || is_null(in, fn, value, "the value array value") ||
        !check_vrs(in, fn, vr, n, t, set)) {
        *st = fmi2Error;
        return 0;
    }
    return 1;
}

/* The slave's variables (_fmi_variables: [(vr, type, causality, variability, name)]) as in->vars. GIL held. */
static int load_variables(Instance *in, char *err, size_t errlen)
{
    PyObject *lst = py.PyObject_CallMethod(in->slave, "_fmi_variables", "()");
    Py_ssize_t n = lst ? py.PyList_Size(lst) : -1;
    size_t nvars = 0;
    for (Py_ssize_t i = 0; i < n; ++i) {
        long vr = py.PyLong_AsLong(py.PyTuple_GetItem(py.PyList_GetItem(lst, i), 0));
        if (vr < 0 || vr > (1L << 24)) {
            n = -1;
            break;
        }
        if ((size_t)vr + 1 > nvars) nvars = (size_t)vr + 1;
    }
    if (n < 0 || py.PyErr_Occurred()) {
        py.PyErr_Clear();
        if (lst) py.Py_DecRef(lst);
        snprintf(err, errlen, "the slave did not list its variables (_fmi_variables)");
        return 0;
    }
    in->vars = calloc(nvars ? nvars : 1, sizeof *in->vars);
    in->nvars = in->vars ? nvars : 0;
    for (Py_ssize_t i = 0; in->vars && i < n; ++i) {
        PyObject *t = py.PyList_GetItem(lst, i);
        Var *v = &in->vars[py.PyLong_AsLong(py.PyTuple_GetItem(t, 0))];
        const char *type = py.PyUnicode_AsUTF8(py.PyTuple_GetItem(t, 1));
        const char *caus = py.PyUnicode_AsUTF8(py.PyTuple_GetItem(t, 2));
        const char *var = py.PyUnicode_AsUTF8(py.PyTuple_GetItem(t, 3));
        const char *name = py.PyUnicode_AsUTF8(py.PyTuple_GetItem(t, 4));
        if (!type || !caus || !var || !name) break;
        v->type = strchr("RIBS", type[0]) ? type[0] : 0;
        v->causality = strcmp(caus, "parameter") == 0 ? C_PARAMETER : strcmp(caus, "input") == 0 ? C_INPUT
                       : strcmp(caus, "output") == 0 ? C_OUTPUT : strcmp(caus, "independent") == 0 ? C_INDEPENDENT
                       : C_OTHER;
        v->variability = strcmp(var, "fixed") == 0 ? V_FIXED : strcmp(var, "tunable") == 0 ? V_TUNABLE
                         : strcmp(var, "constant") == 0 ? V_CONSTANT : V_OTHER;
        v->name = strdup(name);
    }
    int ok = in->vars && !py.PyErr_Occurred();
    py.PyErr_Clear();
    py.Py_DecRef(lst);
    if (!ok) snprintf(err, errlen, "the slave's list of variables (_fmi_variables) is malformed");
    return ok;
}

static PyObject *vr_list(const fmi2ValueReference vr[], size_t n)
{
    PyObject *l = py.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; i < n; ++i) py.PyList_SetItem(l, (Py_ssize_t)i, py.PyLong_FromUnsignedLong(vr[i]));
    return l;
}

/* The value references as a tuple (a new reference): one of the cached ones when they are the same. */
static PyObject *vr_tuple(Instance *in, const fmi2ValueReference vr[], size_t n)
{
    for (int i = 0; i < VR_CACHE; ++i) {
        VrTuple *e = &in->vrs[i];
        if (e->tuple && e->n == n && (n == 0 || memcmp(e->vr, vr, n * sizeof *vr) == 0)) {
            py.Py_IncRef(e->tuple);
            return e->tuple;
        }
    }
    PyObject *t = py.PyTuple_New((Py_ssize_t)n);
    if (!t) return NULL;
    for (size_t i = 0; i < n; ++i) {
        PyObject *x = py.PyLong_FromUnsignedLong(vr[i]);
        if (!x || py.PyTuple_SetItem(t, (Py_ssize_t)i, x) != 0) {
            py.Py_DecRef(t);
            return NULL;
        }
    }
    fmi2ValueReference *copy = malloc(n ? n * sizeof *vr : 1);
    if (copy) {
        VrTuple *e = &in->vrs[in->vrs_next];
        in->vrs_next = (in->vrs_next + 1) % VR_CACHE;
        if (e->tuple) py.Py_DecRef(e->tuple);
        free(e->vr);
        memcpy(copy, vr, n * sizeof *vr);
        e->n = n;
        e->vr = copy;
        e->tuple = t;
        py.Py_IncRef(t);
    }
    return t;
}

/* The model behind an instance ---------------------------------------------------------------------
 * Every call that reaches the model goes through the model_ functions below, after the state machine and
 * the argument checks: to the slave in this process (local_), or to the model process (remote_, remote.c)
 * when the instance is isolated (in->rid != 0). Called with the lock held; log lines reach the host's
 * logger before they return, in the order the slave queued them. Booleans are ints (bsize 4: fmi2Boolean)
 * or bytes (bsize 1: fmi3Boolean); strings are const char * (NULL is set as ""). */
enum { OP_SETUP = 1, OP_ENTER_INIT, OP_EXIT_INIT, OP_TERMINATE, OP_RESET, N_SIMPLE };
static const char *const SIMPLE_NAMES[N_SIMPLE] = {"", "setup_experiment", "enter_initialization_mode",
                                                   "exit_initialization_mode", "terminate", "reset"};

static fmi2Status local_simple(Instance *in, int op, const double a[5])
{
    PyObject *args = op == OP_SETUP ? py.Py_BuildValue("(idd id)", a[0] != 0 ? 1 : 0, a[1], a[2], a[3] != 0 ? 1 : 0, a[4])
                                    : py.Py_BuildValue("()");
    return call(in, SIMPLE_NAMES[op], args, NULL);
}

static fmi2Status local_do_step(Instance *in, double t, double h)
{
    return call_fast(in, FAST_DO_STEP, py.PyFloat_FromDouble(t), py.PyFloat_FromDouble(h), 2, NULL);
}

static fmi2Status get_values(Instance *in, const char *name, const fmi2ValueReference vr[], size_t n,
                             PyObject **list);
static fmi2Status conversion_status(Instance *in, fmi2Status st);

static const char *get_name(char type)
{
    return type == 'R' ? "get_real" : type == 'I' ? "get_integer" : type == 'B' ? "get_boolean" : "get_string";
}

static const char *set_name(char type)
{
    return type == 'R' ? "set_real" : type == 'I' ? "set_integer" : type == 'B' ? "set_boolean" : "set_string";
}

/* local_get wrote the values (the model process sends them back only then) */
static int local_written = 0;

static fmi2Status local_get(Instance *in, char type, const fmi2ValueReference vr[], size_t n, void *out, int bsize)
{
    PyObject *l = NULL;
    fmi2Status st = get_values(in, get_name(type), vr, n, &l);
    local_written = l != NULL;
    if (!l) return st;
    for (size_t i = 0; i < n; ++i) {
        PyObject *x = py.PyList_GetItem(l, (Py_ssize_t)i);
        switch (type) {
        case 'R': ((double *)out)[i] = py.PyFloat_AsDouble(x); break;
        case 'I': ((int *)out)[i] = (int)py.PyLong_AsLong(x); break;
        case 'B': {
            int b = py.PyObject_IsTrue(x) > 0;
            if (bsize == 1)
                ((unsigned char *)out)[i] = (unsigned char)b;
            else
                ((int *)out)[i] = b;
            break;
        }
        default: ((const char **)out)[i] = py.PyUnicode_AsUTF8(x); break;
        }
    }
    st = conversion_status(in, st);
    if (type == 'S' && st <= fmi2Warning) {
        if (in->held) py.Py_DecRef(in->held);
        in->held = l; /* the strings stay valid until the next fmi2GetString */
    } else {
        py.Py_DecRef(l);
    }
    return st;
}

static PyObject *vr_list(const fmi2ValueReference vr[], size_t n);
static PyObject *vr_tuple(Instance *in, const fmi2ValueReference vr[], size_t n);

static fmi2Status local_set(Instance *in, char type, const fmi2ValueReference vr[], size_t n, const void *values,
                            int bsize)
{
    PyObject *vals = py.PyList_New((Py_ssize_t)n);
    for (size_t i = 0; vals && i < n; ++i) {
        PyObject *x;
        switch (type) {
        case 'R': x = py.PyFloat_FromDouble(((const double *)values)[i]); break;
        case 'I': x = py.PyLong_FromLong(((const int *)values)[i]); break;
        case 'B': x = py.PyBool_FromLong((bsize == 1 ? ((const unsigned char *)values)[i] : ((const int *)values)[i]) ? 1 : 0); break;
        default: {
            const char *text = ((const char *const *)values)[i];
            x = py.PyUnicode_FromString(text ? text : "");
            break;
        }
        }
        py.PyList_SetItem(vals, (Py_ssize_t)i, x);
    }
    if (type == 'R') return call_fast(in, FAST_SET_REAL, vr_tuple(in, vr, n), vals, 2, NULL);
    return call(in, set_name(type), vals ? py.Py_BuildValue("(NN)", vr_list(vr, n), vals) : NULL, NULL);
}

/* The slave's state, as bytes (malloc'ed) in *bytes. */
static fmi2Status local_get_state(Instance *in, unsigned char **bytes, size_t *len)
{
    PyObject *blob;
    *bytes = NULL;
    fmi2Status st = call(in, "get_state", py.Py_BuildValue("()"), &blob);
    Py_ssize_t n = blob ? py.PyBytes_Size(blob) : -1;
    if (st <= fmi2Warning && n >= 0) {
        *bytes = malloc(n ? (size_t)n : 1);
        if (*bytes) {
            memcpy(*bytes, py.PyBytes_AsString(blob), (size_t)n);
            *len = (size_t)n;
        } else {
            st = fmi2Error;
        }
    } else {
        py.PyErr_Clear();
        if (st <= fmi2Warning) st = fmi2Error;
    }
    if (blob) py.Py_DecRef(blob);
    return st;
}

static fmi2Status local_set_state(Instance *in, const unsigned char *bytes, size_t len)
{
    PyObject *blob = py.PyBytes_FromStringAndSize((const char *)bytes, (Py_ssize_t)len);
    return call(in, "set_state", blob ? py.Py_BuildValue("(N)", blob) : NULL, NULL);
}

static PyObject *create_slave(const char *resources, const char *instanceName, fmi2Boolean visible, char *msg,
                              size_t msglen);
static int load_variables(Instance *in, char *err, size_t errlen);

/* The slave of the new instance in (its name, v3 and logging set), with its variables in in->vars: 1, or 0
 * with the reason in why. The GIL is held. */
static int local_create(Instance *in, const char *resources, int visible, char *why, size_t whylen)
{
    if (py.PySys_GetObject(OWNED_MARK)) plat_pin_self(); /* a binary like this one started Python: see OWNED_MARK */
    in->slave = create_slave(resources, in->name, visible, why, whylen);
    if (in->slave && !load_variables(in, why, whylen)) {
        py.Py_DecRef(in->slave);
        in->slave = NULL;
    }
    if (!in->slave) return 0;
    in->queue = py.PyObject_GetAttrString(in->slave, "log_queue");
    if (!in->queue) py.PyErr_Clear();
    for (int k = 0; k < N_FAST; ++k) { /* looked up at each call, as _fmi is (a profiler may wrap them) */
        PyObject *m = py.PyObject_GetAttrString(in->slave, FAST_METHODS[k]);
        if (m) {
            py.Py_DecRef(m);
            in->fast[k] = py.PyUnicode_InternFromString(FAST_METHODS[k]);
        }
        py.PyErr_Clear();
    }
    drain_log(in);
    return 1;
}

static void local_release(Instance *in)
{
    if (in->slave) {
        call(in, "free", py.Py_BuildValue("()"), NULL);
        py.Py_DecRef(in->slave);
        in->slave = NULL;
    }
    for (int k = 0; k < N_FAST; ++k)
        if (in->fast[k]) py.Py_DecRef(in->fast[k]);
    for (int i = 0; i < VR_CACHE; ++i) {
        if (in->vrs[i].tuple) py.Py_DecRef(in->vrs[i].tuple);
        free(in->vrs[i].vr);
    }
    if (in->queue) py.Py_DecRef(in->queue);
    if (in->held) py.Py_DecRef(in->held);
}

/* remote.c: the same functions, forwarded to the model process */
static fmi2Status remote_simple(Instance *in, int op, const double a[5]);
static fmi2Status remote_do_step(Instance *in, double t, double h);
static fmi2Status remote_get(Instance *in, char type, const fmi2ValueReference vr[], size_t n, void *out, int bsize);
static fmi2Status remote_set(Instance *in, char type, const fmi2ValueReference vr[], size_t n, const void *values,
                             int bsize);
static fmi2Status remote_get_state(Instance *in, unsigned char **bytes, size_t *len);
static fmi2Status remote_set_state(Instance *in, const unsigned char *bytes, size_t len);
static void remote_release(Instance *in);

static fmi2Status model_simple(Instance *in, int op, const double a[5])
{
    return g_mode == MODE_REMOTE ? remote_simple(in, op, a) : local_simple(in, op, a);
}

static fmi2Status model_do_step(Instance *in, double t, double h)
{
    return g_mode == MODE_REMOTE ? remote_do_step(in, t, h) : local_do_step(in, t, h);
}

static fmi2Status model_get(Instance *in, char type, const fmi2ValueReference vr[], size_t n, void *out, int bsize)
{
    return g_mode == MODE_REMOTE ? remote_get(in, type, vr, n, out, bsize) : local_get(in, type, vr, n, out, bsize);
}

static fmi2Status model_set(Instance *in, char type, const fmi2ValueReference vr[], size_t n, const void *values,
                            int bsize)
{
    return g_mode == MODE_REMOTE ? remote_set(in, type, vr, n, values, bsize) : local_set(in, type, vr, n, values, bsize);
}

static fmi2Status model_get_state(Instance *in, unsigned char **bytes, size_t *len)
{
    return g_mode == MODE_REMOTE ? remote_get_state(in, bytes, len) : local_get_state(in, bytes, len);
}

static fmi2Status model_set_state(Instance *in, const unsigned char *bytes, size_t len)
{
    return g_mode == MODE_REMOTE ? remote_set_state(in, bytes, len) : local_set_state(in, bytes, len);
}

static void model_release(Instance *in)
{
    if (g_mode == MODE_REMOTE)
        remote_release(in);
    else
        local_release(in);
}

/* ---------------------------------------------------------------------- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

static char *uri_to_path(const char *uri)
{
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
#ifdef _WIN32
        else if (*p != '/') p -= 2; /* file://server/share/dir -> //server/share/dir (a UNC path) */
#endif
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    char *out = malloc(strlen(p) + 1), *o = out;
    if (!out) return NULL;
    for (; *p; ++p) {
        if (*p == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            *o++ = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = 0;
#ifdef _WIN32
    /* file:///C:/dir -> C:/dir */
    if (out[0] == '/' && out[1] && out[2] == ':') memmove(out, out + 1, strlen(out));
#endif
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = 0;
    return out;
}

static char *read_first_line(const char *resources, const char *file)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", resources, file);
    FILE *f = plat_fopen(path, "r");
    if (!f) return NULL;
    char line[1024];
    char *out = NULL;
    if (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        out = strdup(line);
    }
    fclose(f);
    return out;
}

/* The slave of a new instance: resources/slavemodule.txt's class slaveclass.txt, created with the GIL held.
 * NULL with the reason in msg. */
static PyObject *create_slave(const char *resources, const char *instanceName, fmi2Boolean visible, char *msg,
                              size_t msglen)
{
    char *module = read_first_line(resources, "slavemodule.txt");
    char *cls = read_first_line(resources, "slaveclass.txt");
    PyObject *slave = NULL;
    if (!module || !cls) {
        snprintf(msg, msglen, "%s/slavemodule.txt or slaveclass.txt is missing: the FMU's resources are incomplete",
                 resources);
    } else {
        PyObject *sys_path = py.PySys_GetObject("path");
        PyObject *rp = py.PyUnicode_FromString(resources);
        py.PyList_Insert(sys_path, 0, rp);
        py.Py_DecRef(rp);
        PyObject *mod = py.PyImport_ImportModule(module);
        PyObject *klass = mod ? py.PyObject_GetAttrString(mod, cls) : NULL;
        if (klass) {
            PyObject *args = py.PyTuple_New(0);
            PyObject *kw = py.Py_BuildValue("{s:s,s:s,s:i}", "instance_name", instanceName, "resources", resources,
                                            "visible", visible ? 1 : 0);
            slave = py.PyObject_Call(klass, args, kw);
            py.Py_DecRef(args);
            py.Py_DecRef(kw);
            py.Py_DecRef(klass);
        }
        if (mod) py.Py_DecRef(mod);
        if (!slave) {
            int why = print_python_error();
            snprintf(msg, msglen, "could not create %s.%s from %s (%s)", module, cls, resources,
                     why == PYERR_INTERRUPT ? "interrupted" : why == PYERR_EXIT ? "the model raised SystemExit"
                                                                             : "the Python error is on stderr");
        }
    }
    free(module);
    free(cls);
    return slave;
}

/* The instantiation both standards share, after the checks of their own arguments: tmp holds the callbacks
 * and the name, token is the host's GUID (FMI 2.0) or instantiation token (FMI 3.0), resources the resources
 * folder (malloc'ed; freed here). The new live instance, or NULL after instantiate_failed. */
static int decide_mode(Instance *tmp, const char *resources, char *why, size_t whylen);
static int remote_create(Instance *in, const char *resources, int visible, char *why, size_t whylen);
static int conflict_goes_remote(Instance *tmp, char *why);

static Instance *instantiate(Instance *tmp, const char *token, char *resources, int visible, int loggingOn)
{
    char why[16384];
    const char *what = tmp->v3 ? "instantiationToken" : "GUID";
    char *guid = resources ? read_first_line(resources, "guid.txt") : NULL;
    if (!guid) {
        snprintf(why, sizeof why, "%s/guid.txt is missing: the resource location given is not the resources folder "
                 "of an extracted rendezvous-fmu FMU", resources ? resources : "?");
        instantiate_failed(tmp, why);
        free(resources);
        return NULL;
    }
    if (strcmp(guid, token) != 0) {
        snprintf(why, sizeof why, "the %s given, %s, is not this FMU's %s, %s: the model description the host "
                 "read does not belong to this binary (extract the FMU again and use its own modelDescription.xml)",
                 what, token, what, guid);
        instantiate_failed(tmp, why);
        free(resources);
        free(guid);
        return NULL;
    }
    free(guid);
    why[0] = 0;
    if (g_mode == MODE_NONE && !decide_mode(tmp, resources, why, sizeof why)) {
        instantiate_failed(tmp, why);
        free(resources);
        return NULL;
    }
    if (g_mode == MODE_LOCAL) {
        why[0] = 0;
        if (!ensure_python(resources, why, sizeof why) && !(g_conflict[0] && conflict_goes_remote(tmp, why))) {
            instantiate_failed(tmp, why);
            free(resources);
            return NULL;
        }
        if (why[0]) host_log(tmp, fmi2Warning, "logStatusWarning", why);
    }
    int lock = lock_take();
    Instance *in = calloc(1, sizeof *in);
    if (!in || !(in->name = strdup(tmp->name))) {
        free(in);
        lock_give(lock);
        instantiate_failed(tmp, "out of memory");
        free(resources);
        return NULL;
    }
    in->cb = tmp->cb;
    in->v3 = tmp->v3;
    in->env3 = tmp->env3;
    in->log3 = tmp->log3;
    in->event_mode_used = tmp->event_mode_used;
    in->logging_on = loggingOn ? 1 : 0;
    in->state = S_INSTANTIATED;
    why[0] = 0;
    int ok = g_mode == MODE_REMOTE ? remote_create(in, resources, visible, why, sizeof why)
                                   : local_create(in, resources, visible, why, sizeof why);
    if (!ok) {
        instantiate_failed(tmp, why);
        release_instance(in);
        lock_give(lock);
        free(resources);
        return NULL;
    }
    in->next_live = live_instances;
    live_instances = in;
    lock_give(lock);
    free(resources);
    return in;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    char why[256];
    if (!functions) {
        instantiate_failed(NULL, "functions (the callback functions) is NULL");
        return NULL;
    }
    Instance tmp = {0};
    tmp.cb = *functions;
    tmp.name = (char *)(instanceName ? instanceName : "(no name)");
    if (!instanceName) {
        instantiate_failed(&tmp, "instanceName is NULL");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        snprintf(why, sizeof why, "fmuType is %d, not fmi2CoSimulation (%d): this FMU supports co-simulation only",
                 (int)fmuType, (int)fmi2CoSimulation);
        instantiate_failed(&tmp, why);
        return NULL;
    }
    if (!fmuGUID) {
        instantiate_failed(&tmp, "fmuGUID is NULL: give the guid attribute of the FMU's modelDescription.xml");
        return NULL;
    }
    if (!fmuResourceLocation) {
        instantiate_failed(&tmp, "fmuResourceLocation is NULL: this FMU needs its resources folder (the file: URI "
                                 "of the extracted FMU's resources/)");
        return NULL;
    }
    return instantiate(&tmp, fmuGUID, uri_to_path(fmuResourceLocation), visible, loggingOn);
}

static void free_instance(void *c, const char *fn)
{
    if (!c) return; /* nothing to free */
    if (g_mode == MODE_NONE) {
        no_instance(fn, c);
        return;
    }
    int lock = lock_take();
    Instance *in = find_live(c);
    if (!in || in->v3 != (strncmp(fn, "fmi3", 4) == 0)) {
        lock_give(lock);
        no_instance(fn, c);
        return;
    }
    unlink_live(in); /* every later call on it is refused */
    if (in->busy)
        in->freed = 1; /* another thread is in a call on it: that call frees it */
    else
        release_instance(in);
    lock_give(lock);
}

void fmi2FreeInstance(fmi2Component c) { free_instance(c, "fmi2FreeInstance"); }

/* The log categories of the model description (fmus/modeldescription.py LOG_CATEGORIES). */
static const char *const CATEGORIES[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                         "logStatusFatal", "logAll"};

static fmi2Status set_debug_logging(void *c, const char *fn, int loggingOn, size_t n, const char *const cats[])
{
    BEGIN(fn, M_LIVE)
    if (n > 0 && is_null(in, fn, cats, "the category array categories")) {
        st = fmi2Error;
    } else {
        for (size_t i = 0; i < n && st == fmi2OK; ++i) {
            size_t k = 0;
            while (k < sizeof CATEGORIES / sizeof *CATEGORIES && !(cats[i] && strcmp(cats[i], CATEGORIES[k]) == 0)) ++k;
            if (!cats[i]) {
                host_logf(in, fmi2Error, "%s: category %u is NULL", fn, (unsigned)i);
                st = fmi2Error;
            } else if (k == sizeof CATEGORIES / sizeof *CATEGORIES) {
                host_logf(in, fmi2Warning, "%s: unknown log category '%s' ignored (this FMU's: logStatusWarning, "
                          "logStatusDiscard, logStatusError, logStatusFatal, logAll)", fn, cats[i]);
                st = fmi2Warning;
            }
        }
        if (st <= fmi2Warning) in->logging_on = loggingOn ? 1 : 0;
    }
    END
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String cats[])
{
    return set_debug_logging(c, "fmi2SetDebugLogging", loggingOn != fmi2False, n, cats);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop)
{
    BEGIN("fmi2SetupExperiment", S_INSTANTIATED)
    if (!isfinite(start) || (stopDef && !(isfinite(stop) && stop >= start))) {
        char stop_text[64] = ""; /* the stop time only when it is defined */
        if (stopDef) snprintf(stop_text, sizeof stop_text, ", stopTime %.17g", stop);
        host_logf(in, fmi2Error, "fmi2SetupExperiment: startTime %.17g%s: the start must be finite and the stop "
                  "time, when defined, finite and not before it", start, stop_text);
        st = fmi2Error;
    } else {
        const double a[5] = {tolDef ? 1 : 0, tol, start, stopDef ? 1 : 0, stop};
        st = model_simple(in, OP_SETUP, a);
    }
    END
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN("fmi2EnterInitializationMode", S_INSTANTIATED)
    st = model_simple(in, OP_ENTER_INIT, NULL);
    next = S_INIT;
    END
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN("fmi2ExitInitializationMode", S_INIT)
    st = model_simple(in, OP_EXIT_INIT, NULL);
    next = S_STEP_COMPLETE;
    END
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN("fmi2Terminate", S_STEP_COMPLETE | S_STEP_FAILED)
    st = model_simple(in, OP_TERMINATE, NULL);
    next = S_TERMINATED;
    END
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN("fmi2Reset", M_LIVE)
    st = model_simple(in, OP_RESET, NULL);
    next = S_INSTANTIATED;
    END
}

/* Values ---------------------------------------------------------------- */
/* A value the slave returned could not be converted: clear the Python error (it must never reach
 * the host) and fail the call. */
static fmi2Status conversion_status(Instance *in, fmi2Status st)
{
    if (py.PyErr_Occurred()) {
        py.PyErr_Clear();
        host_log(in, fmi2Error, "logStatusError", "a value returned by the slave has the wrong type");
        return fmi2Error;
    }
    return st;
}

static fmi2Status get_values(Instance *in, const char *name, const fmi2ValueReference vr[], size_t n,
                             PyObject **list)
{
    fmi2Status st;
    if (strcmp(name, "get_real") == 0)
        st = call_fast(in, FAST_GET_REAL, vr_tuple(in, vr, n), NULL, 1, list);
    else if (strcmp(name, "get_boolean") == 0)
        st = call_fast(in, FAST_GET_BOOLEAN, vr_tuple(in, vr, n), NULL, 1, list);
    else
        st = call(in, name, py.Py_BuildValue("(N)", vr_list(vr, n)), list);
    if (st > fmi2Warning || !*list) {
        if (*list) py.Py_DecRef(*list); /* the value of a failed call is None: drop it */
        *list = NULL;
        return st > fmi2Warning ? st : fmi2Error;
    }
    if (py.PyList_Size(*list) != (Py_ssize_t)n) {
        py.PyErr_Clear();
        host_log(in, fmi2Error, "logStatusError", "the slave returned the wrong number of values");
        py.Py_DecRef(*list);
        *list = NULL;
        return fmi2Error;
    }
    return st;
}

#define GETTER(FN, TYPE, CTYPE)                                                                          \
    fmi2Status FN(fmi2Component c, const fmi2ValueReference vr[], size_t n, CTYPE value[])                \
    {                                                                                                     \
        BEGIN(#FN, M_GET)                                                                                 \
        if (values_call(in, #FN, vr, n, value, TYPE, 0, &st))                                             \
            st = model_get(in, TYPE, vr, n, (void *)value, (int)sizeof(CTYPE));                           \
        END                                                                                               \
    }

GETTER(fmi2GetReal, 'R', fmi2Real)
GETTER(fmi2GetInteger, 'I', fmi2Integer)
GETTER(fmi2GetBoolean, 'B', fmi2Boolean)
GETTER(fmi2GetString, 'S', fmi2String)

#define SETTER(FN, TYPE, CTYPE)                                                                           \
    fmi2Status FN(fmi2Component c, const fmi2ValueReference vr[], size_t n, const CTYPE value[])          \
    {                                                                                                     \
        BEGIN(#FN, M_SET)                                                                                 \
        if (values_call(in, #FN, vr, n, value, TYPE, 1, &st))                                             \
            st = model_set(in, TYPE, vr, n, (const void *)value, (int)sizeof(CTYPE));                     \
        END                                                                                               \
    }

SETTER(fmi2SetReal, 'R', fmi2Real)
SETTER(fmi2SetInteger, 'I', fmi2Integer)
SETTER(fmi2SetBoolean, 'B', fmi2Boolean)
SETTER(fmi2SetString, 'S', fmi2String)

/* FMU states: FmuState records in the instance's list (a pointer the host passes is looked up there
 * before it is used: a freed, foreign or made-up one is refused, never dereferenced) --------------- */
static FmuState *find_state(Instance *in, const void *p)
{
    for (FmuState *s = in->states; s; s = s->next)
        if ((const void *)s == p) return s;
    return NULL;
}

/* The FMU state p of fn, or NULL after logging why it is not one of this instance's. */
static FmuState *known_state(Instance *in, const char *fn, const void *p)
{
    FmuState *s = p ? find_state(in, p) : NULL;
    if (!s) {
        if (p)
            host_logf(in, fmi2Error, "%s: %p is not an FMU state of this instance (freed, made by another instance, "
                      "or never made by fmi2GetFMUstate or fmi2DeSerializeFMUstate)", fn, p);
        else
            host_logf(in, fmi2Error, "%s: the FMU state is NULL", fn);
    }
    return s;
}

/* Keep bytes (malloc'ed; taken over), taken in machine state ms, as the FMU state *state: the same record
 * when *state is one of this instance's. */
static void keep_state(Instance *in, fmi2FMUstate *state, unsigned char *bytes, size_t len, int ms)
{
    FmuState *s = *state ? find_state(in, *state) : NULL;
    if (s) {
        free(s->bytes);
    } else {
        s = calloc(1, sizeof *s);
        if (!s) {
            free(bytes);
            *state = NULL;
            return;
        }
        s->next = in->states;
        in->states = s;
    }
    s->bytes = bytes;
    s->len = len;
    s->state = ms;
    *state = s;
}

static fmi2Status get_fmu_state(void *c, const char *fn, void **state)
{
    BEGIN(fn, M_LIVE)
    if (is_null(in, fn, state, "FMUstate (where the state's pointer goes)") ||
        (*state && !known_state(in, fn, *state))) {
        st = fmi2Error;
    } else {
        unsigned char *bytes = NULL;
        size_t len = 0;
        st = model_get_state(in, &bytes, &len);
        if (st <= fmi2Warning && bytes) {
            keep_state(in, state, bytes, len, in->state);
            if (!*state) st = fmi2Error;
        } else {
            free(bytes);
            if (st <= fmi2Warning) st = fmi2Error;
        }
    }
    END
}

static fmi2Status set_fmu_state(void *c, const char *fn, void *state)
{
    BEGIN(fn, M_LIVE)
    FmuState *s = known_state(in, fn, state);
    if (!s) {
        st = fmi2Error;
    } else {
        st = model_set_state(in, s->bytes, s->len);
        next = s->state;
    }
    END
}

static fmi2Status free_fmu_state(void *c, const char *fn, void **state)
{
    BEGIN(fn, M_LIVE)
    if (is_null(in, fn, state, "FMUstate (the pointer to the state)")) {
        st = fmi2Error;
    } else if (*state) { /* a NULL state: nothing to free */
        FmuState *s = known_state(in, fn, *state);
        if (!s) {
            st = fmi2Error;
        } else {
            for (FmuState **p = &in->states; *p; p = &(*p)->next)
                if (*p == s) {
                    *p = s->next;
                    break;
                }
            free(s->bytes);
            free(s);
            *state = NULL;
        }
    }
    END
}

static fmi2Status serialized_size(void *c, const char *fn, void *state, size_t *size)
{
    BEGIN(fn, M_LIVE)
    FmuState *s = is_null(in, fn, size, "size") ? NULL
                  : known_state(in, fn, state);
    if (!s)
        st = fmi2Error;
    else
        *size = STATE_HEADER + s->len;
    END
}

static fmi2Status serialize_state(void *c, const char *fn, void *state, unsigned char out[], size_t size)
{
    BEGIN(fn, M_LIVE)
    FmuState *s = known_state(in, fn, state);
    size_t need = s ? STATE_HEADER + s->len : 0;
    if (!s || is_null(in, fn, out, "serializedState")) {
        st = fmi2Error;
    } else if (need > size) {
        host_logf(in, fmi2Error, "fmi2SerializeFMUstate: the buffer has %zu bytes, the state needs %zu "
                  "(fmi2SerializedFMUstateSize)", size, need);
        st = fmi2Error;
    } else {
        memcpy(out, STATE_MAGIC, 4);
        out[4] = 1; /* the format's version */
        out[5] = (unsigned char)s->state;
        memcpy(out + STATE_HEADER, s->bytes, s->len);
    }
    END
}

static fmi2Status deserialize_state(void *c, const char *fn, const unsigned char data[], size_t size, void **state)
{
    BEGIN(fn, M_LIVE)
    if (is_null(in, fn, state, "FMUstate (where the state's pointer goes)") ||
        (size > 0 && is_null(in, fn, data, "serializedState"))) {
        st = fmi2Error;
    } else if (size < STATE_HEADER || memcmp(data, STATE_MAGIC, 4) != 0 || data[4] != 1 ||
               !((data[5] & M_LIVE) && !(data[5] & (data[5] - 1))) || (data[5] == S_EVENT && !in->v3) ||
               size > (((size_t)-1) >> 1)) {
        host_logf(in, fmi2Error, "fmi2DeSerializeFMUstate: the %zu bytes are not a state serialised by this FMU "
                  "(fmi2SerializeFMUstate)", size);
        st = fmi2Error;
    } else if (data[5] == S_EVENT && !in->event_mode_used) { /* FMI 3.0: no event mode without eventModeUsed */
        host_logf(in, fmi2Error, "fmi2DeSerializeFMUstate: the state was taken in event mode, and this instance was "
                  "created with eventModeUsed = false: it has no event mode");
        st = fmi2Error;
    } else {
        /* the slave's bytes are checked when the state is set (fmi2SetFMUstate): a broken state fails there */
        size_t len = size - STATE_HEADER;
        unsigned char *bytes = malloc(len ? len : 1);
        if (!bytes) {
            st = fmi2Error;
        } else {
            memcpy(bytes, data + STATE_HEADER, len);
            if (*state && !find_state(in, *state)) *state = NULL; /* an output: a new state */
            keep_state(in, state, bytes, len, data[5]);
            if (!*state) st = fmi2Error;
        }
    }
    END
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    return get_fmu_state(c, "fmi2GetFMUstate", state);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    return set_fmu_state(c, "fmi2SetFMUstate", state);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    return free_fmu_state(c, "fmi2FreeFMUstate", state);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    return serialized_size(c, "fmi2SerializedFMUstateSize", state, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte out[], size_t size)
{
    return serialize_state(c, "fmi2SerializeFMUstate", state, (unsigned char *)out, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte data[], size_t size, fmi2FMUstate *state)
{
    return deserialize_state(c, "fmi2DeSerializeFMUstate", (const unsigned char *)data, size, state);
}


/* Not supported (the model description says so) -------------------------- */
static fmi2Status unsupported(fmi2Component c, const char *fn)
{
    BEGIN(fn, M_LIVE)
    host_logf(in, fmi2Error, "%s is not supported by this FMU", fn);
    st = fmi2Error;
    END
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
                                        fmi2Real dz[])
{
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    BEGIN("fmi2DoStep", S_STEP_COMPLETE)
    if (!isfinite(t) || !isfinite(h) || !(h > 0)) {
        host_logf(in, fmi2Error, "fmi2DoStep: currentCommunicationPoint %.17g, communicationStepSize %.17g: both "
                  "must be finite and the step > 0", t, h);
        st = fmi2Error;
    } else {
        st = model_do_step(in, t, h);
        next = st == fmi2Discard ? S_STEP_FAILED : S_STEP_COMPLETE;
    }
    END
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep (no step runs asynchronously)"); }

/* The status of an asynchronous or failed step: this FMU steps synchronously and never discards one
 * (a failed step is fmi2Error), so only fmi2Terminated has an answer: the FMU never asks to stop. */
#define STATUS_GETTER(FN, T)                                                                             \
    fmi2Status FN(fmi2Component c, const fmi2StatusKind s, T *value)                                     \
    {                                                                                                    \
        BEGIN(#FN, M_STATUS)                                                                             \
        if (is_null(in, #FN, value, "value")) {                                                          \
            st = fmi2Error;                                                                              \
        } else if (strcmp(#T, "fmi2Boolean") == 0 && s == fmi2Terminated) {                            \
            memset(value, 0, sizeof *value); /* fmi2False */                                             \
        } else {                                                                                         \
            host_logf(in, fmi2Discard, #FN ": status kind %d is not available (this FMU steps "          \
                      "synchronously and never discards a step)", (int)s);                              \
            st = fmi2Discard;                                                                            \
        }                                                                                                \
        END                                                                                              \
    }

STATUS_GETTER(fmi2GetStatus, fmi2Status)
STATUS_GETTER(fmi2GetRealStatus, fmi2Real)
STATUS_GETTER(fmi2GetIntegerStatus, fmi2Integer)
STATUS_GETTER(fmi2GetBooleanStatus, fmi2Boolean)
STATUS_GETTER(fmi2GetStringStatus, fmi2String)

/* Model Exchange: not supported, but exported, because some loaders bind every FMI 2.0 function ----- */
#define ME_STUB(FN, PARAMS, UNUSED)                       \
    fmi2Status FN PARAMS                                  \
    {                                                     \
        UNUSED;                                           \
        return unsupported(c, #FN " (Model Exchange)");   \
    }

ME_STUB(fmi2EnterEventMode, (fmi2Component c), (void)0)
ME_STUB(fmi2NewDiscreteStates, (fmi2Component c, fmi2EventInfo *info), (void)info)
ME_STUB(fmi2EnterContinuousTimeMode, (fmi2Component c), (void)0)
ME_STUB(fmi2CompletedIntegratorStep,
        (fmi2Component c, fmi2Boolean noSet, fmi2Boolean *enterEventMode, fmi2Boolean *terminate),
        (void)noSet; (void)enterEventMode; (void)terminate)
ME_STUB(fmi2SetTime, (fmi2Component c, fmi2Real time), (void)time)
ME_STUB(fmi2SetContinuousStates, (fmi2Component c, const fmi2Real x[], size_t n), (void)x; (void)n)
ME_STUB(fmi2GetDerivatives, (fmi2Component c, fmi2Real dx[], size_t n), (void)dx; (void)n)
ME_STUB(fmi2GetEventIndicators, (fmi2Component c, fmi2Real z[], size_t n), (void)z; (void)n)
ME_STUB(fmi2GetContinuousStates, (fmi2Component c, fmi2Real x[], size_t n), (void)x; (void)n)
ME_STUB(fmi2GetNominalsOfContinuousStates, (fmi2Component c, fmi2Real x[], size_t n), (void)x; (void)n)

/* FMI 3.0: the same instances, state machine, checks and slave, with FMI 3.0's signatures */
#include "remote.c"
#include "fmi3_python.c"
