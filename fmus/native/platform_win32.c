/*
 * platform.h on Windows: LoadLibraryExW, CreateProcessW, PATH search. Strings are UTF-8 at the
 * interface and UTF-16 for every Win32 call (the "W" functions: no ANSI code page anywhere).
 *
 * Compiled by zig's x86_64-windows-gnu target (fmus/build.py, windows_binary()), which links the
 * Universal CRT (ucrtbase.dll through the api-ms-win-crt-* sets), the C runtime every CPython for
 * Windows since 3.5 uses too: the process has one CRT environment, shared by this DLL and
 * python3XX.dll, so a variable set here with _wputenv_s (PYTHONHOME, before Py_InitializeEx) is the
 * one python3XX.dll reads with _wgetenv. SetEnvironmentVariableW is called as well, for child
 * processes (the probe) and for code that reads the operating system's block.
 *
 * Needs Windows 7 or newer (K32EnumProcessModules, SetThreadErrorMode, handle lists); CPython
 * 3.11 itself needs Windows 8.1.
 */
#ifndef _WIN32_WINNT
#define _WIN32_WINNT 0x0601
#endif
#ifndef WIN32_LEAN_AND_MEAN
#define WIN32_LEAN_AND_MEAN
#endif
/* EnumProcessModules as K32EnumProcessModules, which kernel32 exports: no psapi.dll import */
#ifndef PSAPI_VERSION
#define PSAPI_VERSION 2
#endif
#include <windows.h>
#include <psapi.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>
#include <wctype.h>

#include "platform.h"

/* for functions of the interface fmi2_python.c may not call on Windows (no -Wunused-function) */
#if defined(__GNUC__) || defined(__clang__)
#define PLAT_MAYBE_UNUSED __attribute__((unused))
#else
#define PLAT_MAYBE_UNUSED
#endif

/* UTF-8 -> UTF-16, malloc'ed (NULL for NULL or on failure; invalid sequences become U+FFFD). */
static wchar_t *w_of(const char *s)
{
    if (!s) return NULL;
    int n = MultiByteToWideChar(CP_UTF8, 0, s, -1, NULL, 0);
    if (n <= 0) return NULL;
    wchar_t *w = malloc((size_t)n * sizeof *w);
    if (w && MultiByteToWideChar(CP_UTF8, 0, s, -1, w, n) <= 0) {
        free(w);
        w = NULL;
    }
    return w;
}

/* UTF-16 -> UTF-8, malloc'ed (NULL for NULL or on failure). */
static char *u8_of(const wchar_t *w)
{
    if (!w) return NULL;
    int n = WideCharToMultiByte(CP_UTF8, 0, w, -1, NULL, 0, NULL, NULL);
    if (n <= 0) return NULL;
    char *s = malloc((size_t)n);
    if (s && WideCharToMultiByte(CP_UTF8, 0, w, -1, s, n, NULL, NULL) <= 0) {
        free(s);
        s = NULL;
    }
    return s;
}

/* err = what + the system's text for the error code (in the user's language, as UTF-8). */
static void win_error(char *err, size_t errlen, const char *what, DWORD code)
{
    wchar_t *msg = NULL;
    DWORD n = FormatMessageW(FORMAT_MESSAGE_ALLOCATE_BUFFER | FORMAT_MESSAGE_FROM_SYSTEM |
                                 FORMAT_MESSAGE_IGNORE_INSERTS,
                             NULL, code, 0, (LPWSTR)&msg, 0, NULL);
    char *text = n ? u8_of(msg) : NULL;
    if (msg) LocalFree(msg);
    if (text) {
        size_t k = strlen(text);
        while (k > 0 && (text[k - 1] == '\r' || text[k - 1] == '\n' || text[k - 1] == ' ' || text[k - 1] == '.'))
            text[--k] = 0;
    }
    snprintf(err, errlen, "%s%s (Windows error %lu)", what, text ? text : "", (unsigned long)code);
    free(text);
}

/* The absolute form of path (backslashes, no . or ..), malloc'ed UTF-16, or NULL. */
static wchar_t *w_full_path(const char *path)
{
    wchar_t *w = w_of(path);
    if (!w) return NULL;
    DWORD n = GetFullPathNameW(w, 0, NULL, NULL);
    wchar_t *full = n ? malloc((size_t)n * sizeof *full) : NULL;
    if (full) {
        DWORD k = GetFullPathNameW(w, n, full, NULL);
        if (k == 0 || k >= n) {
            free(full);
            full = NULL;
        }
    }
    free(w);
    return full;
}

