"""The relocatable Python runtime of standalone FMUs (fmus/standalone.py), without the FMU binary.

The runtime is extracted into a temporary folder and run, isolated from the
build environment, by the build interpreter's executable with
``PYTHONHOME`` pointing into it (and ``LD_LIBRARY_PATH`` to its lib folder,
so that the *carried* libpython is the one loaded), and by a small C host
that loads the carried libpython the way the FMU binary does.
"""

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import textwrap
from pathlib import Path

import numpy as np
import pytest
import pythonfmu
import scipy

from fmus import standalone as sa

ROOT = Path(__file__).resolve().parents[2]
FMU_SCRIPTS = ["__init__.py", "slave.py"]  # what the trace imports of fmus/ (the FMU scripts are generated)
BUILD_PATHS = sorted({sys.prefix, sys.base_prefix, os.path.realpath(sys.prefix), os.path.realpath(sys.base_prefix),
                      str(ROOT)}, key=len, reverse=True)


@pytest.fixture(scope="module")
def files():
    return sa.runtime_files()


@pytest.fixture(scope="module")
def bundle(files, tmp_path_factory):
    """``(root, home, code)``: the runtime extracted under ``root``; ``code`` holds fmus/, models/, pythonfmu/."""
    root = tmp_path_factory.mktemp("standalone")
    for arc, data in files.items():
        p = root / arc
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
        if sa.is_elf(data):
            p.chmod(0o755)
    code = root / "code"
    ignore = shutil.ignore_patterns("__pycache__", "tests")
    shutil.copytree(ROOT / "models", code / "models", ignore=ignore)
    (code / "fmus").mkdir()
    for name in FMU_SCRIPTS:
        shutil.copy(ROOT / "fmus" / name, code / "fmus" / name)
    shutil.copytree(Path(pythonfmu.__file__).resolve().parent, code / "pythonfmu", ignore=ignore)
    return root, root / "resources" / "python", code


def clean_env(home, **extra):
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", "PYTHONHOME": str(home), "PYTHONNOUSERSITE": "1",
           "LD_LIBRARY_PATH": str(home / "lib"), "LC_ALL": "C.UTF-8"}
    env.update(extra)
    return env


def reference_trace():
    """The trace of the interpreter the runtime is made of (the portable CPython), outside the bundle."""
    return sa._build()[1]["trace"]


@pytest.fixture(scope="module")
def build_env_trace():
    """The same trace run by the build environment's own interpreter (``sys.executable``, the venv)."""
    paths = [str(ROOT)] + list(dict.fromkeys(sysconfig.get_paths()[k] for k in ("purelib", "platlib")))
    return sa.run_trace(sys.executable, paths)


def test_the_carried_interpreter_computes_bitwise_what_the_build_environment_computes(build_env_trace):
    """The portable CPython (3.11.2, compiled with zig) on the build environment's numpy and scipy gives
    every value of every FMU call of the trace bitwise as the build environment's own CPython does."""
    ref = reference_trace()
    assert sa.base().executable != Path(sys.executable)
    assert ref["statuses"] == build_env_trace["statuses"]
    assert ref["digest"] == build_env_trace["digest"]
    assert ref["numpy_file"] == build_env_trace["numpy_file"]  # the same numpy files, another interpreter


def check_isolated(trace, root, home, allow=()):
    """Everything Python imported or the process mapped is in the bundle (or a system library)."""
    inside = str(root)
    assert trace["prefix"] == str(home)
    assert all(p.startswith(inside) for p in trace["sys_path"]), trace["sys_path"]
    assert trace["numpy_file"] == str(home / "lib/python3.11/site-packages/numpy/__init__.py")
    assert trace["scipy_file"] == str(home / "lib/python3.11/site-packages/scipy/__init__.py")
    for name, f in trace["modules"].items():
        assert f is None or f.startswith(inside), (name, f)
    outside = [m for m in trace["maps"] if not m.startswith(inside) and m not in allow]
    for m in outside:  # only the system's C libraries, locale data
        assert m.startswith(("/usr/lib/", "/lib/", "/lib64/", "/usr/lib64/")), m
        assert not any(m.startswith(p) for p in BUILD_PATHS), m
        name = m.rsplit("/", 1)[-1]
        assert ".so" not in name or any(name.startswith(lib) for lib in sa.SYSTEM_LIBS), m
    # the carried non-system libraries are the ones loaded (found through the rewritten RUNPATH)
    for lib in sa._build()[1]["vendored"]:
        assert str(home / "lib" / lib) in trace["maps"], lib
    assert str(home / "lib/libpython3.11.so.1.0") in trace["maps"]


