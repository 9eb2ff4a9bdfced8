/* platform.h on Linux (and other POSIX systems): dlopen, posix_spawn, PATH search. */
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "platform.h"

extern char **environ;

PLAT_API plat_lib plat_lib_open(const char *path, char *err, size_t errlen)
{
    void *h = dlopen(path, RTLD_NOW | RTLD_GLOBAL);
    if (!h) {
        const char *e = dlerror();
        snprintf(err, errlen, "%s", e ? e : "dlopen failed");
    }
    return h;
}

PLAT_API void *plat_lib_sym(plat_lib lib, const char *name) { return lib ? dlsym(lib, name) : NULL; }

PLAT_API plat_lib plat_host_python(void)
{
    void *self = dlopen(NULL, RTLD_NOW | RTLD_GLOBAL);
    if (self && dlsym(self, "Py_IsInitialized") && dlsym(self, "PyGILState_Ensure")) return self;
    return NULL;
}

PLAT_API char *plat_lib_file(plat_lib lib, const char *sym)
{
    void *addr = lib ? dlsym(lib, sym) : NULL;
    Dl_info info;
    if (!addr || !dladdr(addr, &info) || !info.dli_fname || !info.dli_fname[0]) return NULL;
    return strdup(info.dli_fname);
}

PLAT_API int plat_same_file(const char *a, const char *b)
{
    struct stat sa, sb;
    return a && b && stat(a, &sa) == 0 && stat(b, &sb) == 0 && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* This process's environment without an LD_PRELOAD of a libpython (a host's old recipe for embedding), for the
 * programs this binary starts (the probe, the model process): each loads the interpreter it is, and a preloaded
 * other one would take its place (the probe would report the preloaded version) or conflict with it. A malloc'ed
 * array of the environment's own strings, or NULL. */
static char **child_environment(void)
{
    size_t n = 0;
    while (environ[n]) ++n;
    char **envp = calloc(n + 1, sizeof *envp);
    for (size_t i = 0, k = 0; envp && i < n; ++i)
        if (!(strncmp(environ[i], "LD_PRELOAD=", 11) == 0 && strstr(environ[i], "libpython"))) envp[k++] = environ[i];
    return envp;
}

PLAT_API int plat_run(const char *exe, const char *arg, char *out, size_t outlen, int timeout_s, char *err,
             size_t errlen)
{
    int fd[2];
    out[0] = 0;
    if (pipe(fd) != 0) {
        snprintf(err, errlen, "pipe: %s", strerror(errno));
        return -1;
    }
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, fd[1], 1);
    posix_spawn_file_actions_addopen(&fa, 2, "/dev/null", O_WRONLY, 0);
    posix_spawn_file_actions_addclose(&fa, fd[0]);
    posix_spawn_file_actions_addclose(&fa, fd[1]);
    char *argv[] = {(char *)exe, (char *)arg, NULL};
    pid_t pid;
    char **envp = child_environment();
    int rc = envp ? posix_spawn(&pid, exe, &fa, NULL, argv, envp) : ENOMEM;
    free(envp);
    posix_spawn_file_actions_destroy(&fa);
    close(fd[1]);
    if (rc != 0) {
        close(fd[0]);
        snprintf(err, errlen, "cannot run it: %s", strerror(rc));
        return -1;
    }
    size_t n = 0;
    double deadline = now_s() + timeout_s;
    int timed_out = 0;
    for (;;) {
        double left = deadline - now_s();
        if (left <= 0) {
            timed_out = 1;
            break;
        }
        struct pollfd p = {fd[0], POLLIN, 0};
        int r = poll(&p, 1, (int)(left * 1000) + 1);
        if (r < 0 && errno == EINTR) continue;
        if (r <= 0) continue;
        char buf[4096];
        ssize_t k = read(fd[0], buf, sizeof buf);
        if (k < 0 && errno == EINTR) continue;
        if (k <= 0) break; /* end of output */
        size_t take = (size_t)k;
        if (n + take > outlen - 1) take = outlen - 1 - n;
        memcpy(out + n, buf, take);
        n += take;
    }
    out[n] = 0;
    close(fd[0]);
    if (timed_out) kill(pid, SIGKILL);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    if (timed_out) {
        snprintf(err, errlen, "no answer within %d s", timeout_s);
        return -1;
    }
    if (WIFSIGNALED(status)) {
        snprintf(err, errlen, "it was killed by signal %d", WTERMSIG(status));
        return -1;
    }
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

PLAT_API int plat_is_file(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISREG(st.st_mode);
}