PLAT_API plat_lib plat_lib_open(const char *path, char *err, size_t errlen)
{
    wchar_t *w = w_full_path(path);
    if (!w) {
        snprintf(err, errlen, "not a valid path");
        return NULL;
    }
    /* LOAD_WITH_ALTERED_SEARCH_PATH: the library's own dependencies (vcruntime140.dll beside
       python3XX.dll) are looked for in its folder first. No error dialog box for a missing
       dependency or entry point: a library that cannot be loaded is an error for the log. */
    DWORD old_mode = 0;
    BOOL mode_set = SetThreadErrorMode(SEM_FAILCRITICALERRORS | SEM_NOOPENFILEERRORBOX, &old_mode);
    HMODULE h = LoadLibraryExW(w, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    DWORD code = GetLastError();
    if (mode_set) SetThreadErrorMode(old_mode, NULL);
    free(w);
    if (!h) win_error(err, errlen, "", code);
    return (plat_lib)h;
}

PLAT_API char *plat_lib_file(plat_lib lib, const char *sym)
{
    (void)sym;
    wchar_t buf[4096];
    DWORD n = lib ? GetModuleFileNameW((HMODULE)lib, buf, 4096) : 0;
    return n && n < 4096 ? u8_of(buf) : NULL;
}

/* The volume and file index of path, for plat_same_file: 1, or 0 when it cannot be opened. */
static int file_id(const char *path, BY_HANDLE_FILE_INFORMATION *info)
{
    wchar_t *w = w_of(path);
    HANDLE h = w ? CreateFileW(w, 0, FILE_SHARE_READ | FILE_SHARE_WRITE | FILE_SHARE_DELETE, NULL, OPEN_EXISTING,
                               FILE_FLAG_BACKUP_SEMANTICS, NULL) : INVALID_HANDLE_VALUE;
    free(w);
    if (h == INVALID_HANDLE_VALUE) return 0;
    BOOL ok = GetFileInformationByHandle(h, info);
    CloseHandle(h);
    return ok != 0;
}

PLAT_API int plat_same_file(const char *a, const char *b)
{
    BY_HANDLE_FILE_INFORMATION x, y;
    return a && b && file_id(a, &x) && file_id(b, &y) && x.dwVolumeSerialNumber == y.dwVolumeSerialNumber &&
           x.nFileIndexHigh == y.nFileIndexHigh && x.nFileIndexLow == y.nFileIndexLow;
}

PLAT_API void *plat_lib_sym(plat_lib lib, const char *name)
{
    if (!lib) return NULL;
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    void *p;
    memcpy(&p, &f, sizeof p); /* a function pointer as void * (POSIX's dlsym does the same) */
    return p;
}

/* 1 if file name base (no folder) is python3<digits>[t][_d].dll: CPython's library, with its full
 * C API (not python3.dll, the stable-ABI forwarder, which lacks some of the functions we use). */
static int is_python_dll(const wchar_t *base)
{
    if (_wcsnicmp(base, L"python3", 7) != 0) return 0;
    const wchar_t *p = base + 7;
    if (!iswdigit(*p)) return 0;
    while (iswdigit(*p)) ++p;
    if (*p == L't' || *p == L'T') ++p; /* free-threaded build */
    if (_wcsnicmp(p, L"_d", 2) == 0) p += 2; /* debug build */
    return _wcsicmp(p, L".dll") == 0;
}

static const wchar_t *base_name(const wchar_t *path)
{
    const wchar_t *b = path;
    for (const wchar_t *p = path; *p; ++p)
        if (*p == L'\\' || *p == L'/') b = p + 1;
    return b;
}

PLAT_API plat_lib plat_host_python(void)
{
    HANDLE self = GetCurrentProcess();
    HMODULE *mods = NULL;
    DWORD bytes = 0, needed = 0;
    /* the list can grow between the calls (another thread loading a library): retry */
    for (int tries = 0; tries < 8; ++tries) {
        if (!EnumProcessModules(self, mods, bytes, &needed)) {
            free(mods);
            return NULL;
        }
        if (needed <= bytes) break;
        free(mods);
        bytes = needed + 16 * sizeof(HMODULE);
        mods = malloc(bytes);
        if (!mods) return NULL;
        needed = 0;
    }
    if (!mods || needed > bytes) {
        free(mods);
        return NULL;
    }
    size_t count = needed / sizeof(HMODULE);
    static wchar_t name[32768];
    HMODULE found = NULL;
    int found_initialized = 0;
    for (size_t i = 0; i < count && !found_initialized; ++i) {
        DWORD n = GetModuleFileNameW(mods[i], name, sizeof name / sizeof *name);
        if (n == 0 || n >= sizeof name / sizeof *name) continue;
        if (!is_python_dll(base_name(name))) continue;
        FARPROC is_init = GetProcAddress(mods[i], "Py_IsInitialized");
        if (!is_init || !GetProcAddress(mods[i], "PyGILState_Ensure")) continue;
        /* more than one CPython in the process (rare): prefer the one that is running */
        int (*initialized)(void);
        memcpy(&initialized, &is_init, sizeof initialized);
        int running = initialized() != 0;
        if (!found || running) {
            found = mods[i];
            found_initialized = running;
        }
    }
    free(mods);
    if (!found) return NULL;
    /* one more reference, so that the library stays loaded while its functions are ours */
    HMODULE pinned = NULL;
    if (GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS, (LPCWSTR)(void *)found, &pinned)) found = pinned;
    return (plat_lib)found;
}

/* Append arg to the command line at o, quoted as CommandLineToArgvW and the C runtimes parse it:
 * backslashes are literal except before a double quote, where each is doubled; a double quote is
 * escaped with a backslash. Returns the new end. o must have room for 2 * wcslen(arg) + 3. */
