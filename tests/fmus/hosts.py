"""Hosts for the no-Python tests: the C host (``native_host.c``), the same loop through fmpy, and a
mount namespace in which every Python installation of the machine is hidden.

A *description* (a small text file, see the header of ``native_host.c``) says which FMUs run, which
values are set before initialisation, how outputs feed inputs, the Gauss-Seidel order, the step and
the number of steps, and which outputs to print. ``native_host --system FILE`` runs it in C;
:func:`run_fmpy` runs exactly the same FMI calls, in the same order, through ``fmpy.fmi2.FMU2Slave``,
reading the same file. Both give a CSV text (``%.17g``), so they can be compared bit for bit
(:func:`compare`).
"""

from __future__ import annotations

import glob
import os
import re
import shlex
import shutil
import struct
import subprocess
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urlparse

HERE = Path(__file__).resolve().parent
HOST_SRC = HERE / "native_host.c"
TYPES = {"Real": "real", "Integer": "integer", "Enumeration": "integer", "Boolean": "boolean"}


# -- the C host --------------------------------------------------------------------------------------
def compile_host(out: Path, src: Path = HOST_SRC, libs=("-ldl",), cc=None) -> Path | None:
    """Compile a test host (default ``native_host.c``) to ``out``; None when there is no C compiler.

    ``cc``: the compiler command (a list; default the machine's ``cc``, ``gcc`` or ``clang``).
    """
    import fmpy

    if cc is None:
        found = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
        if found is None:
            return None
        cc = [found]
    headers = os.path.join(os.path.dirname(fmpy.__file__), "c-code")
    subprocess.run([*cc, "-std=c99", "-O2", "-Wall", "-I", headers, str(src), "-o", str(out), *libs],
                   check=True, capture_output=True, text=True)
    return Path(out)


# -- descriptions --------------------------------------------------------------------------------------
@dataclass
class Component:
    name: str
    guid: str
    binary: str
    resources: str  # file: URI of the resources folder


@dataclass
class Description:
    components: list = field(default_factory=list)  # Component, in instantiation order
    values: list = field(default_factory=list)  # (type, component, vr, value) set before initialisation
    connections: list = field(default_factory=list)  # (type, src, src_vr, dst, dst_vr)
    order: list = field(default_factory=list)
    step: float = 1.0
    steps: int = 0
    start: float = 0.0
    outputs: list = field(default_factory=list)  # (type, component, vr, label)

    def text(self) -> str:
        lines = ["# closed-loop description for tests/fmus/native_host.c (--system) and hosts.run_fmpy"]
        for c in self.components:
            lines += [f"fmu {c.name}", f"guid {c.name} {c.guid}", f"binary {c.name} {c.binary}",
                      f"resources {c.name} {c.resources}"]
        for typ, comp, vr, v in self.values:
            lines.append(f"{typ} {comp} {vr} {_fmt(typ, v)}")
        for typ, a, avr, b, bvr in self.connections:
            lines.append(f"connect {typ} {a} {avr} {b} {bvr}")
        lines.append("order " + " ".join(self.order or [c.name for c in self.components]))
        lines += [f"step {self.step!r}", f"steps {self.steps}", f"start {self.start!r}"]
        for typ, comp, vr, label in self.outputs:
            if re.search(r"[\s,]", label):
                raise ValueError(f"output label {label!r}: no blanks or commas")
            lines.append(f"output {typ} {comp} {vr} {label}")
        return "\n".join(lines) + "\n"

    def write(self, path) -> Path:
        Path(path).write_text(self.text())
        return Path(path)


def _fmt(typ, v):
    if typ == "real":
        return repr(float(v))  # shortest text that reads back to the same double (strtod and float)
    if typ == "boolean":
        return "1" if v else "0"
    return str(int(v))


