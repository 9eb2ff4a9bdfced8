/*
 * Out of process: the model process and the channel to it (docs/export.md, "In process and out of process").
 *
 * fmi2_python.c includes this file: the same translation unit. Compiled with RENDEZVOUS_MODEL_PROCESS it is
 * also the model process's program (binaries/<platform>/rendezvous-model-process, built from the same sources).
 *
 * When the instances of this binary are isolated (decide_mode: the host's own Python cannot run the models,
 * or RENDEZVOUS_FMU_ISOLATE=1), the FMI layer stays here: the state machine, every argument check, the log
 * lines, the FMU states and their serialisation. What reaches the model (fmi2_python.c's model_ functions:
 * create, the five simple calls, get, set, step, get and set the slave's state, free) is forwarded to a
 * model process, shared by the loaded copies of this build that would run the same interpreter (Shared, below;
 * RENDEZVOUS_FMU_ISOLATE=fmu: one per copy), which runs the same local_ functions on the same Python slaves, in
 * the interpreter that the search order finds (RENDEZVOUS_FMU_PYTHON, the FMU's own runtime, the recorded
 * interpreter, PATH), never the host's.
 *
 * Framing (after FMPy's remoting and libcosim's proxy-fmu, but over shared memory rather than a socket): one
 * channel of CHAN_SIZE bytes (a memfd, mapped by both), a request half and an answer half. The host writes a
 * request (op, instance number, logging flag, arguments), increments req and wakes the model process if it
 * sleeps; the model process runs it, writes the answer (status, payload, the log lines the call queued),
 * increments rep and wakes the host if it sleeps. Both sides spin briefly before they sleep on a futex: a call
 * of the master's loop (fmi2GetReal of a few values) then costs a few microseconds more than in process.
 *
 * Lifetime: the model process starts at the first instantiation, ends at the last fmi2FreeInstance (R_EXIT),
 * and ends with the host in any case (platform_posix.c: PR_SET_PDEATHSIG from a thread of this binary).
 * Faults: when the model process ends during a call, or gives no answer within RENDEZVOUS_FMU_TIMEOUT seconds
 * (default DEFAULT_TIMEOUT_S; it is then killed), that call and every later call of its instances return
 * fmi2Fatal with a log line that says what happened.
 */

#define ENV_ISOLATE "RENDEZVOUS_FMU_ISOLATE"
#define ENV_TIMEOUT "RENDEZVOUS_FMU_TIMEOUT"
#define DEFAULT_TIMEOUT_S 300
#define MODEL_PROCESS "rendezvous-model-process"
#define CHAN_MAGIC 0x52445643u /* "RDVC" */
#define CHAN_VERSION 1u
#define CHAN_SIZE ((size_t)64 << 20) /* virtual: the pages a call touches are the only ones used */
/* How long each side waits on the CPU before it sleeps in the kernel (futex), first spinning, then yielding the
 * core at each turn (measured with rendezvous run docking-6dof, docs/export.md): the host for an answer (it has
 * nothing else to do: 500 us covers most steps), the model process for the next request (20 us: a master sends a
 * few to each FMU back to back; between them, other FMUs work, and an idle model process must leave them the
 * cores: 200 us there made docking-6dof 25 % slower on 2 cores). */
#define SPIN_PAUSE_US 5
#define SPIN_HOST_US 500
#define SPIN_SERVER_US 20
/* RENDEZVOUS_FMU_SPIN_US="<host>,<server>[,<pause>]" replaces the two (and how long of each is spent spinning
 * before the yields): for a machine with cores to spare (docs/export.md) */
#define ENV_SPIN "RENDEZVOUS_FMU_SPIN_US"

static double pause_us = SPIN_PAUSE_US;
static double spin_us(int server)
{
    static double host_us = -1, server_us = -1;
    if (host_us < 0) {
        host_us = SPIN_HOST_US;
        server_us = SPIN_SERVER_US;
        char *v = plat_getenv(ENV_SPIN);
        if (v) {
            char *comma = strchr(v, ',');
            double h = atof(v), s = comma ? atof(comma + 1) : h;
            char *c2 = comma ? strchr(comma + 1, ',') : NULL;
            if (c2) pause_us = atof(c2 + 1);
            if (h >= 0 && h <= 1e6) host_us = h;
            if (s >= 0 && s <= 1e6) server_us = s;
            free(v);
        }
    }
    return server ? server_us : host_us;
}

typedef struct {
    unsigned magic, version;
    volatile unsigned req;           /* futex word: requests sent */
    volatile unsigned rep;           /* futex word: answers sent (changed by the host's binary when the process ends) */
    volatile unsigned server_sleeps; /* the model process waits in the kernel: wake it */
    volatile unsigned host_sleeps;   /* the host waits in the kernel: wake it */
    size_t req_len, rep_len;
    unsigned char data[];
} Chan;

#define CHAN_HALF ((CHAN_SIZE - sizeof(Chan)) / 2)
#define REQ_DATA(ch) ((ch)->data)
#define REP_DATA(ch) ((ch)->data + CHAN_HALF)

enum { R_CREATE = 1, R_FREE, R_SIMPLE, R_STEP, R_GET, R_SET, R_GET_STATE, R_SET_STATE, R_EXIT };

/* A message being written or read: bounds-checked (bad: it did not fit, or it is malformed). */
typedef struct {
    unsigned char *p;
    size_t n, cap;
    int bad;
} Msg;

static void put(Msg *m, const void *x, size_t k)
{
    if (m->bad || k > m->cap - m->n) {
        m->bad = 1;
        return;
    }
    if (k) memcpy(m->p + m->n, x, k);
    m->n += k;
}
static void put_u32(Msg *m, unsigned v) { put(m, &v, sizeof v); }
static void put_u64(Msg *m, unsigned long long v) { put(m, &v, sizeof v); }
#if defined(__GNUC__)
#define MAYBE_UNUSED __attribute__((unused))
#else
#define MAYBE_UNUSED
#endif
MAYBE_UNUSED static void put_f64(Msg *m, double v) { put(m, &v, sizeof v); }
static void put_str(Msg *m, const char *s) /* NULL and "" are different */
{
    unsigned k = s ? (unsigned)strlen(s) + 1 : 0;
    put_u32(m, k);
    put(m, s, k);
}
static const void *take(Msg *m, size_t k)
{
    if (m->bad || k > m->cap - m->n) {
        m->bad = 1;
        return NULL;
    }
    const void *r = m->p + m->n;
    m->n += k;
    return r;
}
static unsigned take_u32(Msg *m)
{
    unsigned v = 0;
    const void *x = take(m, sizeof v);
    if (x) memcpy(&v, x, sizeof v);
    return v;
}
static unsigned long long take_u64(Msg *m)
{
    unsigned long long v = 0;
    const void *x = take(m, sizeof v);
    if (x) memcpy(&v, x, sizeof v);
    return v;
}
MAYBE_UNUSED static double take_f64(Msg *m)
{
    double v = 0;
    const void *x = take(m, sizeof v);
    if (x) memcpy(&v, x, sizeof v);
    return v;
}
static const char *take_str(Msg *m)
{
    unsigned k = take_u32(m);
    if (!k) return NULL;
    const char *s = take(m, k);
    if (s && s[k - 1] != 0) {
        m->bad = 1;
        return NULL;
    }
    return s;
}

