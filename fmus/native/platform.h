/*
 * The few operating-system services the FMU binary needs, behind one interface:
 * platform_posix.c (Linux) and platform_win32.c (Windows) implement it, and
 * fmi2_python.c includes the one for the platform it is compiled for (one
 * translation unit: the build compiles fmi2_python.c alone).
 *
 * Strings are UTF-8 (on Windows converted to and from UTF-16 inside the
 * implementation). Functions that can fail write a short reason into
 * err[errlen] (never more than errlen bytes, always NUL-terminated).
 */
#ifndef RDV_PLATFORM_H
#define RDV_PLATFORM_H

#include <stddef.h>
#include <stdio.h>

/* Internal to the one translation unit: nothing but the FMI functions is exported. */
#if defined(__GNUC__)
#define PLAT_API static __attribute__((unused)) /* the FMU binary and the model process use different parts */
#else
#define PLAT_API static
#endif

/* A loaded shared library (libpython, python3XX.dll). */
typedef void *plat_lib;

/* Load the library at path so that its symbols are visible to libraries loaded after it
 * (RTLD_GLOBAL on Linux: numpy's extension modules resolve the Python API against it).
 * Returns NULL with the loader's reason in err. */
PLAT_API plat_lib plat_lib_open(const char *path, char *err, size_t errlen);

/* The address of symbol name in lib, or NULL. */
PLAT_API void *plat_lib_sym(plat_lib lib, const char *name);

/* The Python library the host process already has loaded (a Python host: fmpy, libcosimpy, ...),
 * or NULL when the process has none. The library must export Py_IsInitialized and
 * PyGILState_Ensure. */
PLAT_API plat_lib plat_host_python(void);

/* Run the program exe with the single argument arg (no shell), with the process' environment,
 * and capture its standard output into out[outlen] (NUL-terminated, truncated if longer).
 * Standard error is discarded. The program is killed after timeout_s seconds.
 * Returns the exit status (0..255), or -1 with the reason in err (could not start, killed,
 * timed out). */
PLAT_API int plat_run(const char *exe, const char *arg, char *out, size_t outlen, int timeout_s, char *err,
             size_t errlen);

/* The file of the loaded library lib (the one that defines sym), as a malloc'ed string, or NULL. */
PLAT_API char *plat_lib_file(plat_lib lib, const char *sym);

/* 1 if paths a and b name the same existing file (links followed), else 0. */
PLAT_API int plat_same_file(const char *a, const char *b);

/* 1 if path is an existing regular file (following links), else 0. */
PLAT_API int plat_is_file(const char *path);

/* 1 if path is an existing directory, else 0. */
PLAT_API int plat_is_dir(const char *path);

/* The first file named name found in the folders of the PATH environment variable, as a malloc'ed
 * string, or NULL. On Windows, name is taken as is (give it with its .exe / .dll extension). */
PLAT_API char *plat_which(const char *name);

/* The Python found through PATH, as a malloc'ed string, or NULL: on Linux the executable python3;
 * on Windows python.exe beside the first python3.dll or python3XX.dll found in the PATH folders. */
PLAT_API char *plat_path_python(void);

/* The Python executable of a virtual environment or installation folder dir (bin/python3, bin/python
 * on Linux; Scripts\python.exe, python.exe on Windows), as a malloc'ed string, or NULL. */
PLAT_API char *plat_folder_python(const char *dir);

/* fopen for a UTF-8 path (on Windows _wfopen: the C runtime's fopen takes the ANSI code page). */
PLAT_API FILE *plat_fopen(const char *path, const char *mode);

/* Sleep for ms milliseconds. */
PLAT_API void plat_sleep_ms(int ms);

/* Keep the library this code is in loaded until the process ends, whatever the host unloads. */
PLAT_API void plat_pin_self(void);

/* Environment variables: a malloc'ed copy of the value or NULL; set (value NULL: unset). */
PLAT_API char *plat_getenv(const char *name);
PLAT_API void plat_setenv(const char *name, const char *value);

/* The model process (fmus/native/remote.c, docs/export.md#modes) ------------------------------------ */
/* The wall clock, in seconds (monotonic). */
PLAT_API double plat_now(void);
/* Two recursive locks, process-wide (which: 0 or 1): the registry of isolated instances, and the channel. */
PLAT_API void plat_mutex_lock(int which);
PLAT_API void plat_mutex_unlock(int which);
/* Wake the process waiting on word (in shared memory); wait at most ms while *word == old. */
PLAT_API void plat_wake(volatile unsigned *word);
PLAT_API void plat_wait(volatile unsigned *word, unsigned old, int ms);
/* Give the core to another runnable thread, if any. */
PLAT_API void plat_yield(void);
/* This binary's own path (malloc'ed), or NULL. */
PLAT_API char *plat_self_path(void);
/* A model process: the program exe, started with a channel of size bytes of shared memory, mapped here at
 * *mem, which it finds from its command line (plat_channel_open). It ends when this process ends, however that
 * ends; header_len bytes of header are the channel's first, before it starts. When it ends, the word at wake_offset in the channel is changed and woken. NULL with the reason. */
typedef struct plat_proc plat_proc;
PLAT_API plat_proc *plat_proc_start(const char *exe, size_t size, const void *header, size_t header_len,
                                    void **mem, size_t wake_offset, char *err, size_t errlen);
PLAT_API int plat_proc_pid(plat_proc *p);
/* 1 when it has ended, with how in why ("was killed by signal 9 (SIGKILL)"), else 0. */
PLAT_API int plat_proc_ended(plat_proc *p, char *why, size_t n);
PLAT_API void plat_proc_kill(plat_proc *p);
/* Wait at most ms for it to end, kill it if it has not, and release it and the channel. */
PLAT_API void plat_proc_close(plat_proc *p, int ms);
/* In the model process: the channel its command line names (size in *size), or NULL with the reason. */
PLAT_API void *plat_channel_open(const char *arg, size_t *size, char *err, size_t errlen);
/* In the model process: 1 when the process that started it (pid parent) is gone. */
PLAT_API int plat_parent_gone(int parent);

/* The path separator of PATH lists, and of file paths. */
#ifdef _WIN32
#define PLAT_LIST_SEP ';'
#define PLAT_DIR_SEP "\\"
#else
#define PLAT_LIST_SEP ':'
#define PLAT_DIR_SEP "/"
#endif

#endif