def parse(path) -> Description:
    """Read a description file (the same grammar as ``native_host.c``)."""
    d = Description()
    order = None
    comps = {}
    for ln in Path(path).read_text().splitlines():
        tok = ln.split()
        if not tok or tok[0].startswith("#"):
            continue
        key = tok[0]
        rest = ln.split(None, 2)[2].strip() if len(tok) > 2 else ""
        if key == "fmu":
            comps[tok[1]] = Component(tok[1], "", "", "")
            d.components.append(comps[tok[1]])
        elif key == "guid":
            comps[tok[1]].guid = rest
        elif key == "binary":
            comps[tok[1]].binary = rest
        elif key == "resources":
            comps[tok[1]].resources = rest
        elif key in ("real", "integer", "boolean"):
            v = float(tok[3]) if key == "real" else int(tok[3])
            d.values.append((key, tok[1], int(tok[2]), v))
        elif key == "connect":
            d.connections.append((tok[1], tok[2], int(tok[3]), tok[4], int(tok[5])))
        elif key == "order":
            order = tok[1:]
        elif key == "step":
            d.step = float(tok[1])
        elif key == "steps":
            d.steps = int(tok[1])
        elif key == "start":
            d.start = float(tok[1])
        elif key == "output":
            d.outputs.append((tok[1], tok[2], int(tok[3]), ln.split(None, 4)[4].strip()))
        else:
            raise ValueError(f"{path}: unknown directive {key!r}")
    d.order = order or [c.name for c in d.components]
    return d


def groups(d: Description) -> list:
    """Connections of one (source, destination, type), in the order of their first appearance:
    ``[(type, src, [src_vr...], dst, [dst_vr...])]`` (as native_host.c groups them)."""
    out = {}
    for typ, a, avr, b, bvr in d.connections:
        g = out.setdefault((a, b, typ), (typ, a, [], b, []))
        g[2].append(avr)
        g[4].append(bvr)
    return list(out.values())


# -- building descriptions from FMUs and SSDs ---------------------------------------------------------
def extract(fmu, dest) -> Path:
    """Unzip ``fmu`` into ``dest`` (once) and return ``dest``."""
    dest = Path(dest)
    if not (dest / "modelDescription.xml").exists():
        dest.mkdir(parents=True, exist_ok=True)
        with zipfile.ZipFile(fmu) as z:
            z.extractall(dest)
    return dest


def component(name, fmu, unzip_root) -> tuple[Component, object]:
    """The description entry of FMU ``fmu`` as component ``name`` (extracted under ``unzip_root``),
    and its model description."""
    import fmpy

    md = fmpy.read_model_description(str(fmu))
    d = extract(fmu, Path(unzip_root) / name)
    mid = md.coSimulation.modelIdentifier
    binary = d / "binaries" / "linux64" / f"{mid}.so"
    return Component(name, md.guid, str(binary), (d / "resources").as_uri()), md


def _outputs(name, md):
    return [(TYPES[v.type], name, v.valueReference, f"{name}.{v.name}")
            for v in md.modelVariables if v.causality == "output"]


def plant_alone(fmu_dir, unzip_root, steps=20, step=60.0) -> Description:
    """The plant FMU alone (no inputs, its defaults), printing every output."""
    c, md = component("plant", Path(fmu_dir) / "RelativeMotionPlant.fmu", unzip_root)
    return Description([c], order=["plant"], step=step, steps=steps, outputs=_outputs("plant", md))


def from_ssd(ssd, fmu_dir, unzip_root, steps, step=None) -> Description:
    """The system of the SSD ``ssd`` (components, parameter bindings, connections, the project's
    Gauss-Seidel order and step), its FMUs taken from ``fmu_dir`` by file name; every output printed."""
    from orchestrator.engine import execution_order
    from orchestrator.system import read_system

    spec = read_system(ssd)
    try:
        d = Description(step=float(step or spec.step), steps=int(steps), start=float(spec.start_time))
        mds, vrs = {}, {}
        for name, cs in spec.components.items():
            if cs.step_multiple != 1:
                raise ValueError(f"{ssd}: {name}: multi-rate components are not supported here")
            c, md = component(name, Path(fmu_dir) / os.path.basename(cs.source), unzip_root)
            d.components.append(c)
            mds[name] = md
            vrs[name] = {v.name: v for v in md.modelVariables}
            for pname, p in cs.parameters.items():
                v = vrs[name][pname]
                typ = TYPES[v.type]
                if typ == "real":
                    val = float(p.value)
                elif typ == "boolean":
                    val = p.value.strip().lower() in ("true", "1")
                else:
                    val = int(p.value)
                d.values.append((typ, name, v.valueReference, val))
        for cn in spec.connections:
            if cn.factor != 1.0 or cn.offset != 0.0:
                raise ValueError(f"{ssd}: {cn}: linear transformations are not supported here")
            a = vrs[cn.start_element][cn.start_connector]
            b = vrs[cn.end_element][cn.end_connector]
            d.connections.append((TYPES[a.type], cn.start_element, a.valueReference, cn.end_element,
                                  b.valueReference))
        d.order = execution_order(spec, mds)
        for name in spec.components:
            d.outputs += _outputs(name, mds[name])
    finally:
        spec.cleanup()
    return d