static wchar_t *append_quoted(wchar_t *o, const wchar_t *arg)
{
    *o++ = L'"';
    for (const wchar_t *p = arg;; ++p) {
        size_t backslashes = 0;
        while (*p == L'\\') {
            ++p;
            ++backslashes;
        }
        if (*p == 0) {
            for (size_t i = 0; i < 2 * backslashes; ++i) *o++ = L'\\'; /* before the closing quote */
            break;
        }
        if (*p == L'"') {
            for (size_t i = 0; i < 2 * backslashes + 1; ++i) *o++ = L'\\';
        } else {
            for (size_t i = 0; i < backslashes; ++i) *o++ = L'\\';
        }
        *o++ = *p;
    }
    *o++ = L'"';
    *o = 0;
    return o;
}

PLAT_API int plat_run(const char *exe, const char *arg, char *out, size_t outlen, int timeout_s, char *err,
             size_t errlen)
{
    out[0] = 0;
    wchar_t *wexe = w_full_path(exe);
    wchar_t *warg = w_of(arg);
    if (!wexe || !warg) {
        free(wexe);
        free(warg);
        snprintf(err, errlen, "cannot run it: not a valid path");
        return -1;
    }
    /* the command line: "exe" "arg". The program's name is never parsed for escapes (and a
       Windows path cannot hold a double quote); it is a full path, so no search is made. */
    wchar_t *cmdline = malloc((wcslen(wexe) + 2 * wcslen(warg) + 8) * sizeof *cmdline);
    if (!cmdline) {
        free(wexe);
        free(warg);
        snprintf(err, errlen, "cannot run it: out of memory");
        return -1;
    }
    wchar_t *o = cmdline;
    *o++ = L'"';
    wcscpy(o, wexe);
    o += wcslen(wexe);
    *o++ = L'"';
    *o++ = L' ';
    append_quoted(o, warg);
    free(warg);

    SECURITY_ATTRIBUTES inherit = {sizeof inherit, NULL, TRUE};
    HANDLE rd = NULL, wr = NULL;
    HANDLE nul = CreateFileW(L"NUL", GENERIC_READ | GENERIC_WRITE, FILE_SHARE_READ | FILE_SHARE_WRITE, &inherit,
                             OPEN_EXISTING, 0, NULL);
    if (nul == INVALID_HANDLE_VALUE || !CreatePipe(&rd, &wr, &inherit, 65536)) {
        win_error(err, errlen, "cannot run it: ", GetLastError());
        if (nul != INVALID_HANDLE_VALUE) CloseHandle(nul);
        free(wexe);
        free(cmdline);
        return -1;
    }
    SetHandleInformation(rd, HANDLE_FLAG_INHERIT, 0); /* the read end stays ours */

    /* the child inherits these two handles and no other of the host's inheritable handles */
    HANDLE handles[2] = {wr, nul};
    SIZE_T attr_size = 0;
    InitializeProcThreadAttributeList(NULL, 1, 0, &attr_size);
    LPPROC_THREAD_ATTRIBUTE_LIST attrs = malloc(attr_size);
    int have_attrs = attrs && InitializeProcThreadAttributeList(attrs, 1, 0, &attr_size);
    if (have_attrs && !UpdateProcThreadAttribute(attrs, 0, PROC_THREAD_ATTRIBUTE_HANDLE_LIST, handles,
                                                 sizeof handles, NULL, NULL)) {
        DeleteProcThreadAttributeList(attrs);
        have_attrs = 0;
    }
    STARTUPINFOEXW si;
    memset(&si, 0, sizeof si);
    si.StartupInfo.cb = have_attrs ? sizeof si : sizeof si.StartupInfo;
    si.StartupInfo.dwFlags = STARTF_USESTDHANDLES;
    si.StartupInfo.hStdInput = nul;
    si.StartupInfo.hStdOutput = wr;
    si.StartupInfo.hStdError = nul;
    si.lpAttributeList = have_attrs ? attrs : NULL;
    PROCESS_INFORMATION pi;
    memset(&pi, 0, sizeof pi);
    DWORD flags = CREATE_NO_WINDOW | (have_attrs ? EXTENDED_STARTUPINFO_PRESENT : 0);
    BOOL started = CreateProcessW(NULL, cmdline, NULL, NULL, TRUE, flags, NULL, NULL, &si.StartupInfo, &pi);
    DWORD code = GetLastError();
    if (have_attrs) DeleteProcThreadAttributeList(attrs);
    free(attrs);
    free(wexe);
    free(cmdline);
    CloseHandle(wr); /* the child's copy is the only writer left */
    CloseHandle(nul);
    if (!started) {
        CloseHandle(rd);
        win_error(err, errlen, "cannot run it: ", code);
        return -1;
    }
    CloseHandle(pi.hThread);

    /* Anonymous pipes have no timed read: poll. The loop ends when every writer has closed the
       pipe, or once the child has exited and what it wrote is read (a process it started may
       still hold the pipe), or at the deadline. Output beyond outlen is read and dropped. */
    size_t n = 0;
    int timed_out = 0, exited = 0;
    ULONGLONG deadline = GetTickCount64() + (ULONGLONG)(timeout_s > 0 ? timeout_s : 0) * 1000;
    for (;;) {
        DWORD avail = 0;
        if (!PeekNamedPipe(rd, NULL, 0, NULL, &avail, NULL)) break; /* broken pipe: end of output */
        if (avail > 0) {
            char buf[4096];
            DWORD got = 0;
            if (!ReadFile(rd, buf, avail < sizeof buf ? avail : (DWORD)sizeof buf, &got, NULL) || got == 0) break;
            size_t take = got;
            if (n + take > outlen - 1) take = outlen - 1 - n;
            memcpy(out + n, buf, take);
            n += take;
            continue;
        }
        if (exited) break;
        ULONGLONG now = GetTickCount64();
        if (now >= deadline) {
            timed_out = 1;
            break;
        }
        ULONGLONG left = deadline - now;
        exited = WaitForSingleObject(pi.hProcess, left < 20 ? (DWORD)left : 20) == WAIT_OBJECT_0;
    }
    out[n] = 0;
    CloseHandle(rd);
    if (timed_out) {
        TerminateProcess(pi.hProcess, 1);
        WaitForSingleObject(pi.hProcess, 5000);
        CloseHandle(pi.hProcess);
        snprintf(err, errlen, "no answer within %d s", timeout_s);
        return -1;
    }
    WaitForSingleObject(pi.hProcess, INFINITE); /* it has closed its output: it is ending */
    DWORD status = 0;
    BOOL got_status = GetExitCodeProcess(pi.hProcess, &status);
    CloseHandle(pi.hProcess);
    if (!got_status) {
        win_error(err, errlen, "no exit status: ", GetLastError());
        return -1;
    }
    if (status > 255) { /* an exception (0xC0000005: access violation, ...) or a large exit code */
        snprintf(err, errlen, "it ended with status 0x%08lX", (unsigned long)status);
        return -1;
    }
    return (int)status;
}

