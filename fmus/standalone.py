"""The relocatable CPython runtime carried by standalone FMUs (``resources/python/``).

A standalone FMU runs in an FMI host that is not Python (a C program that
``dlopen``\\ s the FMU binary), or out of process in a Python host that
cannot serve it, on a Linux x86_64 machine without any Python: it carries a
shared libpython, the part of the standard library the models use, and the
*same installed builds* of numpy and scipy as the build environment (their
files are copied, so results are bitwise identical).

Which interpreter it carries (:func:`base`, ``RENDEZVOUS_STANDALONE_PYTHON``):
by default the *portable* CPython 3.11 that :mod:`fmus.cpython` builds from
source with zig for glibc 2.28 and x86-64-v2 (once per machine, cached).
numpy's and scipy's wheels are manylinux2014 (glibc 2.17), so the whole
runtime then needs at most glibc 2.28: RHEL 8 and 9, Ubuntu 20.04, Debian 10
and 11 and newer. ``build-env`` carries the build environment's own
interpreter instead (the runtime then needs the build machine's glibc; for a
machine where the portable one cannot be built).

Layout (arcnames relative to the FMU root; the C binary relies on it)
---------------------------------------------------------------------
``resources/python/runtime.txt``
    ``key=value`` lines: ``libpython`` (relative to ``resources/python``),
    ``version`` (``3.11``); informational: ``python`` (full version),
    ``glibc`` (highest ``GLIBC_`` symbol version any bundled ELF file needs),
    ``glibcxx`` (same for libstdc++), ``cpu`` (numpy's CPU baseline),
    ``numpy``, ``scipy`` (versions), ``needs`` (the system libraries the
    bundle expects: glibc's, libstdc++, libgcc_s, libz), ``interpreter``
    (``portable`` or ``build-env``, see :func:`base`).
``resources/python/lib/libpython3.11.so.1.0``
    The carried interpreter's libpython (a RUNPATH, if it has one, rewritten to ``$ORIGIN``).
``resources/python/lib/python3.11/``
    The pure-Python standard library subset (``.py`` sources; ``os.py`` is
    getpath's landmark), ``LICENSE.txt``, the build configuration
    ``_sysconfigdata_*.py`` with the build machine's paths replaced by
    neutral ones, and ``lib-dynload/``: the extension modules used. The
    portable CPython links libffi (``_ctypes``; scipy imports ctypes),
    libuuid (``_uuid``; pythonfmu calls ``uuid1()`` per instance) and zlib
    statically into them; carried from a ``build-env`` interpreter, their
    RUNPATH is rewritten to ``$ORIGIN/../..``, i.e. ``resources/python/lib``,
    where the non-system libraries they need are carried. A folder rather than
    ``python311.zip``: same size in the FMU, and Python can cache the
    bytecode next to the sources when the FMU's folder is writable (from a
    zip, the ~100 modules are compiled again at every start: +1.3 s).
``resources/python/lib/python3.11/site-packages/``
    numpy, scipy, numpy.libs, scipy.libs (the subset below) and the
    distributions' metadata and licences.

The C binary sets ``PYTHONHOME=<resources>/python`` before
``Py_InitializeEx``; Python then finds everything above by itself.

What is carried, and how it is found
------------------------------------
The set is computed when the runtime is built, from a trace
(:data:`TRACE_SCRIPT`): the five FMU slave classes (as their generated scripts define them) are run
in a subprocess of the build interpreter through their real code paths (the
FMI calls of the C binary through ``ComponentSlave._fmi``: instantiate,
parameters, initialisation, steps, FMU state get/set, reset; the error
paths: invalid parameters, a non-finite input, an invalid step, an unknown
call, with their tracebacks formatted; several Riccati methods and the
solver's fallbacks), and ``sys.modules`` and ``/proc/self/maps`` are
recorded at the end. Computing it at build time (rather than keeping a
list) makes the bundle follow the code: a new import in ``models/`` is
carried without anyone updating a list; the tests run the same trace
*inside* the extracted bundle, isolated from the build environment, and
check the results are bitwise those of the build environment.

* Standard library: every top-level module or package imported in the trace
  is carried whole (without its ``test``/``tests`` folders), plus
  :data:`ALWAYS_STDLIB` (cheap, and what ``site``, tracebacks and the
  encodings need). Extension modules: those loaded in the trace plus
  :data:`ALWAYS_EXTENSIONS`, minus :data:`EXCLUDED_EXTENSIONS`.
* numpy and scipy: the files directly in the package, and every
  subpackage imported in the trace, whole. For this project (numpy 2.4,
  scipy 1.17) that is all of numpy but ``distutils``, ``doc``,
  ``_pyinstaller`` and ``tests`` (scipy's array-API layer imports
  ``numpy.f2py``, ``numpy.testing``, ``numpy.typing``, ``numpy.random``...),
  and of scipy only ``scipy._lib`` and ``scipy.linalg``: ``cluster``,
  ``constants``, ``datasets``, ``differentiate``, ``fft``, ``fftpack``,
  ``integrate``, ``interpolate``, ``io``, ``misc``, ``ndimage``, ``odr``,
  ``optimize``, ``signal``, ``sparse``, ``spatial``, ``special`` and
  ``stats`` are never imported by the models (scipy.linalg imports
  ``scipy.sparse``, ``scipy.special`` and ``scipy.fft`` only inside a few
  functions the models do not call: ``clarkson_woodruff_transform``,
  ``scipy.linalg.interpolative``, ``invhilbert``, ``pascal``, ``invpascal``,
  ``matmul_toeplitz``; calling one of them in a standalone FMU raises
  ``ModuleNotFoundError``).
* Inside the carried packages, :data:`EXCLUDED_DIRS`, :data:`KEPT_SUFFIXES`
  and :data:`TEST_EXTENSION` (test-only extension modules, dropped only when
  the trace did not load them) leave out tests, type stubs, Cython
  declarations, C sources and headers, static libraries and
  ``__pycache__``: only ``.py`` sources (no ``.pyc``: they carry the build
  machine's paths) and shared objects are carried, plus licences.
* ``scipy.libs`` copies that are byte-identical to a file of the same name
  in ``numpy.libs`` (libgfortran, libquadmath) are left out: scipy imports
  numpy first, whose extension modules load numpy.libs' copy, and the
  dynamic loader resolves scipy's dependency on the same soname to the
  already loaded library (the trace shows only numpy.libs' copy mapped).

:func:`runtime_files` checks the result: every library each carried ELF
file needs is either carried (reachable through its RUNPATH) or in
:data:`SYSTEM_LIBS`. The only bytes changed in copied files are the RUNPATH
strings of libpython and lib-dynload (the build interpreter's absolute lib
folder, replaced in place by ``$ORIGIN``-relative ones; the symbol and
version tables are untouched) and the paths in ``_sysconfigdata``.

Embedding (what the FMU binary does)
------------------------------------
``dlopen(<resources>/python/<libpython>, RTLD_NOW | RTLD_GLOBAL)`` (global:
extension modules take the Python API from it), then before
``Py_InitializeEx(0)``: ``PYTHONHOME=<resources>/python`` suffices in a clean
environment, but the host's ``PYTHONPATH``/``PYTHONHOME``/user site and a
virtual environment's ``python3`` on ``PATH`` (getpath then takes the venv's
``pyvenv.cfg`` and replaces the carried site-packages by the venv's) would
leak in. Isolated, as the tests' C host does: ``Py_IgnoreEnvironmentFlag = 1``,
``Py_NoUserSiteDirectory = 1``, ``Py_SetPythonHome(home)`` and
``Py_SetProgramName(home + "/bin/python3")`` (a path inside the runtime;
the file need not exist), the strings from ``Py_DecodeLocale``.
"""

