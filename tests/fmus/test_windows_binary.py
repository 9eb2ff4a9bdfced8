"""The FMUs' Windows binary, binaries/win64/<model>.dll: this project's own, cross-compiled with zig.

Nothing here can run Windows: these tests read the DLL as a file (``pefile``) and check what can be
checked without loading it: that it is a 64-bit x86-64 DLL, that it exports every FMI 2.0 function
(the same set as the Linux binary), that it depends on nothing but DLLs every Windows 10 or newer
has (KERNEL32 and the Universal CRT: no Python, no MinGW runtime), that its C runtime is the one
CPython uses (so the PYTHONHOME the binary sets is the one python3XX.dll reads), that it is the DLL
``windows_binary()`` compiles from fmus/native/ (not pythonfmu's), and that it is deterministic and
free of build-machine paths. Whether it works on Windows is for a Windows machine to show.
"""

import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import pytest

from fmus import build
from fmus.build import FMUS, ROOT, windows_binary

pefile = pytest.importorskip("pefile")

NAMES = list(FMUS)
#: DLLs of every Windows 10 or newer (the api-ms-win-crt-* sets are ucrtbase.dll's).
SYSTEM_DLLS = {"kernel32.dll", "ucrtbase.dll"}


def fmi2_header_functions() -> set:
    """Every function fmi2Functions.h (the FMI 2.0 standard header, from fmpy) declares."""
    import fmpy

    text = (Path(fmpy.__file__).resolve().parent / "c-code" / "fmi2Functions.h").read_text()
    names = set(re.findall(r"FMI2_Export\s+fmi2\w+TYPE\s+(fmi2\w+)\s*;", text))
    assert len(names) >= 40, names  # the header was parsed
    return names


def fmi3_header_functions() -> set:
    """Every function fmi3Functions.h (the FMI 3.0 standard header, from fmpy) declares."""
    import fmpy

    text = (Path(fmpy.__file__).resolve().parent / "c-code" / "fmi3Functions.h").read_text()
    names = set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+)\s*;", text))
    assert len(names) >= 70, names  # the header was parsed
    return names


def archive_member(fmu_dir, name, suffix):
    with zipfile.ZipFile(fmu_dir / f"{name}.fmu") as z:
        return z.read(f"binaries/{suffix.format(name=name)}")


def dll(fmu_dir, name) -> bytes:
    return archive_member(fmu_dir, name, "win64/{name}.dll")


def pe(data: bytes):
    return pefile.PE(data=data)


def exports(p) -> set:
    return {s.name.decode() for s in p.DIRECTORY_ENTRY_EXPORT.symbols if s.name}


def imports(p) -> dict:
    return {e.dll.decode().lower(): {i.name.decode() for i in e.imports if i.name}
            for e in getattr(p, "DIRECTORY_ENTRY_IMPORT", [])}


@pytest.mark.parametrize("name", NAMES)
def test_is_ours_not_pythonfmus(fmu_dir, name):
    assert dll(fmu_dir, name) == windows_binary()
    for other in (Path(build._PYTHONFMU) / "resources" / "binaries" / "win64").glob("*.dll"):
        assert dll(fmu_dir, name) != other.read_bytes()


def test_is_a_64_bit_x86_64_dll(fmu_dir):
    p = pe(dll(fmu_dir, NAMES[0]))
    assert p.FILE_HEADER.Machine == pefile.MACHINE_TYPE["IMAGE_FILE_MACHINE_AMD64"]
    assert p.OPTIONAL_HEADER.Magic == pefile.OPTIONAL_HEADER_MAGIC_PE_PLUS  # PE32+
    assert p.is_dll()
    flags = p.OPTIONAL_HEADER.DllCharacteristics
    for f in ("DYNAMIC_BASE", "NX_COMPAT", "HIGH_ENTROPY_VA"):  # ASLR and DEP, as Windows expects
        assert flags & pefile.DLL_CHARACTERISTICS[f"IMAGE_DLLCHARACTERISTICS_{f}"], f