static void cpu_relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

/* Wait at most us microseconds while *word == old, without sleeping in the kernel: the new value (or old). First
 * pause-spin (the other side runs on another core and answers within microseconds), then yield the core at each
 * turn (it may run on this very core: the scheduler puts a woken process beside its waker). */
static unsigned spin_while(volatile unsigned *word, unsigned old, double us, double pause_us)
{
    double start = plat_now(), spin_until = start + pause_us * 1e-6, until = start + us * 1e-6;
    for (;;) {
        for (int i = 0; i < 64; ++i) {
            unsigned v = __atomic_load_n(word, __ATOMIC_ACQUIRE);
            if (v != old) return v;
            cpu_relax();
        }
        double now = plat_now();
        if (now > until) return old;
        if (now > spin_until) plat_yield();
    }
}

/* The element size of a value of type t on the channel (booleans as they came: bsize bytes). */
static size_t elem_size(char t, int bsize) { return t == 'R' ? 8 : t == 'I' ? 4 : t == 'B' ? (size_t)bsize : 0; }

#ifndef RENDEZVOUS_MODEL_PROCESS
/* The host's side ========================================================================================= */

/* One model process per host process and FMU build: the loaded copies of this binary (one per FMU: the plant's,
 * the controller's, ...) that would start model processes on the same interpreter share the first one's
 * (its Shared record: the channel, the process, the instance numbers, the channel's lock). A master then talks to
 * one process that stays awake between its calls, rather than waking one of several at each call (docs/export.md:
 * docking-6dof, three FMUs, 1.98x in-process wall time with a process per FMU). RENDEZVOUS_FMU_ISOLATE=fmu keeps a
 * process per FMU. The copies find each other by an exported function (rendezvous_fmu_shared_v1), and share only
 * when they are the same build (RENDEZVOUS_BUILD_ID, a digest of these sources) and would run the same
 * interpreter (the same resources/python/runtime.txt and resources/python.txt). */
#ifndef RENDEZVOUS_BUILD_ID
#define RENDEZVOUS_BUILD_ID "dev"
#endif
#define SHARED_MAGIC 0x52445653u /* "RDVS" */
typedef struct Shared {
    unsigned magic;
    char build[64];
    char key[2400];        /* what the interpreter of a model process started from this binary depends on */
    int root;              /* this record serves as a model process's; other copies may use it */
    Chan *chan;
    plat_proc *proc;
    unsigned gen;          /* the model processes started, the current one's number */
    unsigned next_rid;
    int instances;         /* instances in the current model process, of every copy that uses this record */
    int exchanging;        /* a call is on the channel (a logger that calls back is refused) */
    char gone[600];        /* how the current model process ended, once it has */
    char exe[4200];
    void (*lock)(void);    /* the channel's lock: the owner's LOCK_CHANNEL */
    void (*unlock)(void);
} Shared;
static void own_lock(void) { plat_mutex_lock(LOCK_CHANNEL); }
static void own_unlock(void) { plat_mutex_unlock(LOCK_CHANNEL); }
static Shared g_own = {SHARED_MAGIC, RENDEZVOUS_BUILD_ID, "", 0, NULL, NULL, 0, 0, 0, 0, "", "", own_lock, own_unlock};
static Shared *S = &g_own; /* the record this copy's instances use: its own, or another copy's (chosen once) */
#define g_chan (S->chan)
#define g_proc (S->proc)
#define g_gen (S->gen)
#define g_next_rid (S->next_rid)
#define g_instances (S->instances)
#define g_exchanging (S->exchanging)
#define g_gone (S->gone)
#define g_exe (S->exe)

static void collect_log(fmi2Status st, const char *cat, const char *msg) { (void)st; (void)cat; (void)msg; }

static double call_timeout_s(void)
{
    char *v = plat_getenv(ENV_TIMEOUT);
    double t = v ? atof(v) : 0;
    free(v);
    return t > 0 ? t : DEFAULT_TIMEOUT_S;
}

/* The model process of in has ended (or in belongs to one that has): 1 after logging it (fmi2Fatal). */
static int remote_dead(Instance *in, const char *fn)
{
    S->lock();
    if (in->gen == g_gen && g_proc && !g_gone[0]) {
        char why[512];
        if (!plat_proc_ended(g_proc, why, sizeof why)) {
            S->unlock();
            return 0;
        }
        snprintf(g_gone, sizeof g_gone, "the model process (pid %d) %s", plat_proc_pid(g_proc), why);
    }
    host_logf(in, fmi2Fatal, "%s: %s; this instance can no longer be used (free it; a new instance starts a new "
              "model process)", fn, in->gen == g_gen && g_gone[0] ? g_gone : "its model process has ended");
    S->unlock();
    return 1;
}