# -- the fmpy loop: the same calls as native_host.c --system --------------------------------------------
def run_fmpy(path) -> str:
    """Run the description file ``path`` through fmpy's FMI 2.0 bindings; the CSV text native_host prints."""
    from fmpy.fmi2 import FMU2Slave

    d = parse(path)
    fmus = {}
    for c in d.components:
        unzip = Path(unquote(urlparse(c.resources).path)).parent
        f = FMU2Slave(guid=c.guid, modelIdentifier=Path(c.binary).stem, unzipDirectory=str(unzip),
                      instanceName=c.name, libraryPath=c.binary)
        fmus[c.name] = f
    try:
        for c in d.components:
            fmus[c.name].instantiate(visible=False, loggingOn=False)
        stop = d.start + d.steps * d.step
        for c in d.components:
            fmus[c.name].setupExperiment(tolerance=None, startTime=d.start, stopTime=stop)
        for typ, comp, vr, v in d.values:
            f = fmus[comp]
            if typ == "real":
                f.setReal([vr], [v])
            elif typ == "integer":
                f.setInteger([vr], [v])
            else:
                f.setBoolean([vr], [bool(v)])
        for c in d.components:
            fmus[c.name].enterInitializationMode()
        for c in d.components:
            fmus[c.name].exitInitializationMode()
        gs = groups(d)

        def transfer(g):
            typ, a, avr, b, bvr = g
            if typ == "real":
                fmus[b].setReal(bvr, fmus[a].getReal(avr))
            elif typ == "integer":
                fmus[b].setInteger(bvr, fmus[a].getInteger(avr))
            else:
                fmus[b].setBoolean(bvr, fmus[a].getBoolean(avr))

        def row(t):
            cells = ["%.17g" % t]
            for typ, comp, vr, _ in d.outputs:
                f = fmus[comp]
                if typ == "real":
                    cells.append("%.17g" % f.getReal([vr])[0])
                elif typ == "integer":
                    cells.append("%d" % f.getInteger([vr])[0])
                else:
                    cells.append("%d" % (1 if f.getBoolean([vr])[0] else 0))
            return ",".join(cells)

        lines = [",".join(["time"] + [o[3] for o in d.outputs])]
        for k in range(d.steps + 1):
            t = d.start + k * d.step
            for c in d.order:
                for g in gs:
                    if g[3] == c:
                        transfer(g)
            lines.append(row(t))
            if k == d.steps:
                break
            stepped = set()
            for c in d.order:
                for g in gs:
                    if g[3] == c and g[1] in stepped:
                        transfer(g)
                fmus[c].doStep(t, d.step, True)
                stepped.add(c)
        for c in d.components:
            fmus[c.name].terminate()
    finally:
        for f in fmus.values():
            try:
                f.freeInstance()
            except Exception:
                pass
    return "\n".join(lines) + "\n"


def run_c(host, path, prefix=(), env=None, timeout=300) -> subprocess.CompletedProcess:
    """``native_host --system path`` (optionally behind ``prefix``, e.g. a namespace)."""
    return subprocess.run(list(prefix) + [str(host), "--system", str(path)], capture_output=True, text=True,
                          env=env, timeout=timeout)


def table(csv_text) -> tuple[list, list]:
    """``(header, rows)`` of a CSV text, the values as floats (integers and booleans too)."""
    lines = [ln for ln in csv_text.splitlines() if ln]
    return lines[0].split(","), [[float(x) for x in ln.split(",")] for ln in lines[1:]]


def _bits(x):
    return struct.pack("<d", x)


def compare(a_text, b_text) -> dict:
    """Bitwise comparison of two CSV texts: ``{"identical", "rows", "columns", "differing", "first"}``."""
    ha, ra = table(a_text)
    hb, rb = table(b_text)
    differing, first = 0, None
    if ha != hb or len(ra) != len(rb):
        return {"identical": False, "rows": (len(ra), len(rb)), "columns": (len(ha), len(hb)),
                "differing": None, "first": "headers or row counts differ"}
    for i, (x, y) in enumerate(zip(ra, rb)):
        for j, (u, v) in enumerate(zip(x, y)):
            if _bits(u) != _bits(v):
                differing += 1
                if first is None:
                    first = f"row {i} (t = {x[0]!r}) {ha[j]}: {u!r} != {v!r}"
    return {"identical": differing == 0 and a_text == b_text, "rows": len(ra), "columns": len(ha),
            "differing": differing, "first": first, "same_text": a_text == b_text}