def test_exports_every_fmi2_and_fmi3_function_and_nothing_else(fmu_dir):
    # the co-simulation, common and FMU-state functions (canGetAndSetFMUstate and
    # canSerializeFMUstate are true), and the Model-Exchange ones as stubs: some loaders bind all;
    # the same binary is the FMI 3.0 FMUs' (fmi3_python.c), with the whole FMI 3.0 API
    got = exports(pe(dll(fmu_dir, NAMES[0])))
    # and the one function by which the FMUs of one build find each other's model process (remote.c, Shared)
    assert got == fmi2_header_functions() | fmi3_header_functions() | {"rendezvous_fmu_shared_v1"}
    md = zipfile.ZipFile(fmu_dir / f"{NAMES[0]}.fmu").read("modelDescription.xml").decode()
    assert 'canGetAndSetFMUstate="true"' in md and 'canSerializeFMUstate="true"' in md
    for fn in ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
               "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate", "fmi2DoStep", "fmi2Instantiate"):
        assert fn in got


@pytest.mark.skipif(not shutil.which("nm"), reason="needs nm (binutils) to read the Linux binary")
def test_exports_the_same_functions_as_the_linux_binary(fmu_dir, tmp_path):
    so = tmp_path / "model.so"
    so.write_bytes(archive_member(fmu_dir, NAMES[0], "linux64/{name}.so"))
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    linux = {line.split()[-1] for line in out.splitlines()
             if line.split() and line.split()[-1].startswith(("fmi", "rendezvous_"))}
    assert exports(pe(dll(fmu_dir, NAMES[0]))) == linux


def test_the_model_process_is_a_64_bit_console_program_on_system_dlls_alone(fmu_dir):
    """binaries/win64/rendezvous-model-process.exe (out of process on Windows): an x86-64 executable, not a DLL,
    importing nothing but KERNEL32 and the Universal CRT."""
    data = archive_member(fmu_dir, NAMES[0], "win64/" + build.MODEL_PROCESS + ".exe")
    p = pe(data)
    assert p.FILE_HEADER.Machine == 0x8664 and not p.FILE_HEADER.Characteristics & 0x2000  # IMAGE_FILE_DLL
    assert p.OPTIONAL_HEADER.Subsystem == 3  # IMAGE_SUBSYSTEM_WINDOWS_CUI
    deps = imports(p)
    assert not {d for d in deps if d not in SYSTEM_DLLS and not d.startswith("api-ms-win-crt-")}, deps
    assert "MapViewOfFile" in deps["kernel32.dll"] and "WaitForSingleObject" in deps["kernel32.dll"]
    assert "AssignProcessToJobObject" in imports(pe(dll(fmu_dir, NAMES[0])))["kernel32.dll"]  # the host's side


def test_imports_only_system_dlls(fmu_dir):
    deps = imports(pe(dll(fmu_dir, NAMES[0])))
    foreign = {d for d in deps if d not in SYSTEM_DLLS and not d.startswith("api-ms-win-crt-")}
    # no python3XX.dll (Python is found at run time), no libgcc_s / libwinpthread / MinGW runtime,
    # no vcruntime140.dll (not on every machine), no psapi.dll (K32EnumProcessModules is kernel32's)
    assert not foreign, foreign
    assert "K32EnumProcessModules" in deps["kernel32.dll"]
    assert "LoadLibraryExW" in deps["kernel32.dll"] and "CreateProcessW" in deps["kernel32.dll"]


def test_uses_cpythons_c_runtime(fmu_dir):
    """The Universal CRT, as python3XX.dll: not msvcrt.dll, whose environment Python never reads.

    The binary sets PYTHONHOME with _wputenv_s before Py_InitializeEx, and python3XX.dll reads it
    with _wgetenv from the UCRT's copy of the environment, which one process shares.
    """
    deps = imports(pe(dll(fmu_dir, NAMES[0])))
    assert "msvcrt.dll" not in deps
    env = {fn for d, fns in deps.items() if d.startswith("api-ms-win-crt-environment") or d == "ucrtbase.dll"
           for fn in fns}
    assert "_wputenv_s" in env
    assert "SetEnvironmentVariableW" in deps["kernel32.dll"]


def test_is_deterministic_and_has_no_build_machine_path(monkeypatch):
    first = windows_binary()
    monkeypatch.setattr(build, "_native_cache", {})  # compile again, in another temporary folder
    assert windows_binary() == first
    p = pe(first)
    assert not hasattr(p, "DIRECTORY_ENTRY_DEBUG") or all(
        d.struct.Type == pefile.DEBUG_TYPE["IMAGE_DEBUG_TYPE_REPRO"] for d in p.DIRECTORY_ENTRY_DEBUG)  # no PDB path
    for path in {str(ROOT), str(Path.home()), tempfile.gettempdir(), "rdv_win64_"}:
        if len(path) > 1:
            assert path.encode() not in first, path
            assert path.encode("utf-16-le") not in first, path