/* Wait for answer seq: 1, or 0 with the reason in why (the process ended, or timed out and was killed). */
static int wait_answer(unsigned seq, char *why, size_t n)
{
    if (spin_while(&g_chan->rep, seq - 1, spin_us(0), pause_us) == seq) return 1;
    double t0 = plat_now(), limit = call_timeout_s();
    __atomic_store_n(&g_chan->host_sleeps, 1, __ATOMIC_SEQ_CST);
    for (;;) {
        unsigned r = __atomic_load_n(&g_chan->rep, __ATOMIC_SEQ_CST);
        if (r == seq) {
            __atomic_store_n(&g_chan->host_sleeps, 0, __ATOMIC_SEQ_CST);
            return 1;
        }
        char how[512];
        if (plat_proc_ended(g_proc, how, sizeof how)) {
            snprintf(g_gone, sizeof g_gone, "the model process (pid %d) %s", plat_proc_pid(g_proc), how);
            snprintf(why, n, "%s during the call", g_gone);
            return 0;
        }
        if (plat_now() - t0 > limit) {
            plat_proc_kill(g_proc);
            snprintf(g_gone, sizeof g_gone, "the model process (pid %d) gave no answer within %g s (%s) and was killed",
                     plat_proc_pid(g_proc), limit, ENV_TIMEOUT);
            snprintf(why, n, "%s", g_gone);
            return 0;
        }
        plat_wait(&g_chan->rep, r, 100);
    }
}

/* A request to the model process, written straight into the channel. */
static Msg request(unsigned op, Instance *in)
{
    Msg m = {REQ_DATA(g_chan), 0, CHAN_HALF, 0};
    put_u32(&m, op);
    put_u32(&m, in ? in->rid : 0);
    put_u32(&m, in ? (unsigned)in->logging_on : 0);
    put_u32(&m, in ? (unsigned)in->v3 : 0);
    return m;
}

/* Send m and wait for its answer; the log lines of the call go to in's logger. The status, with the payload in
 * *a (valid until the next call). fn names the call in messages. */
static fmi2Status exchange(Instance *in, const char *fn, Msg *m, Msg *a)
{
    *a = (Msg){NULL, 0, 0, 1};
    if (g_exchanging) {
        host_logf(in, fmi2Error, "%s: called from inside this FMU's logger, during another call of its model process",
                  fn);
        return fmi2Error;
    }
    if (m->bad) {
        host_logf(in, fmi2Error, "%s: the call's arguments do not fit the channel to the model process (%zu MiB)", fn,
                  (size_t)(CHAN_HALF >> 20));
        return fmi2Error;
    }
    if (remote_dead(in, fn)) return fmi2Fatal;
    g_chan->req_len = m->n;
    unsigned seq = g_chan->req + 1;
    __atomic_store_n(&g_chan->req, seq, __ATOMIC_SEQ_CST);
    if (__atomic_load_n(&g_chan->server_sleeps, __ATOMIC_SEQ_CST)) plat_wake(&g_chan->req);
    char why[700];
    if (!wait_answer(seq, why, sizeof why)) {
        host_logf(in, fmi2Fatal, "%s: %s; this instance can no longer be used", fn, why);
        return fmi2Fatal;
    }
    size_t len = g_chan->rep_len;
    Msg r = {REP_DATA(g_chan), 0, len <= CHAN_HALF ? len : 0, 0};
    fmi2Status st = (fmi2Status)take_u32(&r);
    unsigned long long payload = take_u64(&r);
    Msg logs = r;
    take(&logs, (size_t)payload);
    unsigned nlog = take_u32(&logs);
    g_exchanging = 1;
    for (unsigned i = 0; i < nlog && !logs.bad; ++i) {
        unsigned ls = take_u32(&logs);
        const char *cat = take_str(&logs), *msg = take_str(&logs);
        if (!logs.bad) host_log(in, ls <= fmi2Pending ? (fmi2Status)ls : fmi2Error, cat ? cat : "logAll", msg ? msg : "");
    }
    g_exchanging = 0;
    if (r.bad || logs.bad || st > fmi2Pending) {
        host_logf(in, fmi2Fatal, "%s: the model process answered outside its protocol with this binary: this instance "
                  "can no longer be used", fn);
        return fmi2Fatal;
    }
    r.cap = r.n + (size_t)payload;
    *a = r;
    return st;
}

/* The model process's program: beside this binary. */
static int model_process_path(char *why, size_t n)
{
    char *self = plat_self_path();
    if (!self) {
        snprintf(why, n, "the path of this FMU's binary is unknown, so its %s is not found", MODEL_PROCESS);
        return 0;
    }
    char *slash = strrchr(self, '/');
#ifdef _WIN32
    char *bslash = strrchr(self, '\\');
    if (!slash || (bslash && bslash > slash)) slash = bslash;
#endif
    if (slash) *slash = 0;
#ifdef _WIN32
    snprintf(g_exe, sizeof g_exe, "%s" PLAT_DIR_SEP "%s.exe", slash ? self : ".", MODEL_PROCESS);
#else
    snprintf(g_exe, sizeof g_exe, "%s" PLAT_DIR_SEP "%s", slash ? self : ".", MODEL_PROCESS);
#endif
    free(self);
    if (!plat_is_file(g_exe)) {
        snprintf(why, n, "%s is missing: this FMU cannot run its model in a process of its own (build it again with "
                 "rendezvous build)", g_exe);
        return 0;
    }
    return 1;
}

/* A model process to create instances in: the current one, or a new one. 1, or 0 with the reason. */
static int ensure_model_process(char *why, size_t n)
{
    if (g_proc && !g_gone[0] && !plat_proc_ended(g_proc, NULL, 0)) return 1;
    if (g_proc && g_instances == 0) { /* the old one ended with no instance left: release it */
        plat_proc_close(g_proc, 0);
        g_proc = NULL;
    }
    if (!model_process_path(why, n)) return 0;
    char err[600] = "";
    void *mem = NULL;
    Chan header = {CHAN_MAGIC, CHAN_VERSION, 0, 0, 0, 0, 0, 0};
    plat_proc *p = plat_proc_start(g_exe, CHAN_SIZE, &header, sizeof header, &mem, offsetof(Chan, rep), err, sizeof err);
    if (!p) {
        snprintf(why, n, "could not start the model process %s: %s", g_exe, err);
        return 0;
    }
    /* an ended process whose instances are not all freed stays referenced: leak its record rather than its
       instances' (their calls all fail with fmi2Fatal) */
    g_proc = p;
    g_chan = mem;
    g_gone[0] = 0;
    g_instances = 0;
    ++g_gen;
    return 1;
}

/* The last instance is gone: end the model process (it answers, then exits). */
static void end_model_process(void)
{


    if (!g_proc) return;
    if (!g_gone[0] && !plat_proc_ended(g_proc, NULL, 0)) { /* it exits after its answer: not waited for here */
        Msg m = request(R_EXIT, NULL);
        g_chan->req_len = m.n;
        unsigned seq = g_chan->req + 1;
        __atomic_store_n(&g_chan->req, seq, __ATOMIC_SEQ_CST);
        if (__atomic_load_n(&g_chan->server_sleeps, __ATOMIC_SEQ_CST)) plat_wake(&g_chan->req);
    }
    plat_proc_close(g_proc, 5000);
    g_proc = NULL;
    g_chan = NULL;
}