from __future__ import annotations

import functools
import json
import os
import re
import struct
import subprocess
import sys
import sysconfig
import zlib
from pathlib import Path

from .build import BuildError

PREFIX = "resources/python/"
VERSION = f"{sys.version_info.major}.{sys.version_info.minor}"
_STDLIB_ARC = f"lib/python{VERSION}"
_SITE_ARC = f"{_STDLIB_ARC}/site-packages"
_DYNLOAD_ARC = f"{_STDLIB_ARC}/lib-dynload"

#: Standard-library modules always carried, traced or not: what ``site``, the
#: codecs, tracebacks (the slave formats them), JSON (the FMU state) and the
#: import system use. Cheap (a few hundred kB of source).
ALWAYS_STDLIB = (
    "__future__", "_collections_abc", "_compat_pickle", "_weakrefset", "_sitebuiltins", "abc", "ast", "codecs",
    "collections", "contextlib", "copy", "copyreg", "dataclasses", "encodings", "enum", "functools",
    "genericpath", "importlib", "io", "json", "keyword", "linecache", "operator", "os", "posixpath", "re",
    "reprlib", "site", "stat", "struct", "sysconfig", "token", "tokenize", "traceback", "types", "typing",
    "warnings", "weakref", "zipimport",
)

#: Extension modules (lib-dynload) always carried: the hash functions hashlib
#: falls back to without OpenSSL (see :data:`EXCLUDED_EXTENSIONS`; without
#: them ``import hashlib`` logs errors), and the accelerators of the modules
#: above.
ALWAYS_EXTENSIONS = ("_blake2", "_md5", "_sha1", "_sha256", "_sha3", "_sha512", "_json", "_struct", "math",
                     "_datetime", "_heapq", "_bisect", "binascii", "zlib", "select", "fcntl")

#: Extension modules left out although the trace imports them: each needs a
#: library that is not part of glibc and that the build machine's version of
#: may not match the target's (OpenSSL's libcrypto, libbz2, liblzma), and every
#: import of them is guarded (``hashlib``, ``hmac``: the builtin hashes;
#: ``shutil``, ``zipfile``, ``tarfile``: no bz2/lzma archives). Measured: the
#: models never use them (the tests run the trace without them).
EXCLUDED_EXTENSIONS = {
    "_hashlib": "OpenSSL libcrypto; hashlib and hmac fall back to the builtin hashes",
    "_ssl": "OpenSSL; not imported",
    "_bz2": "libbz2; imported by shutil/zipfile under a guard, never used",
    "_lzma": "liblzma; imported by shutil/zipfile under a guard, never used",
}

#: Directories never carried, anywhere (test suites, bytecode caches, build
#: and example files, C headers and static libraries).
EXCLUDED_DIRS = frozenset({"tests", "test", "idle_test", "__pycache__", "_examples", "include"})
#: Folders inside numpy only needed to build against it (static libraries, pkg-config, C sources).
EXCLUDED_PATHS = ("numpy/_core/lib/", "numpy/random/lib/", "numpy/f2py/src/")
#: The only files carried from numpy and scipy: Python sources and shared objects
#: (``.pyi`` stubs, ``.pxd`` Cython declarations, ``.pyx``, ``.c``, ``.h``,
#: ``.a``, build templates and ``.pyc`` are left out), plus licences.
KEPT_SUFFIXES = (".py", ".so")
_LICENCE = re.compile(r"^(LICEN[CS]E|COPYING)", re.IGNORECASE)
#: Test-only extension modules of numpy and scipy (``numpy._core._multiarray_tests``,
#: ``_umath_tests``, ``_rational_tests``, ``_simd`` (numpy's SIMD test
#: interface), scipy's ``_test_ccallback``...): left out unless the trace loaded one.
TEST_EXTENSION = re.compile(r"^(_test_\w+|\w+_tests|_simd)\.cpython-")
#: pytest configuration files: import pytest, never imported by the models.
_CONFTEST = "conftest.py"

#: Libraries the bundle expects from the target system (glibc's, the GCC
#: runtime and zlib: what the manylinux wheels of numpy and scipy assume).
SYSTEM_LIBS = frozenset({
    "libc.so.6", "libm.so.6", "libpthread.so.0", "libdl.so.2", "librt.so.1", "libutil.so.1",
    "ld-linux-x86-64.so.2", "libgcc_s.so.1", "libstdc++.so.6", "libz.so.1",
})

_MARK = "@@RUNTIME-TRACE@@"

