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
* ``resources/``: the FMU script (``fmus/<Name>.py``; FMI 3.0: ``fmus/fmi3/<Name>.py``),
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
import io
import os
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
#: The FMUs this project ships: model name -> script in fmus/.
FMUS = {name: FMU_DIR / f"{name}.py" for name in COMPONENTS}
#: Their FMI 3.0 twins: model name -> script in fmus/fmi3/.
FMUS3 = {name: FMU_DIR / "fmi3" / f"{name}.py" for name in COMPONENTS}
#: The FMI versions this project builds.
FMI_VERSIONS = (2, 3)
_DATE = (1980, 1, 1, 0, 0, 0)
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


def c_compiler() -> list[str]:
    """The machine's C compiler: ``$CC``, ``cc``, ``gcc`` or ``clang``, else ziglang's (``pip install ziglang``).

    For the bench's trivial FMUs; the FMU binaries use :func:`zig_cc`.
    """
    if os.environ.get("CC"):
        return os.environ["CC"].split()
    for c in ("cc", "gcc", "clang"):
        p = shutil.which(c)
        if p:
            return [p]
    if importlib.util.find_spec("ziglang") is not None:
        return [sys.executable, "-m", "ziglang", "cc"]
    raise BuildError("no C compiler found for the FMU binary: install one (Debian: apt-get install gcc) "
                     "or run 'pip install ziglang', or set CC")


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
    "linux64": ("x86_64-linux-gnu.2.17", ".so", ["-fPIC", "-ldl", "-lpthread"]),
    # 64-bit Windows, MinGW-w64 headers, linked to the Universal C runtime (ucrtbase.dll through the
    # api-ms-win-crt-* sets), CPython's own C runtime on Windows: one CRT environment. zig's linker
    # writes a content hash where a PE has its time stamp and no PDB path: deterministic bytes.
    "win64": ("x86_64-windows-gnu", ".dll", []),
}


def fmu_binary(platform: str, model_process: bool = False) -> bytes:
    """This project's FMU binary for ``platform`` (a key of :data:`TARGETS`), compiled once per process.

    One translation unit (fmi2_python.c with the platform layer for the target), compiled with zig
    (:func:`zig_cc`) in a temporary folder from copies of the sources, so that no path of the
    building machine can end up in it; ``-s`` leaves no symbol table. The Windows DLL imports only
    KERNEL32.dll and the Universal CRT; Python is loaded at run time on both.
    """
    import fmpy

    target, suffix, flags = TARGETS[platform]
    sources = {p.name: p.read_bytes() for p in NATIVE_SOURCES}
    digest = hashlib.sha256(b"".join(k.encode() + b"\0" + v for k, v in sorted(sources.items())))
    key = f"{platform}:{model_process}:{digest.hexdigest()}"
    if key in _native_cache:
        return _native_cache[key]
    headers = Path(fmpy.__file__).resolve().parent / "c-code"  # the standard FMI 2.0 and 3.0 headers
    missing = [h for h in FMI_HEADERS if not (headers / h).exists()]
    if missing:
        raise BuildError(f"FMI headers {', '.join(missing)} not found in {headers}")
    cc = zig_cc(target)
    out = MODEL_PROCESS if model_process else "fmi2_python" + suffix
    with tempfile.TemporaryDirectory(prefix=f"rdv_{platform}_") as d:
        for h in FMI_HEADERS:
            shutil.copy(headers / h, Path(d) / h)
        for name, data in sources.items():
            (Path(d) / name).write_bytes(data)
        kind = ["-DRENDEZVOUS_MODEL_PROCESS"] if model_process else ["-shared"]
        # the build's identity: copies of one build in a host share a model process (remote.c, Shared)
        kind.append(f'-DRENDEZVOUS_BUILD_ID="{digest.hexdigest()[:32]}"')
        cmd = cc + ["-std=c99", "-O2"] + kind + ["-s", "-Wall", "-I", ".", "fmi2_python.c", "-o", out] + flags
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=d)
        if r.returncode != 0:
            raise BuildError(f"compiling the FMU binary for {platform} failed ({' '.join(cmd)}):\n{r.stderr}")
        data = (Path(d) / out).read_bytes()
    _native_cache[key] = data
    return data


def native_binary() -> bytes:
    """The Linux x86_64 FMU binary (``binaries/linux64``): :func:`fmu_binary` ``("linux64")``."""
    return fmu_binary("linux64")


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


def _binaries(model_identifier: str, fmi_version: int = 2) -> dict:
    """This project's binary (fmus/native/), compiled from its sources, in the FMI version's platform folders
    (FMI 2.0: linux64, win64; FMI 3.0: x86_64-linux, x86_64-windows)."""
    files = {f"binaries/{platform if fmi_version == 2 else PLATFORMS3[platform]}/{model_identifier}{suffix}":
             fmu_binary(platform) for platform, (_, suffix, _) in TARGETS.items()}
    for platform, name in (("linux64", MODEL_PROCESS), ("win64", MODEL_PROCESS + ".exe")):
        folder = platform if fmi_version == 2 else PLATFORMS3[platform]
        files[f"binaries/{folder}/{name}"] = fmu_binary(platform, model_process=True)
    return files


