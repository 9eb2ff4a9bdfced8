"""Build the FMUs: self-contained, deterministic FMI 2.0 and FMI 3.0 co-simulation archives.

Each ``.fmu`` holds

* ``modelDescription.xml`` generated from the component's declaration
  (:mod:`fmus.modeldescription`: FMI 2.0, or FMI 3.0 with ``fmi_version=3``),
* this project's FMU binary (``fmus/native/``, compiled with zig; one binary exports the FMI 2.0 and
  the FMI 3.0 functions) as ``binaries/linux64/<modelIdentifier>.so`` and
  ``binaries/win64/<modelIdentifier>.dll`` (FMI 3.0: ``binaries/x86_64-linux/``,
  ``binaries/x86_64-windows/``, the same bytes), and the
  script it runs on a candidate interpreter, ``resources/probe_python.py``,
* ``resources/python.txt``, the one file of build-machine hints (the interpreter that built it),
  or, in a standalone build, a relocatable CPython runtime in ``resources/python/``
  (:mod:`fmus.standalone`),
* ``resources/``: the FMU script (generated from the component's declaration, :func:`fmu_script`),
  pythonfmu's Python package, and this
  project's ``models`` package with :mod:`fmus.slave`, bundled under a
  package name that carries a hash of their sources (``rdv_<hash>``), so
  that FMUs from different versions of this project can share one Python
  interpreter without their modules colliding, while FMUs of one build, FMI
  2.0 and FMI 3.0 alike, share one copy,
* ``documentation/index.html``: the variables table.

Building is deterministic: same sources, same bytes, same GUID (fixed
timestamps and file order in the archive; the GUID is a hash of the
content without the hints file and the bytecode, so it does not depend on where the build ran
or with which Python; the bytes, with the bytecode of the building Python's version, do).
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pythonfmu

from models.components import COMPONENTS

from .modeldescription import deterministic_guid, model_description, model_description3, variables_table

ROOT = Path(__file__).resolve().parent.parent
FMU_DIR = Path(__file__).resolve().parent
#: The FMUs this project ships, by model name: one per component declared in :mod:`models.components`
#: (FMI 2.0 and FMI 3.0 alike; each FMU's script is generated from the declaration, :func:`fmu_script`).
FMUS = tuple(COMPONENTS)
#: The FMI versions this project builds.
FMI_VERSIONS = (2, 3)
_PYTHONFMU = Path(pythonfmu.__file__).resolve().parent


def _py_files(folder: Path, base: Path):
    for p in sorted(folder.rglob("*.py")):
        if "__pycache__" not in p.parts:
            yield p.relative_to(base).as_posix(), p.read_bytes()


def bundle() -> tuple[str, dict]:
    """``(package_name, {arcname: bytes})`` of the shared Python code for ``resources/``."""
    files = dict(_py_files(ROOT / "models", ROOT))
    for name in ("__init__.py", "slave.py"):
        files[f"fmus/{name}"] = (FMU_DIR / name).read_bytes()
    for arc, data in files.items():
        text = data.decode("utf-8")
        if arc.startswith("models/") and re.search(r"^\s*(from|import)\s+(models|fmus|orchestrator)\b",
                                                   text, re.MULTILINE):
            raise RuntimeError(f"{arc}: absolute import of a project package; models/ must use relative "
                               "imports to be bundled")
    h = hashlib.sha256()
    for arc in sorted(files):
        h.update(arc.encode() + b"\0" + files[arc] + b"\0")
    h.update(pythonfmu.__version__.encode())
    pkg = f"rdv_{h.hexdigest()[:12]}"
    out = {f"{pkg}/__init__.py": b'"""rendezvous-fmu models bundled into an FMU."""\n'}
    for arc, data in files.items():
        out[f"{pkg}/{arc}"] = data
    for arc, data in _py_files(_PYTHONFMU, _PYTHONFMU.parent):
        if not arc.startswith("pythonfmu/tests/"):
            out[arc] = data
    return pkg, out


class BuildError(RuntimeError):
    """The FMUs could not be built (e.g. no C compiler for the FMU binary)."""


NATIVE_DIR = FMU_DIR / "native"
NATIVE_SRC = NATIVE_DIR / "fmi2_python.c"
#: Every file the FMU binary is compiled from (one translation unit: fmi2_python.c includes the rest).
NATIVE_SOURCES = (NATIVE_SRC, NATIVE_DIR / "fmi3_python.c", NATIVE_DIR / "remote.c", NATIVE_DIR / "platform.h",
                  NATIVE_DIR / "platform_posix.c", NATIVE_DIR / "platform_win32.c")
#: The model process's program, beside the FMU binary (fmus/native/remote.c): the same sources compiled with
#: RENDEZVOUS_MODEL_PROCESS into an executable (``.exe`` on Windows).
MODEL_PROCESS = "rendezvous-model-process"
#: The standard FMI headers the binary is compiled against (fmpy's copies: FMI 2.0.4 and FMI 3.0).
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h",
               "fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
#: The script the binary runs on a candidate interpreter (resources/probe_python.py).
PROBE = NATIVE_DIR / "probe.py"
#: The one file of build-machine hints: the interpreter recorded at build time. It is left out of
#: the GUID, so the GUID does not depend on where the project or its virtual environment lies.
HINTS = "resources/python.txt"
#: The FMU's GUID, which the binary compares with the one the host passes to fmi2Instantiate (a host whose
#: model description is not this FMU's is refused). Derived from the content, so left out of the GUID.
GUID_FILE = "resources/guid.txt"
#: The file that marks a standalone FMU's runtime (fmus/standalone.py).
RUNTIME_MARK = "resources/python/runtime.txt"
_native_cache: dict = {}


def zig_cc(target: str) -> list[str]:
    """ziglang's C compiler cross-compiling for ``target``: ``python -m ziglang cc -target <target>``.

    The FMU binaries are compiled with zig on every machine: the same compiler everywhere (the same
    bytes, so the same GUID, from any build machine), a Windows DLL from Linux, and a Linux binary
    against glibc 2.17 that runs on any Linux of the last decade. Its first use on a machine also
    compiles the target's C library into zig's cache (two or three minutes for Windows).
    """
    if importlib.util.find_spec("ziglang") is None:
        raise BuildError(f"the FMU binary for {target} is compiled with zig, which is missing: "
                         "pip install ziglang")
    return [sys.executable, "-m", "ziglang", "cc", "-target", target]


#: The FMI 3.0 name of each FMI 2.0 platform folder (the binary is the same file: it exports both APIs).
PLATFORMS3 = {"linux64": "x86_64-linux", "win64": "x86_64-windows"}
#: The FMU binaries: FMI 2.0 platform folder -> (zig target, file suffix, extra flags).
TARGETS = {
    # x86_64 Linux, glibc 2.17 or newer (posix_spawn, clock_gettime, dlopen in libdl)
    # -rtlib=none: the binary needs no symbol of zig's compiler_rt (-z defs makes the link fail should it ever
    # need one), so a cold zig cache does not compile compiler_rt first (about 10 s on a loaded 2-core machine);
    # the bytes are the same as with it
    "linux64": ("x86_64-linux-gnu.2.17", ".so", ["-fPIC", "-ldl", "-lpthread", "-rtlib=none", "-Wl,-z,defs"]),
    # 64-bit Windows, MinGW-w64 headers, linked to the Universal C runtime (ucrtbase.dll through the
    # api-ms-win-crt-* sets), CPython's own C runtime on Windows: one CRT environment. zig's linker
    # writes a content hash where a PE has its time stamp and no PDB path: deterministic bytes.
    # (it needs compiler_rt: ___chkstk_ms)
    "win64": ("x86_64-windows-gnu", ".dll", []),
}


def host_platform() -> str | None:
    """The platform folder (a key of :data:`TARGETS`) whose binary runs on this machine, or None."""
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    return "linux64" if sys.platform.startswith("linux") else "win64" if sys.platform == "win32" else None


def host_platforms() -> tuple:
    """The platforms an FMU built for use on this machine carries (:func:`ensure_built`): the host's, or
    every one of :data:`TARGETS` on a machine that runs none of them."""
    host = host_platform()
    return (host,) if host else tuple(TARGETS)


def _check_platforms(platforms) -> tuple:
    """``platforms`` (None: every one of :data:`TARGETS`) as a tuple in :data:`TARGETS`' order."""
    if platforms is None:
        return tuple(TARGETS)
    unknown = sorted(set(platforms) - set(TARGETS))
    if unknown or not platforms:
        raise BuildError(f"platforms {', '.join(unknown) or '(none)'}: this project builds {', '.join(TARGETS)}")
    return tuple(p for p in TARGETS if p in platforms)


