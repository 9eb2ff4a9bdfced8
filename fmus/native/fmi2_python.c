/*
 * FMI 2.0 co-simulation entry points for a Python slave (this project's FMU binary).
 *
 * Every fmi2 function forwards to the slave object's ``_fmi(name, args)``
 * method (fmus/slave.py), which returns ``(status, value)`` and never raises;
 * log lines the slave queued are passed to the host's logger after each call.
 *
 * Why not pythonfmu's binary: it maps every Python exception to fmi2Fatal
 * (so invalid parameters cannot give fmi2Error), releases a borrowed
 * reference to the module dictionary on each instantiation (a second
 * instance of the same FMU in one process crashes), and needs libpython to be
 * preloaded and PYTHONPATH set in a host that is not Python.
 *
 * Python is reached only through symbols looked up at run time (no Python
 * headers, no link-time dependency): in a Python host they are the host's
 * own; in any other host the libpython recorded at build time in
 * resources/python.txt is loaded and initialised, with the recorded search
 * paths (the build environment's site-packages, for numpy and scipy).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

typedef void PyObject;
typedef int PyGILState_STATE;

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
    PyObject *(*Py_BuildValue)(const char *, ...);
    PyObject *(*PyTuple_New)(long);
    PyObject *(*PyTuple_GetItem)(PyObject *, long);
    long (*PyTuple_Size)(PyObject *);
    PyObject *(*PyList_New)(long);
    int (*PyList_SetItem)(PyObject *, long, PyObject *);
    PyObject *(*PyList_GetItem)(PyObject *, long);
    long (*PyList_Size)(PyObject *);
    int (*PyList_Insert)(PyObject *, long, PyObject *);
    int (*PyList_Append)(PyObject *, PyObject *);
    PyObject *(*PyLong_FromUnsignedLong)(unsigned long);
    PyObject *(*PyLong_FromLong)(long);
    long (*PyLong_AsLong)(PyObject *);
    PyObject *(*PyFloat_FromDouble)(double);
    double (*PyFloat_AsDouble)(PyObject *);
    PyObject *(*PyBool_FromLong)(long);
    int (*PyObject_IsTrue)(PyObject *);
    PyObject *(*PyUnicode_FromString)(const char *);
    const char *(*PyUnicode_AsUTF8)(PyObject *);
    PyObject *(*PyBytes_FromStringAndSize)(const char *, long);
    char *(*PyBytes_AsString)(PyObject *);
    long (*PyBytes_Size)(PyObject *);
    PyObject *(*PySys_GetObject)(const char *);
    PyObject *(*PyErr_Occurred)(void);
    void (*PyErr_Print)(void);
    void (*PyErr_Clear)(void);
    void (*Py_IncRef)(PyObject *);
    void (*Py_DecRef)(PyObject *);
} py;

static int py_loaded = 0;
static char py_error[1024] = "";

#define SYM(name)                                                              \
    do {                                                                       \
        *(void **)(&py.name) = dlsym(handle, #name);                           \
        if (!py.name) {                                                        \
            snprintf(py_error, sizeof py_error, "symbol %s not found", #name); \
            return 0;                                                          \
        }                                                                      \
    } while (0)

static int load_symbols(void *handle)
{
    SYM(Py_IsInitialized); SYM(Py_InitializeEx); SYM(PyEval_SaveThread);
    SYM(PyGILState_Ensure); SYM(PyGILState_Release); SYM(PyImport_ImportModule);
    SYM(PyObject_GetAttrString); SYM(PyObject_Call); SYM(PyObject_CallMethod); SYM(Py_BuildValue);
    SYM(PyTuple_New); SYM(PyTuple_GetItem); SYM(PyTuple_Size); SYM(PyList_New); SYM(PyList_SetItem);
    SYM(PyList_GetItem); SYM(PyList_Size); SYM(PyList_Insert); SYM(PyList_Append);
    SYM(PyLong_FromUnsignedLong); SYM(PyLong_FromLong); SYM(PyLong_AsLong); SYM(PyFloat_FromDouble);
    SYM(PyFloat_AsDouble); SYM(PyBool_FromLong); SYM(PyObject_IsTrue); SYM(PyUnicode_FromString);
    SYM(PyUnicode_AsUTF8); SYM(PyBytes_FromStringAndSize); SYM(PyBytes_AsString); SYM(PyBytes_Size);
    SYM(PySys_GetObject); SYM(PyErr_Occurred); SYM(PyErr_Print); SYM(PyErr_Clear);
    SYM(Py_IncRef); SYM(Py_DecRef);
    return 1;
}

/* Read "key=value" lines of resources/python.txt; returns a malloc'ed value or NULL. */
static char *config_value(const char *resources, const char *key)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/python.txt", resources);
    FILE *f = fopen(path, "r");
    if (!f) return NULL;
    char line[4096];
    size_t n = strlen(key);
    char *out = NULL;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = 0;
        if (strncmp(line, key, n) == 0 && line[n] == '=') {
            out = strdup(line + n + 1);
            break;
        }
    }
    fclose(f);
    return out;
}