#: The trace: run by the build interpreter (``-S -E``) with ``argv[1]`` a JSON
#: object ``{"path": [...]}`` (prepended to ``sys.path``: a folder holding
#: ``fmus/`` and ``models/``, the site-packages with numpy, scipy and
#: pythonfmu); prints one line ``@@RUNTIME-TRACE@@{json}`` with the imported
#: modules, the mapped files, the files opened, the versions, numpy's CPU
#: baseline, and a digest of every value the FMUs computed.
TRACE_SCRIPT = r'''
import sys
_opened = set()


def _audit(event, args):
    if event == "open" and args and isinstance(args[0], str):
        _opened.add(args[0])


sys.addaudithook(_audit)
import json
cfg = json.loads(sys.argv[1])
sys.path[:0] = cfg["path"]
import hashlib
import importlib
import math
import traceback

import numpy as np
import scipy

from fmus.slave import ComponentSlave
from models.components import COMPONENTS

digest = hashlib.sha256()
statuses = []


def record(x):
    digest.update(repr(x).encode())


def call(s, name, *args):
    st, val = s._fmi(name, args)
    statuses.append((name, st))
    record((name, st, val))
    return st, val


def log(s):
    """The queued log lines: tracebacks carry the files' paths, so only their last line is recorded."""
    for status, category, msg in s._fmi_log(True):
        record((status, category, msg.rstrip().splitlines()[-1] if msg.strip() else msg))


def vrs_of(s):
    out = {}
    for vr, v in s.vars.items():
        out.setdefault(type(v).__name__, []).append(vr)
    return out


def new(name):
    # the class the FMU's script defines (fmus.build.fmu_script): the slave over the component's declaration
    cls = type(name, (ComponentSlave,), {"component": COMPONENTS[name], "__module__": "trace"})
    return cls(instance_name="trace", resources=None, visible=False)


def by_name(s):
    return {v.name: vr for vr, v in s.vars.items()}


def setvals(s, values):
    names = by_name(s)
    for key, val in values.items():
        if isinstance(val, bool):
            call(s, "set_boolean", [names[key]], [val])
        elif isinstance(val, int):
            call(s, "set_integer", [names[key]], [val])
        elif isinstance(val, str):
            call(s, "set_string", [names[key]], [val])
        elif isinstance(val, (list, tuple)):
            var = next(v for v in s.component.VARIABLES if v.name == key)
            call(s, "set_real", [names[n] for n in var.element_names()], [float(x) for x in val])
        else:
            call(s, "set_real", [names[key]], [float(val)])


def getall(s):
    for typ, vrs in sorted(vrs_of(s).items()):
        call(s, "get_" + typ.lower(), vrs)


INPUTS = {
    "RelativeMotionPlant": {"F": [0.1, -0.2, 0.05], "tau": [1e-3, 0.0, -2e-3], "h_w": [0.01, 0.0, 0.0]},
    "SDREController": {"r": [120.0, -80.0, 30.0], "v": [0.1, -0.05, 0.02], "q": [0.1, 0.2, 0.3, 0.927362],
                       "w": [1e-3, -2e-3, 5e-4], "r_T": 6.9e6, "omega_T": 1.1e-3},
    "LQRController": {"r": [120.0, -80.0, 30.0], "v": [0.1, -0.05, 0.02], "q": [0.1, 0.2, 0.3, 0.927362],
                      "w": [1e-3, -2e-3, 5e-4], "r_T": 6.9e6, "omega_T": 1.1e-3},
    "ReactionWheelActuator": {"tau_cmd": [0.05, -0.5, 2.0]},
    "ThrusterActuator": {"tau_cmd": [0.05, -0.5, 2.0]},
}
VARIANTS = {
    "RelativeMotionPlant": [{}, {"translation_model": 1}],
    "SDREController": [{}, {"riccati_method": 1}, {"riccati_method": 2}, {"wheels": True, "F_max": 0.5,
                        "tau_max": 0.1}, {"I_C": [50.0, 0, 0, 0, 50.0, 0, 0, 0, 50.0]}],
    "LQRController": [{}, {"orbit_rate": 1.1e-3}],
    "ReactionWheelActuator": [{}, {"preset": "HR12", "h_max": 25.0, "time_constant": 0.2,
                                   "viscous_friction": 1e-5, "coulomb_friction": 1e-4}],
    "ThrusterActuator": [{}, {"tau_max": 0.2}],
}
INVALID = {"RelativeMotionPlant": {"chaser_mass": -1.0}, "SDREController": {"riccati_method": 7},
           "LQRController": {"mass": 0.0}, "ReactionWheelActuator": {"preset": "nonsense"},
           "ThrusterActuator": {"tau_max": -1.0}}

for name in COMPONENTS:  # a component not listed above is traced on its defaults
    inputs = INPUTS.get(name, {})
    for params in VARIANTS.get(name, [{}]):
        s = new(name)
        call(s, "setup_experiment", 0, 0.0, 0.0, 0, 0.0)
        call(s, "enter_initialization_mode")
        setvals(s, params)
        getall(s)
        call(s, "exit_initialization_mode")
        setvals(s, inputs)
        for k in range(3):
            call(s, "do_step", float(k), 1.0)
            getall(s)
        st, state = call(s, "get_state")
        call(s, "do_step", 3.0, 1.0)
        call(s, "set_state", state)
        call(s, "do_step", 3.0, 1.0)
        getall(s)
        call(s, "do_step", 4.0, 0.0)          # invalid step
        call(s, "do_step", 99.0, 1.0)         # wrong communication point
        for key, val in list(inputs.items())[:1]:
            setvals(s, {key: [float("nan")] * len(val)} if isinstance(val, list) else {key: float("nan")})
            call(s, "do_step", 4.0, 1.0)      # non-finite input
        call(s, "no_such_call")
        call(s, "reset")
        call(s, "terminate")
        call(s, "free")
        log(s)
    s = new(name)
    call(s, "setup_experiment", 0, 0.0, 0.0, 0, 0.0)
    call(s, "enter_initialization_mode")
    setvals(s, INVALID.get(name, {}))
    call(s, "exit_initialization_mode")       # invalid parameter: logged with its traceback
    call(s, "get_real", [10 ** 6])             # no such variable
    log(s)

# the Riccati solvers directly: every method, the fallbacks, the error
from models import riccati
from models.errors import RiccatiError
A = np.array([[0.0, 1.0], [0.0, 0.0]])
B = np.array([[0.0], [1.0]])
for method in ("auto", "eigen", "sign", "schur"):
    P = riccati.solve_care(A, B, np.eye(2), np.eye(1), method)
    record(P.tolist())
    record(riccati.riccati_residual(P, A, B, np.eye(2), np.eye(1)))
    record(riccati.newton_refine(P, A, B, np.eye(2), np.eye(1)).tolist())
A3 = np.zeros((6, 6)); A3[:3, 3:] = np.eye(3)
B3 = np.vstack((np.zeros((3, 3)), np.eye(3)))
for method in ("auto", "sign", "schur"):                 # repeated eigenvalues: the fallbacks
    record(riccati.solve_care(A3, B3, np.eye(6), np.eye(3), method).tolist())
for method in ("auto", "eigen", "schur", "sign"):
    try:
        riccati.solve_care(np.eye(2), np.zeros((2, 1)), np.eye(2), np.eye(1), method)
    except (RiccatiError, np.linalg.LinAlgError, ValueError) as exc:
        record("".join(traceback.format_exception(exc)).rstrip().splitlines()[-1])
try:
    np.linalg.solve(np.zeros((2, 2)), np.ones(2))
except np.linalg.LinAlgError as exc:
    record(len(traceback.format_exc()) > 0)
json.dumps({"x": [float("nan"), 1.0]}, allow_nan=True)

try:
    from numpy._core import _multiarray_umath as _mu
except ImportError:  # numpy < 2
    from numpy.core import _multiarray_umath as _mu
with open("/proc/self/maps") as f:
    maps = sorted({line.split(None, 5)[5].strip() for line in f if len(line.split(None, 5)) == 6
                   and line.split(None, 5)[5].startswith("/")})
out = {
    "modules": {k: getattr(m, "__file__", None) for k, m in sorted(sys.modules.items()) if m is not None},
    "maps": maps, "opened": sorted(_opened), "numpy": np.__version__, "scipy": scipy.__version__,
    "numpy_file": np.__file__, "scipy_file": scipy.__file__, "cpu_baseline": list(_mu.__cpu_baseline__),
    "sys_path": sys.path, "prefix": sys.prefix, "digest": digest.hexdigest(), "statuses": statuses,
}
print("@@RUNTIME-TRACE@@" + json.dumps(out))
'''