static int remote_create_locked(Instance *in, const char *resources, int visible, char *why, size_t whylen)
{
    if (!ensure_model_process(why, whylen)) return 0;
    in->gen = g_gen;
    in->rid = ++g_next_rid;
    Msg m = request(R_CREATE, in), a;
    put_str(&m, resources);
    put_str(&m, in->name);
    put_u32(&m, (unsigned)in->event_mode_used);
    put_u32(&m, visible ? 1u : 0u);
    fmi2Status st = exchange(in, in->v3 ? "fmi3InstantiateCoSimulation" : "fmi2Instantiate", &m, &a);
    const char *msg = a.bad ? NULL : take_str(&a);
    if (st > fmi2Warning || a.bad) {
        snprintf(why, whylen, "in the model process %s: %s", g_exe, msg ? msg : "it could not create the instance");
        in->rid = 0; /* nothing to free there */
        if (g_instances == 0) end_model_process();
        return 0;
    }
    if (msg && *msg) host_log(in, fmi2Warning, "logStatusWarning", msg);
    size_t nvars = take_u32(&a);
    in->vars = calloc(nvars ? nvars : 1, sizeof *in->vars);
    in->nvars = in->vars ? nvars : 0;
    for (size_t i = 0; in->vars && i < nvars && !a.bad; ++i) {
        Var *v = &in->vars[i];
        v->type = (char)take_u32(&a);
        v->causality = (char)take_u32(&a);
        v->variability = (char)take_u32(&a);
        const char *name = take_str(&a);
        v->name = name ? strdup(name) : NULL;
    }
    ++g_instances;
    if (!in->vars || a.bad) {
        snprintf(why, whylen, "the model process's list of variables is malformed");
        return 0; /* release_instance frees it there */
    }
    return 1;
}

static void remote_release_locked(Instance *in)
{
    if (!in->rid) return;
    if (in->gen == g_gen && g_proc && !g_gone[0]) {
        Msg m = request(R_FREE, in), a;
        exchange(in, in->v3 ? "fmi3FreeInstance" : "fmi2FreeInstance", &m, &a);
    }
    in->rid = 0;
    if (in->gen == g_gen && --g_instances == 0) end_model_process();
}

static fmi2Status remote_simple_locked(Instance *in, int op, const double a5[5])
{
    static const char *const FN2[N_SIMPLE] = {"", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
                                              "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset"};
    Msg m = request(R_SIMPLE, in), a;
    put_u32(&m, (unsigned)op);
    for (int i = 0; i < 5; ++i) put_f64(&m, a5 ? a5[i] : 0.0);
    return exchange(in, FN2[op], &m, &a);
}

static fmi2Status remote_do_step_locked(Instance *in, double t, double h)
{
    Msg m = request(R_STEP, in), a;
    put_f64(&m, t);
    put_f64(&m, h);
    return exchange(in, in->v3 ? "fmi3DoStep" : "fmi2DoStep", &m, &a);
}

static fmi2Status remote_get_locked(Instance *in, char type, const fmi2ValueReference vr[], size_t n, void *out, int bsize)
{
    const char *fn = type == 'R' ? "fmi2GetReal" : type == 'I' ? "fmi2GetInteger" : type == 'B' ? "fmi2GetBoolean"
                                                                                               : "fmi2GetString";
    Msg m = request(R_GET, in), a;
    put_u32(&m, (unsigned char)type);
    put_u32(&m, (unsigned)bsize);
    put_u64(&m, n);
    put(&m, vr, n * sizeof *vr);
    fmi2Status st = exchange(in, fn, &m, &a);
    if (a.bad) return st;
    unsigned written = take_u32(&a);
    if (!written) return st;
    if (type != 'S') {
        const void *x = take(&a, n * elem_size(type, bsize));
        if (x) memcpy(out, x, n * elem_size(type, bsize));
    } else if (st <= fmi2Warning) { /* the strings stay valid until the next fmi2GetString */
        size_t total = 0;
        Msg b = a;
        for (size_t i = 0; i < n; ++i) {
            const char *s = take_str(&b);
            total += s ? strlen(s) + 1 : 0;
        }
        char *text = malloc(total ? total : 1);
        const char **ptrs = malloc((n ? n : 1) * sizeof *ptrs);
        if (!text || !ptrs || b.bad) {
            free(text);
            free(ptrs);
            return fmi2Error;
        }
        char *o = text;
        for (size_t i = 0; i < n; ++i) {
            const char *s = take_str(&a);
            if (s) {
                size_t k = strlen(s) + 1;
                memcpy(o, s, k);
                ptrs[i] = o;
                o += k;
            } else {
                ptrs[i] = NULL;
            }
            ((const char **)out)[i] = ptrs[i];
        }
        free(in->held_text);
        free(in->held_ptrs);
        in->held_text = text;
        in->held_ptrs = ptrs;
    }
    return st;
}

static fmi2Status remote_set_locked(Instance *in, char type, const fmi2ValueReference vr[], size_t n, const void *values,
                             int bsize)
{
    const char *fn = type == 'R' ? "fmi2SetReal" : type == 'I' ? "fmi2SetInteger" : type == 'B' ? "fmi2SetBoolean"
                                                                                               : "fmi2SetString";
    Msg m = request(R_SET, in), a;
    put_u32(&m, (unsigned char)type);
    put_u32(&m, (unsigned)bsize);
    put_u64(&m, n);
    put(&m, vr, n * sizeof *vr);
    if (type != 'S')
        put(&m, values, n * elem_size(type, bsize));
    else
        for (size_t i = 0; i < n; ++i) put_str(&m, ((const char *const *)values)[i]);
    return exchange(in, fn, &m, &a);
}

static fmi2Status remote_get_state_locked(Instance *in, unsigned char **bytes, size_t *len)
{
    Msg m = request(R_GET_STATE, in), a;
    *bytes = NULL;
    fmi2Status st = exchange(in, "fmi2GetFMUstate", &m, &a);
    if (st > fmi2Warning || a.bad) return st;
    size_t n = (size_t)take_u64(&a);
    const void *x = take(&a, n);
    if (!x) return fmi2Error;
    *bytes = malloc(n ? n : 1);
    if (!*bytes) return fmi2Error;
    memcpy(*bytes, x, n);
    *len = n;
    return st;
}