def test_runtime_runs_the_fmus_isolated_with_bitwise_identical_results(bundle):
    root, home, code = bundle
    trace = sa.run_trace(sa.base_executable(), [code], env=clean_env(home), args=("-P",))
    check_isolated(trace, root, home, allow=(str(sa.base_executable().resolve()),))
    ref = reference_trace()
    assert trace["statuses"] == ref["statuses"]
    assert 3 in {st for _, st in ref["statuses"]}  # the error paths ran
    assert trace["digest"] == ref["digest"]  # every value every FMU call returned, bitwise
    # nothing but the trace's own imports; the left-out extension modules were not needed
    for name in sa.EXCLUDED_EXTENSIONS:
        assert name not in trace["modules"]


PLANT_AND_SDRE = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import numpy, scipy, scipy.linalg
    from models.components import PlantComponent, SDREControllerComponent
    p = PlantComponent(); p.initialize(0.0)
    p.values["F"][:] = [25.0, -10.0, 5.0]
    p.step(0.0, 100.0); p.compute_outputs(100.0)
    c = SDREControllerComponent(); c.initialize(0.0)
    for k in ("r", "v", "q", "w", "r_T", "omega_T", "omegadot_T"):
        c.values[k] = numpy.array(p.values[k], dtype=float).reshape(c.values[k].shape)
    c.compute_outputs(100.0)
    out = {k: [float(x).hex() for x in numpy.ravel(v)] for k, v in list(p.values.items()) + list(c.values.items())
           if isinstance(v, numpy.ndarray)}
    print(json.dumps({"out": out, "path": sys.path, "numpy": numpy.__file__, "scipy": scipy.__file__,
                      "linalg": scipy.linalg.__file__, "riccati_ok": bool(c.values["riccati_ok"])}))
""")


def test_plant_step_and_sdre_solve_match_the_build_environment(bundle):
    root, home, code = bundle
    got = subprocess.run([str(sa.base_executable()), "-P", "-c", PLANT_AND_SDRE, str(code)], env=clean_env(home),
                         capture_output=True, text=True, check=True)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    ref = subprocess.run([sys.executable, "-c", PLANT_AND_SDRE, str(ROOT)], env=env, capture_output=True,
                         text=True, check=True)
    g, r = json.loads(got.stdout), json.loads(ref.stdout)
    assert g["out"] == r["out"] and g["riccati_ok"]
    assert all(p.startswith(str(root)) for p in g["path"]), g["path"]
    for key in ("numpy", "scipy", "linalg"):
        assert g[key].startswith(str(home / "lib/python3.11/site-packages")), g[key]
    assert r["numpy"] == np.__file__  # the reference is the build environment's


HOST_C = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <wchar.h>

/* argv: runtime folder (resources/python), mode ("env": PYTHONHOME only; "isolated": the recommended
   set-up, immune to the host's PYTHON* variables and to a venv's python on PATH), script file */
int main(int argc, char **argv)
{
    if (argc != 4) return 2;
    char lib[4096], prog[4096], line[4096];
    FILE *f = NULL;
    snprintf(line, sizeof line, "%s/runtime.txt", argv[1]);
    if (!(f = fopen(line, "r"))) return 3;
    lib[0] = 0;
    while (fgets(line, sizeof line, f))
        if (!strncmp(line, "libpython=", 10)) {
            line[strcspn(line, "\r\n")] = 0;
            snprintf(lib, sizeof lib, "%s/%s", argv[1], line + 10);
        }
    fclose(f);
    void *h = dlopen(lib, RTLD_NOW | RTLD_GLOBAL);
    if (!h) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 4; }
    wchar_t *(*decode)(const char *, size_t *) = dlsym(h, "Py_DecodeLocale");
    void (*set_program)(const wchar_t *) = dlsym(h, "Py_SetProgramName");
    void (*set_home)(const wchar_t *) = dlsym(h, "Py_SetPythonHome");
    int *ignore_env = dlsym(h, "Py_IgnoreEnvironmentFlag");
    int *no_user_site = dlsym(h, "Py_NoUserSiteDirectory");
    void (*init)(int) = dlsym(h, "Py_InitializeEx");
    int (*run)(const char *) = dlsym(h, "PyRun_SimpleString");
    int (*fin)(void) = dlsym(h, "Py_FinalizeEx");
    if (!decode || !set_program || !set_home || !ignore_env || !no_user_site || !init || !run || !fin) return 5;
    if (!strcmp(argv[2], "isolated")) {
        *ignore_env = 1;
        *no_user_site = 1;
        snprintf(prog, sizeof prog, "%s/bin/python3", argv[1]);
        set_home(decode(argv[1], NULL));
        set_program(decode(prog, NULL));
    } else {
        setenv("PYTHONHOME", argv[1], 1);
    }
    static char script[1 << 20];
    if (!(f = fopen(argv[3], "rb"))) return 6;
    script[fread(script, 1, sizeof script - 1, f)] = 0;
    fclose(f);
    init(0);
    int rc = run(script);
    if (fin() < 0) rc = -1;
    return rc ? 1 : 0;
}
"""


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        pytest.skip("no C compiler for the test host")
    d = tmp_path_factory.mktemp("host")
    (d / "host.c").write_text(HOST_C)
    subprocess.run([cc, "-O1", "-o", str(d / "host"), str(d / "host.c"), "-ldl"], check=True, capture_output=True)
    return d / "host"