def run_trace(python, path, env=None, args=("-S", "-E"), timeout=300) -> dict:
    """Run :data:`TRACE_SCRIPT` with interpreter ``python``; return its record.

    Parameters
    ----------
    python : str or Path
        The interpreter.
    path : list of str
        Folders prepended to ``sys.path`` (one holding ``fmus/`` and
        ``models/``; for the build environment also its site-packages).
    env : dict, optional
        The environment (default: this process's, with one BLAS thread).
    args : tuple of str
        Interpreter options (default ``-S -E``: no ``site``, no ``PYTHON*``
        variables, so that nothing but the trace is imported).

    Returns
    -------
    dict
        ``modules`` (name -> file or None), ``maps`` (mapped files),
        ``opened``, ``numpy``/``scipy`` (versions and ``*_file``),
        ``cpu_baseline``, ``sys_path``, ``prefix``, ``digest`` (of every
        value and status the FMU calls returned), ``statuses``.
    """
    if env is None:
        env = dict(os.environ)
        env.setdefault("OPENBLAS_NUM_THREADS", "1")
    r = subprocess.run([str(python), *args, "-c", TRACE_SCRIPT, json.dumps({"path": [str(p) for p in path]})],
                       capture_output=True, text=True, env=env, timeout=timeout)
    for line in r.stdout.splitlines():
        if line.startswith(_MARK):
            return json.loads(line[len(_MARK):])
    raise RuntimeError(f"the runtime trace failed (exit {r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-6000:]}")


# -- ELF -----------------------------------------------------------------------------------------
_DT_NEEDED, _DT_STRTAB, _DT_SYMTAB, _DT_STRSZ, _DT_SONAME, _DT_RPATH, _DT_RUNPATH = 1, 5, 6, 10, 14, 15, 29
_DT_VERNEED, _DT_VERNEEDNUM, _DT_VERDEF, _DT_VERDEFNUM = 0x6FFFFFFE, 0x6FFFFFFF, 0x6FFFFFFC, 0x6FFFFFFD
_STRING_TAGS = {_DT_NEEDED, _DT_SONAME, _DT_RPATH, _DT_RUNPATH, 0x7FFFFFFD, 0x7FFFFFFF}  # + AUXILIARY, FILTER


def is_elf(data: bytes) -> bool:
    """Whether ``data`` is an ELF file."""
    return data[:4] == b"\x7fELF"