static fmi2Status remote_set_state_locked(Instance *in, const unsigned char *bytes, size_t len)
{
    Msg m = request(R_SET_STATE, in), a;
    put_u64(&m, len);
    put(&m, bytes, len);
    return exchange(in, "fmi2SetFMUstate", &m, &a);
}


/* Sharing a model process (see Shared) ---------------------------------------------------------------------- */
static int g_share = 1;  /* RENDEZVOUS_FMU_ISOLATE=fmu: 0 */
static int g_chosen = 0; /* S is chosen (at this copy's first forwarded instantiation) */

#ifndef _WIN32
#include <link.h>

/* Another loaded copy's record, found by this name (a function: dlsym finds it in a library loaded RTLD_LOCAL). */
__attribute__((visibility("default"))) void *rendezvous_fmu_shared_v1(void) { return &g_own; }

typedef struct {
    char names[64][1024];
    int n;
} Loaded;

/* The loaded FMU binaries (an FMU's binary lies in its binaries/<platform>/ folder). */
static int list_loaded(struct dl_phdr_info *info, size_t size, void *data)
{
    (void)size;
    Loaded *l = data;
    const char *name = info->dlpi_name;
    if (name && name[0] == '/' && strstr(name, "/binaries/") && l->n < 64 && strlen(name) < sizeof l->names[0])
        snprintf(l->names[l->n++], sizeof l->names[0], "%s", name);
    return 0;
}

/* The record of another loaded copy of this build that serves model processes for the same interpreter (key), or
 * NULL. The copy found is pinned (never unloaded): its record and its lock outlive its own instances. */
static Shared *find_peer(const char *key)
{
    static Loaded l; /* under the registry lock: one thread at a time */
    l.n = 0;
    dl_iterate_phdr(list_loaded, &l); /* names first: dlopen is not called under the loader's list lock */
    for (int i = 0; i < l.n; ++i) {
        void *h = dlopen(l.names[i], RTLD_LAZY | RTLD_NOLOAD);
        if (!h) continue;
        void *(*f)(void) = (void *(*)(void))dlsym(h, "rendezvous_fmu_shared_v1");
        Shared *s = f ? (Shared *)f() : NULL;
        if (s && s != &g_own && s->magic == SHARED_MAGIC && __atomic_load_n(&s->root, __ATOMIC_ACQUIRE) &&
            strcmp(s->build, g_own.build) == 0 && strcmp(s->key, key) == 0 &&
            dlopen(l.names[i], RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE)) {
            dlclose(h);
            return s;
        }
        dlclose(h);
    }
    return NULL;
}
#else
/* Another loaded copy's record, found by this name (GetProcAddress on every module of the process). */
__declspec(dllexport) void *rendezvous_fmu_shared_v1(void) { return &g_own; }

static Shared *find_peer(const char *key)
{
    HMODULE mods[1024];
    DWORD need = 0;
    if (!K32EnumProcessModules(GetCurrentProcess(), mods, sizeof mods, &need)) return NULL;
    DWORD n = need / sizeof mods[0];
    for (DWORD i = 0; i < n && i < 1024; ++i) {
        void *(*f)(void) = (void *(*)(void))(void *)GetProcAddress(mods[i], "rendezvous_fmu_shared_v1");
        Shared *s = f ? (Shared *)f() : NULL;
        HMODULE pinned;
        if (s && s != &g_own && s->magic == SHARED_MAGIC && __atomic_load_n(&s->root, __ATOMIC_ACQUIRE) &&
            strcmp(s->build, g_own.build) == 0 && strcmp(s->key, key) == 0 &&
            GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_PIN,
                               (LPCWSTR)(void *)f, &pinned))
            return s;
    }
    return NULL;
}
#endif

/* The first bytes of resources/<file> (empty when it does not exist). */
static void read_resource(const char *resources, const char *file, char *out, size_t n)
{
    char path[4200];
    snprintf(path, sizeof path, "%s" PLAT_DIR_SEP "%s", resources, file);
    out[0] = 0;
    FILE *f = fopen(path, "rb");
    if (!f) return;
    size_t k = fread(out, 1, n - 1, f);
    out[k] = 0;
    fclose(f);
}

/* S, once per copy: another copy's record when one serves the same interpreter, else this copy's own. */
static void choose_shared(const char *resources)
{
    if (g_chosen) return;
    g_chosen = 1;
    char runtime[1100], hint[1100];
    read_resource(resources, "python" PLAT_DIR_SEP "runtime.txt", runtime, sizeof runtime);
    read_resource(resources, "python.txt", hint, sizeof hint);
    snprintf(g_own.key, sizeof g_own.key, "runtime.txt:%s\npython.txt:%s", runtime, hint);
    Shared *peer = g_share ? find_peer(g_own.key) : NULL;
    if (peer) {
        S = peer;
        return;
    }
    S = &g_own;
    if (g_share) __atomic_store_n(&g_own.root, 1, __ATOMIC_RELEASE);
}

/* The channel is one thread's at a time (S->lock): from the request to the last byte of the answer read. */
static int remote_create(Instance *in, const char *resources, int visible, char *why, size_t whylen)
{
    choose_shared(resources);
    S->lock();
    int r = remote_create_locked(in, resources, visible, why, whylen);
    S->unlock();
    return r;
}

static void remote_release(Instance *in)
{
    S->lock();
    remote_release_locked(in);
    S->unlock();
}

static fmi2Status remote_simple(Instance *in, int op, const double a5[5])
{
    S->lock();
    fmi2Status r = remote_simple_locked(in, op, a5);
    S->unlock();
    return r;
}

static fmi2Status remote_do_step(Instance *in, double t, double h)
{
    S->lock();
    fmi2Status r = remote_do_step_locked(in, t, h);
    S->unlock();
    return r;
}

static fmi2Status remote_get(Instance *in, char type, const fmi2ValueReference vr[], size_t n, void *out, int bsize)
{
    S->lock();
    fmi2Status r = remote_get_locked(in, type, vr, n, out, bsize);
    S->unlock();
    return r;
}

static fmi2Status remote_set(Instance *in, char type, const fmi2ValueReference vr[], size_t n, const void *values,
                             int bsize)
{
    S->lock();
    fmi2Status r = remote_set_locked(in, type, vr, n, values, bsize);
    S->unlock();
    return r;
}