def run_host(host, home, mode, code, env, tmp_path):
    script = tmp_path / "script.py"
    script.write_text(f"import sys\nsys.argv = ['', {json.dumps({'path': [str(code)]})!r}]\n" + sa.TRACE_SCRIPT)
    r = subprocess.run([str(host), str(home), mode, str(script)], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-4000:]
    line = next(x for x in r.stdout.splitlines() if x.startswith(sa._MARK))
    return json.loads(line[len(sa._MARK):])


def test_a_c_host_runs_the_fmus_on_the_carried_libpython_alone(bundle, host, tmp_path):
    """No file of the build interpreter or the venv is mapped: as on a machine without Python."""
    root, home, code = bundle
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}
    trace = run_host(host, home, "env", code, env, tmp_path)
    check_isolated(trace, root, home, allow=(str(host),))
    assert trace["digest"] == reference_trace()["digest"]


def test_isolated_set_up_ignores_the_hosts_python_environment(bundle, host, tmp_path):
    """With PYTHONHOME alone, a venv's python on PATH or PYTHONPATH would leak in; the isolated set-up holds."""
    root, home, code = bundle
    hostile = {"PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1",
               "PYTHONPATH": os.pathsep.join(sys.path[1:]), "PYTHONHOME": sys.base_prefix,
               "PYTHONSTARTUP": "/nonexistent", "PYTHONUSERBASE": str(tmp_path)}
    trace = run_host(host, home, "isolated", code, hostile, tmp_path)
    check_isolated(trace, root, home, allow=(str(host),))
    assert trace["digest"] == reference_trace()["digest"]


def test_files_are_under_resources_python_and_minimal(files):
    assert files and all(arc.startswith(sa.PREFIX) for arc in files)
    arcs = [a[len(sa.PREFIX):] for a in files]
    site = "lib/python3.11/site-packages/"
    for a in arcs:
        parts = a.split("/")
        assert not set(parts) & {"tests", "test", "__pycache__"}, a
        assert not a.endswith((".pyc", ".pyi", ".pxd", ".pyx", ".c", ".h", ".a")), a
        assert not parts[-1] == "conftest.py", a
    scipy_subs = {a[len(site + "scipy/"):].split("/")[0] for a in arcs if a.startswith(site + "scipy/")
                  and a.count("/") > site.count("/") + 1}
    assert scipy_subs == {"_lib", "linalg"}
    assert not any(a.startswith(site + p) for a in arcs for p in ("numpy/distutils/", "numpy/_pyinstaller/",
                                                                   "numpy/doc/"))
    assert not any(re.search(r"/_simd\.|_tests\.cpython|/_test_", a) for a in arcs)
    dynload = {a.split("/")[-1].split(".")[0] for a in arcs if "/lib-dynload/" in a}
    assert not dynload & set(sa.EXCLUDED_EXTENSIONS)
    assert {"_ctypes", "_uuid", "_json", "math", "_struct"} <= dynload
    assert "lib/libpython3.11.so.1.0" in arcs and "runtime.txt" in arcs
    assert "lib/python3.11/os.py" in arcs and "lib/python3.11/encodings/utf_8.py" in arcs


def test_every_elf_file_finds_its_libraries_inside_the_bundle(files):
    """RUNPATHs are relative ($ORIGIN); what is not carried is a system library."""
    for arc, data in files.items():
        if sa.is_elf(data):
            elf = sa._Elf(data)
            for d in filter(None, elf.runpath.split(":")):
                assert d.startswith("$ORIGIN"), (arc, d)
            assert all(n in sa.SYSTEM_LIBS or any(a.endswith("/" + n) for a in files) for n in elf.needed), arc
    sa._check_closure({a[len(sa.PREFIX):]: d for a, d in files.items()})