def fmu_binary(platform: str, model_process: bool = False) -> bytes:
    """This project's FMU binary for ``platform`` (a key of :data:`TARGETS`), compiled once per process
    (:func:`fmu_binaries`); ``model_process``: the model process's program instead of the shared library."""
    return fmu_binaries([(platform, model_process)])[(platform, model_process)]


def fmu_binaries(wanted) -> dict:
    """``{(platform, model_process): bytes}`` of :func:`fmu_binary` for every pair in ``wanted``, those not yet
    compiled in this process compiled at the same time (one zig process each).

    One translation unit (fmi2_python.c with the platform layer for the target), compiled with zig
    (:func:`zig_cc`) in a temporary folder from copies of the sources, so that no path of the
    building machine can end up in it; ``-s`` leaves no symbol table. The Windows DLL imports only
    KERNEL32.dll and the Universal CRT; Python is loaded at run time on both.
    """
    sources = {p.name: p.read_bytes() for p in NATIVE_SOURCES}
    digest = hashlib.sha256(b"".join(k.encode() + b"\0" + v for k, v in sorted(sources.items()))).hexdigest()
    keys = {w: f"{w[0]}:{w[1]}:{digest}" for w in dict.fromkeys(wanted)}
    todo = [w for w, k in keys.items() if k not in _native_cache]
    if todo:
        import fmpy

        headers = Path(fmpy.__file__).resolve().parent / "c-code"  # the standard FMI 2.0 and 3.0 headers
        missing = [h for h in FMI_HEADERS if not (headers / h).exists()]
        if missing:
            raise BuildError(f"FMI headers {', '.join(missing)} not found in {headers}")
        with tempfile.TemporaryDirectory(prefix="rdv_native_") as root:
            jobs = []
            try:
                for platform, model_process in todo:
                    target, suffix, flags = TARGETS[platform]
                    d = Path(root) / f"{platform}-{int(model_process)}"
                    d.mkdir()
                    for h in FMI_HEADERS:
                        shutil.copy(headers / h, d / h)
                    for name, data in sources.items():
                        (d / name).write_bytes(data)
                    out = MODEL_PROCESS if model_process else "fmi2_python" + suffix
                    kind = ["-DRENDEZVOUS_MODEL_PROCESS"] if model_process else ["-shared"]
                    # the build's identity: copies of one build in a host share a model process (remote.c, Shared)
                    kind.append(f'-DRENDEZVOUS_BUILD_ID="{digest[:32]}"')
                    cmd = zig_cc(target) + ["-std=c99", "-O2"] + kind + ["-s", "-Wall", "-I", ".", "fmi2_python.c",
                                                                         "-o", out] + flags
                    log = open(d / "compiler.log", "w+")  # noqa: SIM115 (closed below)
                    jobs.append(((platform, model_process), cmd, d / out, log,
                                 subprocess.Popen(cmd, cwd=d, stdout=log, stderr=subprocess.STDOUT, text=True)))
                for w, cmd, out, log, proc in jobs:
                    if proc.wait() != 0:
                        log.seek(0)
                        raise BuildError(f"compiling the FMU binary for {w[0]} failed ({' '.join(cmd)}):\n{log.read()}")
                    _native_cache[keys[w]] = out.read_bytes()
            finally:
                for _, _, _, log, proc in jobs:
                    if proc.poll() is None:
                        proc.kill()
                        proc.wait()
                    log.close()
    return {w: _native_cache[k] for w, k in keys.items()}