/* Make the Python C API available: the host's own, or the recorded libpython. */
static int ensure_python(const char *resources)
{
    if (py_loaded) return 1;
    void *self = dlopen(NULL, RTLD_NOW | RTLD_GLOBAL);
    if (self && dlsym(self, "Py_IsInitialized") && dlsym(self, "PyGILState_Ensure")) {
        if (!load_symbols(self)) return 0;
    } else {
        char *lib = config_value(resources, "libpython");
        if (!lib) {
            snprintf(py_error, sizeof py_error, "the host has no Python and %s/python.txt names no libpython",
                     resources);
            return 0;
        }
        void *h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
        if (!h) {
            snprintf(py_error, sizeof py_error, "cannot load %s: %s", lib, dlerror());
            free(lib);
            return 0;
        }
        free(lib);
        if (!load_symbols(h)) return 0;
    }
    if (!py.Py_IsInitialized()) {
        char *home = config_value(resources, "home");
        if (home && !getenv("PYTHONHOME")) setenv("PYTHONHOME", home, 0);
        free(home);
        /* one BLAS thread unless the host says otherwise: the FMUs' matrices are small and
           OpenBLAS's worker threads only contend for the cores */
        setenv("OPENBLAS_NUM_THREADS", "1", 0);
        py.Py_InitializeEx(0);
        PyGILState_STATE g = py.PyGILState_Ensure();
        PyObject *sys_path = py.PySys_GetObject("path"); /* borrowed */
        char key[32];
        for (int i = 0; i < 64; ++i) {
            snprintf(key, sizeof key, "path%d", i);
            char *p = config_value(resources, key);
            if (!p) break;
            PyObject *s = py.PyUnicode_FromString(p);
            py.PyList_Append(sys_path, s);
            py.Py_DecRef(s);
            free(p);
        }
        py.PyGILState_Release(g);
        py.PyEval_SaveThread(); /* the interpreter is ours: release the GIL between calls */
    }
    py_loaded = 1;
    return 1;
}

typedef struct {
    PyObject *slave;
    PyObject *queue; /* the slave's log_queue (a list), or NULL: drain_log skips the call when it is empty */
    PyObject *held; /* keeps the strings returned by fmi2GetString alive */
    fmi2CallbackFunctions cb;
    char *name;
    int logging_on;
} Instance;

/* The message is passed as the format string (with any '%' doubled), so that hosts which do not
 * expand printf arguments (fmpy, for one) see the text itself. */