# ---------------------------------------------------------------------------------------------------
# Optional: the DLL under wine (skipped without it; Debian: apt-get install wine64, whose program is
# /usr/lib/wine/wine64). Wine is not Windows, but its loader, CreateProcessW, pipes and ucrtbase.dll
# run the platform layer for real. A host (HOST_C), a fake python.exe (FAKE_PYTHON_C: answers the
# probe as FAKE_MODE says) and a fake python312.dll (FAKE_LIB_C: the C API functions the binary
# looks up, printing what they are given) are cross-compiled with zig; no real Python runs.

def _find_wine():
    for name in ("wine64", "wine"):
        if shutil.which(name):
            return shutil.which(name)
    for p in ("/usr/lib/wine/wine64", "/usr/lib/wine/wine"):
        if os.access(p, os.X_OK):
            return p
    return None


WINE = _find_wine()
needs_wine = pytest.mark.skipif(WINE is None, reason="needs wine (Debian: apt-get install wine64)")

HOST_C = r"""
#include <windows.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi2Functions.h"
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat,
                   fmi2String msg, ...)
{
    (void)env;
    printf("LOG [%s] status=%d %s: %s\n", name, (int)st, cat, msg);
}
int main(int argc, char **argv)
{
    if (argc < 3) return 2;
    if (argc > 3) printf("preloaded=%d\n", LoadLibraryA(argv[3]) != NULL);
    HMODULE h = LoadLibraryA(argv[1]);
    if (!h) { printf("LoadLibrary failed: %lu\n", GetLastError()); return 1; }
    fmi2GetVersionTYPE *ver = (fmi2GetVersionTYPE *)(void *)GetProcAddress(h, "fmi2GetVersion");
    fmi2GetTypesPlatformTYPE *tp = (fmi2GetTypesPlatformTYPE *)(void *)GetProcAddress(h, "fmi2GetTypesPlatform");
    fmi2InstantiateTYPE *inst = (fmi2InstantiateTYPE *)(void *)GetProcAddress(h, "fmi2Instantiate");
    printf("version=%s types=%s\n", ver(), tp());
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = inst("inst1", fmi2CoSimulation, getenv("FMU_GUID"), argv[2], &cb, fmi2False, fmi2True);
    printf("instance=%s\n", c ? "created" : "NULL");
    char *e = getenv("PYTHONHOME");
    printf("host PYTHONHOME after=%s\n", e ? e : "(unset)");
    fflush(stdout);
    return 0;
}
"""