class _Elf:
    """The dynamic section of a little-endian ELF64 file (what the dynamic loader reads)."""

    def __init__(self, data: bytes):
        if not (is_elf(data) and data[4] == 2 and data[5] == 1):
            raise ValueError("not a little-endian ELF64 file")
        self.data = data
        phoff, = struct.unpack_from("<Q", data, 0x20)
        shoff, = struct.unpack_from("<Q", data, 0x28)
        phentsize, phnum, shentsize, shnum = struct.unpack_from("<HHHH", data, 0x36)
        self.loads, dyn = [], None
        for i in range(phnum):
            p_type, _, p_offset, p_vaddr, _, p_filesz, _, _ = struct.unpack_from("<IIQQQQQQ", data,
                                                                                 phoff + i * phentsize)
            if p_type == 1:
                self.loads.append((p_vaddr, p_offset, p_filesz))
            elif p_type == 2:
                dyn = (p_offset, p_filesz)
        self.sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize) for i in range(shnum)]
        self.entries = []
        if dyn is not None:
            for off in range(dyn[0], dyn[0] + dyn[1], 16):
                tag, val = struct.unpack_from("<qQ", data, off)
                if tag == 0:
                    break
                self.entries.append((off, tag, val))
        tags = {t: v for _, t, v in self.entries}
        self.strtab = self._offset(tags[_DT_STRTAB]) if _DT_STRTAB in tags else None
        self.tags = tags

    def _offset(self, vaddr):
        for v, o, n in self.loads:
            if v <= vaddr < v + n:
                return vaddr - v + o
        raise ValueError(f"address {vaddr:#x} is in no loaded segment")

    def string(self, off):
        start = self.strtab + off
        return self.data[start:self.data.index(b"\0", start)].decode()

    def values(self, tag):
        return [self.string(v) for _, t, v in self.entries if t == tag]

    @property
    def needed(self):
        return self.values(_DT_NEEDED)

    @property
    def soname(self):
        v = self.values(_DT_SONAME)
        return v[0] if v else None

    @property
    def runpath(self):
        return (self.values(_DT_RUNPATH) or self.values(_DT_RPATH) or [""])[0]

    def _verneed(self):
        """``(file offset of each string referenced, (library, version))`` of the version needs."""
        out = []
        if _DT_VERNEED not in self.tags:
            return out
        off = self._offset(self.tags[_DT_VERNEED])
        for _ in range(self.tags.get(_DT_VERNEEDNUM, 0)):
            _, cnt, vn_file, vn_aux, vn_next = struct.unpack_from("<HHIII", self.data, off)
            lib = self.string(vn_file)
            out.append((vn_file, None))
            aux = off + vn_aux
            for _ in range(cnt):
                _, _, _, vna_name, vna_next = struct.unpack_from("<IHHII", self.data, aux)
                out.append((vna_name, (lib, self.string(vna_name))))
                aux += vna_next
            if not vn_next:
                break
            off += vn_next
        return out

    def version_needs(self):
        """``{library: {version, ...}}``: the symbol versions needed, e.g. ``{"libc.so.6": {"GLIBC_2.34"}}``."""
        out = {}
        for _, lv in self._verneed():
            if lv:
                out.setdefault(lv[0], set()).add(lv[1])
        return out

    def _string_refs(self):
        """Every string-table offset the loader may read (dynamic entries, versions, symbols)."""
        refs = [v for _, t, v in self.entries if t in _STRING_TAGS]
        refs += [o for o, _ in self._verneed()]
        if _DT_VERDEF in self.tags:
            off = self._offset(self.tags[_DT_VERDEF])
            for _ in range(self.tags.get(_DT_VERDEFNUM, 0)):
                _, _, _, cnt, _, vd_aux, vd_next = struct.unpack_from("<HHHHIII", self.data, off)
                aux = off + vd_aux
                for _ in range(cnt):
                    vda_name, vda_next = struct.unpack_from("<II", self.data, aux)
                    refs.append(vda_name)
                    aux += vda_next
                if not vd_next:
                    break
                off += vd_next
        symtab = self.tags.get(_DT_SYMTAB)
        dynsym = [s for s in self.sections if s[1] == 11]  # SHT_DYNSYM: its size gives the number of symbols
        if symtab is not None:
            if len(dynsym) != 1:
                raise ValueError("no (or several) .dynsym section headers: cannot check string sharing")
            start, size = self._offset(symtab), dynsym[0][5]
            refs += [struct.unpack_from("<I", self.data, start + i)[0] for i in range(0, size, 24)]
        return refs

    def with_runpath(self, new: str) -> bytes:
        """The file with its RUNPATH (or RPATH) string replaced by ``new`` (no longer), in place.

        Refuses (``ValueError``) when another entry shares the string's bytes
        (linkers merge string tails).
        """
        hits = [(off, t, v) for off, t, v in self.entries if t in (_DT_RUNPATH, _DT_RPATH)]
        if not hits:
            raise ValueError("no RUNPATH")
        out = bytearray(self.data)
        for _, _, v in hits:
            old = self.string(v)
            if len(new.encode()) > len(old.encode()):
                raise ValueError(f"new RUNPATH {new!r} longer than {old!r}")
            shared = [r for r in self._string_refs() if v <= r <= v + len(old) and r not in [h[2] for h in hits]]
            if shared:
                raise ValueError(f"the RUNPATH string {old!r} is shared with other entries")
            start = self.strtab + v
            out[start:start + len(old)] = new.encode().ljust(len(old), b"\0")
        return bytes(out)


def _glibc_key(version: str):
    return tuple(int(x) for x in re.findall(r"\d+", version))


# -- what is carried -------------------------------------------------------------------------------
#: ``RENDEZVOUS_STANDALONE_PYTHON``: which interpreter's libpython, standard
#: library and extension modules the runtime carries. ``portable`` (the
#: default): the CPython that :mod:`fmus.cpython` builds with zig for glibc
#: 2.28 (built once per machine). ``build-env``: the build environment's own
#: interpreter (the runtime then needs the build machine's glibc; the fallback
#: where the portable one cannot be built).
BASES = ("portable", "build-env")


class StandaloneBuildError(BuildError):
    """The standalone runtime cannot be made (the message names the cause and the fix)."""


class _Base:
    """The interpreter whose libpython, standard library and extension modules are carried."""

    def __init__(self, kind: str, prefix: Path, executable: Path, version: str, subs: list):
        self.kind, self.prefix, self.executable, self.version = kind, prefix, executable, version
        self.stdlib = prefix / "lib" / f"python{VERSION}"
        self.libpython = prefix / "lib" / f"libpython{VERSION}.so.1.0"
        self._subs = subs  # (build-machine path, neutral path) replaced in _sysconfigdata

    def sanitised_sysconfigdata(self, text: str) -> str:
        """The build configuration with the build machine's paths replaced by neutral ones."""
        for old, new in sorted(self._subs, key=lambda s: -len(s[0])):
            text = text.replace(old, new)
        return text