/* The attributes of path, following symbolic links and junctions; INVALID_FILE_ATTRIBUTES if none. */
static DWORD attributes(const char *path)
{
    wchar_t *w = w_of(path);
    if (!w || !*w) {
        free(w);
        return INVALID_FILE_ATTRIBUTES;
    }
    DWORD a = GetFileAttributesW(w);
    if (a != INVALID_FILE_ATTRIBUTES && (a & FILE_ATTRIBUTE_REPARSE_POINT)) {
        HANDLE h = CreateFileW(w, FILE_READ_ATTRIBUTES, FILE_SHARE_READ | FILE_SHARE_WRITE | FILE_SHARE_DELETE, NULL,
                               OPEN_EXISTING, FILE_FLAG_BACKUP_SEMANTICS, NULL);
        if (h != INVALID_HANDLE_VALUE) {
            BY_HANDLE_FILE_INFORMATION fi;
            if (GetFileInformationByHandle(h, &fi)) a = fi.dwFileAttributes; /* the target's */
            CloseHandle(h);
        } else {
            DWORD e = GetLastError();
            if (e == ERROR_FILE_NOT_FOUND || e == ERROR_PATH_NOT_FOUND) a = INVALID_FILE_ATTRIBUTES; /* dangling */
            /* else a link that cannot be opened but can be run (an app execution alias, such as
               the Microsoft Store's python.exe): the link's own attributes */
        }
    }
    free(w);
    return a;
}

PLAT_API int plat_is_file(const char *path)
{
    DWORD a = attributes(path);
    return a != INVALID_FILE_ATTRIBUTES && !(a & FILE_ATTRIBUTE_DIRECTORY);
}

PLAT_API int plat_is_dir(const char *path)
{
    DWORD a = attributes(path);
    return a != INVALID_FILE_ATTRIBUTES && (a & FILE_ATTRIBUTE_DIRECTORY);
}

/* dir[0..dn) + "\" + name, malloc'ed (no separator added when dir ends with one). */
static char *join(const char *dir, size_t dn, const char *name)
{
    size_t nn = strlen(name);
    char *p = malloc(dn + nn + 2);
    if (!p) return NULL;
    memcpy(p, dir, dn);
    size_t k = dn;
    if (k > 0 && dir[k - 1] != '\\' && dir[k - 1] != '/') p[k++] = '\\';
    memcpy(p + k, name, nn + 1);
    return p;
}

PLAT_API char *plat_getenv(const char *name);

/* Call found(folder, len, ctx) for each folder of PATH (surrounding double quotes removed) until it
 * returns a non-NULL string, which is returned. */
static char *each_path_folder(char *(*found)(const char *, size_t, const char *), const char *ctx)
{
    char *path = plat_getenv("PATH");
    if (!path) return NULL;
    char *result = NULL;
    const char *s = path;
    while (!result) {
        const char *e = strchr(s, PLAT_LIST_SEP);
        size_t dn = e ? (size_t)(e - s) : strlen(s);
        const char *d = s;
        if (dn >= 2 && d[0] == '"' && d[dn - 1] == '"') {
            ++d;
            dn -= 2;
        }
        if (dn > 0) result = found(d, dn, ctx);
        if (!e) break;
        s = e + 1;
    }
    free(path);
    return result;
}