def windows_binary() -> bytes:
    """The 64-bit Windows FMU binary (``binaries/win64``): :func:`fmu_binary` ``("win64")``."""
    return fmu_binary("win64")


def python_config() -> bytes:
    """resources/python.txt: the build-machine hint, the interpreter a non-Python host tries third.

    Only a hint: the binary runs it on ``probe_python.py`` like any other candidate
    (fmus/native/fmi2_python.c), and it is left out of the GUID.
    """
    return (f"# the interpreter that built this FMU; a host that is not Python tries it after "
            f"RENDEZVOUS_FMU_PYTHON\npython={sys.executable}\n").encode()


def _binaries(model_identifier: str, fmi_version: int = 2, platforms=None) -> dict:
    """This project's binary (fmus/native/), compiled from its sources, in the FMI version's platform folders
    (FMI 2.0: linux64, win64; FMI 3.0: x86_64-linux, x86_64-windows), with the model process's program beside
    it; ``platforms``: those of :data:`TARGETS` only (None: every one)."""
    platforms = _check_platforms(platforms)
    compiled = fmu_binaries([(p, mp) for p in platforms for mp in (False, True)])  # all at once
    files = {}
    for platform in platforms:
        suffix = TARGETS[platform][1]
        folder = platform if fmi_version == 2 else PLATFORMS3[platform]
        files[f"binaries/{folder}/{model_identifier}{suffix}"] = compiled[(platform, False)]
        exe = ".exe" if platform == "win64" else ""
        files[f"binaries/{folder}/{MODEL_PROCESS}{exe}"] = compiled[(platform, True)]
    return files