PLAT_API int plat_is_dir(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}

static char *join(const char *dir, size_t dn, const char *name)
{
    size_t nn = strlen(name);
    char *p = malloc(dn + nn + 2);
    if (!p) return NULL;
    memcpy(p, dir, dn);
    p[dn] = '/';
    memcpy(p + dn + 1, name, nn + 1);
    return p;
}

PLAT_API char *plat_which(const char *name)
{
    const char *path = getenv("PATH");
    if (!path) return NULL;
    const char *s = path;
    for (;;) {
        const char *e = strchr(s, PLAT_LIST_SEP);
        size_t dn = e ? (size_t)(e - s) : strlen(s);
        if (dn > 0) {
            char *p = join(s, dn, name);
            if (p && plat_is_file(p) && access(p, X_OK) == 0) return p;
            free(p);
        }
        if (!e) break;
        s = e + 1;
    }
    return NULL;
}

PLAT_API char *plat_path_python(void) { return plat_which("python3"); }

PLAT_API char *plat_folder_python(const char *dir)
{
    static const char *names[] = {"bin/python3", "bin/python"};
    for (size_t i = 0; i < sizeof names / sizeof *names; ++i) {
        char *p = join(dir, strlen(dir), names[i]);
        if (p && plat_is_file(p) && access(p, X_OK) == 0) return p;
        free(p);
    }
    return NULL;
}

PLAT_API FILE *plat_fopen(const char *path, const char *mode) { return fopen(path, mode); }

PLAT_API char *plat_getenv(const char *name)
{
    const char *v = getenv(name);
    return v ? strdup(v) : NULL;
}

PLAT_API void plat_setenv(const char *name, const char *value)
{
    if (value)
        setenv(name, value, 1);
    else
        unsetenv(name);
}

PLAT_API void plat_pin_self(void)
{
    static int pinned = 0;
    Dl_info info;
    if (!pinned && dladdr((void *)&plat_pin_self, &info) && info.dli_fname)
        pinned = dlopen(info.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE) != NULL;
}

PLAT_API void plat_sleep_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    while (nanosleep(&ts, &ts) != 0 && errno == EINTR) {
    }
}

/* The model process (remote.c) ------------------------------------------------------------------------- */
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <sys/prctl.h>
#include <sys/syscall.h>

PLAT_API double plat_now(void) { return now_s(); }

static pthread_mutex_t plat_mutexes[2];
static pthread_once_t mutexes_once = PTHREAD_ONCE_INIT;

static void mutexes_init(void)
{
    pthread_mutexattr_t a;
    pthread_mutexattr_init(&a);
    pthread_mutexattr_settype(&a, PTHREAD_MUTEX_RECURSIVE);
    for (int i = 0; i < 2; ++i) pthread_mutex_init(&plat_mutexes[i], &a);
    pthread_mutexattr_destroy(&a);
}

PLAT_API void plat_mutex_lock(int which)
{
    pthread_once(&mutexes_once, mutexes_init);
    pthread_mutex_lock(&plat_mutexes[which]);
}

PLAT_API void plat_mutex_unlock(int which) { pthread_mutex_unlock(&plat_mutexes[which]); }

/* futex(2) on a word of the shared mapping (not FUTEX_PRIVATE: the two processes share it) */
PLAT_API void plat_wake(volatile unsigned *word) { syscall(SYS_futex, (unsigned *)word, 1 /* FUTEX_WAKE */, 1, NULL, NULL, 0); }

PLAT_API void plat_wait(volatile unsigned *word, unsigned old, int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    syscall(SYS_futex, (unsigned *)word, 0 /* FUTEX_WAIT */, old, &ts, NULL, 0);
}

PLAT_API char *plat_self_path(void)
{
    Dl_info info;
    if (dladdr((void *)&plat_self_path, &info) && info.dli_fname && info.dli_fname[0] == '/') return strdup(info.dli_fname);
    char buf[4096];
    ssize_t n = readlink("/proc/self/exe", buf, sizeof buf - 1); /* the model process itself */
    if (n <= 0) return NULL;
    buf[n] = 0;
    return strdup(buf);
}

/*
 * The model process is started, and waited for, by a thread of this binary that lives exactly as long as
 * the process: PR_SET_PDEATHSIG kills the model process when the thread that started it ends, which is
 * when this process ends, however it ends (SIGKILL included). The channel is a memfd (no name in
 * /dev/shm, nothing to remove), inherited as the model process's file descriptor 3.
 */