static char *file_in(const char *dir, size_t dn, const char *name)
{
    char *p = join(dir, dn, name);
    if (p && plat_is_file(p)) return p;
    free(p);
    return NULL;
}

PLAT_MAYBE_UNUSED PLAT_API char *plat_which(const char *name) { return each_path_folder(file_in, name); }

/* python.exe in dir, if dir also has python3.dll or python3XX.dll (CPython's installation folder:
 * not a folder of the Microsoft Store's python.exe aliases, nor a virtual environment's Scripts,
 * which have no library). */
static char *python_in(const char *dir, size_t dn, const char *unused)
{
    (void)unused;
    char *pattern = join(dir, dn, "python3*.dll");
    wchar_t *wpattern = w_of(pattern);
    free(pattern);
    if (!wpattern) return NULL;
    WIN32_FIND_DATAW fd;
    HANDLE h = FindFirstFileExW(wpattern, FindExInfoBasic, &fd, FindExSearchNameMatch, NULL, 0);
    free(wpattern);
    if (h == INVALID_HANDLE_VALUE) return NULL;
    int has_lib = 0;
    do {
        if (!(fd.dwFileAttributes & FILE_ATTRIBUTE_DIRECTORY) &&
            (_wcsicmp(fd.cFileName, L"python3.dll") == 0 || is_python_dll(fd.cFileName)))
            has_lib = 1;
    } while (!has_lib && FindNextFileW(h, &fd));
    FindClose(h);
    return has_lib ? file_in(dir, dn, "python.exe") : NULL;
}

PLAT_API char *plat_path_python(void) { return each_path_folder(python_in, NULL); }

PLAT_API char *plat_folder_python(const char *dir)
{
    static const char *names[] = {"Scripts\\python.exe", "python.exe"};
    for (size_t i = 0; i < sizeof names / sizeof *names; ++i) {
        char *p = file_in(dir, strlen(dir), names[i]);
        if (p) return p;
    }
    return NULL;
}

/* Read from the operating system's block: it has every variable the host was started with or set
 * (the UCRT's _wputenv_s writes it too), and the CRT's copy may not be initialised yet in a host
 * that does not use the UCRT. */
PLAT_API char *plat_getenv(const char *name)
{
    wchar_t *w = w_of(name);
    if (!w) return NULL;
    char *out = NULL;
    DWORD n = GetEnvironmentVariableW(w, NULL, 0);
    while (n > 0) {
        wchar_t *v = malloc((size_t)n * sizeof *v);
        if (!v) break;
        SetLastError(0);
        DWORD k = GetEnvironmentVariableW(w, v, n);
        if (k < n) {
            if (k > 0 || GetLastError() != ERROR_ENVVAR_NOT_FOUND) out = u8_of(v);
            free(v);
            break;
        }
        free(v);
        n = k; /* it grew meanwhile */
    }
    free(w);
    return out;
}

/* Both copies of the environment: the operating system's (child processes) and the UCRT's
 * (python3XX.dll's _wgetenv: PYTHONHOME, PYTHONPATH, ... at Py_InitializeEx). In the UCRT an empty
 * value removes the variable. */
PLAT_API void plat_setenv(const char *name, const char *value)
{
    wchar_t *wn = w_of(name);
    wchar_t *wv = w_of(value);
    if (!wn || (value && !wv)) {
        free(wn);
        free(wv);
        return;
    }
    SetEnvironmentVariableW(wn, wv);
    _wputenv_s(wn, wv ? wv : L"");
    free(wn);
    free(wv);
}

/* fopen for a UTF-8 path (the C runtime's fopen takes the ANSI code page). */
PLAT_MAYBE_UNUSED static FILE *plat_fopen(const char *path, const char *mode)
{
    wchar_t *wp = w_of(path), *wm = w_of(mode);
    FILE *f = wp && wm ? _wfopen(wp, wm) : NULL;
    free(wp);
    free(wm);
    return f;
}

PLAT_API void plat_pin_self(void)
{
    HMODULE h;
    GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_PIN,
                       (LPCWSTR)(void *)&plat_pin_self, &h);
}

PLAT_API void plat_sleep_ms(int ms) { Sleep((DWORD)ms); }

/* The model process (remote.c, docs/export.md "In process and out of process") ------------------------------
 *
 * The channel is an unnamed file mapping, inherited by the model process (its handle on the command line). The
 * futex words of the channel become named auto-reset events, one per word, named after the channel (the host's
 * process id and a counter) and the word's offset: plat_wake sets the word's event, plat_wait waits on it while
 * the word still holds the old value (a wake-up that comes first leaves the event set: none is lost; one left
 * over only makes a wait return early, and every caller waits in a loop).
 *
 * The model process is in a job object with JOB_OBJECT_LIMIT_KILL_ON_JOB_CLOSE, whose only handle is the host's:
 * when the host ends, however it ends (TerminateProcess included), the system closes that handle and ends the
 * model process. It is in a process group of its own, so a Ctrl+C in the host's console is the host's to handle.
 * A thread of this binary waits for it and wakes the host when it ends.
 */