static void host_log(Instance *in, fmi2Status st, const char *cat, const char *msg)
{
    if (!in->cb.logger) return;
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

/* Pass the slave's queued log lines to the host. Called with the GIL held. */
static void drain_log(Instance *in)
{
    if (in->queue) {
        long queued = py.PyList_Size(in->queue);
        if (queued == 0) return; /* nothing logged: no call (most FMI calls) */
        if (queued < 0) py.PyErr_Clear();
    }
    PyObject *lst = py.PyObject_CallMethod(in->slave, "_fmi_log", "(i)", in->logging_on);
    if (!lst) {
        py.PyErr_Clear();
        return;
    }
    long n = py.PyList_Size(lst);
    for (long i = 0; i < n; ++i) {
        PyObject *t = py.PyList_GetItem(lst, i);
        long st = py.PyLong_AsLong(py.PyTuple_GetItem(t, 0));
        const char *cat = py.PyUnicode_AsUTF8(py.PyTuple_GetItem(t, 1));
        const char *msg = py.PyUnicode_AsUTF8(py.PyTuple_GetItem(t, 2));
        host_log(in, (fmi2Status)st, cat ? cat : "logAll", msg ? msg : "");
    }
    py.Py_DecRef(lst);
}

/*
 * Call slave._fmi(name, args); store the value (new reference) in *value if wanted.
 * Consumes the reference to args. Called with the GIL held.
 */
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
    fmi2Status st = fmi2Error;
    if (!res) {
        py.PyErr_Print();
        char msg[256];
        snprintf(msg, sizeof msg, "%s: Python raised outside the slave's error handling", name);
        host_log(in, fmi2Error, "logStatusError", msg);
    } else {
        st = (fmi2Status)py.PyLong_AsLong(py.PyTuple_GetItem(res, 0));
        if (value) {
            *value = py.PyTuple_GetItem(res, 1);
            py.Py_IncRef(*value);
        }
        py.Py_DecRef(res);
    }
    drain_log(in);
    return st;
}

#define BEGIN                                                          \
    Instance *in = (Instance *)c;                                      \
    if (!in) return fmi2Error;                                         \
    PyGILState_STATE gil = py.PyGILState_Ensure();                     \
    fmi2Status st;
#define END                                                            \
    py.PyGILState_Release(gil);                                        \
    return st;

static PyObject *vr_list(const fmi2ValueReference vr[], size_t n)
{
    PyObject *l = py.PyList_New((long)n);
    for (size_t i = 0; i < n; ++i) py.PyList_SetItem(l, (long)i, py.PyLong_FromUnsignedLong(vr[i]));
    return l;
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
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    char *out = malloc(strlen(p) + 1), *o = out;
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
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = 0;
    return out;
}