def _check_version(fmi_version) -> int:
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"FMI version {fmi_version!r}: this project builds FMI 2.0 and FMI 3.0 FMUs (2 or 3)")
    return fmi_version


def fmu_contents(name: str, standalone: bool = False, fmi_version: int = 2, platforms=None) -> dict:
    """Every file of FMU ``name`` as ``{arcname: bytes}``.

    ``standalone``: carry a relocatable CPython runtime in ``resources/python/``
    (:mod:`fmus.standalone`) instead of the build-machine hint ``resources/python.txt``.
    ``fmi_version``: 2 (FMI 2.0) or 3 (FMI 3.0: the FMI 3.0 slave class, description and
    platform folders, the same binary and bundle).
    ``platforms``: the binaries to carry, keys of :data:`TARGETS` (None: every one; an FMU for this machine
    only, :func:`host_platforms`, spares the cross-compilation). The bytes and the GUID are a function of
    the sources, the version, the kind and the platforms.
    """
    _check_version(fmi_version)
    platforms = _check_platforms(platforms)
    comp = COMPONENTS[name]
    pkg, shared = bundle()
    module = f"{name}_{pkg[4:]}" if fmi_version == 2 else f"{name}_fmi3_{pkg[4:]}"
    files = {f"resources/{k}": v for k, v in shared.items()}
    files[f"resources/{module}.py"] = fmu_script(name, pkg, fmi_version)
    files["resources/slavemodule.txt"] = module.encode()
    files["resources/slaveclass.txt"] = name.encode()
    files["resources/probe_python.py"] = PROBE.read_bytes()
    if standalone:
        from .standalone import runtime_files

        files.update(runtime_files())
    else:
        files[HINTS] = python_config()
    files.update(_binaries(name, fmi_version, platforms))
    files["documentation/index.html"] = documentation(comp, name if fmi_version == 2 else f"{name} (FMI 3.0)",
                                                      standalone)
    files = with_bytecode(files)
    tool = f"rendezvous-fmu (pythonfmu {pythonfmu.__version__})"
    describe = model_description if fmi_version == 2 else model_description3
    draft = describe(comp, generation_tool=tool, needs_execution_tool=not standalone)
    guid = deterministic_guid(draft.encode(), *[k.encode() + b"\0" + files[k] for k in sorted(files)
                                                if k != HINTS and PYCACHE not in k])
    files["modelDescription.xml"] = describe(comp, guid, generation_tool=tool,
                                             needs_execution_tool=not standalone).encode()
    files[GUID_FILE] = guid.encode()  # derived from the rest, so outside the hash
    return files