PLAT_API double plat_now(void)
{
    static LARGE_INTEGER f;
    LARGE_INTEGER c;
    if (!f.QuadPart) QueryPerformanceFrequency(&f);
    QueryPerformanceCounter(&c);
    return (double)c.QuadPart / (double)f.QuadPart;
}

static CRITICAL_SECTION plat_cs[3]; /* 0, 1: plat_mutex_lock's; 2: the channels' table */
static INIT_ONCE cs_once = INIT_ONCE_STATIC_INIT;

static BOOL CALLBACK cs_init(PINIT_ONCE once, PVOID param, PVOID *ctx)
{
    (void)once; (void)param; (void)ctx;
    for (int i = 0; i < 3; ++i) InitializeCriticalSection(&plat_cs[i]);
    return TRUE;
}

PLAT_API void plat_mutex_lock(int which)
{
    InitOnceExecuteOnce(&cs_once, cs_init, NULL, NULL);
    EnterCriticalSection(&plat_cs[which]);
}

PLAT_API void plat_mutex_unlock(int which) { LeaveCriticalSection(&plat_cs[which]); }

/* The channels mapped in this process, and the events of their words. */
#define MAX_CHANNELS 64
#define MAX_WORDS 4
typedef struct {
    char *base;
    size_t size;
    char id[64];
    size_t offset[MAX_WORDS];
    HANDLE event[MAX_WORDS];
} WinChannel;
static WinChannel channels[MAX_CHANNELS];

static void channel_add(void *base, size_t size, const char *id)
{
    plat_mutex_lock(2);
    for (int i = 0; i < MAX_CHANNELS; ++i)
        if (!channels[i].base) {
            memset(&channels[i], 0, sizeof channels[i]);
            channels[i].base = base;
            channels[i].size = size;
            snprintf(channels[i].id, sizeof channels[i].id, "%s", id);
            break;
        }
    plat_mutex_unlock(2);
}

static void channel_remove(void *base)
{
    plat_mutex_lock(2);
    for (int i = 0; i < MAX_CHANNELS; ++i)
        if (channels[i].base == base) {
            for (int k = 0; k < MAX_WORDS; ++k)
                if (channels[i].event[k]) CloseHandle(channels[i].event[k]);
            memset(&channels[i], 0, sizeof channels[i]);
        }
    plat_mutex_unlock(2);
}

/* The event of word (created, or opened when the other process created it first), or NULL. */
static HANDLE word_event(volatile unsigned *word)
{
    HANDLE h = NULL;
    plat_mutex_lock(2);
    for (int i = 0; i < MAX_CHANNELS && !h; ++i) {
        WinChannel *c = &channels[i];
        if (!c->base || (char *)word < c->base || (char *)word >= c->base + c->size) continue;
        size_t off = (size_t)((char *)word - c->base);
        int k = 0;
        while (k < MAX_WORDS && c->event[k] && c->offset[k] != off) ++k;
        if (k == MAX_WORDS) break;
        if (!c->event[k]) {
            wchar_t name[128];
            swprintf(name, 128, L"Local\\rendezvous-fmu-%hs-%zu", c->id, off);
            c->event[k] = CreateEventW(NULL, FALSE, FALSE, name);
            c->offset[k] = off;
        }
        h = c->event[k];
    }
    plat_mutex_unlock(2);
    return h;
}

PLAT_API void plat_wake(volatile unsigned *word)
{
    HANDLE h = word_event(word);
    if (h) SetEvent(h);
}

PLAT_API void plat_wait(volatile unsigned *word, unsigned old, int ms)
{
    HANDLE h = word_event(word);
    if (__atomic_load_n(word, __ATOMIC_SEQ_CST) != old) return;
    if (h)
        WaitForSingleObject(h, (DWORD)ms);
    else
        Sleep(1);
}

PLAT_API char *plat_self_path(void)
{
    HMODULE h = NULL;
    if (!GetModuleHandleExW(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCWSTR)(void *)&plat_self_path, &h))
        return NULL;
    wchar_t buf[4096];
    DWORD n = GetModuleFileNameW(h, buf, 4096);
    if (n == 0 || n >= 4096) return NULL;
    return u8_of(buf);
}

struct plat_proc {
    HANDLE process, job, map, waiter;
    DWORD pid;
    int ended;
    void *mem;
    size_t size;
    volatile unsigned *wake; /* woken when the process ends */
    char why[512];
    CRITICAL_SECTION cs;
};

/* How a process with this exit code ended. */
static void describe_exit(DWORD code, char *why, size_t n)
{
    const char *what = code == 0xC0000005u ? "an access violation" : code == 0xC00000FDu ? "a stack overflow"
                       : code == 0xC0000409u ? "a failed security check (abort)" : code == 0xC000001Du
                       ? "an illegal instruction" : code == 0xC0000094u ? "an integer division by zero" : NULL;
    if (what)
        snprintf(why, n, "crashed with %s (exception 0x%08lX)", what, (unsigned long)code);
    else if (code == 137)
        snprintf(why, n, "was terminated (exit code 137)");
    else
        snprintf(why, n, "exited with status %lu", (unsigned long)code);
}