static char *read_first_line(const char *resources, const char *file)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", resources, file);
    FILE *f = fopen(path, "r");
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

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)fmuGUID;
    if (!functions || !instanceName || !fmuResourceLocation) return NULL;
    Instance tmp = {0};
    tmp.cb = *functions;
    tmp.name = (char *)instanceName;
    if (fmuType != fmi2CoSimulation) {
        host_log(&tmp, fmi2Error, "logStatusError", "this FMU supports co-simulation only");
        return NULL;
    }
    char *resources = uri_to_path(fmuResourceLocation);
    if (!ensure_python(resources)) {
        host_log(&tmp, fmi2Fatal, "logStatusFatal", py_error);
        free(resources);
        return NULL;
    }
    char *module = read_first_line(resources, "slavemodule.txt");
    char *cls = read_first_line(resources, "slaveclass.txt");
    if (!module || !cls) {
        host_log(&tmp, fmi2Error, "logStatusError", "resources/slavemodule.txt or slaveclass.txt missing");
        free(resources); free(module); free(cls);
        return NULL;
    }
    PyGILState_STATE gil = py.PyGILState_Ensure();
    Instance *in = calloc(1, sizeof *in);
    in->cb = *functions;
    in->name = strdup(instanceName);
    in->logging_on = loggingOn ? 1 : 0;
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
        in->slave = py.PyObject_Call(klass, args, kw);
        py.Py_DecRef(args);
        py.Py_DecRef(kw);
        py.Py_DecRef(klass);
    }
    if (mod) py.Py_DecRef(mod);
    if (in->slave) {
        in->queue = py.PyObject_GetAttrString(in->slave, "log_queue");
        if (!in->queue) py.PyErr_Clear();
    }
    if (!in->slave) {
        py.PyErr_Print();
        char msg[2048];
        snprintf(msg, sizeof msg, "could not create %s.%s from %s (the Python error is on stderr)", module, cls,
                 resources);
        host_log(in, fmi2Error, "logStatusError", msg);
        py.PyGILState_Release(gil);
        free(in->name); free(in); free(resources); free(module); free(cls);
        return NULL;
    }
    drain_log(in);
    py.PyGILState_Release(gil);
    free(resources); free(module); free(cls);
    return in;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *in = (Instance *)c;
    if (!in) return;
    PyGILState_STATE gil = py.PyGILState_Ensure();
    call(in, "free", py.Py_BuildValue("()"), NULL);
    py.Py_DecRef(in->slave);
    if (in->queue) py.Py_DecRef(in->queue);
    if (in->held) py.Py_DecRef(in->held);
    py.PyGILState_Release(gil);
    free(in->name);
    free(in);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String cats[])
{
    (void)n; (void)cats;
    Instance *in = (Instance *)c;
    if (!in) return fmi2Error;
    in->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop)
{
    BEGIN
    st = call(in, "setup_experiment", py.Py_BuildValue("(idd id)", tolDef ? 1 : 0, tol, start, stopDef ? 1 : 0,
                                                       stop), NULL);
    END
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN st = call(in, "enter_initialization_mode", py.Py_BuildValue("()"), NULL); END
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN st = call(in, "exit_initialization_mode", py.Py_BuildValue("()"), NULL); END
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN st = call(in, "terminate", py.Py_BuildValue("()"), NULL); END
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN st = call(in, "reset", py.Py_BuildValue("()"), NULL); END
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
    fmi2Status st = call(in, name, py.Py_BuildValue("(N)", vr_list(vr, n)), list);
    if (st > fmi2Warning || !*list) {
        if (*list) py.Py_DecRef(*list); /* the value of a failed call is None: drop it */
        *list = NULL;
        return st > fmi2Warning ? st : fmi2Error;
    }
    if ((size_t)py.PyList_Size(*list) != n) {
        host_log(in, fmi2Error, "logStatusError", "the slave returned the wrong number of values");
        py.Py_DecRef(*list);
        *list = NULL;
        return fmi2Error;
    }
    return st;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    BEGIN
    PyObject *l;
    st = get_values(in, "get_real", vr, n, &l);
    if (l) {
        for (size_t i = 0; i < n; ++i) value[i] = py.PyFloat_AsDouble(py.PyList_GetItem(l, (long)i));
        py.Py_DecRef(l);
        st = conversion_status(in, st);
    }
    END
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[])
{
    BEGIN
    PyObject *l;
    st = get_values(in, "get_integer", vr, n, &l);
    if (l) {
        for (size_t i = 0; i < n; ++i) value[i] = (fmi2Integer)py.PyLong_AsLong(py.PyList_GetItem(l, (long)i));
        py.Py_DecRef(l);
        st = conversion_status(in, st);
    }
    END
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[])
{
    BEGIN
    PyObject *l;
    st = get_values(in, "get_boolean", vr, n, &l);
    if (l) {
        for (size_t i = 0; i < n; ++i) value[i] = py.PyObject_IsTrue(py.PyList_GetItem(l, (long)i)) ? fmi2True : fmi2False;
        py.Py_DecRef(l);
    }
    END
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[])
{
    BEGIN
    PyObject *l;
    st = get_values(in, "get_string", vr, n, &l);
    if (l) {
        for (size_t i = 0; i < n; ++i) value[i] = py.PyUnicode_AsUTF8(py.PyList_GetItem(l, (long)i));
        if (in->held) py.Py_DecRef(in->held);
        in->held = l; /* the strings stay valid until the next fmi2GetString */
    }
    END
}