FAKE_PYTHON_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <windows.h>
int wmain(int argc, wchar_t **argv)
{
    const char *mode = getenv("FAKE_MODE");
    char arg[2048] = "";
    if (argc > 1) WideCharToMultiByte(CP_UTF8, 0, argv[1], -1, arg, sizeof arg, NULL, NULL);
    fprintf(stderr, "stderr: discarded\n");
    if (!mode || !strcmp(mode, "refuse")) { printf("refused=fake python, argc=%d, arg=[%s]\n", argc, arg); return 0; }
    if (!strcmp(mode, "exit3")) return 3;
    printf("ok=1\nlibpython=%s\nhome=C:\\fake home\\\xc3\xa9t\xc3\xa9\nversion=3.12\nnumpy=2.0\nscipy=1.14\n"
           "path=C:\\p1\npath=C:\\p2\n", getenv("FAKE_LIB"));
    return 0;
}
"""

FAKE_LIB_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>
#include <windows.h>
#define X __declspec(dllexport)
typedef long long ssize;
static int inited = 0;
static char dummy[64];
static void say(const char *what, const wchar_t *name)
{
    const wchar_t *v = _wgetenv(name);
    char u[1024] = "(unset)";
    if (v) WideCharToMultiByte(CP_UTF8, 0, v, -1, u, sizeof u, NULL, NULL);
    printf("FAKEPY %s %ls=%s\n", what, name, u);
}
X int Py_IsInitialized(void) { return inited; }
X void Py_InitializeEx(int s)
{
    (void)s;
    inited = 1;
    say("init", L"PYTHONHOME");
    say("init", L"OPENBLAS_NUM_THREADS");
    printf("FAKEPY init pid=%lu\n", (unsigned long)GetCurrentProcessId());
    fflush(stdout);
    if (getenv("FAKE_SLEEP")) Sleep((DWORD)atoi(getenv("FAKE_SLEEP")) * 1000); /* a model process that stays */
}
X void *PyEval_SaveThread(void) { return dummy; }
X int PyGILState_Ensure(void) { return 1; }
X void PyGILState_Release(int s) { (void)s; }
X void *PyImport_ImportModule(const char *m) { printf("FAKEPY import %s\n", m); fflush(stdout); return NULL; }
X void *PyObject_GetAttrString(void *o, const char *n) { (void)o; (void)n; return NULL; }
X void *PyObject_Call(void *a, void *b, void *c) { (void)a; (void)b; (void)c; return NULL; }
X void *PyObject_CallMethod(void *o, const char *n, const char *f, ...) { (void)o; (void)n; (void)f; return NULL; }
X void *Py_BuildValue(const char *f, ...) { (void)f; return dummy; }
X void *PyTuple_New(ssize n) { (void)n; return dummy; }
X void *PyTuple_GetItem(void *t, ssize i) { (void)t; (void)i; return dummy; }
X int PyTuple_SetItem(void *t, ssize i, void *o) { (void)t; (void)i; (void)o; return 0; }
X void *PyObject_CallMethodObjArgs(void *o, void *n, ...) { (void)o; (void)n; return NULL; }
X void *PyUnicode_InternFromString(const char *s) { (void)s; return dummy; }
X ssize PyTuple_Size(void *t) { (void)t; return 0; }
X void *PyList_New(ssize n) { (void)n; return dummy; }
X int PyList_SetItem(void *l, ssize i, void *o) { (void)l; (void)i; (void)o; return 0; }
X void *PyList_GetItem(void *l, ssize i) { (void)l; (void)i; return dummy; }
X ssize PyList_Size(void *l) { (void)l; return 0; }
X int PyList_Insert(void *l, ssize i, void *o) { (void)l; (void)i; printf("FAKEPY sys.path.insert %s\n", (char *)o); return 0; }
X int PyList_Append(void *l, void *o) { (void)l; printf("FAKEPY sys.path.append %s\n", (char *)o); fflush(stdout); return 0; }
X int PyList_SetSlice(void *l, ssize a, ssize b, void *v) { (void)l; (void)a; (void)b; (void)v; return 0; }
X void *PyLong_FromUnsignedLong(unsigned long v) { (void)v; return dummy; }
X void *PyLong_FromLong(long v) { (void)v; return dummy; }
X long PyLong_AsLong(void *o) { (void)o; return 0; }
X void *PyFloat_FromDouble(double d) { (void)d; return dummy; }
X double PyFloat_AsDouble(void *o) { (void)o; return 0; }
X void *PyBool_FromLong(long v) { (void)v; return dummy; }
X int PyObject_IsTrue(void *o) { (void)o; return 0; }
X void *PyUnicode_FromString(const char *s) { return _strdup(s); } /* leaked: a test */
X const char *PyUnicode_AsUTF8(void *o) { (void)o; return ""; }
X void *PyBytes_FromStringAndSize(const char *s, ssize n) { (void)s; (void)n; return dummy; }
X char *PyBytes_AsString(void *o) { (void)o; return dummy; }
X ssize PyBytes_Size(void *o) { (void)o; return 0; }
X void *PySys_GetObject(const char *n) { (void)n; return dummy; }
X int PySys_SetObject(const char *n, void *o) { (void)n; (void)o; return 0; }
X void *PyErr_Occurred(void) { return NULL; }
X void PyErr_Print(void) { printf("FAKEPY PyErr_Print\n"); }
X void PyErr_Clear(void) {}
X int PyErr_ExceptionMatches(void *e) { (void)e; return 0; }
X void *PyExc_KeyboardInterrupt = 0;
X void *PyExc_SystemExit = 0;
X void Py_IncRef(void *o) { (void)o; }
X void Py_DecRef(void *o) { (void)o; }
"""


def win_path(p) -> str:
    return "Z:" + str(Path(p).resolve()).replace("/", "\\")


def file_uri(p) -> str:
    from urllib.parse import quote

    return "file:///Z:" + quote(str(Path(p).resolve()))