static DWORD WINAPI proc_waiter(LPVOID arg)
{
    plat_proc *p = arg;
    WaitForSingleObject(p->process, INFINITE);
    DWORD code = 0;
    GetExitCodeProcess(p->process, &code);
    EnterCriticalSection(&p->cs);
    describe_exit(code, p->why, sizeof p->why);
    p->ended = 1;
    LeaveCriticalSection(&p->cs);
    __atomic_store_n(p->wake, *p->wake + 1000, __ATOMIC_SEQ_CST); /* any value the host does not wait for */
    plat_wake(p->wake);
    return 0;
}

/* An inheritable duplicate of this process's standard handle std, or NULL. */
static HANDLE inheritable_std(DWORD std)
{
    HANDLE h = GetStdHandle(std), d = NULL;
    if (!h || h == INVALID_HANDLE_VALUE) return NULL;
    if (!DuplicateHandle(GetCurrentProcess(), h, GetCurrentProcess(), &d, 0, TRUE, DUPLICATE_SAME_ACCESS)) return NULL;
    return d;
}

PLAT_API plat_proc *plat_proc_start(const char *exe, size_t size, const void *header, size_t header_len,
                                    void **mem, size_t wake_offset, char *err, size_t errlen)
{
    static volatile LONG counter = 0;
    plat_proc *p = calloc(1, sizeof *p);
    wchar_t *wexe = w_of(exe);
    if (!p || !wexe) {
        free(p);
        free(wexe);
        snprintf(err, errlen, "out of memory");
        return NULL;
    }
    plat_pin_self(); /* the thread that waits for the process runs this library's code: never unload it */
    InitializeCriticalSection(&p->cs);
    p->size = size;
    SECURITY_ATTRIBUTES sa = {sizeof sa, NULL, TRUE};
    p->map = CreateFileMappingW(INVALID_HANDLE_VALUE, &sa, PAGE_READWRITE, (DWORD)((unsigned long long)size >> 32),
                                (DWORD)(size & 0xFFFFFFFFu), NULL);
    p->mem = p->map ? MapViewOfFile(p->map, FILE_MAP_ALL_ACCESS, 0, 0, size) : NULL;
    if (!p->mem) {
        win_error(err, errlen, "cannot create the shared memory: ", GetLastError());
        goto fail;
    }
    memcpy(p->mem, header, header_len); /* before the process starts: it checks the header */
    p->wake = (volatile unsigned *)((char *)p->mem + wake_offset);
    char id[64];
    snprintf(id, sizeof id, "%lu-%ld", (unsigned long)GetCurrentProcessId(), (long)InterlockedIncrement(&counter));
    channel_add(p->mem, size, id);

    p->job = CreateJobObjectW(NULL, NULL);
    JOBOBJECT_EXTENDED_LIMIT_INFORMATION li;
    memset(&li, 0, sizeof li);
    li.BasicLimitInformation.LimitFlags = JOB_OBJECT_LIMIT_KILL_ON_JOB_CLOSE;
    if (!p->job || !SetInformationJobObject(p->job, JobObjectExtendedLimitInformation, &li, sizeof li)) {
        win_error(err, errlen, "cannot create the job object that ends the model process with this one: ",
                  GetLastError());
        goto fail;
    }

    /* "<exe>" --model-process <mapping>:<size>:<id>:<this process's id> */
    size_t cl = wcslen(wexe) * 2 + 200;
    wchar_t *cmd = malloc(cl * sizeof *cmd);
    if (!cmd) {
        snprintf(err, errlen, "out of memory");
        goto fail;
    }
    wchar_t *o = append_quoted(cmd, wexe);
    swprintf(o, cl - (size_t)(o - cmd), L" --model-process %llu:%llu:%hs:%lu", (unsigned long long)(ULONG_PTR)p->map,
             (unsigned long long)size, id, (unsigned long)GetCurrentProcessId());

    HANDLE inherit[3] = {p->map, inheritable_std(STD_OUTPUT_HANDLE), inheritable_std(STD_ERROR_HANDLE)};
    DWORD ninherit = 1;
    if (inherit[1]) inherit[ninherit++] = inherit[1];
    if (inherit[2]) inherit[ninherit++] = inherit[2];
    SIZE_T asz = 0;
    InitializeProcThreadAttributeList(NULL, 1, 0, &asz);
    LPPROC_THREAD_ATTRIBUTE_LIST attrs = malloc(asz);
    STARTUPINFOEXW si;
    memset(&si, 0, sizeof si);
    si.StartupInfo.cb = sizeof si;
    si.StartupInfo.dwFlags = STARTF_USESTDHANDLES;
    si.StartupInfo.hStdInput = NULL;
    si.StartupInfo.hStdOutput = inherit[1];
    si.StartupInfo.hStdError = inherit[2];
    PROCESS_INFORMATION pi;
    memset(&pi, 0, sizeof pi);
    BOOL ok = attrs && InitializeProcThreadAttributeList(attrs, 1, 0, &asz) &&
              UpdateProcThreadAttribute(attrs, 0, PROC_THREAD_ATTRIBUTE_HANDLE_LIST, inherit, ninherit * sizeof(HANDLE),
                                        NULL, NULL);
    si.lpAttributeList = attrs;
    DWORD flags = EXTENDED_STARTUPINFO_PRESENT | CREATE_SUSPENDED | CREATE_NEW_PROCESS_GROUP | CREATE_NO_WINDOW |
                  CREATE_UNICODE_ENVIRONMENT;
    DWORD e = 0;
    if (ok && !CreateProcessW(wexe, cmd, NULL, NULL, TRUE, flags, NULL, NULL, &si.StartupInfo, &pi)) e = GetLastError();
    if (!ok && !e) e = GetLastError();
    if (attrs) {
        DeleteProcThreadAttributeList(attrs);
        free(attrs);
    }
    for (DWORD i = 1; i < ninherit; ++i) CloseHandle(inherit[i]);
    free(cmd);
    if (e) {
        char what[600];
        snprintf(what, sizeof what, "cannot run %s: ", exe);
        win_error(err, errlen, what, e);
        goto fail;
    }
    if (!AssignProcessToJobObject(p->job, pi.hProcess)) {
        win_error(err, errlen, "cannot put the model process in the job object that ends it with this process: ",
                  GetLastError());
        TerminateProcess(pi.hProcess, 137);
        CloseHandle(pi.hThread);
        CloseHandle(pi.hProcess);
        goto fail;
    }
    ResumeThread(pi.hThread);
    CloseHandle(pi.hThread);
    p->process = pi.hProcess;
    p->pid = pi.dwProcessId;
    p->waiter = CreateThread(NULL, 0, proc_waiter, p, 0, NULL);
    if (!p->waiter) {
        win_error(err, errlen, "cannot start a thread: ", GetLastError());
        TerminateProcess(p->process, 137);
        WaitForSingleObject(p->process, 5000);
        CloseHandle(p->process);
        p->process = NULL;
        goto fail;
    }
    *mem = p->mem;
    free(wexe);
    return p;
fail:
    if (p->mem) {
        channel_remove(p->mem);
        UnmapViewOfFile(p->mem);
    }
    if (p->map) CloseHandle(p->map);
    if (p->job) CloseHandle(p->job);
    DeleteCriticalSection(&p->cs);
    free(p);
    free(wexe);
    return NULL;
}