static fmi2Status remote_get_state(Instance *in, unsigned char **bytes, size_t *len)
{
    S->lock();
    fmi2Status r = remote_get_state_locked(in, bytes, len);
    S->unlock();
    return r;
}

static fmi2Status remote_set_state(Instance *in, const unsigned char *bytes, size_t len)
{
    S->lock();
    fmi2Status r = remote_set_state_locked(in, bytes, len);
    S->unlock();
    return r;
}

/* The probe (resources/probe_python.py) run in the host's own interpreter: 0 when it can run the models,
 * else 1 with the reason in out. The GIL is taken here. exe and version describe the interpreter. */
static int host_python_refusal(const char *resources, char *out, size_t n, char *exe, size_t exelen)
{
    PyGILState_STATE g = py.PyGILState_Ensure();
    snprintf(exe, exelen, "the host's Python");
    PyObject *e = py.PySys_GetObject("executable"); /* borrowed */
    const char *es = e ? py.PyUnicode_AsUTF8(e) : NULL;
    if (es && *es) snprintf(exe, exelen, "%s", es);
    py.PyErr_Clear();
    char path[4200];
    snprintf(path, sizeof path, "%s" PLAT_DIR_SEP "probe_python.py", resources);
    int refused = 0;
    PyObject *util = py.PyImport_ImportModule("importlib.util");
    PyObject *spec = util ? py.PyObject_CallMethod(util, "spec_from_file_location", "(ss)", "_rendezvous_fmu_probe",
                                                   path) : NULL;
    PyObject *mod = spec ? py.PyObject_CallMethod(util, "module_from_spec", "(O)", spec) : NULL;
    PyObject *loader = spec && mod ? py.PyObject_GetAttrString(spec, "loader") : NULL;
    PyObject *done = loader ? py.PyObject_CallMethod(loader, "exec_module", "(O)", mod) : NULL;
    PyObject *res = done ? py.PyObject_CallMethod(mod, "refusal", "(i)", 0) : NULL;
    if (!res) {
        py.PyErr_Clear();
        snprintf(out, n, "the probe %s could not run in it", path);
        refused = 1;
    } else {
        const char *why = py.PyUnicode_AsUTF8(res); /* None: it can */
        if (why) {
            snprintf(out, n, "%s", why);
            refused = 1;
        }
        py.PyErr_Clear();
    }
    PyObject *objs[] = {res, done, loader, mod, spec, util};
    for (size_t i = 0; i < sizeof objs / sizeof *objs; ++i)
        if (objs[i]) py.Py_DecRef(objs[i]);
    py.PyGILState_Release(g);
    return refused;
}

#define FIXES                                                                                                      \
    "Fixes: install numpy and scipy there (%s -m pip install \"numpy>=1.26\" \"scipy>=1.11\"); or use a standalone FMU " \
    "(rendezvous build --standalone), which carries its own Python; or run the model in a process of its own: "     \
    ENV_ISOLATE "=1, with " ENV_PYTHON " set to a CPython 3.11 or newer that has numpy and scipy (a default FMU "     \
    "needs one; a standalone FMU uses its own)."

/* Where this process's instances run (g_mode), decided at the first instantiation: 1, or 0 with the reason. */
static int decide_mode(Instance *tmp, const char *resources, char *why, size_t whylen)
{
    char *iso = plat_getenv(ENV_ISOLATE);
    int per_fmu = iso && strcmp(iso, "fmu") == 0;
    int force = iso && (strcmp(iso, "1") == 0 || per_fmu), forbid = iso && strcmp(iso, "0") == 0;
    if (iso && *iso && !force && !forbid) {
        char msg[600];
        snprintf(msg, sizeof msg, "%s=%s is not 0, 1 or fmu: ignored (1 runs the model in a process of its own, shared "
                 "by the FMUs of this build; fmu, in one per FMU; 0 in the host's process)", ENV_ISOLATE, iso);
        host_log(tmp, fmi2Warning, "logStatusWarning", msg);
    }
    free(iso);
    g_share = !per_fmu;
    if (force) {
        g_mode = MODE_REMOTE;
        return 1;
    }
    plat_lib host = plat_host_python();
    char err[256];
    if (host && load_symbols(host, err, sizeof err) && py.Py_IsInitialized()) { /* a Python host */
        char reason[2048] = "", exe[2048];
        int refused = host_python_refusal(resources, reason, sizeof reason, exe, sizeof exe);
        char *env = plat_getenv(ENV_PYTHON);
        if (!refused) {
            if (env && *env) {
                char msg[4600];
                snprintf(msg, sizeof msg, "%s=%s is not used: the model runs in the host's own Python, %s, which can run "
                         "it; set %s=1 to run it in that interpreter instead, in a process of its own", ENV_PYTHON, env,
                         exe, ENV_ISOLATE);
                host_log(tmp, fmi2Warning, "logStatusWarning", msg);
            }
            free(env);
            py_loaded = 1;
            g_mode = MODE_LOCAL;
            return 1;
        }
        free(env);
        if (forbid) {
            snprintf(why, whylen, "the model cannot run in this host's Python, %s: %s; and %s=0 forbids a model process "
                     "of its own. " FIXES, exe, reason, ENV_ISOLATE, exe);
            return 0;
        }
        char msg[4600];
        snprintf(msg, sizeof msg, "the model cannot run in this host's Python, %s: %s; it runs in a process of its own "
                 "instead (a model process; %s=0 forbids it)", exe, reason, ENV_ISOLATE);
        host_log(tmp, fmi2Warning, "logStatusWarning", msg);
        g_mode = MODE_REMOTE;
        return 1;
    }
    g_mode = MODE_LOCAL; /* a host that is not Python: this binary starts a Python of its own in it */
    return 1;
}

/* The first instantiation found that its interpreter's libpython conflicts with one already in the process
 * (g_conflict): 1 when its model runs in a model process instead (g_mode set, a warning logged, why emptied), or 0
 * with why explaining (RENDEZVOUS_FMU_ISOLATE=0 forbids it, or an instance already runs here). */