# -- hiding Python: a mount namespace ----------------------------------------------------------------------
SEARCH_DIRS = ("/usr/bin", "/usr/local/bin", "/bin", "/usr/sbin", "/sbin", "/usr/lib/x86_64-linux-gnu",
               "/lib/x86_64-linux-gnu", "/usr/lib64", "/lib64", "/usr/lib", "/lib", "/usr/local/lib")
EXE_NAME = re.compile(r"^python(\d+(\.\d+)?[a-z]?)?$")  # python, python3, python3.11, python3.6m (not -config)
LIB_NAME = re.compile(r"^libpython.*\.so(\..*)?$")
#: Never searched nor hidden: the kernel's and devices' trees, and /tmp (it holds the test's files).
NOT_SEARCHED = ("/proc", "/sys", "/dev", "/run", "/tmp")


def under(p, dirs):
    return any(p == d or p.startswith(d.rstrip("/") + "/") for d in dirs)


def _python_file(p) -> bool:
    name = os.path.basename(p)
    try:
        if not os.path.isfile(p):
            return False
    except OSError:
        return False
    if LIB_NAME.match(name):
        return True
    return bool(EXE_NAME.match(name)) and os.access(p, os.X_OK)


def find_python(keep=()) -> tuple[list, list, dict]:
    """Every Python installation on this machine: ``(dirs, files, notes)``.

    ``dirs``: folders to cover with an empty tmpfs: the running interpreter's prefixes (its virtual
    environment, ``sys.base_prefix``), pyenv's root (shims!), the system's ``lib/python*`` folders
    and the ``lib/python*`` folders of every other installation found. ``files``: every
    ``libpython*.so*`` and ``python*`` executable outside those folders (real paths), to cover with
    ``/dev/null``: found in :data:`SEARCH_DIRS`, the ``PATH`` folders and a walk of the root file
    system (not :data:`NOT_SEARCHED`). Nothing under ``keep`` is hidden.
    """
    keep = [os.path.realpath(k) for k in keep] + ["/tmp"]
    dirs = {os.path.realpath(p) for p in (sys.prefix, sys.exec_prefix, sys.base_prefix, sys.base_exec_prefix)}
    pyenv = os.environ.get("PYENV_ROOT") or os.path.expanduser("~/.pyenv")
    if os.path.isdir(pyenv):
        dirs.add(os.path.realpath(pyenv))
    for pat in ("/usr/lib/python*", "/usr/local/lib/python*", "/usr/lib64/python*", "/usr/local/lib64/python*",
                "/usr/share/python*"):
        dirs.update(os.path.realpath(p) for p in glob.glob(pat) if os.path.isdir(p))
    candidates = set()
    where = list(SEARCH_DIRS) + [p for p in os.environ.get("PATH", "").split(os.pathsep) if p]
    for d in where:
        try:
            for e in os.scandir(d):
                candidates.add(e.path)
        except OSError:
            pass
    prune = " -o ".join(f"-path {shlex.quote(p)}" for p in NOT_SEARCHED + tuple(sorted(dirs)))
    walk = subprocess.run(f"find / -xdev \\( {prune} \\) -prune -o \\( -name 'libpython*.so*' -o -name 'python*' "
                          f"\\) -print 2>/dev/null", shell=True, capture_output=True, text=True)
    candidates.update(walk.stdout.splitlines())
    files = set()
    for p in candidates:
        if _python_file(p):
            files.add(os.path.realpath(p))
    # other installations: the lib/python* folders of the prefixes their files are in
    for f in files:
        parent = os.path.dirname(f)
        if os.path.basename(parent) in ("bin", "lib", "lib64"):
            prefix = os.path.dirname(parent)
            if prefix not in ("/", "/usr", "/usr/local"):
                dirs.update(os.path.realpath(p) for p in glob.glob(os.path.join(prefix, "lib", "python*"))
                            if os.path.isdir(p))
    # /tmp itself stays visible (the hosts and FMUs live there), but not a Python installation under it:
    # the running interpreter's own virtual environment may be there (a clone in a temporary folder)
    own = {os.path.realpath(p) for p in (sys.prefix, sys.exec_prefix, sys.base_prefix, sys.base_exec_prefix)}
    dirs = {d for d in dirs if os.path.isdir(d) and not any(under(k, [d]) for k in keep)
            and (d in own or not under(d, keep))}
    outer = sorted(d for d in dirs if not any(d != o and under(d, [o]) for o in dirs))
    files = sorted(f for f in files if not under(f, outer) and not under(f, keep))
    return outer, files, {"searched": where, "walked": "/ (one file system; not " + ", ".join(NOT_SEARCHED) + ")"}