PLAT_API int plat_proc_pid(plat_proc *p) { return p ? (int)p->pid : 0; }

PLAT_API int plat_proc_ended(plat_proc *p, char *why, size_t n)
{
    EnterCriticalSection(&p->cs);
    int ended = p->ended;
    if (ended && why) snprintf(why, n, "%s", p->why);
    LeaveCriticalSection(&p->cs);
    return ended;
}

PLAT_API void plat_proc_kill(plat_proc *p)
{
    EnterCriticalSection(&p->cs);
    if (!p->ended && p->process) TerminateProcess(p->process, 137);
    LeaveCriticalSection(&p->cs);
}

PLAT_API void plat_proc_close(plat_proc *p, int ms)
{
    if (WaitForSingleObject(p->process, (DWORD)ms) != WAIT_OBJECT_0) TerminateProcess(p->process, 137);
    WaitForSingleObject(p->waiter, INFINITE);
    CloseHandle(p->waiter);
    CloseHandle(p->process);
    CloseHandle(p->job);
    channel_remove(p->mem);
    UnmapViewOfFile(p->mem);
    CloseHandle(p->map);
    DeleteCriticalSection(&p->cs);
    free(p);
}

static DWORD model_parent = 0;

/* In the model process: the channel its command line names ("<mapping>:<size>:<id>:<parent>"). */
PLAT_API void *plat_channel_open(const char *arg, size_t *size, char *err, size_t errlen)
{
    unsigned long long handle = 0, sz = 0;
    unsigned long parent = 0;
    char id[64] = "";
    if (sscanf(arg, "%llu:%llu:%63[^:]:%lu", &handle, &sz, id, &parent) != 4 || !sz) {
        snprintf(err, errlen, "%s does not name a channel", arg);
        return NULL;
    }
    void *mem = MapViewOfFile((HANDLE)(ULONG_PTR)handle, FILE_MAP_ALL_ACCESS, 0, 0, (SIZE_T)sz);
    if (!mem) {
        win_error(err, errlen, "cannot map the channel: ", GetLastError());
        return NULL;
    }
    CloseHandle((HANDLE)(ULONG_PTR)handle);
    channel_add(mem, (size_t)sz, id);
    model_parent = (DWORD)parent;
    *size = (size_t)sz;
    return mem;
}

/* The model process: the process that started it is gone (a backstop to the job object). */
PLAT_API int plat_parent_gone(int parent)
{
    static HANDLE h = NULL;
    static int opened = 0;
    DWORD pid = parent ? (DWORD)parent : model_parent;
    if (!pid) return 0;
    if (!opened) {
        opened = 1;
        h = OpenProcess(SYNCHRONIZE, FALSE, pid);
        if (!h) return GetLastError() == ERROR_INVALID_PARAMETER; /* no such process: it is gone already */
    }
    return h && WaitForSingleObject(h, 0) == WAIT_OBJECT_0;
}

PLAT_API void plat_yield(void) { SwitchToThread(); }
