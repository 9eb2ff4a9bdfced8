"""From a system name or file to results on disk: load, replace, resolve, validate, simulate, report."""

from __future__ import annotations

import json
import os
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .ssp import SystemSpec, SystemSpecError, read_system
from .validate import replace_component, validate

DEFAULT_FMU_DIR = "build/fmus"


@dataclass
class RunOutput:
    spec: SystemSpec
    result: object
    metrics: dict
    files: list
    out_dir: str
    columns: dict


def load(system: str) -> SystemSpec:
    """A shipped scenario by name, or an ``.ssd``/``.ssp`` path."""
    from .scenarios import SCENARIOS, ssd_path

    if system in SCENARIOS:
        return read_system(ssd_path(system))
    p = Path(system)
    if not p.exists():
        raise SystemSpecError([f"{system}: neither a scenario ({', '.join(SCENARIOS)}) nor an existing file"])
    return read_system(p)


def ensure_fmus(names, fmu_dir=DEFAULT_FMU_DIR, log=None) -> dict:
    """Build this project's FMUs ``names`` into ``fmu_dir`` when missing or older than their sources.

    An FMU is rebuilt as the kind it was: a standalone FMU (``rendezvous build --standalone``) stays
    standalone.
    """
    from fmus.build import build, is_standalone, sources_mtime

    newest = sources_mtime()
    out = {}
    for n in names:
        p = Path(fmu_dir) / f"{n}.fmu"
        if not p.exists() or p.stat().st_mtime < newest:
            standalone = p.exists() and is_standalone(p)
            if log:
                log(f"building {p}" + (" (standalone)" if standalone else ""))
            build(n, fmu_dir, standalone=standalone)
        out[n] = str(p)
    return out


def resolve_sources(spec: SystemSpec, fmu_dir=DEFAULT_FMU_DIR, log=None):
    """Point every component at an existing FMU: its own source, or this project's FMU of that name."""
    from fmus.build import FMUS

    ours = {}
    for c in spec.components.values():
        p = Path(c.source)
        if not p.exists() and p.suffix == ".fmu" and p.stem in FMUS:
            ours[c.name] = p.stem
    if ours:
        paths = ensure_fmus(sorted(set(ours.values())), fmu_dir, log)
        for cname, fmu in ours.items():
            spec.components[cname].source = paths[fmu]


def resolve_fmu_argument(text: str, fmu_dir=DEFAULT_FMU_DIR, log=None) -> str:
    """``--replace`` target: a path to an ``.fmu``, or the name of one of this project's FMUs."""
    from fmus.build import FMUS

    if text in FMUS:
        return ensure_fmus([text], fmu_dir, log)[text]
    if not Path(text).exists():
        raise SystemSpecError([f"--replace: {text!r} is neither an FMU file nor one of {', '.join(FMUS)}"])
    return text


def vector(columns: dict, prefix: str, n: int):
    """The recorded vector ``prefix[1..n]`` as an (N, n) array, or None when not recorded."""
    keys = [f"{prefix}[{i}]" for i in range(1, n + 1)]
    if all(k in columns for k in keys):
        return np.column_stack([columns[k] for k in keys])
    return None


def compute_metrics(columns: dict, controls=None) -> dict:
    """Run metrics (:mod:`models.metrics`) from recorded columns of the standard components."""
    from models.metrics import compute_metrics as cm

    def vec(prefix, n):
        return vector(columns, prefix, n)

    t = columns["time"]
    r, v, F = vec("plant.r", 3), vec("plant.v", 3), vec("controller.F", 3)
    q, w, tau, h = vec("plant.q", 4), vec("plant.w", 3), vec("actuator.tau", 3), vec("actuator.h_w", 3)
    pos = controls.get("position") if controls else None
    att = controls.get("attitude") if controls else None
    if pos is None:
        pos = F is not None and bool(np.any(F))
    if att is None:
        att = tau is not None and bool(np.any(tau))
    from models.orbit import KeplerOrbit

    period = None
    if controls and controls.get("orbit"):
        period = KeplerOrbit.from_altitudes(**controls["orbit"]).period
    wheels = h is not None and bool(np.any(h))
    return cm(t, r=r if pos else None, v=v if pos else None, F=F if pos else None,
              q=q if att else None, w=w if att else None, tau=tau if att else None,
              h_w=h if (att and wheels) else None, mass=controls.get("mass") if controls else None,
              target_period=period)