struct plat_proc {
    pthread_t thread;
    pthread_mutex_t m;
    pthread_cond_t cv;
    int started;  /* 1: running; -1: could not start (why) */
    int ended;    /* the process ended (why) */
    pid_t pid;
    int fd;
    void *mem;
    size_t size;
    volatile unsigned *wake; /* woken when the process ends */
    char exe[4096];
    char why[512];
};

static void describe_end(int status, char *why, size_t n)
{
    if (WIFSIGNALED(status)) {
        int s = WTERMSIG(status);
        const char *name = s == SIGKILL ? " (SIGKILL)" : s == SIGSEGV ? " (SIGSEGV)" : s == SIGABRT ? " (SIGABRT)"
                           : s == SIGTERM ? " (SIGTERM)" : s == SIGBUS ? " (SIGBUS)" : s == SIGFPE ? " (SIGFPE)"
                           : s == SIGILL ? " (SIGILL)" : s == SIGINT ? " (SIGINT)" : "";
        snprintf(why, n, "was killed by signal %d%s", s, name);
    } else {
        snprintf(why, n, "exited with status %d", WIFEXITED(status) ? WEXITSTATUS(status) : -1);
    }
}

static void *proc_thread(void *arg)
{
    plat_proc *p = arg;
    sigset_t all;
    sigfillset(&all);
    pthread_sigmask(SIG_BLOCK, &all, NULL); /* the host's signals are not this thread's */
    int errpipe[2];
    pid_t parent = getpid();
    char fdarg[16];
    snprintf(fdarg, sizeof fdarg, "%d", 3);
    /* a binary without the executable bit (zipfile does not keep it) runs through the dynamic loader */
    int direct = access(p->exe, X_OK) == 0;
    char *argv_direct[] = {p->exe, "--model-process", fdarg, NULL};
    char *argv_loader[] = {"/lib64/ld-linux-x86-64.so.2", p->exe, "--model-process", fdarg, NULL};
    char **argv = direct ? argv_direct : argv_loader;
    char **envp = child_environment(); /* before fork: the child may only call async-signal-safe functions */
    int rc = envp ? pipe(errpipe) : -1;
    if (rc == 0) {
        fcntl(errpipe[0], F_SETFD, FD_CLOEXEC);
        fcntl(errpipe[1], F_SETFD, FD_CLOEXEC);
    }
    pid_t pid = rc == 0 ? fork() : -1;
    if (pid == 0) { /* the child: async-signal-safe calls only */
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        if (getppid() != parent) _exit(127); /* the host ended meanwhile */
        int e = 0;
        if (p->fd != 3) {
            if (dup2(p->fd, 3) < 0) e = errno;
        } else {
            fcntl(3, F_SETFD, 0);
        }
        if (errpipe[1] == 3 || errpipe[0] == 3) e = EBADF;
        signal(SIGINT, SIG_IGN); /* Ctrl-C is the host's to handle: it frees the instances, or ends */
        signal(SIGPIPE, SIG_DFL);
        sigset_t none;
        sigemptyset(&none);
        sigprocmask(SIG_SETMASK, &none, NULL);
        for (int fd = 4; fd < 1024; ++fd) /* nothing else of the host's: its sockets, its pipes */
            if (fd != errpipe[1]) close(fd);
        if (!e) execve(argv[0], argv, envp);
        if (!e) e = errno;
        ssize_t w = write(errpipe[1], &e, sizeof e);
        (void)w;
        _exit(127);
    }
    int err = pid < 0 ? errno : 0;
    if (rc == 0) close(errpipe[1]);
    if (pid > 0 && rc == 0) {
        int e = 0;
        ssize_t k;
        while ((k = read(errpipe[0], &e, sizeof e)) < 0 && errno == EINTR) {
        }
        if (k == (ssize_t)sizeof e) err = e; /* exec failed */
    }
    if (rc == 0) close(errpipe[0]);
    free(envp); /* the child has its copy (or the exec failed) */
    if (!envp) err = ENOMEM;
    pthread_mutex_lock(&p->m);
    if (err) {
        snprintf(p->why, sizeof p->why, "cannot run %s: %s", argv[0], strerror(err));
        p->started = -1;
    } else {
        p->pid = pid;
        p->started = 1;
    }
    pthread_cond_broadcast(&p->cv);
    pthread_mutex_unlock(&p->m);
    if (pid <= 0) return NULL;
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    pthread_mutex_lock(&p->m);
    if (p->started == 1) describe_end(status, p->why, sizeof p->why);
    p->ended = 1;
    pthread_mutex_unlock(&p->m);
    __atomic_store_n(p->wake, *p->wake + 1000, __ATOMIC_SEQ_CST); /* any value the host does not wait for */
    plat_wake(p->wake);
    return NULL;
}