def unshare_prefix() -> list:
    """The command that starts a private mount namespace (root: -m; otherwise also a user namespace)."""
    if os.geteuid() == 0:
        return ["unshare", "-m", "--propagation", "private"]
    return ["unshare", "-U", "-r", "-m", "--propagation", "private"]


def namespace_problem() -> str | None:
    """Why a private mount namespace with a tmpfs cannot be made here, or None."""
    if shutil.which("unshare") is None:
        return "no unshare program (util-linux)"
    try:
        r = subprocess.run(unshare_prefix() + ["sh", "-c", "mount -t tmpfs rdv-probe /mnt && echo ok"],
                           capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unshare: {exc}"
    if r.returncode != 0 or r.stdout.strip() != "ok":
        return f"cannot make a private mount namespace ({' '.join(unshare_prefix())}): " + \
            (r.stderr.strip() or f"exit status {r.returncode}")
    return None


def mount_script(dirs, files) -> str:
    """Shell commands that hide ``dirs`` (empty tmpfs) and ``files`` (/dev/null); any failure exits 97."""
    out = []
    for f in files:
        q = shlex.quote(f)
        out.append(f"mount --bind /dev/null {q} || {{ echo 'cannot hide {f}' >&2; exit 97; }}")
    for d in dirs:
        q = shlex.quote(d)
        out.append(f"mount -t tmpfs -o size=64k,mode=755 rdv-no-python {q} || {{ echo 'cannot hide {d}' >&2; "
                   f"exit 97; }}")
    return "\n".join(out)


def in_namespace(dirs, files, script, env=None, cwd=None, timeout=600) -> subprocess.CompletedProcess:
    """Run the shell ``script`` in a private mount namespace where ``dirs`` and ``files`` are hidden."""
    full = mount_script(dirs, files) + "\n" + script
    return subprocess.run(unshare_prefix() + ["sh", "-c", full], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=timeout)


def proof_script(dirs, files, venv) -> str:
    """Shell commands that show Python is gone (lines ``@KEY value`` for :func:`parse_proof`)."""
    lines = [
        # every interpreter name, through PATH
        "for p in python3 python python3.11 python2; do",
        "  out=$($p -c 1 2>&1); echo \"@run $p rc=$? $(echo $out | head -c 200)\"",
        "done",
        "echo \"@which $(command -v python3 || echo none)\"",
        f"echo \"@venv_entries $(ls -A {shlex.quote(venv)} | wc -l)\"",
    ]
    for d in dirs:
        lines.append(f"echo \"@dir_entries {d} $(ls -A {shlex.quote(d)} | wc -l)\"")
    for f in files:
        lines.append(f"echo \"@file {f} $(stat -L -c %F {shlex.quote(f)})\"")
    lines += [
        "ldconfig -p | grep libpython | sed 's/.*=> //' | while read f; do",
        "  echo \"@ldconfig $f $(stat -L -c %F \"$f\")\"",
        "done",
        # what is left: regular libpython/python files anywhere but /tmp (which holds the test's FMUs)
        "find / -xdev \\( -path /proc -o -path /sys -o -path /dev -o -path /run -o -path /tmp \\) -prune -o "
        "-type f \\( -name 'libpython*.so*' -o -name 'python*' \\) -print 2>/dev/null | while read f; do",
        "  [ -f \"$f\" ] || continue  # find sees the directory entry; a file hidden by /dev/null is no file",
        "  case \"$(basename \"$f\")\" in libpython*.so*) echo \"@left $f\";; *) [ -x \"$f\" ] && "
        "echo \"$(basename \"$f\")\" | grep -Eq '^python[0-9]*(\\.[0-9]+)?[a-z]?$' && echo \"@left $f\";; esac",
        "done",
        "echo @end",
    ]
    return "\n".join(lines)


def parse_proof(stdout) -> dict:
    out = {"run": [], "dir_entries": {}, "file": {}, "ldconfig": {}, "left": [], "which": None, "venv_entries": None,
           "end": False}
    for ln in stdout.splitlines():
        if not ln.startswith("@"):
            continue
        key, _, rest = ln[1:].partition(" ")
        if key == "run":
            out["run"].append(rest)
        elif key == "which":
            out["which"] = rest
        elif key == "venv_entries":
            out["venv_entries"] = int(rest)
        elif key == "dir_entries":
            d, n = rest.rsplit(" ", 1)
            out["dir_entries"][d] = int(n)
        elif key in ("file", "ldconfig"):
            f, kind = rest.split(" ", 1)
            out[key][f] = kind
        elif key == "left":
            out["left"].append(rest)
        elif key == "end":
            out["end"] = True
    return out


# -- an older glibc: Debian 11's, run through its own dynamic loader ----------------------------------------
#: Debian 11 (bullseye) packages: glibc 2.31, and the GCC runtime and zlib the manylinux wheels of numpy and
#: scipy expect from the system; {pool path: sha256}.
DEBIAN11 = {
    "g/glibc/libc6_2.31-13+deb11u11_amd64.deb": "05f7264da867b37f4c5ce49266b558ea1e81e05a9464f623152fca70f3550282",
    "g/gcc-10/libstdc++6_10.2.1-6_amd64.deb": "5c155c58935870bf3b4bfe769116841c0d286a74f59eccfd5645693ac23f06b1",
    "g/gcc-10/libgcc-s1_10.2.1-6_amd64.deb": "e478f2709d8474165bb664de42e16950c391f30eaa55bc9b3573281d83a29daf",
    "z/zlib/zlib1g_1.2.11.dfsg-2+deb11u2_amd64.deb": "03d2ab2174af76df6f517b854b77460fbdafc3dac0dca979317da67538159a3e",
}


def _deb_data(deb: bytes):
    """The ``data.tar.*`` member of a ``.deb`` (an ar archive), as a tarfile."""
    import io
    import tarfile
    if not deb.startswith(b"!<arch>\n"):
        raise ValueError("not an ar archive")
    pos = 8
    while pos + 60 <= len(deb):
        name, size = deb[pos:pos + 16].decode().strip().rstrip("/"), int(deb[pos + 48:pos + 58].decode().strip())
        body = deb[pos + 60:pos + 60 + size]
        if name.startswith("data.tar"):
            return tarfile.open(fileobj=io.BytesIO(body))
        pos += 60 + size + (size & 1)
    raise ValueError("no data.tar member")


def debian11_root(out: Path) -> tuple[Path | None, str]:
    """Debian 11's glibc 2.31 (libc6, libstdc++6, libgcc-s1, zlib1g) extracted under ``out``: ``(root, why)``.

    The packages are fetched once from deb.debian.org (checked by sha256) into
    ``~/.cache/rendezvous-fmu/debian11/``; ``root`` is None (and ``why`` says why) when they cannot be had.
    """
    import hashlib
    import urllib.request
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rendezvous-fmu" / "debian11"
    cache.mkdir(parents=True, exist_ok=True)
    root = out / "debian11"
    for pool, want in DEBIAN11.items():
        f = cache / pool.rsplit("/", 1)[-1]
        if not f.is_file() or hashlib.sha256(f.read_bytes()).hexdigest() != want:
            url = "http://deb.debian.org/debian/pool/main/" + pool.replace("+", "%2B")
            try:
                with urllib.request.urlopen(url, timeout=60) as r:
                    data = r.read()
            except OSError as exc:
                return None, f"cannot fetch {url}: {exc}"
            if hashlib.sha256(data).hexdigest() != want:
                return None, f"{url}: unexpected sha256"
            f.write_bytes(data)
        with _deb_data(f.read_bytes()) as tf:
            tf.extractall(root, filter="tar")
    return root, ""


def debian11_runner(root: Path, extra_libs=()) -> list[str]:
    """The command prefix that runs a program on Debian 11's glibc (its loader, its libraries first)."""
    libs = [root / "lib/x86_64-linux-gnu", root / "usr/lib/x86_64-linux-gnu", *extra_libs]
    return [str(root / "lib/x86_64-linux-gnu/ld-linux-x86-64.so.2"), "--library-path", ":".join(map(str, libs))]