def _check_version(fmi_version) -> int:
    if fmi_version not in FMI_VERSIONS:
        raise BuildError(f"FMI version {fmi_version!r}: this project builds FMI 2.0 and FMI 3.0 FMUs (2 or 3)")
    return fmi_version


def fmu_contents(name: str, standalone: bool = False, fmi_version: int = 2) -> dict:
    """Every file of FMU ``name`` as ``{arcname: bytes}``.

    ``standalone``: carry a relocatable CPython runtime in ``resources/python/``
    (:mod:`fmus.standalone`) instead of the build-machine hint ``resources/python.txt``.
    ``fmi_version``: 2 (FMI 2.0) or 3 (FMI 3.0: the script of ``fmus/fmi3/``, the FMI 3.0 description and
    platform folders, the same binary and bundle).
    """
    _check_version(fmi_version)
    comp = COMPONENTS[name]
    pkg, shared = bundle()
    module = f"{name}_{pkg[4:]}" if fmi_version == 2 else f"{name}_fmi3_{pkg[4:]}"
    files = {f"resources/{k}": v for k, v in shared.items()}
    files[f"resources/{module}.py"] = bundled_script(FMUS[name] if fmi_version == 2 else FMUS3[name], pkg)
    files["resources/slavemodule.txt"] = module.encode()
    files["resources/slaveclass.txt"] = name.encode()
    files["resources/probe_python.py"] = PROBE.read_bytes()
    if standalone:
        from .standalone import runtime_files

        files.update(runtime_files())
    else:
        files[HINTS] = python_config()
    files.update(_binaries(name, fmi_version))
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
    import importlib._bootstrap_external as bootstrap  # the stdlib's pyc writer (py_compile's own)

    tag = sys.implementation.cache_tag
    out = {k: v for k, v in files.items() if PYCACHE not in k}
    if tag is None or not hasattr(bootstrap, "_code_to_hash_pyc"):
        return out
    for arc, src in list(out.items()):
        if not (arc.startswith("resources/") and arc.endswith(".py")) or arc.startswith("resources/python/") \
                or arc == "resources/probe_python.py":  # the standalone runtime's own; a script, not imported
            continue
        folder, _, fname = arc.rpartition("/")
        code = compile(src, fname, "exec", dont_inherit=True)
        out[f"{folder}{PYCACHE}{fname[:-3]}.{tag}.pyc"] = bytes(
            bootstrap._code_to_hash_pyc(code, importlib.util.source_hash(src), True))
    return out


def bundled_script(script: Path, pkg: str) -> bytes:
    """The FMU script ``script`` importing ``fmus``/``models`` from the bundle ``pkg`` (``resources/<module>.py``)."""
    text = re.sub(r"^from (fmus|models)\.", rf"from {pkg}.\1.", script.read_text(), flags=re.MULTILINE)
    return text.encode()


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


def write_zip(path: Path, files: dict):
    """Write ``files`` as a zip archive with fixed timestamps and order (deterministic bytes)."""
    buf = io.BytesIO()
    order = ["modelDescription.xml"] + sorted(k for k in files if k != "modelDescription.xml")
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for arc in order:
            info = zipfile.ZipInfo(arc, date_time=_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if arc.startswith("binaries/") else 0o644) << 16
            z.writestr(info, files[arc])
    path.write_bytes(buf.getvalue())


def write_fmu(path, files: dict) -> Path:
    """Write the FMU archive ``path`` (:func:`write_zip`), atomically: never a half-written FMU; return ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".fmu.tmp")
    write_zip(tmp, files)
    tmp.replace(path)
    return path


def build(name: str, out_dir, standalone: bool = False, fmi_version: int = 2) -> Path:
    """Build FMU ``name`` (a key of :data:`FMUS`) into ``out_dir``; return its path.

    ``standalone``: with its own Python runtime; ``fmi_version``: 2 or 3 (see :func:`fmu_contents`).
    """
    if name not in FMUS:
        raise KeyError(f"unknown FMU {name!r}; known: {', '.join(FMUS)}")
    return write_fmu(Path(out_dir) / f"{name}.fmu", fmu_contents(name, standalone=standalone,
                                                                 fmi_version=fmi_version))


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


def build_all(out_dir="build/fmus", names=None, standalone: bool = False, fmi_version: int = 2) -> list[Path]:
    """Build every FMU (or those in ``names``) into ``out_dir``."""
    return [build(n, out_dir, standalone=standalone, fmi_version=fmi_version) for n in (names or FMUS)]


def sources_mtime() -> float:
    """Newest modification time of everything an FMU (FMI 2.0 or 3.0) is built from."""
    paths = (list((ROOT / "models").rglob("*.py")) + list(FMU_DIR.glob("*.py")) + list(FMU_DIR.glob("fmi3/*.py"))
             + [p for p in NATIVE_SOURCES if p.exists()] + [PROBE])
    return max(p.stat().st_mtime for p in paths)