@functools.lru_cache(maxsize=None)
def base(kind: str | None = None) -> _Base:
    """The interpreter the runtime is made of (``kind``: one of :data:`BASES`; default from the environment).

    Raises
    ------
    StandaloneBuildError
        An unknown kind, a build environment that is not Python 3.11, or a
        portable CPython that could not be built (with the cause and the fixes).
    """
    kind = kind or os.environ.get("RENDEZVOUS_STANDALONE_PYTHON") or "portable"
    if kind not in BASES:
        raise StandaloneBuildError(f"RENDEZVOUS_STANDALONE_PYTHON={kind!r}: must be one of {', '.join(BASES)}")
    if kind == "build-env":
        bp = Path(sys.base_prefix)
        lib = Path(sysconfig.get_config_var("LIBDIR") or bp / "lib") / (
            sysconfig.get_config_var("INSTSONAME") or f"libpython{VERSION}.so.1.0")
        if not lib.is_file() or not sysconfig.get_config_var("Py_ENABLE_SHARED"):
            raise StandaloneBuildError(f"the build interpreter has no shared libpython ({lib}): a standalone FMU "
                                       "made from it needs a Python built with --enable-shared")
        subs = [(v, "/build/Python") for v in (sysconfig.get_config_var("abs_builddir"),
                                               sysconfig.get_config_var("abs_srcdir")) if v and len(v) > 1]
        subs += [(p, "/usr/local") for p in {sys.base_prefix, sys.base_exec_prefix, str(bp.resolve())}]
        exe = next((Path(c) for c in (getattr(sys, "_base_executable", None), bp / "bin" / f"python{VERSION}")
                    if c and Path(c).is_file() and Path(c).resolve().is_relative_to(bp.resolve())),
                   bp / "bin" / f"python{VERSION}")
        b = _Base(kind, lib.parent.parent, exe, ".".join(map(str, sys.version_info[:3])), subs)
        b.libpython = lib
        b.stdlib = Path(sysconfig.get_path("stdlib", vars={"installed_base": sys.base_prefix,
                                                             "base": sys.base_prefix})).resolve()
        return b
    if sys.version_info[:2] != (3, 11):
        raise StandaloneBuildError(
            f"a standalone FMU carries the build environment's numpy and scipy, built for its Python "
            f"{VERSION}; the portable CPython is 3.11: build standalone FMUs from a Python 3.11 environment, "
            "or set RENDEZVOUS_STANDALONE_PYTHON=build-env")
    from . import cpython  # noqa: PLC0415
    try:
        prefix = cpython.ensure()
    except cpython.CPythonBuildError as exc:
        raise StandaloneBuildError(f"the portable CPython for the standalone runtime could not be built: {exc}. "
                                   "To carry the build environment's own interpreter instead (the FMU then needs "
                                   "this machine's glibc), set RENDEZVOUS_STANDALONE_PYTHON=build-env") from exc
    return _Base(kind, prefix, prefix / "bin" / f"python{VERSION}", cpython.PYTHON_VERSION, [])


def base_executable() -> Path:
    """The executable of the interpreter the runtime is made of (:func:`base`)."""
    return base().executable


def _walk(root: Path):
    """Files under ``root`` (sorted, relative posix paths), without :data:`EXCLUDED_DIRS`."""
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d not in EXCLUDED_DIRS)
        for f in filenames:
            out.append((Path(dirpath) / f).relative_to(root).as_posix())
    return sorted(out)


def _package_files(site: Path, pkg: str, imported: set, loaded: set) -> dict:
    """``{path relative to site-packages: source}`` of numpy or scipy: top level + imported subpackages."""
    root = site / pkg
    out = {}
    for rel in _walk(root):
        parts = rel.split("/")
        if len(parts) > 1 and f"{pkg}.{parts[0]}" not in imported:
            continue  # a subpackage never imported
        name = parts[-1]
        arc = f"{pkg}/{rel}"
        src = root / rel
        if name == _CONFTEST or any(arc.startswith(p) for p in EXCLUDED_PATHS):
            continue
        if not (name.endswith(KEPT_SUFFIXES) or _LICENCE.match(name)):
            continue
        if TEST_EXTENSION.match(name) and str(src.resolve()) not in loaded:
            continue
        out[arc] = src
    return out


def _libs_files(site: Path) -> dict:
    out = {}
    numpy_libs = site / "numpy.libs"
    for d in ("numpy.libs", "scipy.libs"):
        for p in sorted((site / d).glob("*")) if (site / d).is_dir() else []:
            twin = numpy_libs / p.name
            if d == "scipy.libs" and twin.is_file() and twin.read_bytes() == p.read_bytes():
                continue  # numpy's identical copy, loaded first, serves scipy's dependency (see the docstring)
            out[f"{d}/{p.name}"] = p
    return out


def _dist_info(site: Path, pkg: str, version: str) -> dict:
    out = {}
    for d in sorted(site.glob(f"{pkg}-{version}.dist-info")):
        for rel in _walk(d):
            name = rel.split("/")[-1]
            if name in ("METADATA", "WHEEL") or _LICENCE.match(name) or rel.startswith("licenses/"):
                out[f"{d.name}/{rel}"] = d / rel
    return out


def _deflated_size(data: bytes) -> int:
    c = zlib.compressobj(6, zlib.DEFLATED, -15)  # what zipfile's ZIP_DEFLATED writes
    return len(c.compress(data)) + len(c.flush())