def controls(spec: SystemSpec, mds: dict, overrides: dict) -> dict:
    """Which loops are closed and the numbers the metrics need, from bindings and FMU defaults.

    Each value is the override (``--set``), else the SSD's binding, else the
    FMU's start value.

    Parameters
    ----------
    spec : SystemSpec
        The system.
    mds : dict
        ``{component: fmpy model description}``.
    overrides : dict
        ``{component: {variable: value}}``, the ``--set`` values.

    Returns
    -------
    dict
        ``position``, ``attitude``: whether the controller closes that loop
        (``None`` without a controller); ``mass``: the chaser's mass [kg] or
        ``None``; ``orbit``: the plant's orbit (``perigee_altitude``,
        ``apogee_altitude``, ``earth_radius``, ``mu``) or ``None``.
    """

    def value(comp, var, default=None):
        if comp not in mds:
            return default
        if var in overrides.get(comp, {}):
            return overrides[comp][var]
        c = spec.components[comp]
        if var in c.parameters:
            return c.parameters[var].value
        for v in mds[comp].modelVariables:
            if v.name == var:
                return v.start
        return default

    def boolean(x):
        return None if x is None else str(x).lower() in ("true", "1")

    out = {"position": boolean(value("controller", "control_position")),
           "attitude": boolean(value("controller", "control_attitude"))}
    m = value("plant", "chaser_mass")
    out["mass"] = float(m) if m is not None else None
    try:
        out["orbit"] = dict(perigee_altitude=float(value("plant", "perigee_altitude")),
                            apogee_altitude=float(value("plant", "apogee_altitude")),
                            earth_radius=float(value("plant", "earth_radius")), mu=float(value("plant", "mu")))
    except (TypeError, ValueError):
        out["orbit"] = None
    return out


def run_system(system, out_dir=None, stop_time=None, step=None, algorithm=None, sets=(), replaces=(),
               fmu_dir=DEFAULT_FMU_DIR, progress=True, plots=True, stop_when_docked=False, decimation=1,
               record=None, logging_on=False, log=None) -> RunOutput:
    """Run a system end to end and write ``results.csv``, ``metrics.json`` and plots into ``out_dir``.

    Raises
    ------
    SystemSpecError
        On bad input (every problem listed), before any FMU is stepped.
    """
    from .master import DockedStop, ProgressObserver, Recorder, Simulation

    log = log or (lambda m: print(m, file=sys.stderr))
    spec, mds, overrides = prepare(system, sets, replaces, fmu_dir, log)
    try:
        return _run(spec, mds, overrides, out_dir, stop_time, step, algorithm, progress, plots, stop_when_docked,
                    decimation, record, logging_on)
    finally:
        spec.cleanup()


def prepare(system, sets=(), replaces=(), fmu_dir=DEFAULT_FMU_DIR, log=None):
    """Load a system, apply ``--set`` and ``--replace``, find its FMUs and validate it.

    Returns ``(spec, model_descriptions, overrides)``.

    Raises
    ------
    SystemSpecError
        With every problem found, from all the steps together.
    """
    from .validate import check_parameters, parse_binding

    log = log or (lambda m: print(m, file=sys.stderr))
    spec = load(system)
    problems = []
    overrides = {}
    for s in sets:
        try:
            c, v, val = parse_binding(s)
            overrides.setdefault(c, {})[v] = val
        except ValueError as exc:
            problems.append(str(exc))
    try:
        resolve_sources(spec, fmu_dir, log)
        for r in replaces:
            if "=" not in r:
                problems.append(f"--replace {r!r}: expected COMPONENT=FMU")
                continue
            cname, fmu = (x.strip() for x in r.split("=", 1))
            try:
                path = resolve_fmu_argument(fmu, fmu_dir, log)
            except SystemSpecError as exc:
                problems += exc.problems
                continue
            problems += replace_component(spec, cname, path, lambda m: log(f"warning: {m}"), label=fmu)
        mds = {}
        try:
            mds = validate(spec, overrides)
        except SystemSpecError as exc:
            problems += exc.problems
        else:
            problems += check_parameters(spec, mds, overrides)
    except BaseException:
        spec.cleanup()
        raise
    if problems:
        spec.cleanup()
        raise SystemSpecError(problems)
    return spec, mds, overrides


def _run(spec, mds, overrides, out_dir, stop_time, step, algorithm, progress, plots, stop_when_docked,
         decimation, record, logging_on) -> RunOutput:
    from .master import DockedStop, ProgressObserver, Recorder, Simulation

    H = step if step is not None else spec.step
    T = stop_time if stop_time is not None else spec.stop_time
    if H is None:
        raise SystemSpecError([f"{spec.file}: no communication step: give --step"])
    if T is None:
        raise SystemSpecError([f"{spec.file}: no stop time: give --stop-time"])
    t0 = spec.start_time or 0.0
    if not T > t0:
        what = f"--stop-time {T!r}" if stop_time is not None else f"stop time {T!r}"
        raise SystemSpecError([f"{spec.file}: {what} s is not after the start time {t0!r} s"])
    algo = algorithm or spec.algorithm or "gauss-seidel"
    out_dir = out_dir or os.path.join("results", spec.name)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise SystemSpecError([f"--out {out_dir}: exists and is not a folder"])
    os.makedirs(out_dir, exist_ok=True)
    csv_path = os.path.join(out_dir, "results.csv")
    metrics_path = os.path.join(out_dir, "metrics.json")
    for p in (csv_path, metrics_path):  # never leave old results looking like this run's
        if os.path.exists(p):
            os.remove(p)
    rec = Recorder(csv_path, record, decimation)
    obs = [rec]
    docked = None
    if stop_when_docked:
        docked = DockedStop()
        obs.append(docked)
    if progress:
        obs.append(ProgressObserver(spec.name))
    sim = Simulation(spec, mds, H, T, algo, overrides, obs, logging_on)
    res = sim.run()
    cols = rec.columns()
    loops = controls(spec, mds, overrides)
    metrics = compute_metrics(cols, loops) if len(cols["time"]) > 1 else {}
    doc = {"system": spec.name, "file": spec.file, "status": res.status, "error": res.error,
           "algorithm": algo, "step_s": H, "stop_time_s": T, "end_time_s": res.end_time,
           "macro_steps": res.steps, "order": res.order, "wall_time_s": res.wall_time_s,
           "docked_at_s": docked.time if docked else None, "metrics": metrics}
    from models.metrics import METRIC_DOCS

    doc["definitions"] = METRIC_DOCS
    with open(metrics_path, "w") as fh:
        json.dump(doc, fh, indent=2)
    files = [csv_path, metrics_path]
    if plots and len(cols["time"]) > 1:
        files += make_plots(cols, loops, out_dir)
    return RunOutput(spec, res, metrics, files, out_dir, cols)