@pytest.fixture(scope="module")
def wine_box(fmu_dir, tmp_path_factory):
    """(folder, environment): the host and fakes compiled, a wine prefix, an FMU unpacked (its name has a space)."""
    import fmpy

    d = tmp_path_factory.mktemp("wine")
    headers = Path(fmpy.__file__).resolve().parent / "c-code"
    for h in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
        shutil.copy(headers / h, d / h)
    cc = build.zig_cc("x86_64-windows-gnu")
    for src, out, extra in ((HOST_C, "host.exe", []), (FAKE_PYTHON_C, "python.exe", ["-municode"]),
                            (FAKE_LIB_C, "python312.dll", ["-shared"])):
        (d / "src.c").write_text(src)
        subprocess.run(cc + extra + ["-I", ".", "src.c", "-o", out], cwd=d, check=True, capture_output=True)
    fmu = d / "an fmu"
    with zipfile.ZipFile(fmu_dir / f"{NAMES[0]}.fmu") as z:
        z.extractall(fmu)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("RENDEZVOUS_", "PYTHON", "WINE"))}
    env.update(WINEPREFIX=str(d / "prefix"), WINEDEBUG="-all", WINEDLLOVERRIDES="mscoree,mshtml=", WINEPATH="")
    subprocess.run([WINE, "wineboot", "-i"], env=env, capture_output=True, timeout=600)
    return d, env, fmu


def run_host(box, preload=None, **extra) -> str:
    d, env, fmu = box
    args = [WINE, str(d / "host.exe"), win_path(fmu / "binaries" / "win64" / f"{NAMES[0]}.dll"),
            file_uri(fmu / "resources")] + ([win_path(preload)] if preload else [])
    guid = re.search(r' guid="([^"]+)"', (fmu / "modelDescription.xml").read_text()).group(1)  # as a host reads it
    r = subprocess.run(args, env={**env, "FMU_GUID": guid, **extra}, capture_output=True, timeout=300)
    return r.stdout.decode("utf-8", "replace").replace("\r\n", "\n")


@needs_wine
def test_wine_no_python_is_an_error_with_every_candidate(wine_box):
    out = run_host(wine_box)
    assert "version=2.0 types=default" in out
    assert "no usable Python for this FMU" in out and "RENDEZVOUS_FMU_PYTHON: not set" in out
    assert "no python3.dll or python3XX.dll in the PATH folders" in out
    assert "instance=NULL" in out


@needs_wine
def test_wine_runs_the_probe_with_its_path_quoted(wine_box):
    d, _, fmu = wine_box
    out = run_host(wine_box, RENDEZVOUS_FMU_PYTHON=win_path(d / "python.exe"), FAKE_MODE="refuse")
    m = re.search(r"fake python, argc=2, arg=\[(.*?)\]", out)
    assert m, out  # one argument, though the path has a space
    assert m.group(1).startswith("Z:" + str((fmu / "resources").resolve()) + "\\"), m.group(1)
    out = run_host(wine_box, RENDEZVOUS_FMU_PYTHON=win_path(d), FAKE_MODE="exit3")  # a folder: its python.exe
    assert "failed to run the probe (exit status 3" in out, out


@needs_wine
def test_wine_python_library_sees_the_home_the_binary_sets(wine_box):
    """PYTHONHOME (UTF-8 'été' from the probe) reaches the library's _wgetenv: one UCRT environment."""
    d, _, fmu = wine_box
    module = (fmu / "resources" / "slavemodule.txt").read_text().strip()
    out = run_host(wine_box, RENDEZVOUS_FMU_PYTHON=win_path(d / "python.exe"), FAKE_MODE="ok",
                   FAKE_LIB=win_path(d / "python312.dll"))
    assert "FAKEPY init PYTHONHOME=C:\\fake home\\\u00e9t\u00e9" in out, out
    assert "FAKEPY init OPENBLAS_NUM_THREADS=1" in out
    assert "FAKEPY sys.path.append C:\\p1" in out and "FAKEPY sys.path.append C:\\p2" in out
    assert f"FAKEPY import {module}" in out
    assert "could not create" in out and "instance=NULL" in out
    assert "host PYTHONHOME after=(unset)" in out  # restored after initialisation


@needs_wine
def test_wine_a_preloaded_python_library_nobody_started_is_started_with_the_probed_home(wine_box):
    """A host that has a python3XX.dll loaded but not initialised (not a Python host): started bare it would
    find neither its standard library nor numpy, so the binary finds an interpreter as in any host, and starts
    the library the probe names (the one loaded) with the probe's home."""
    d, _, _ = wine_box
    out = run_host(wine_box, preload=d / "python312.dll")
    assert "preloaded=1" in out
    assert "no usable Python for this FMU" in out and "instance=NULL" in out, out  # nothing found: not used bare
    out = run_host(wine_box, preload=d / "python312.dll", RENDEZVOUS_FMU_PYTHON=win_path(d / "python.exe"),
                   FAKE_MODE="ok", FAKE_LIB=win_path(d / "python312.dll"))
    assert "preloaded=1" in out and "FAKEPY import" in out, out
    assert "FAKEPY init PYTHONHOME=C:\\fake home\\\u00e9t\u00e9" in out, out