@functools.lru_cache(maxsize=1)
def _build():
    if not sys.platform.startswith("linux"):
        raise RuntimeError("the standalone runtime is built on Linux only (it carries ELF libraries)")
    paths = [str(Path(__file__).resolve().parent.parent)]
    for key in ("purelib", "platlib"):  # the build environment's site-packages (the trace runs without site)
        p = sysconfig.get_paths()[key]
        if p not in paths:
            paths.append(p)
    b = base()
    trace = run_trace(b.executable, paths)
    stdlib = b.stdlib
    dynload = stdlib / "lib-dynload"
    modules = trace["modules"]
    loaded = {str(Path(p).resolve()) for p in trace["maps"]}
    site = Path(trace["numpy_file"]).resolve().parent.parent
    if Path(trace["scipy_file"]).resolve().parent.parent != site:
        raise RuntimeError("numpy and scipy are in different site-packages folders")

    files, parts = {}, {}  # arcname (under resources/python/) -> bytes; arcname -> part

    def add(arc, data, part):
        files[arc] = data
        parts[arc] = part

    # libpython, found from the dynamic loader's point of view through $ORIGIN
    lib = b.libpython
    add(f"lib/{lib.name}", _relocated(lib.read_bytes(), "$ORIGIN"), "libpython")

    # the standard library
    tops, exts = set(ALWAYS_STDLIB), set(ALWAYS_EXTENSIONS)
    for name, f in modules.items():
        if not f:
            continue
        p = Path(f).resolve()
        if p.parent == dynload:
            exts.add(name.split(".")[-1])
        elif p.is_relative_to(stdlib) and not p.is_relative_to(stdlib / "site-packages"):
            tops.add(p.relative_to(stdlib).parts[0].removesuffix(".py"))
    n_pure = 0
    for top in sorted(tops):
        if (stdlib / top).is_dir():
            for rel in _walk(stdlib / top):
                if rel.endswith(".py"):
                    add(f"{_STDLIB_ARC}/{top}/{rel}", (stdlib / top / rel).read_bytes(), "stdlib")
                    n_pure += 1
        elif (stdlib / f"{top}.py").is_file():
            data = (stdlib / f"{top}.py").read_bytes()
            if top.startswith("_sysconfigdata_"):
                data = b.sanitised_sysconfigdata(data.decode()).encode()
            add(f"{_STDLIB_ARC}/{top}.py", data, "stdlib")
            n_pure += 1
    if (stdlib / "LICENSE.txt").is_file():
        add(f"{_STDLIB_ARC}/LICENSE.txt", (stdlib / "LICENSE.txt").read_bytes(), "stdlib")
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    for ext in sorted(exts - set(EXCLUDED_EXTENSIONS)):
        p = dynload / f"{ext}{suffix}"
        if p.is_file():
            add(f"{_DYNLOAD_ARC}/{p.name}", _relocated(p.read_bytes(), "$ORIGIN/../.."), "stdlib")

    # numpy and scipy, with their bundled libraries
    imported = set(modules)
    for pkg in ("numpy", "scipy"):
        for rel, src in _package_files(site, pkg, imported, loaded).items():
            add(f"{_SITE_ARC}/{rel}", src.read_bytes(), pkg)
        for rel, src in _dist_info(site, pkg, trace[pkg]).items():
            add(f"{_SITE_ARC}/{rel}", src.read_bytes(), pkg)
    for rel, src in _libs_files(site).items():
        add(f"{_SITE_ARC}/{rel}", src.read_bytes(), rel.split("/")[0])

    # the libraries the carried extension modules need that are neither carried nor the system's
    vendored = _vendor(files, trace["maps"])
    for soname, data in vendored.items():
        add(f"lib/{soname}", data, "vendored")
    _check_closure(files)

    info = _elf_summary(files)
    fields = {
        "libpython": f"lib/{lib.name}", "version": VERSION, "python": b.version,
        "glibc": info["glibc"], "glibcxx": info["glibcxx"], "cpu": ",".join(trace["cpu_baseline"]),
        "numpy": trace["numpy"], "scipy": trace["scipy"], "needs": ",".join(info["needs"]),
        "interpreter": b.kind,
    }
    text = "".join(f"{k}={v}\n" for k, v in fields.items())
    add("runtime.txt", text.encode(), "runtime.txt")
    out = {PREFIX + k: files[k] for k in sorted(files)}
    meta = {"fields": fields, "parts": {PREFIX + k: v for k, v in parts.items()}, "trace": trace,
            "glibc_file": info["glibc_file"], "glibc_per_file": info["glibc_per_file"],
            "stdlib_modules": sorted(tops),
            "extensions": sorted(exts - set(EXCLUDED_EXTENSIONS)), "vendored": sorted(vendored),
            "stdlib_sources": n_pure}
    return out, meta


def _relocated(data: bytes, runpath: str) -> bytes:
    """``data`` with its RUNPATH set to ``runpath`` (unchanged when it has none)."""
    elf = _Elf(data)
    if not elf.runpath:
        return data
    return elf.with_runpath(runpath)


def _vendor(files: dict, maps: list) -> dict:
    """``{soname: bytes}`` of the non-system libraries the carried lib-dynload modules need."""
    carried = {arc.rsplit("/", 1)[-1] for arc in files}
    by_soname = {}
    for p in maps:
        if ".so" in Path(p).name and Path(p).is_file():
            try:
                so = _Elf(Path(p).read_bytes()).soname
            except ValueError:
                continue
            if so:
                by_soname.setdefault(so, Path(p))
    out = {}
    for arc in sorted(files):
        if not arc.startswith(_DYNLOAD_ARC + "/"):
            continue
        for need in _Elf(files[arc]).needed:
            if need in SYSTEM_LIBS or need in carried or need in out:
                continue
            if need not in by_soname:
                raise RuntimeError(f"{arc} needs {need}, which the trace never loaded: cannot carry it")
            out[need] = _relocated(by_soname[need].read_bytes(), "$ORIGIN")
    return out


def _check_closure(files: dict):
    """Check that the dynamic loader finds every library each carried ELF file needs.

    Simulates one process that loads libpython, then every extension module
    (sorted: lib-dynload, numpy, scipy, as imports happen), as glibc's
    loader searches: a soname already loaded is reused; otherwise the
    object's RUNPATH, or, without one, its RPATH and those of the objects
    that loaded it (``$ORIGIN`` expanded in the bundle); otherwise it must be
    one of :data:`SYSTEM_LIBS`. Raises ``RuntimeError`` listing what is missing.
    """
    elves = {arc: _Elf(data) for arc, data in files.items() if is_elf(data)}

    def dirs(arc, tag):
        folder = arc.rsplit("/", 1)[0]
        out = []
        for v in elves[arc].values(tag)[:1]:
            for d in filter(None, v.split(":")):
                if d.startswith("$ORIGIN"):
                    out.append(os.path.normpath(folder + d[len("$ORIGIN"):]))
        return out

    loaded, missing = set(), []
    roots = [a for a in sorted(elves) if a.startswith("lib/libpython")]
    roots += [a for a in sorted(elves) if ".cpython-" in a]
    for root in roots:
        queue = [(root, [])]
        loaded.add(root.rsplit("/", 1)[-1])
        while queue:
            arc, inherited = queue.pop(0)
            elf = elves[arc]
            runpath = dirs(arc, _DT_RUNPATH)
            own_rpath = [] if runpath else dirs(arc, _DT_RPATH)
            search = runpath if runpath else own_rpath + inherited
            for need in elf.needed:
                if need in loaded or need in SYSTEM_LIBS:
                    continue
                hit = next((f"{d}/{need}" for d in search if f"{d}/{need}" in elves), None)
                if hit is None:
                    missing.append(f"{arc}: {need}")
                    continue
                loaded.add(need)
                queue.append((hit, own_rpath + inherited))
    if missing:
        raise RuntimeError("libraries needed but not carried where the loader looks: " + "; ".join(missing))