static int conflict_goes_remote(Instance *tmp, char *why)
{
    char *iso = plat_getenv(ENV_ISOLATE);
    int forbid = iso && strcmp(iso, "0") == 0;
    free(iso);
    if (py_loaded || live_instances) return 0; /* not the first: the process already runs models here */
    if (forbid) {
        snprintf(why, 16384, "the model cannot run in this process: %s; and %s=0 forbids a model process of its own. "
                 "Fixes: unset %s, or leave the other libpython out of this process (LD_PRELOAD, the host's own "
                 "linking), or set %s to an interpreter that uses the libpython already loaded",
                 g_conflict, ENV_ISOLATE, ENV_ISOLATE, ENV_PYTHON);
        return 0;
    }
    char msg[3000];
    snprintf(msg, sizeof msg, "%s; the model runs in a process of its own instead (a model process; %s=0 forbids it)",
             g_conflict, ENV_ISOLATE);
    host_log(tmp, fmi2Warning, "logStatusWarning", msg);
    g_mode = MODE_REMOTE;
    why[0] = 0;
    return 1;
}

#else
/* The model process ========================================================================================= */

static Msg g_logs;             /* the log lines of the call in progress */
static unsigned g_v3 = 0, g_logging = 0; /* the request's */
static unsigned char *g_logbuf = NULL;
static unsigned g_nlogs = 0;
static size_t g_logcap = 0;

static void collect_log(fmi2Status st, const char *cat, const char *msg)
{
    size_t need = 16 + strlen(cat ? cat : "") + strlen(msg ? msg : "") + 2;
    if (g_logs.n + need > g_logcap) {
        size_t cap = (g_logcap + need) * 2;
        unsigned char *b = realloc(g_logbuf, cap);
        if (!b) return;
        g_logbuf = b;
        g_logcap = cap;
    }
    g_logs.p = g_logbuf;
    g_logs.cap = g_logcap;
    put_u32(&g_logs, (unsigned)st);
    put_str(&g_logs, cat);
    put_str(&g_logs, msg);
    ++g_nlogs;
}

static int remote_dead(Instance *in, const char *fn) { (void)in; (void)fn; return 0; }
static int conflict_goes_remote(Instance *tmp, char *why) { (void)tmp; (void)why; return 0; }
static int decide_mode(Instance *tmp, const char *resources, char *why, size_t whylen)
{
    (void)tmp; (void)resources; (void)why; (void)whylen;
    g_mode = MODE_LOCAL;
    return 1;
}
static int remote_create(Instance *in, const char *resources, int visible, char *why, size_t whylen)
{
    return local_create(in, resources, visible, why, whylen);
}
static void remote_release(Instance *in) { local_release(in); }
static fmi2Status remote_simple(Instance *in, int op, const double a[5]) { return local_simple(in, op, a); }
static fmi2Status remote_do_step(Instance *in, double t, double h) { return local_do_step(in, t, h); }
static fmi2Status remote_get(Instance *in, char type, const fmi2ValueReference vr[], size_t n, void *out, int bsize)
{
    return local_get(in, type, vr, n, out, bsize);
}
static fmi2Status remote_set(Instance *in, char type, const fmi2ValueReference vr[], size_t n, const void *values,
                             int bsize)
{
    return local_set(in, type, vr, n, values, bsize);
}
static fmi2Status remote_get_state(Instance *in, unsigned char **bytes, size_t *len)
{
    return local_get_state(in, bytes, len);
}
static fmi2Status remote_set_state(Instance *in, const unsigned char *bytes, size_t len)
{
    return local_set_state(in, bytes, len);
}

/* The instances of this model process, by number */
typedef struct Served {
    struct Served *next;
    unsigned rid;
    Instance *in;
} Served;
static Served *g_served = NULL;

static Instance *served(unsigned rid)
{
    for (Served *s = g_served; s; s = s->next)
        if (s->rid == rid) return s->in;
    return NULL;
}