@needs_wine
def test_wine_resources_in_a_folder_with_a_non_ascii_name(wine_box):
    d, env, fmu = wine_box
    other = d / "fmu \u00e9t\u00e9"
    if not other.exists():
        shutil.copytree(fmu, other)
    out = run_host((d, env, other), RENDEZVOUS_FMU_PYTHON=win_path(d / "python.exe"), FAKE_MODE="ok",
                   FAKE_LIB=win_path(d / "python312.dll"))
    assert "FAKEPY import" in out and "slaveclass.txt missing" not in out, out


# -- out of process on Windows: the model process, its channel and its job object (under wine) ----------------
@needs_wine
def test_wine_out_of_process_the_model_process_runs_the_python_and_answers(wine_box):
    """RENDEZVOUS_FMU_ISOLATE=1: the binary starts binaries/win64/rendezvous-model-process.exe, which finds the
    (fake) Python by the search order and tries to create the slave there; its answer, the failure with the
    reason, comes back over the channel (file mapping, named events) into the host's logger. The host's own
    process never starts a Python."""
    d, _, fmu = wine_box
    module = (fmu / "resources" / "slavemodule.txt").read_text().strip()
    out = run_host(wine_box, RENDEZVOUS_FMU_ISOLATE="1", RENDEZVOUS_FMU_PYTHON=win_path(d / "python.exe"),
                   FAKE_MODE="ok", FAKE_LIB=win_path(d / "python312.dll"))
    assert f"FAKEPY import {module}" in out, out  # in the model process: its output is the host's
    log = [ln for ln in out.splitlines() if ln.startswith("LOG ")]
    assert any("in the model process" in ln and "rendezvous-model-process.exe" in ln and "could not create" in ln
               for ln in log), out
    assert "instance=NULL" in out and "host PYTHONHOME after=(unset)" in out
    pids = re.findall(r"FAKEPY init pid=(\d+)", out)
    assert len(pids) == 1, out


def _wine_processes(name) -> list[int]:
    """The Unix pids of the wine processes running a program called name."""
    out = []
    for e in os.listdir("/proc"):
        if e.isdigit():
            try:
                cmd = open(f"/proc/{e}/cmdline", "rb").read().decode("utf-8", "replace")
            except OSError:
                continue
            if name in cmd:
                out.append(int(e))
    return out


@needs_wine
def test_wine_the_model_process_ends_with_the_host_killed(wine_box):
    """The job object (JOB_OBJECT_LIMIT_KILL_ON_JOB_CLOSE): the host killed while the model process is busy
    (the fake Python sleeps in its initialisation) leaves no model process."""
    import time

    d, env, fmu = wine_box
    args = [WINE, str(d / "host.exe"), win_path(fmu / "binaries" / "win64" / f"{NAMES[0]}.dll"),
            file_uri(fmu / "resources")]
    guid = re.search(r' guid="([^"]+)"', (fmu / "modelDescription.xml").read_text()).group(1)
    before = set(_wine_processes("rendezvous-model-process.exe"))
    p = subprocess.Popen(args, env={**env, "FMU_GUID": guid, "RENDEZVOUS_FMU_ISOLATE": "1",
                                    "RENDEZVOUS_FMU_PYTHON": win_path(d / "python.exe"), "FAKE_MODE": "ok",
                                    "FAKE_LIB": win_path(d / "python312.dll"), "FAKE_SLEEP": "120"},
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        deadline, model = time.monotonic() + 120, []
        while time.monotonic() < deadline and not model:
            model = sorted(set(_wine_processes("rendezvous-model-process.exe")) - before)
            time.sleep(0.2)
        assert model, "the model process never started"
        time.sleep(2.0)  # it is in the fake Python's initialisation now
        hosts = [q for q in _wine_processes("host.exe") if q not in model]
        assert hosts, "the host is not found"
        for q in hosts:
            os.kill(q, 9)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and set(model) & set(_wine_processes("rendezvous-model-process.exe")):
            time.sleep(0.2)
        left = set(model) & set(_wine_processes("rendezvous-model-process.exe"))
        assert not left, f"the model process {sorted(left)} outlived the host"
    finally:
        p.kill()
        p.wait(timeout=30)

