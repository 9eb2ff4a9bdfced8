"""Run a packed SSP archive in other FMI tools and compare their trajectories with this master.

The archive is what ``rendezvous pack`` writes (:func:`orchestrator.system.pack`):
``SystemStructure.ssd`` with inline parameter bindings, and the FMUs under
``resources/``. Each tool here reads it with its own SSP parser and steps it
with its own master:

``libcosim``
    OSP libcosim through ``libcosimpy`` (``CosimExecution.from_ssp_file``):
    fixed-step Jacobi exchange, bindings applied.
``ecos``
    Ecos in this process through ``ecospy`` (``EcosSimulation``): Jacobi,
    bindings applied (Ecos applies the parameter sets of one name, which
    :data:`orchestrator.system.ssd.PARAMETER_SET_NAME` gives them all). Needs the shared library ``libtbb.so.12`` (Debian
    package ``libtbb12``; ``bash .ci/setup --test`` installs it).
``ecos-cli``
    Ecos' native command-line simulator ``ecos simulate`` (a C++ program),
    started with an empty environment (no ``LD_PRELOAD``, no ``PYTHONPATH``):
    the FMU binary finds the Python recorded at build time by itself. Its CSV
    is printed with 6 decimals, which bounds the agreement it can show.
``fmpy``
    ``fmpy.ssp.simulate_ssp``: it ignores the SSD's parameter bindings (each
    FMU runs with its own start values) and accumulates its time (``t += h``),
    so it is a smoke test of the archive, not an agreement check, unless the
    bindings equal the FMUs' defaults. On ``paper-position`` (whose bindings
    turn attitude control off) it closes the attitude loop at the 10 s step
    and takes about 0.6 s per step.

All tools use Jacobi exchange (outputs at ``t_k`` to inputs, then every
component steps), so they are compared with this master's ``jacobi``
algorithm at the same step: the same FMUs and the same exchange should give
the same numbers up to floating-point order. Against the default
``gauss-seidel`` they differ by the co-simulation splitting error, which is
first order in the step.
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.metadata
import os
import shutil
import stat
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field

import numpy as np

from .system.ssd import PARAMETER_SET_NAME
from models.timegrid import number_of_steps

from .errors import RendezvousError
from .files import replacing

TOOLS = ("libcosim", "ecos", "ecos-cli", "fmpy")


class ToolUnavailableError(RendezvousError, RuntimeError):
    """A tool is not installed here (the message says how to install it)."""


class ToolRunError(RendezvousError, RuntimeError):
    """A tool failed while loading or running the archive (the message has its own words)."""


@dataclass
class Trajectory:
    """What one tool produced: ``columns`` maps ``"time"`` and ``"component.variable"`` to arrays."""

    tool: str
    version: str
    columns: dict = field(default_factory=dict)
    note: str = ""
    resolution: float = 0.0  # absolute resolution of the recorded values (0: full double precision)


def _version(dist):
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def tool_versions() -> dict:
    """``{tool: version or None}`` for every tool in :data:`TOOLS` (None: not installed)."""
    return {"libcosim": _version("libcosimpy"), "ecos": _version("ecospy"), "ecos-cli": _version("ecospy"),
            "fmpy": _version("fmpy")}


def _split(variables):
    out = []
    for v in variables:
        comp, sep, name = v.partition(".")
        if not sep or not comp or not name:
            raise ValueError(f"variable {v!r}: expected COMPONENT.VARIABLE")
        out.append((comp, name))
    return out


# -- libcosim ------------------------------------------------------------------
def run_libcosim(ssp, stop_time, step, variables) -> Trajectory:
    """Run ``ssp`` in libcosim at a fixed ``step`` [s] to ``stop_time`` [s], recording ``variables``.

    libcosim initialises on its first step, so the first row is ``t = step``.
    """
    try:
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError as exc:
        raise ToolUnavailableError(f"libcosim: {exc}; install it with `pip install libcosimpy`") from exc
    n = number_of_steps(stop_time, step)
    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(ssp_path=os.path.abspath(ssp), step_size=int(round(step * 1e9)))
    if ex is None:
        raise ToolRunError(f"libcosim could not load {ssp}")
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    refs = {}
    groups = {}
    for comp, name in _split(variables):
        idx = ex.slave_index_from_instance_name(comp)
        if idx is None or idx < 0:
            raise ToolRunError(f"libcosim: {ssp} has no component {comp!r}")
        if idx not in refs:
            refs[idx] = {v.name.decode(): v.reference for v in ex.slave_variables(idx)}
        if name not in refs[idx]:
            raise ToolRunError(f"libcosim: component {comp!r} has no variable {name!r}")
        groups.setdefault(idx, []).append((f"{comp}.{name}", refs[idx][name]))
    rows = []
    for k in range(1, n + 1):
        if not ex.step():
            raise ToolRunError(f"libcosim: step {k} (t = {k * step!r} s) failed: {ex.status()}")
        row = [k * step]
        for idx, items in groups.items():
            row += obs.last_real_values(idx, [r for _, r in items])
        rows.append(row)
    names = [nm for items in groups.values() for nm, _ in items]
    return Trajectory("libcosim", _version("libcosimpy"), _columns(rows, names))


def _columns(rows, names):
    a = np.asarray(rows, dtype=float).reshape(len(rows), len(names) + 1)
    cols = {"time": a[:, 0]}
    for i, nm in enumerate(names):
        cols[nm] = a[:, i + 1]
    return cols


# -- Ecos in process -----------------------------------------------------------
def import_ecospy():
    """The ``ecospy`` module (Ecos' Python bindings), imported on first use.

    Returns
    -------
    module
        ``ecospy``, with its native library loaded.

    Raises
    ------
    ToolUnavailableError
        If ``ecospy`` is not installed, or its shared library's dependencies
        (``libtbb.so.12``) are missing; the message says how to install it.
    """
    try:
        return importlib.import_module("ecospy")
    except ImportError as exc:
        raise ToolUnavailableError(f"ecos: {exc}; install it with `pip install ecospy`") from exc
    except OSError as exc:  # the shared library's dependencies
        raise ToolUnavailableError(f"ecos: {exc}; on Debian install the package libtbb12 "
                                   "(`apt-get install libtbb12`; bash .ci/setup --test does it)") from exc


#: The prefix of the lines this project's FMU binary writes on stderr when an instance could not be created
#: or a host called it with no instance (fmus/native/fmi2_python.c): Ecos carries on after a failed
#: fmi2Instantiate and shows FMU log lines only at debug level, so these lines are how a run knows.
FMU_STDERR_PREFIX = "rendezvous-fmu: "


def _fmu_failures(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith(FMU_STDERR_PREFIX)]


@contextlib.contextmanager
def _stderr_captured(out: list):
    """Collect what this process (its C code included) writes on file descriptor 2 into ``out``; echo it."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            tmp.seek(0)
            text = tmp.read().decode("utf-8", "replace")
            out.append(text)
            if text:
                sys.stderr.write(text)
                sys.stderr.flush()


@contextlib.contextmanager
def _ecos_temporary_folder(environ=os.environ):
    """A temporary folder of our own as ``TMPDIR`` in ``environ`` while entered, removed with what is in it.

    Ecos extracts an archive into ``ecos_ssp_<uuid>`` under ``TMPDIR`` (``std::filesystem::temp_directory_path``)
    and leaves that folder behind (one per run: 1.1 MB for our systems, 111 MB for a standalone one); here it
    goes into this folder. The folder is made before ``TMPDIR`` changes, so Python's own :func:`tempfile.gettempdir`,
    cached on first use, is never this one.
    """
    folder = tempfile.mkdtemp(prefix="rdv_ecos_tmp_")
    old = environ.get("TMPDIR")
    environ["TMPDIR"] = folder
    try:
        yield folder
    finally:
        if old is None:
            environ.pop("TMPDIR", None)
        else:
            environ["TMPDIR"] = old
        shutil.rmtree(folder, ignore_errors=True)


def run_ecos(ssp, stop_time, step, variables) -> Trajectory:
    """Run ``ssp`` in Ecos (in this process) at a fixed ``step`` [s], recording ``variables`` from ``t = 0``.

    Ecos carries on when an FMU cannot be instantiated: the FMU's stderr lines during loading and
    initialisation make it a :class:`ToolRunError` instead of a run of zeros. Ecos' extraction of the archive
    goes into a temporary folder that is removed after the run (:func:`_ecos_temporary_folder`).
    """
    with _ecos_temporary_folder():
        return _run_ecos(ssp, stop_time, step, variables)


def _run_ecos(ssp, stop_time, step, variables) -> Trajectory:
    ecospy = import_ecospy()
    n = number_of_steps(stop_time, step)
    ids = [(f"{c}.{v}", f"{c}::{v}") for c, v in _split(variables)]
    err: list = []
    try:
        with _stderr_captured(err):
            sim = ecospy.EcosSimulation(step_size=step, ssp_path=os.path.abspath(ssp))
    except Exception as exc:  # ecospy raises bare Exception with the library's message
        raise ToolRunError(f"ecos could not load {ssp}: {exc}") from exc
    try:
        with _stderr_captured(err):
            ok = sim.init(parameter_set=PARAMETER_SET_NAME)
        failures = _fmu_failures("".join(err))
        if failures:
            raise ToolRunError(f"ecos: an FMU of {ssp} could not start:\n  " + "\n  ".join(failures[:4]))
        if not ok:
            raise ToolRunError(f"ecos: initialisation of {ssp} failed: {ecospy.EcosLib.get_last_error()}")

        def row(t):
            r = [t]
            for _, ident in ids:
                try:
                    r.append(sim.get_real(ident))
                except Exception as exc:
                    raise ToolRunError(f"ecos: cannot read {ident}: {exc}") from exc
            return r

        rows = [row(0.0)]
        for k in range(1, n + 1):
            sim.step(1)
            rows.append(row(k * step))
        sim.terminate()
    finally:
        sim.free()
    return Trajectory("ecos", _version("ecospy"), _columns(rows, [nm for nm, _ in ids]))


# -- Ecos' native command-line simulator ------------------------------------------
def ecos_executable() -> str:
    """Path to an executable copy of Ecos' ``ecos`` program from the ecospy wheel.

    The wheel ships ``ecospy/binaries/ecos`` without its execute bit; an
    executable copy is kept in the user's cache folder (``$XDG_CACHE_HOME``
    or ``~/.cache``, under ``rendezvous-fmu/ecos-<version>/``).
    """
    import importlib.util

    spec = importlib.util.find_spec("ecospy")
    if spec is None or not spec.submodule_search_locations:
        raise ToolUnavailableError("ecos-cli: ecospy is not installed; install it with `pip install ecospy`")
    src = os.path.join(list(spec.submodule_search_locations)[0], "binaries", "ecos")
    if not os.path.isfile(src):
        raise ToolUnavailableError(f"ecos-cli: ecospy has no native program at {src}")
    if os.access(src, os.X_OK):
        return src
    cache = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    dst_dir = os.path.join(cache, "rendezvous-fmu", f"ecos-{_version('ecospy')}")
    dst = os.path.join(dst_dir, "ecos")
    if not (os.path.isfile(dst) and os.path.getsize(dst) == os.path.getsize(src) and os.access(dst, os.X_OK)):
        os.makedirs(dst_dir, exist_ok=True)
        with replacing(dst) as tmp:
            shutil.copyfile(src, tmp)
            os.chmod(tmp, os.stat(tmp).st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return dst


def run_ecos_cli(ssp, stop_time, step, variables, workdir=None, timeout=600) -> Trajectory:
    """Run ``ecos simulate`` on ``ssp`` with an empty environment and read the CSV it writes.

    The program runs with only ``PATH=/usr/bin:/bin`` and ``TMPDIR`` in its environment: no
    ``LD_PRELOAD`` of libpython and no ``PYTHONPATH``; ``TMPDIR`` is a folder of our own, removed after the run,
    where Ecos extracts the archive (:func:`_ecos_temporary_folder`). Values come from its CSV, printed with 6
    decimals.
    """
    exe = ecos_executable()
    n = number_of_steps(stop_time, step)
    own = workdir is None
    workdir = workdir or tempfile.mkdtemp(prefix="rdv_ecos_")
    env = {"PATH": "/usr/bin:/bin"}
    try:
        cmd = [exe, "simulate", "--path", os.path.abspath(ssp), "--stepSize", repr(float(step)),
               "--stopTime", repr(float(n * step)), "--parameterSet", PARAMETER_SET_NAME, "--noParallel",
               "--logLevel", "warn"]
        try:
            with _ecos_temporary_folder(env):
                p = subprocess.run(cmd, cwd=workdir, env=env, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired as exc:
            raise ToolRunError(f"ecos-cli: no result after {timeout} s: {' '.join(cmd)}") from exc
        csvs = [f for f in os.listdir(workdir) if f.endswith(".csv")]
        failures = _fmu_failures(p.stderr or "")
        if failures:  # Ecos exits 0 and writes a CSV after a failed fmi2Instantiate
            raise ToolRunError(f"ecos-cli: an FMU of {ssp} could not start:\n  " + "\n  ".join(failures[:4]))
        if p.returncode != 0 or len(csvs) != 1:
            tail = (p.stderr or p.stdout or "").strip().splitlines()[-8:]
            raise ToolRunError(f"ecos-cli exited {p.returncode} on {ssp}:\n  " + "\n  ".join(tail))
        # fields are separated by ", " (matrix element names such as I_C[1,2] hold a bare comma)
        with open(os.path.join(workdir, csvs[0])) as fh:
            lines = [ln.rstrip("\n") for ln in fh if ln.strip()]
        header = lines[0].split(", ")
        data = [ln.split(", ") for ln in lines[1:]]
        index = {}
        for i, h in enumerate(header):
            if "::" in h:
                comp, rest = h.split("::", 1)
                index[f"{comp}.{rest.rsplit('[', 1)[0]}"] = i
        names = [f"{c}.{v}" for c, v in _split(variables)]
        missing = [nm for nm in names if nm not in index]
        if missing:
            raise ToolRunError(f"ecos-cli: its CSV has no column for {', '.join(missing)}")
        t_i = header.index("time")
        rows = [[float(r[t_i])] + [float(r[index[nm]]) for nm in names] for r in data]
        return Trajectory("ecos-cli", f"ecos {_version('ecospy')}", _columns(rows, names),
                          note="CSV printed with 6 decimals", resolution=5e-7)
    finally:
        if own:
            shutil.rmtree(workdir, ignore_errors=True)


# -- fmpy ----------------------------------------------------------------------------
def run_fmpy(ssp, stop_time, step, variables) -> Trajectory:
    """Run ``ssp`` with ``fmpy.ssp.simulate_ssp`` (bindings ignored; time accumulated)."""
    from fmpy.ssp.simulation import simulate_ssp

    r = simulate_ssp(os.path.abspath(ssp), stop_time=stop_time, step_size=step)
    names = [f"{c}.{v}" for c, v in _split(variables)]
    have = [nm for nm in names if nm in r.dtype.names]
    if not have:
        raise ToolRunError(f"fmpy: its result has none of the {len(names)} variables asked for")
    cols = {"time": np.asarray(r["time"], dtype=float)}
    cols.update({nm: np.asarray(r[nm], dtype=float) for nm in have})
    note = "parameter bindings ignored; time accumulated"
    if len(have) < len(names):
        note += f"; records only connected variables ({len(have)} of {len(names)})"
    return Trajectory("fmpy", _version("fmpy"), cols, note=note)


SHOWS_FEEDTHROUGH_AHEAD = frozenset({"ecos", "ecos-cli"})
"""Tools whose recorded direct-feedthrough outputs (outputs that depend on inputs: the
controller's and actuator's) are already those of the inputs exchanged at the end of the
step. Ecos reads them after its exchange; this master and libcosim record each output as it
was exchanged and used over the next step. The exchanged values, and so the states, are the
same: Ecos' value at ``t_k`` is this master's at ``t_k+1``."""


def feedthrough_outputs(mds) -> set:
    """``component.variable`` of every output that depends on an input (the model descriptions say)."""
    return {f"{c}.{u.variable.name}" for c, md in mds.items() for u in md.outputs if u.dependencies}


RUNNERS = {"libcosim": run_libcosim, "ecos": run_ecos, "ecos-cli": run_ecos_cli, "fmpy": run_fmpy}


def run_tool(tool, ssp, stop_time, step, variables) -> Trajectory:
    """Run the archive ``ssp`` in ``tool`` (one of :data:`TOOLS`)."""
    if tool not in RUNNERS:
        raise ValueError(f"tool {tool!r}: expected one of {', '.join(TOOLS)}")
    return RUNNERS[tool](ssp, stop_time, step, variables)


def compare(reference: dict, other: dict, variables, step, ahead=()) -> dict:
    """Largest differences of ``other`` from ``reference`` at the times both have.

    Times are matched on the step grid (``round(t / step)``). A variable in
    ``ahead`` is compared one step shifted: ``other`` at ``t_k`` against
    ``reference`` at ``t_k+1`` (see :data:`SHOWS_FEEDTHROUGH_AHEAD`). Returns
    ``{variable: {"max_abs": ..., "scale": max |reference|, "max_rel": max_abs / scale}}``
    and ``"_samples"``: the number of common times.
    """
    kr = np.rint(np.asarray(reference["time"]) / step).astype(np.int64)
    ko = np.rint(np.asarray(other["time"]) / step).astype(np.int64)
    out = {}
    for shift in (0, 1):
        common, ir, io = np.intersect1d(kr, ko + shift, assume_unique=False, return_indices=True)
        if len(common) == 0:
            raise ValueError("the two trajectories have no time in common")
        if shift == 0:
            out["_samples"] = int(len(common))
        for v in variables:
            if (v in ahead) != bool(shift):
                continue
            a = np.asarray(reference[v])[ir]
            b = np.asarray(other[v])[io]
            d = float(np.max(np.abs(a - b)))
            scale = float(np.max(np.abs(a)))
            out[v] = {"max_abs": d, "scale": scale, "max_rel": d / scale if scale > 0 else d}
    return out


# -- the cross-check: pack, run here (Jacobi and Gauss-Seidel) and in each tool, compare ---------------
def real_outputs(mds) -> list:
    """``component.variable`` of every Real (FMI 3: Float64) output of a system's FMUs."""
    return [f"{c}.{v.name}" for c, md in mds.items() for v in md.modelVariables
            if v.causality == "output" and v.type in ("Real", "Float64")]


def summarize(diffs: dict, atol: float) -> dict:
    """Worst variable of a :func:`compare` result, by ``max_abs / (scale + atol)``.

    Also gives ``largest_abs``: the largest absolute difference of any variable, and which.
    """
    worst, score, big, big_v = None, -1.0, -1.0, None
    for v, d in diffs.items():
        if v.startswith("_"):
            continue
        s = d["max_abs"] / (d["scale"] + atol)
        if s > score:
            worst, score = v, s
        if d["max_abs"] > big:
            big, big_v = d["max_abs"], v
    return {"worst": worst, "score": score, **(diffs[worst] if worst else {}), "largest_abs": big,
            "largest_abs_variable": big_v}


def crosscheck(system, tools=None, stop_time=None, step=None, fmu_dir="build/fmus", out_dir=None,
               log=None) -> dict:
    """Pack ``system``, run it in this master (Jacobi and Gauss-Seidel) and in ``tools``; compare.

    Parameters
    ----------
    system : str
        A scenario name or an ``.ssd``/``.ssp`` path (as ``rendezvous run`` takes).
    tools : list of str, optional
        Any of :data:`TOOLS` (default: every one installed here but fmpy, which
        ignores the bindings: on ``paper-position`` its attitude loop is then
        closed at the 10 s step, and its plant crawls).
    stop_time, step : float, optional
        Run length and communication step [s] (default: the system's).
    out_dir : str, optional
        Where to keep the packed archive and ``crosscheck.json`` (default: a
        temporary folder, removed afterwards).

    Returns
    -------
    dict
        ``{"system", "step_s", "stop_time_s", "variables", "gauss_seidel_vs_jacobi", "tools": {tool: {...}}}``
        where each tool has its ``version``, ``wall_time_s``, ``samples`` and
        the worst differences against ``jacobi`` and ``gauss_seidel`` (see
        :func:`summarize`), or an ``error``.
    """
    import json
    import time

    from .run import run_system
    from .system import load_system, pack, read_spec

    log = log or (lambda m: None)
    spec = read_spec(system)
    H = step if step is not None else spec.step
    T = stop_time if stop_time is not None else spec.stop_time
    spec.cleanup()
    if tools is None:  # fmpy only when asked: it ignores the bindings, so it runs another system
        tools = [t for t, v in tool_versions().items() if v is not None and t != "fmpy"]
    own = out_dir is None
    out_dir = out_dir or tempfile.mkdtemp(prefix="rdv_xcheck_")
    os.makedirs(out_dir, exist_ok=True)
    try:
        ssp = pack(system, os.path.join(out_dir, f"{spec.name}.ssp"), fmu_dir, log=log)
        with load_system(ssp, fmu_dir=fmu_dir, log=log) as packed:
            mds = packed.model_descriptions
        variables = real_outputs(mds)
        ours = {}
        for algo in ("jacobi", "gauss-seidel"):
            log(f"crosscheck: this master, {algo}")
            t0 = time.perf_counter()
            o = run_system(ssp, out_dir=os.path.join(out_dir, algo), stop_time=T, step=H, algorithm=algo,
                           fmu_dir=fmu_dir, progress=False, plots=False, log=log)
            if o.result.status != "completed":
                raise ToolRunError(f"this master ({algo}) did not complete: {o.result.error}")
            ours[algo] = (o.columns, time.perf_counter() - t0)
        atol = 1e-9
        doc = {"system": spec.name, "step_s": H, "stop_time_s": T, "variables": len(variables),
               "this_master_wall_time_s": {a: w for a, (_, w) in ours.items()},
               "gauss_seidel_vs_jacobi": summarize(compare(ours["jacobi"][0], ours["gauss-seidel"][0], variables, H),
                                                   atol),
               "tools": {}}
        for tool in tools:
            log(f"crosscheck: {tool}")
            t0 = time.perf_counter()
            try:
                tr = run_tool(tool, ssp, T, H, variables)
            except (ToolUnavailableError, ToolRunError) as exc:
                doc["tools"][tool] = {"error": str(exc)}
                continue
            wall = time.perf_counter() - t0
            ahead = feedthrough_outputs(mds) if tool in SHOWS_FEEDTHROUGH_AHEAD else ()
            have = [v for v in variables if v in tr.columns]
            j = compare(ours["jacobi"][0], tr.columns, have, H, ahead)
            g = compare(ours["gauss-seidel"][0], tr.columns, have, H, ahead)
            tol = max(atol, tr.resolution)
            doc["tools"][tool] = {"version": tr.version, "note": tr.note, "resolution": tr.resolution,
                                  "wall_time_s": wall,
                                  "samples": j["_samples"], "variables": len(have),
                                  "vs_jacobi": summarize(j, tol), "vs_gauss_seidel": summarize(g, tol)}
        with open(os.path.join(out_dir, "crosscheck.json"), "w") as fh:
            json.dump(doc, fh, indent=2)
        return doc
    finally:
        if own:
            shutil.rmtree(out_dir, ignore_errors=True)
