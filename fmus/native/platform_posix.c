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

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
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
    int rc = posix_spawn(&pid, exe, &fa, NULL, argv, environ);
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