def _elf_summary(files: dict) -> dict:
    glibc, glibc_file, glibcxx, needs, per_file = "0", None, "", set(), {}
    carried = {arc.rsplit("/", 1)[-1] for arc in files}
    for arc in sorted(files):
        data = files[arc]
        if not is_elf(data):
            continue
        elf = _Elf(data)
        needs.update(n for n in elf.needed if n not in carried)
        for libname, versions in elf.version_needs().items():
            for v in versions:
                if v.startswith("GLIBC_") and v[6:7].isdigit():
                    if _glibc_key(v) > _glibc_key(per_file.get(arc, "0")):
                        per_file[arc] = v[6:]
                    if _glibc_key(v) > _glibc_key(glibc):
                        glibc, glibc_file = v[6:], arc
                if v.startswith("GLIBCXX_") and (not glibcxx or _glibc_key(v) > _glibc_key(glibcxx)):
                    glibcxx = v[8:]
    unexpected = needs - SYSTEM_LIBS
    if unexpected:
        raise RuntimeError(f"the runtime needs non-system libraries it does not carry: {sorted(unexpected)}")
    return {"glibc": glibc, "glibc_file": glibc_file, "glibcxx": glibcxx, "needs": sorted(needs),
            "glibc_per_file": per_file}


# -- public ----------------------------------------------------------------------------------------
def runtime_files() -> dict[str, bytes]:
    """Every file of the relocatable runtime, ``{arcname: bytes}``, arcnames under ``resources/python/``.

    Computed once per process (a trace of the FMUs in a subprocess, then the
    files copied; a few seconds). Deterministic: the same build environment
    and sources give the same bytes.

    Returns
    -------
    dict of str to bytes
        A new dict each call (sorted by arcname); the bytes are shared.
    """
    return dict(_build()[0])


def runtime_fields() -> dict[str, str]:
    """The ``key=value`` fields of ``resources/python/runtime.txt``."""
    return dict(_build()[1]["fields"])


@functools.lru_cache(maxsize=1)
def runtime_report() -> dict:
    """Sizes of the runtime and what it holds, for the docs.

    Returns
    -------
    dict
        ``fields`` (runtime.txt), ``files`` (count), ``uncompressed`` and
        ``compressed`` (bytes: deflate level 6, as zipfile's ``ZIP_DEFLATED``),
        ``parts`` (``{part: {"files", "uncompressed", "compressed", "glibc"}}``
        for libpython, stdlib, numpy, numpy.libs, scipy, scipy.libs, vendored,
        runtime.txt; ``glibc``:
        the highest version the part's ELF files need), ``largest``
        (the 15 largest files: arcname, uncompressed, compressed),
        ``glibc_file`` (the file needing the highest glibc version),
        ``stdlib_modules``, ``extensions``, ``vendored``,
        ``scipy_subpackages``/``numpy_subpackages`` (carried) and
        ``dropped_subpackages`` (not carried).
    """
    files, meta = _build()
    parts, largest = {}, []
    for arc, data in files.items():
        c = _deflated_size(data)
        p = parts.setdefault(meta["parts"][arc], {"files": 0, "uncompressed": 0, "compressed": 0, "glibc": None})
        g = meta["glibc_per_file"].get(arc[len(PREFIX):])
        if g and (p["glibc"] is None or _glibc_key(g) > _glibc_key(p["glibc"])):
            p["glibc"] = g
        p["files"] += 1
        p["uncompressed"] += len(data)
        p["compressed"] += c
        largest.append((arc, len(data), c))
    largest.sort(key=lambda x: -x[1])
    site = Path(meta["trace"]["numpy_file"]).resolve().parent.parent
    carried, dropped = {}, {}
    for pkg in ("numpy", "scipy"):
        subs = sorted(p.name for p in (site / pkg).iterdir() if p.is_dir() and p.name not in EXCLUDED_DIRS)
        carried[pkg] = [s for s in subs if f"{pkg}.{s}" in meta["trace"]["modules"]]
        dropped[pkg] = [s for s in subs if f"{pkg}.{s}" not in meta["trace"]["modules"]]
    return {
        "fields": dict(meta["fields"]), "files": len(files),
        "uncompressed": sum(p["uncompressed"] for p in parts.values()),
        "compressed": sum(p["compressed"] for p in parts.values()),
        "parts": parts, "largest": largest[:15], "glibc_file": meta["glibc_file"],
        "stdlib_modules": meta["stdlib_modules"], "extensions": meta["extensions"], "vendored": meta["vendored"],
        "numpy_subpackages": carried["numpy"], "scipy_subpackages": carried["scipy"],
        "dropped_subpackages": dropped,
    }


def main(argv=None) -> int:
    """``python -m fmus.standalone``: print :func:`runtime_report` (sizes in MB)."""
    r = runtime_report()
    mb = 1e6
    print(f"runtime: {r['files']} files, {r['uncompressed'] / mb:.1f} MB, deflated {r['compressed'] / mb:.1f} MB")
    for name, p in sorted(r["parts"].items(), key=lambda kv: -kv[1]["uncompressed"]):
        print(f"  {name:12s} {p['files']:5d} files {p['uncompressed'] / mb:7.2f} MB -> {p['compressed'] / mb:6.2f} MB"
              f"  glibc {p['glibc'] or '-'}")
    print("largest:")
    for arc, n, c in r["largest"]:
        print(f"  {n / mb:7.2f} MB -> {c / mb:6.2f} MB  {arc}")
    for k, v in r["fields"].items():
        print(f"{k}={v}")
    print(f"glibc {r['fields']['glibc']} needed by {r['glibc_file']}")
    print("dropped subpackages:", json.dumps(r["dropped_subpackages"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