#define SETTER(FN, NAME, CTYPE, MAKE)                                                        \
    fmi2Status FN(fmi2Component c, const fmi2ValueReference vr[], size_t n, const CTYPE value[]) \
    {                                                                                        \
        BEGIN                                                                                \
        PyObject *vals = py.PyList_New((long)n);                                             \
        for (size_t i = 0; i < n; ++i) py.PyList_SetItem(vals, (long)i, MAKE(value[i]));     \
        st = call(in, NAME, py.Py_BuildValue("(NN)", vr_list(vr, n), vals), NULL);          \
        END                                                                                  \
    }

#define MK_REAL(x) py.PyFloat_FromDouble(x)
#define MK_INT(x) py.PyLong_FromLong(x)
#define MK_BOOL(x) py.PyBool_FromLong((x) ? 1 : 0)
#define MK_STR(x) py.PyUnicode_FromString((x) ? (x) : "")
SETTER(fmi2SetReal, "set_real", fmi2Real, MK_REAL)
SETTER(fmi2SetInteger, "set_integer", fmi2Integer, MK_INT)
SETTER(fmi2SetBoolean, "set_boolean", fmi2Boolean, MK_BOOL)
SETTER(fmi2SetString, "set_string", fmi2String, MK_STR)

/* FMU state: a Python bytes object (the serialised state) -------------- */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    BEGIN
    PyObject *blob;
    st = call(in, "get_state", py.Py_BuildValue("()"), &blob);
    if (st <= fmi2Warning && blob) {
        if (*state) py.Py_DecRef((PyObject *)*state);
        *state = blob;
    } else if (blob) {
        py.Py_DecRef(blob);
    }
    END
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{
    BEGIN
    if (!state) {
        host_log(in, fmi2Error, "logStatusError", "fmi2SetFMUstate: no state");
        st = fmi2Error;
    } else {
        py.Py_IncRef((PyObject *)state);
        st = call(in, "set_state", py.Py_BuildValue("(N)", (PyObject *)state), NULL);
    }
    END
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{
    BEGIN
    if (state && *state) {
        py.Py_DecRef((PyObject *)*state);
        *state = NULL;
    }
    st = fmi2OK;
    END
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{
    BEGIN
    *size = state ? (size_t)py.PyBytes_Size((PyObject *)state) : 0;
    st = state ? fmi2OK : fmi2Error;
    END
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte out[], size_t size)
{
    BEGIN
    if (!state || (size_t)py.PyBytes_Size((PyObject *)state) > size) {
        st = fmi2Error;
    } else {
        memcpy(out, py.PyBytes_AsString((PyObject *)state), (size_t)py.PyBytes_Size((PyObject *)state));
        st = fmi2OK;
    }
    END
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte data[], size_t size, fmi2FMUstate *state)
{
    BEGIN
    PyObject *blob = py.PyBytes_FromStringAndSize(data, (long)size);
    if (*state) py.Py_DecRef((PyObject *)*state);
    *state = blob;
    st = blob ? fmi2OK : fmi2Error;
    END
}

/* Not supported --------------------------------------------------------- */
static fmi2Status unsupported(fmi2Component c, const char *fn)
{
    Instance *in = (Instance *)c;
    if (in) {
        char msg[128];
        snprintf(msg, sizeof msg, "%s is not supported by this FMU", fn);
        host_log(in, fmi2Error, "logStatusError", msg);
    }
    return fmi2Error;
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
    BEGIN st = call(in, "do_step", py.Py_BuildValue("(dd)", t, h), NULL); END
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

#define STATUS_GETTER(FN, T)                                                     \
    fmi2Status FN(fmi2Component c, const fmi2StatusKind s, T *value)             \
    {                                                                            \
        (void)s; (void)value;                                                    \
        return unsupported(c, #FN);                                              \
    }

STATUS_GETTER(fmi2GetStatus, fmi2Status)
STATUS_GETTER(fmi2GetRealStatus, fmi2Real)
STATUS_GETTER(fmi2GetIntegerStatus, fmi2Integer)
STATUS_GETTER(fmi2GetBooleanStatus, fmi2Boolean)
STATUS_GETTER(fmi2GetStringStatus, fmi2String)