PLAT_API plat_proc *plat_proc_start(const char *exe, size_t size, const void *header, size_t header_len,
                                    void **mem, size_t wake_offset, char *err, size_t errlen)
{
    plat_proc *p = calloc(1, sizeof *p);
    if (!p) {
        snprintf(err, errlen, "out of memory");
        return NULL;
    }
    plat_pin_self(); /* the thread that waits for the process runs this library's code: never unload it */
    snprintf(p->exe, sizeof p->exe, "%s", exe);
    p->size = size;
    p->fd = (int)syscall(SYS_memfd_create, "rendezvous-fmu-channel", 1u /* MFD_CLOEXEC */);
    if (p->fd < 0 || ftruncate(p->fd, (off_t)size) != 0) {
        snprintf(err, errlen, "cannot create the shared memory: %s", strerror(errno));
        if (p->fd >= 0) close(p->fd);
        free(p);
        return NULL;
    }
    p->mem = mmap(NULL, size, PROT_READ | PROT_WRITE, MAP_SHARED, p->fd, 0);
    if (p->mem == MAP_FAILED) {
        snprintf(err, errlen, "cannot map the shared memory: %s", strerror(errno));
        close(p->fd);
        free(p);
        return NULL;
    }
    memcpy(p->mem, header, header_len); /* before the process starts: it checks the header */
    p->wake = (volatile unsigned *)((char *)p->mem + wake_offset);
    *mem = p->mem;
    pthread_mutex_init(&p->m, NULL);
    pthread_cond_init(&p->cv, NULL);
    if (pthread_create(&p->thread, NULL, proc_thread, p) != 0) {
        snprintf(err, errlen, "cannot start a thread: %s", strerror(errno));
        munmap(p->mem, size);
        close(p->fd);
        free(p);
        return NULL;
    }
    pthread_mutex_lock(&p->m);
    while (!p->started) pthread_cond_wait(&p->cv, &p->m);
    int ok = p->started == 1;
    pthread_mutex_unlock(&p->m);
    if (!ok) {
        snprintf(err, errlen, "%s", p->why);
        pthread_join(p->thread, NULL);
        munmap(p->mem, size);
        close(p->fd);
        free(p);
        return NULL;
    }
    return p;
}

PLAT_API int plat_proc_pid(plat_proc *p) { return p ? (int)p->pid : 0; }

PLAT_API int plat_proc_ended(plat_proc *p, char *why, size_t n)
{
    pthread_mutex_lock(&p->m);
    int ended = p->ended;
    if (ended && why) snprintf(why, n, "%s", p->why);
    pthread_mutex_unlock(&p->m);
    return ended;
}

PLAT_API void plat_proc_kill(plat_proc *p)
{
    pthread_mutex_lock(&p->m);
    if (!p->ended && p->pid > 0) kill(p->pid, SIGKILL);
    pthread_mutex_unlock(&p->m);
}

PLAT_API void plat_proc_close(plat_proc *p, int ms)
{
    double deadline = now_s() + ms / 1000.0;
    while (!plat_proc_ended(p, NULL, 0) && now_s() < deadline) plat_sleep_ms(1);
    plat_proc_kill(p);
    pthread_join(p->thread, NULL);
    munmap(p->mem, p->size);
    close(p->fd);
    pthread_mutex_destroy(&p->m);
    pthread_cond_destroy(&p->cv);
    free(p);
}

/* In the model process: the channel on file descriptor arg ("3"). */
PLAT_API void *plat_channel_open(const char *arg, size_t *size, char *err, size_t errlen)
{
    int fd = atoi(arg);
    struct stat st;
    if (fstat(fd, &st) != 0 || st.st_size <= 0) {
        snprintf(err, errlen, "file descriptor %s is not the channel: %s", arg, strerror(errno));
        return NULL;
    }
    void *mem = mmap(NULL, (size_t)st.st_size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
    if (mem == MAP_FAILED) {
        snprintf(err, errlen, "cannot map the channel: %s", strerror(errno));
        return NULL;
    }
    close(fd);
    *size = (size_t)st.st_size;
    return mem;
}

/* The model process: its parent is gone (a backstop to PR_SET_PDEATHSIG). */
PLAT_API int plat_parent_gone(int parent) { return getppid() != (pid_t)parent; }

PLAT_API void plat_yield(void) { sched_yield(); }