def test_no_file_carries_the_build_machines_paths(files):
    venv = {sys.prefix, os.path.realpath(sys.prefix)} - {sys.base_prefix}
    for arc, data in files.items():
        for p in venv:
            assert p.encode() not in data, (arc, p)  # no file at all names the venv
        if not sa.is_elf(data):  # text files: nor the interpreter's prefix, the repository or a home folder
            for p in BUILD_PATHS + ["/root/"]:
                assert p.encode() not in data, (arc, p)


def test_runtime_files_are_deterministic(files):
    assert sa.runtime_files() == files
    code = ("import hashlib, sys; sys.path.insert(0, sys.argv[1]); from fmus.standalone import runtime_files\n"
            "h = hashlib.sha256()\n"
            "for k, v in sorted(runtime_files().items()): h.update(k.encode() + b'\\0' + v + b'\\0')\n"
            "print(h.hexdigest())")
    h = hashlib.sha256()
    for k, v in sorted(files.items()):
        h.update(k.encode() + b"\0" + v + b"\0")
    r = subprocess.run([sys.executable, "-c", code, str(ROOT)], capture_output=True, text=True, check=True,
                       env=dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    assert r.stdout.strip() == h.hexdigest()


def fields_of(files):
    text = files[sa.PREFIX + "runtime.txt"].decode()
    return dict(line.split("=", 1) for line in text.splitlines())


def test_runtime_txt_fields(files):
    f = fields_of(files)
    assert f == sa.runtime_fields()
    assert f["libpython"] == "lib/libpython3.11.so.1.0" and sa.PREFIX + f["libpython"] in files
    carried = subprocess.run([str(sa.base_executable()), "-S", "-E", "-c", "import platform; print(platform.python_version())"],
                             capture_output=True, text=True, check=True).stdout.strip()
    assert f["version"] == "3.11" and f["python"] == carried == sa.base().version
    assert f["interpreter"] == sa.base().kind
    assert f["numpy"] == np.__version__ and f["scipy"] == scipy.__version__
    # glibc: a plausible version, not above the running system's, and the maximum over the ELF files
    assert re.fullmatch(r"2\.\d+", f["glibc"])
    system = os.confstr("CS_GNU_LIBC_VERSION").split()[-1]
    key = sa._glibc_key
    assert key("2.17") <= key(f["glibc"]) <= key(system)
    versions = [v for d in files.values() if sa.is_elf(d)
                for vs in sa._Elf(d).version_needs().values() for v in vs if re.fullmatch(r"GLIBC_[\d.]+", v)]
    assert max(versions, key=key) == "GLIBC_" + f["glibc"]
    # cpu: numpy's baseline (what the carried numpy requires of the processor)
    try:
        from numpy._core._multiarray_umath import __cpu_baseline__
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_baseline__
    assert f["cpu"] and f["cpu"].split(",") == list(__cpu_baseline__)
    assert set(f["needs"].split(",")) <= sa.SYSTEM_LIBS and "libc.so.6" in f["needs"].split(",")


def test_glibc_field_agrees_with_readelf(files, tmp_path):
    readelf = shutil.which("readelf")
    if not readelf:
        pytest.skip("no readelf")
    lib = tmp_path / "libpython.so"
    lib.write_bytes(files[sa.PREFIX + "lib/libpython3.11.so.1.0"])
    out = subprocess.run([readelf, "-V", "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    got = max(re.findall(r"GLIBC_(2\.\d+)", out), key=sa._glibc_key)
    assert sa._glibc_key(got) <= sa._glibc_key(fields_of(files)["glibc"])
    # a libpython with a RUNPATH (a build-env interpreter's) has it rewritten to the bundle's lib folder;
    # the portable CPython's needs only glibc and has none
    runpath = re.findall(r"Library runpath: \[([^\]]*)\]", out)
    assert runpath in ([], ["$ORIGIN"]), runpath


def test_size_fits_the_fmu_budget():
    """The issue's goal: a whole standalone FMU at most 60 MB; the models and binary take well under 1 MB."""
    r = sa.runtime_report()
    assert r["compressed"] < 55e6, r["parts"]
    assert set(r["parts"]) >= {"libpython", "stdlib", "numpy", "numpy.libs", "scipy", "scipy.libs"}
    assert r["fields"] == sa.runtime_fields()
    assert "stats" in r["dropped_subpackages"]["scipy"] and "linalg" in r["scipy_subpackages"]