def make_plots(cols, controls, out_dir) -> list:
    from .plots import attitude_plots, position_plots

    def vec(prefix, n):
        return vector(cols, prefix, n)

    s = {"r": vec("plant.r", 3), "v": vec("plant.v", 3), "F": vec("controller.F", 3),
         "rC_eci": vec("plant.rC_eci", 3), "rT_eci": vec("plant.rT_eci", 3), "q": vec("plant.q", 4),
         "w": vec("plant.w", 3), "tau": vec("actuator.tau", 3), "h_w": vec("actuator.h_w", 3)}
    files = []
    t = cols["time"]
    pos = controls.get("position")
    att = controls.get("attitude")
    if pos is None:
        pos = s["F"] is not None and bool(np.any(s["F"]))
    if att is None:
        att = s["tau"] is not None and bool(np.any(s["tau"]))
    if pos and all(s[k] is not None for k in ("r", "v", "F", "rC_eci", "rT_eci")):
        files += position_plots(t, s, out_dir)
    if att and all(s[k] is not None for k in ("q", "w", "tau")):
        wheels = s["h_w"] is not None and bool(np.any(s["h_w"]))
        if s["h_w"] is None:
            s["h_w"] = np.zeros((len(t), 3))
        files += attitude_plots(t, s, out_dir, wheels=wheels)
    return files


def pack(system, out_file, fmu_dir=DEFAULT_FMU_DIR, sets=(), replaces=(), log=None) -> str:
    """Write a standard SSP archive: ``SystemStructure.ssd`` plus the FMUs under ``resources/``.

    The parameter bindings (and any ``--set`` parameter values) are written inline; the
    FMU sources become ``resources/<file>.fmu``; the connectors are declared with their
    kind and type from the FMUs' model descriptions.
    """
    import zipfile

    from .fmu import base_type
    from .ssp import write_ssd

    spec, mds, overrides = prepare(system, sets, replaces, fmu_dir, log)
    try:
        comps, kinds, files = [], {}, {}
        for name, c in spec.components.items():
            fname = os.path.basename(c.source)
            if fname in files and files[fname] != c.source:
                fname = f"{name}_{fname}"
            files[fname] = c.source
            vs = {v.name: v for v in mds[name].modelVariables}
            params = {k: (base_type(p.type), p.value) for k, p in c.parameters.items()}
            for k, text in overrides.get(name, {}).items():
                if vs[k].causality == "parameter":
                    params[k] = (base_type(vs[k].type), text)
            comps.append((name, f"resources/{fname}", params, c.step_multiple))
        for cn in spec.connections:
            for elem, conn, kind in ((cn.start_element, cn.start_connector, "output"),
                                     (cn.end_element, cn.end_connector, "input")):
                v = {x.name: x for x in mds[elem].modelVariables}[conn]
                kinds[(elem, conn)] = (kind, base_type(v.type))  # SSP types: FMI 3.0 Float64 is Real
        conns = [(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in spec.connections]
        with tempfile.TemporaryDirectory(prefix="rdv_pack_") as d:
            ssd = os.path.join(d, "SystemStructure.ssd")
            write_ssd(ssd, spec.name, comps, conns, spec.description, spec.start_time, spec.stop_time, spec.step,
                      spec.algorithm, kinds)
            out_file = str(out_file)
            os.makedirs(os.path.dirname(os.path.abspath(out_file)), exist_ok=True)
            tmp = out_file + ".tmp"
            with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
                for arc, src in [("SystemStructure.ssd", ssd)] + sorted((f"resources/{f}", p) for f, p in files.items()):
                    info = zipfile.ZipInfo(arc, date_time=(1980, 1, 1, 0, 0, 0))
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info.external_attr = 0o644 << 16
                    with open(src, "rb") as fh:
                        z.writestr(info, fh.read())
            os.replace(tmp, out_file)
        return out_file
    finally:
        spec.cleanup()