/* One request: the answer's status and payload written into *a. */
static fmi2Status serve_one(unsigned op, unsigned rid, Msg *q, Msg *a, Instance **logto)
{
    Instance *in = served(rid);
    *logto = in;
    static unsigned char *tmp = NULL;
    static size_t tmpcap = 0;
    switch (op) {
    case R_CREATE: {
        const char *resources = take_str(q), *name = take_str(q);
        unsigned emu = take_u32(q), visible = take_u32(q);
        if (q->bad || !resources || !name || in) {
            put_str(a, "malformed request");
            return fmi2Error;
        }
        char why[16384] = "";
        if (!ensure_python(resources, why, sizeof why)) {
            put_str(a, why);
            return fmi2Error;
        }
        char warning[16384];
        snprintf(warning, sizeof warning, "%s", why);
        int lock = lock_take();
        Instance *n = calloc(1, sizeof *n);
        Served *s = calloc(1, sizeof *s);
        if (!n || !s || !(n->name = strdup(name))) {
            lock_give(lock);
            free(n);
            free(s);
            put_str(a, "out of memory");
            return fmi2Error;
        }
        n->collect = 1;
        n->v3 = (int)(g_v3 != 0);
        n->event_mode_used = (int)emu;
        n->logging_on = (int)g_logging;
        n->state = S_INSTANTIATED;
        why[0] = 0;
        if (!local_create(n, resources, (int)visible, why, sizeof why)) {
            release_instance(n);
            lock_give(lock);
            free(s);
            put_str(a, why);
            return fmi2Error;
        }
        lock_give(lock);
        s->rid = rid;
        s->in = n;
        s->next = g_served;
        g_served = s;
        put_str(a, warning);
        put_u32(a, (unsigned)n->nvars);
        for (size_t i = 0; i < n->nvars; ++i) {
            put_u32(a, (unsigned char)n->vars[i].type);
            put_u32(a, (unsigned char)n->vars[i].causality);
            put_u32(a, (unsigned char)n->vars[i].variability);
            put_str(a, n->vars[i].name);
        }
        return fmi2OK;
    }
    case R_EXIT: return fmi2OK;
    default: break;
    }
    if (!in) return fmi2Fatal; /* the host's binary sends only its own instances' numbers */
    in->logging_on = (int)g_logging;
    int lock = lock_take();
    fmi2Status st = fmi2OK;
    switch (op) {
    case R_FREE:
        for (Served **p = &g_served; *p; p = &(*p)->next)
            if ((*p)->rid == rid) {
                Served *s = *p;
                *p = s->next;
                free(s);
                break;
            }
        release_instance(in);
        *logto = NULL; /* logged lines were collected before the instance went */
        break;
    case R_SIMPLE: {
        int k = (int)take_u32(q);
        double v[5];
        for (int i = 0; i < 5; ++i) v[i] = take_f64(q);
        st = (q->bad || k <= 0 || k >= N_SIMPLE) ? fmi2Fatal : local_simple(in, k, v);
        break;
    }
    case R_STEP: {
        double t = take_f64(q), h = take_f64(q);
        st = q->bad ? fmi2Fatal : local_do_step(in, t, h);
        break;
    }
    case R_GET:
    case R_SET: {
        char type = (char)take_u32(q);
        int bsize = (int)take_u32(q);
        size_t n = (size_t)take_u64(q);
        const void *vrp = take(q, n * sizeof(fmi2ValueReference));
        if (q->bad || !strchr("RIBS", type) || !type || (type == 'B' && bsize != 1 && bsize != 4)) {
            st = fmi2Fatal;
            break;
        }
        size_t es = type == 'S' ? sizeof(const char *) : elem_size(type, bsize);
        if (n * es + 8 > tmpcap) {
            unsigned char *t = realloc(tmp, n * es + 8);
            if (!t) {
                st = fmi2Error;
                break;
            }
            tmp = t;
            tmpcap = n * es + 8;
        }
        fmi2ValueReference *vr = malloc(n ? n * sizeof *vr : 1);
        if (!vr) {
            st = fmi2Error;
            break;
        }
        memcpy(vr, vrp, n * sizeof *vr);
        if (op == R_GET) {
            local_written = 0;
            st = local_get(in, type, vr, n, tmp, bsize);
            put_u32(a, (unsigned)local_written);
            if (local_written) {
                if (type != 'S')
                    put(a, tmp, n * es);
                else
                    for (size_t i = 0; i < n; ++i) put_str(a, ((const char **)(void *)tmp)[i]);
            }
        } else {
            if (type != 'S') {
                const void *x = take(q, n * es);
                if (x) memcpy(tmp, x, n * es);
            } else {
                for (size_t i = 0; i < n; ++i) ((const char **)(void *)tmp)[i] = take_str(q);
            }
            st = q->bad ? fmi2Fatal : local_set(in, type, vr, n, tmp, bsize);
        }
        free(vr);
        break;
    }
    case R_GET_STATE: {
        unsigned char *bytes = NULL;
        size_t len = 0;
        st = local_get_state(in, &bytes, &len);
        if (st <= fmi2Warning && bytes) {
            put_u64(a, len);
            put(a, bytes, len);
        }
        free(bytes);
        break;
    }
    case R_SET_STATE: {
        size_t len = (size_t)take_u64(q);
        const void *x = take(q, len);
        st = x || len == 0 ? local_set_state(in, x ? x : (const void *)"", len) : fmi2Fatal;
        break;
    }
    default: st = fmi2Fatal; break;
    }
    lock_give(lock);
    return st;
}


int main(int argc, char **argv)
{
    if (argc < 3 || strcmp(argv[1], "--model-process") != 0) {
        fprintf(stderr, "%s: the model process of a rendezvous-fmu FMU; the FMU's binary starts it (see the FMU's "
                "documentation), it is not run by hand\n", MODEL_PROCESS);
        return 2;
    }
    int parent = 0;
#ifndef _WIN32
    parent = (int)getppid();
#endif
    size_t size = 0;
    char err[512];
    Chan *ch = plat_channel_open(argv[2], &size, err, sizeof err);
    if (!ch || size < CHAN_SIZE || ch->magic != CHAN_MAGIC || ch->version != CHAN_VERSION) {
        fprintf(stderr, "%s: %s\n", MODEL_PROCESS, ch ? "the channel is not this version's" : err);
        return 2;
    }
    g_mode = MODE_LOCAL;
    plat_setenv("RENDEZVOUS_FMU_PROBE", "versions"); /* probe_python.py: the versions, not the imports (done here) */
    unsigned seen = 0; /* the header's: the first request may be there before this process looks */
    for (;;) {
        unsigned seq = spin_while(&ch->req, seen, spin_us(1), pause_us);
        if (seq == seen) {
            __atomic_store_n(&ch->server_sleeps, 1, __ATOMIC_SEQ_CST);
            while ((seq = __atomic_load_n(&ch->req, __ATOMIC_SEQ_CST)) == seen) {
                if (plat_parent_gone(parent)) _exit(3);
                plat_wait(&ch->req, seen, 1000);
            }
            __atomic_store_n(&ch->server_sleeps, 0, __ATOMIC_SEQ_CST);
        }
        seen = seq;
        Msg q = {REQ_DATA(ch), 0, ch->req_len <= CHAN_HALF ? ch->req_len : 0, 0};
        unsigned op = take_u32(&q), rid = take_u32(&q);
        g_logging = take_u32(&q);
        g_v3 = take_u32(&q);
        Msg a = {REP_DATA(ch), 0, CHAN_HALF, 0};
        put_u32(&a, 0);   /* the status, written below */
        put_u64(&a, 0);   /* the payload's length */
        g_logs = (Msg){g_logbuf, 0, g_logcap, 0};
        g_nlogs = 0;
        Instance *logto = NULL;
        fmi2Status st = q.bad ? fmi2Fatal : serve_one(op, rid, &q, &a, &logto);
        (void)logto;
        unsigned long long payload = a.n - 12;
        put_u32(&a, g_nlogs);
        put(&a, g_logbuf, g_logs.n);
        if (a.bad) { /* too much to answer: the status says so, without the payload */
            a = (Msg){REP_DATA(ch), 0, CHAN_HALF, 0};
            put_u32(&a, fmi2Error);
            put_u64(&a, 0);
            put_u32(&a, 1);
            put_u32(&a, fmi2Error);
            put_str(&a, "logStatusError");
            put_str(&a, "the answer does not fit the channel between the FMU's binary and its model process");
            st = fmi2Error;
            payload = 0;
        }
        memcpy(REP_DATA(ch), &st, 4);
        memcpy(REP_DATA(ch) + 4, &payload, 8);
        ch->rep_len = a.n;
        __atomic_store_n(&ch->rep, seq, __ATOMIC_SEQ_CST);
        if (__atomic_load_n(&ch->host_sleeps, __ATOMIC_SEQ_CST)) plat_wake(&ch->rep);
        if (op == R_EXIT) {
            fflush(stdout);
            fflush(stderr);
            _exit(0);
        }
    }
}
#endif