#: Where the bytecode of a bundled module goes, beside it (Python's own layout).
PYCACHE = "/__pycache__/"
_pyc_cache: dict = {}


def with_bytecode(files: dict) -> dict:
    """``files`` with the bytecode of every bundled module beside it, as this Python writes its own cache:
    ``resources/<dir>/__pycache__/<module>.<cache tag>.pyc``, hash-checked (the pyc holds the source's
    hash, which the import compares with the file's: a pyc is never used for another source, and its
    bytes do not depend on timestamps).

    Without it the FMU's Python compiles the bundle from source whenever it is extracted, about 85 ms
    at every run. A host running another Python version (another cache tag) ignores the files and
    compiles, as before. The bytecode is left out of the GUID (:func:`fmu_contents`): it is derived from
    the sources, which are in it.
    """
    import py_compile

    tag = sys.implementation.cache_tag
    out = {k: v for k, v in files.items() if PYCACHE not in k}
    if tag is None:
        return out
    with tempfile.TemporaryDirectory(prefix="rdv_pyc_") as d:
        source, pyc = Path(d) / "module.py", Path(d) / "module.pyc"
        for arc, src in list(out.items()):
            if not (arc.startswith("resources/") and arc.endswith(".py")) or arc.startswith("resources/python/") \
                    or arc == "resources/probe_python.py":  # the standalone runtime's own; a script, not imported
                continue
            folder, _, fname = arc.rpartition("/")
            key = (fname, hashlib.sha256(src).digest())
            if key not in _pyc_cache:  # each FMU of a build carries the same bundle: compiled once
                source.write_bytes(src)
                # dfile: the file name the code objects carry, the module's own name only (no path of this machine)
                py_compile.compile(str(source), cfile=str(pyc), dfile=fname, doraise=True,
                                   invalidation_mode=py_compile.PycInvalidationMode.CHECKED_HASH)
                _pyc_cache[key] = pyc.read_bytes()
            out[f"{folder}{PYCACHE}{fname[:-3]}.{tag}.pyc"] = _pyc_cache[key]
    return out


def fmu_script(name: str, pkg: str = "", fmi_version: int = 2) -> bytes:
    """The script of FMU ``name`` (``resources/<module>.py``), generated from its declaration: the slave class
    over :class:`fmus.slave.ComponentSlave` (FMI 3.0: ``ComponentSlave3``) with the component class of
    :mod:`models.components`, importing them from the bundle ``pkg`` (``""``: from this checkout)."""
    comp = COMPONENTS[name]
    base = "ComponentSlave" if fmi_version == 2 else "ComponentSlave3"
    prefix = f"{pkg}." if pkg else ""
    return (f'"""FMI {fmi_version}.0 FMU {name}: {comp.__name__} of models.components (generated by fmus.build)."""\n'
            f"\nfrom {prefix}fmus.slave import {base}\nfrom {prefix}models.components import {comp.__name__}\n"
            f"\n\nclass {name}({base}):\n    component = {comp.__name__}\n").encode()


def requirements_html(standalone: bool) -> str:
    """What the FMU needs where it runs, and how it finds it (the documentation's second section)."""
    from .native.probe import MIN_NUMPY, MIN_PYTHON, MIN_SCIPY

    py, np_, sp = (".".join(map(str, v)) for v in (MIN_PYTHON, MIN_NUMPY, MIN_SCIPY))
    modes = ("<p>In a Python host (fmpy, ...) whose own Python cannot run the model, and wherever "
             "<code>RENDEZVOUS_FMU_ISOLATE=1</code> is set, the model runs in a process of its own "
             "(<code>binaries/&lt;platform&gt;/rendezvous-model-process</code>, <code>.exe</code> on Windows; one "
             "for the FMUs of one build, <code>RENDEZVOUS_FMU_ISOLATE=fmu</code>: one per FMU), to which the binary "
             "forwards every call; <code>RENDEZVOUS_FMU_ISOLATE=0</code> forbids that. See the project's "
             "<code>docs/export.md</code>.</p>")
    if standalone:
        from .standalone import runtime_fields

        f = runtime_fields()
        return ("<h2>What it needs</h2><p>Nothing beyond the FMU: it carries its own CPython " + f["python"]
                + ", numpy " + f["numpy"] + " and scipy " + f["scipy"] + " in "
                "<code>resources/python/</code> (<code>needsExecutionTool=\"false\"</code>). "
                "It runs on Linux x86_64 with glibc " + f["glibc"] + " or newer and a CPU with numpy's baseline ("
                + f["cpu"] + "); <code>resources/python/runtime.txt</code> names the system libraries it expects. "
                "On Windows it needs a Python as the default FMU does.</p>" + modes)
    return ("<h2>What it needs</h2><p>A CPython " + py + " or newer with numpy &gt;= " + np_ + " and scipy &gt;= "
            + sp + " where it runs (<code>needsExecutionTool=\"true\"</code>): the binary looks for one in this order: "
            "<code>RENDEZVOUS_FMU_PYTHON</code> (an executable, or a virtual environment's folder), the interpreter "
            "recorded at build time (<code>resources/python.txt</code>), then <code>python3</code> on "
            "<code>PATH</code>; in a Python host, the host's own interpreter first. A standalone build "
            "(<code>rendezvous build --standalone</code>) carries its own and needs none.</p>" + modes)


def documentation(comp, heading: str, standalone: bool = False) -> bytes:
    """``documentation/index.html`` of the component class ``comp``: its description, what it needs where it runs
    (:func:`requirements_html`) and its variables table."""
    return (f"<html><head><meta charset='utf-8'><title>{comp.NAME}</title></head><body>"
            f"<h1>{heading}</h1><p>{comp.DESCRIPTION}</p>{requirements_html(standalone)}"
            f"{variables_table(comp, 'html')}</body></html>\n").encode()


def write_zip(path, files: dict):
    """Write the FMU ``files`` as a zip archive (:func:`fmus.ziparchive.write_zip`: fixed timestamps and order,
    ``modelDescription.xml`` first, the binaries executable): deterministic bytes."""
    from .ziparchive import write_zip as deterministic_zip

    deterministic_zip(path, files, first="modelDescription.xml", executable=lambda arc: arc.startswith("binaries/"))


def write_fmu(path, files: dict) -> Path:
    """Write the FMU archive ``path`` (:func:`write_zip`), atomically: never a half-written FMU; return ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".fmu.tmp")
    write_zip(tmp, files)
    tmp.replace(path)
    return path


def build(name: str, out_dir, standalone: bool = False, fmi_version: int = 2, platforms=None) -> Path:
    """Build FMU ``name`` (one of :data:`FMUS`) into ``out_dir``; return its path.

    ``standalone``: with its own Python runtime; ``fmi_version``: 2 or 3; ``platforms``: the binaries it
    carries, None: every platform's (see :func:`fmu_contents`).
    """
    if name not in FMUS:
        raise KeyError(f"unknown FMU {name!r}; known: {', '.join(FMUS)}")
    return write_fmu(Path(out_dir) / f"{name}.fmu", fmu_contents(name, standalone=standalone,
                                                                 fmi_version=fmi_version, platforms=platforms))


def is_standalone(path) -> bool:
    """Whether the FMU archive at ``path`` carries its own Python runtime (a standalone build)."""
    try:
        with zipfile.ZipFile(path) as z:
            return RUNTIME_MARK in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def fmi_version_of(path) -> int:
    """The FMI version (2 or 3) of this project's FMU archive at ``path``: 3 when it has FMI 3.0 platform folders."""
    try:
        with zipfile.ZipFile(path) as z:
            return 3 if any(n.startswith(f"binaries/{PLATFORMS3['linux64']}/") for n in z.namelist()) else 2
    except (OSError, zipfile.BadZipFile):
        return 2


def platforms_of(path) -> tuple:
    """The platforms (keys of :data:`TARGETS`) whose binary this project's FMU archive at ``path`` carries."""
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
    except (OSError, zipfile.BadZipFile):
        return ()
    return tuple(p for p, (_, suffix, _) in TARGETS.items()
                 if any(n.startswith((f"binaries/{p}/", f"binaries/{PLATFORMS3[p]}/")) and n.endswith(suffix)
                        for n in names))


def build_all(out_dir="build/fmus", names=None, standalone: bool = False, fmi_version: int = 2,
              platforms=None) -> list[Path]:
    """Build every FMU (or those in ``names``) into ``out_dir`` (``platforms``: as :func:`build`)."""
    return [build(n, out_dir, standalone=standalone, fmi_version=fmi_version, platforms=platforms)
            for n in (names or FMUS)]


def sources_mtime() -> float:
    """Newest modification time of everything an FMU (FMI 2.0 or 3.0) is built from."""
    paths = (list((ROOT / "models").rglob("*.py")) + list(FMU_DIR.glob("*.py"))
             + [p for p in NATIVE_SOURCES if p.exists()] + [PROBE])
    return max(p.stat().st_mtime for p in paths)


def stale(path, fmi_version=None, platforms=None) -> str | None:
    """Why this project's FMU at ``path`` must be built (again) for a use, or None when it serves as it is.

    ``fmi_version`` (2, 3, None: either): the version the use needs; ``platforms``: the binaries it needs
    (None: every platform's, as an export does). An FMU with more platforms than needed serves; one built for
    this machine only (:func:`host_platforms`) does not serve an export.
    """
    p = Path(path)
    if not p.exists():
        return "missing"
    if p.stat().st_mtime < sources_mtime():
        return "older than its sources"
    have = fmi_version_of(p)
    if fmi_version and have != fmi_version:
        return f"FMI {have}.0, not the FMI {fmi_version}.0 asked"
    lacking = [q for q in _check_platforms(platforms) if q not in platforms_of(p)]
    if lacking:
        return f"no {', '.join(lacking)} binary"
    return None


def ensure_built(names, fmu_dir, fmi_version=None, export: bool = False, log=None) -> dict:
    """Build those of this project's FMUs ``names`` in ``fmu_dir`` that are :func:`stale`; return
    ``{name: path}`` of all of them.

    One message (``log``) names what is built and why, before anything is. An FMU is rebuilt as the kind it was:
    a standalone FMU (``rendezvous build --standalone``, an export) stays standalone, with every platform's
    binary; an FMI 3.0 FMU stays FMI 3.0 unless ``fmi_version`` asks for the other. ``fmi_version``: the version
    to build a missing FMU as (None: FMI 2.0). ``export``: the FMUs leave this machine (``rendezvous pack``), so
    they need every platform's binary; else this machine's (:func:`host_platforms`) is enough, and a missing FMU
    is built with it only: a first run does not wait for the cold start of zig's Windows C runtime (minutes).
    A newly made ``fmu_dir`` is named in the message.
    """
    platforms = None if export else host_platforms()
    out, todo = {}, []
    for n in dict.fromkeys(names):
        p = Path(fmu_dir) / f"{n}.fmu"
        out[n] = str(p)
        why = stale(p, fmi_version, platforms)
        if why:
            standalone = p.exists() and is_standalone(p)
            want = fmi_version or (fmi_version_of(p) if p.exists() else 2)
            todo.append((n, why, standalone, want))
    if todo:
        if log:
            kinds = sorted({", ".join(k for k, on in (("FMI 3.0", w == 3), ("standalone", s)) if on)
                            for _, _, s, w in todo} - {""})
            only = _check_platforms(platforms)
            where = "" if only == tuple(TARGETS) or all(s for _, _, s, _ in todo) else \
                (", the default ones" if any(s for _, _, s, _ in todo) else "") + \
                f" with the {', '.join(only)} binary only ('rendezvous build' builds every platform's)"
            new = "" if Path(fmu_dir).is_dir() else f" (a new folder: {Path(fmu_dir).resolve()})"
            log(f"building {', '.join(f'{n} ({why})' for n, why, _, _ in todo)} into {fmu_dir}{new}"
                + (f" as {'; '.join(kinds)}" if kinds else "") + where)
        for n, _, standalone, want in todo:
            build(n, fmu_dir, standalone=standalone, fmi_version=want, platforms=None if standalone else platforms)
    return out
