"""The run record, ``run.json``: what produced a results folder.

Written last, beside ``results.csv`` and ``metrics.json``, by ``rendezvous run`` (:func:`orchestrator.run.execute`),
whatever ends the run (completion, an error, an interrupt). It holds:

``command``
    The command line, as typed (``null`` when the run came from Python, not the CLI).
``system``
    Its name, description, file and that file's sha256.
``components``
    For every component: the FMU's file, its sha256, GUID (or FMI 3.0 instantiation token), model
    identifier, FMI version, generation tool and build (``default`` or ``standalone`` for this project's FMUs,
    ``foreign`` otherwise), and, when ``--replace`` swapped it, ``replaced`` (the ``--replace`` argument).
``parameters``
    Every parameter value the run used, one entry per component variable of causality ``parameter``:
    ``value``, ``type`` and ``origin``. The origin is ``--set``, the file that holds the binding or the
    system parameter (a binding in the ``.ssd`` or an ``.ssv``), or ``start``: the FMU's own start value,
    from its model description.
``master``
    Algorithm, step, stop time, the order the FMUs were stepped in.
``versions``
    This project's version and, run from a git checkout, its commit (with ``dirty`` when the tree has
    changes); Python's, numpy's, scipy's and fmpy's.
``platform``, ``started``, ``ended``
    The machine (``platform.platform()``), and the start and end (UTC, ISO 8601).
``status``, ``error``, ``end_time_s``, ``macro_steps``
    How the run ended, as in ``metrics.json``.
``files``
    The files the run wrote into the folder (names relative to it), this record last.
"""

from __future__ import annotations

import datetime
import hashlib
import os
import platform
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RECORD = "run.json"


def now_utc() -> str:
    """The current time, UTC, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.timezone.utc).replace(microsecond=0).isoformat()


def sha256_of(path) -> str | None:
    """The sha256 of the file at ``path``, or None when it cannot be read."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    except OSError:
        return None
    return h.hexdigest()


def _git_commit() -> dict | None:
    """``{"commit", "dirty"}`` of the checkout this code runs from, or None (an installed copy, no git)."""
    if not (ROOT / ".git").exists():
        return None
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=10)
        status = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    if head.returncode != 0:
        return None
    return {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip())}


def versions() -> dict:
    """This project's version (and git commit when run from a checkout), Python's, numpy's, scipy's, fmpy's."""
    from importlib import metadata

    out = {}
    for key, dist in (("rendezvous-fmu", "rendezvous-fmu"), ("numpy", "numpy"), ("scipy", "scipy"),
                      ("fmpy", "fmpy")):
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    out["python"] = platform.python_version()
    git = _git_commit()
    if git:
        out["git_commit"] = git["commit"]
        out["git_dirty"] = git["dirty"]
    return out


def _build_kind(fmu_path, md) -> str:
    tool = (md.generationTool or "") if md is not None else ""
    if "rendezvous-fmu" not in tool:
        return "foreign"
    try:
        with zipfile.ZipFile(fmu_path) as z:
            return "standalone" if "resources/python/runtime.txt" in z.namelist() else "default"
    except (OSError, zipfile.BadZipFile):
        return "default"


def components(system, replaced: dict) -> list[dict]:
    """One entry per component of ``system`` (a loaded :class:`~orchestrator.system.System`)."""
    out = []
    for name, comp in system.spec.components.items():
        md = system.model_descriptions.get(name)
        entry = {
            "name": name,
            "fmu": os.path.abspath(comp.source),
            "sha256": sha256_of(comp.source),
            "guid": getattr(md, "guid", None) or getattr(md, "instantiationToken", None),
            "model_identifier": (md.coSimulation.modelIdentifier if md is not None and md.coSimulation else None),
            "fmi_version": getattr(md, "fmiVersion", None),
            "generation_tool": getattr(md, "generationTool", None),
            "build": _build_kind(comp.source, md),
        }
        if name in replaced:
            entry["replaced"] = replaced[name]
        out.append(entry)
    return out


def _start_text(v):
    return v.start if v.start is not None else None


def parameters(system) -> list[dict]:
    """Every parameter value the run used, with where it came from (see the module's documentation)."""
    out = []
    for name, md in system.model_descriptions.items():
        given = system.values.get(name, {})
        for v in md.modelVariables:
            if v.causality != "parameter":
                continue
            p = given.get(v.name)
            if p is not None:
                out.append({"component": name, "variable": v.name, "value": p.value, "type": p.type,
                            "origin": p.origin or "binding"})
            else:
                out.append({"component": name, "variable": v.name, "value": _start_text(v), "type": v.type,
                            "origin": "start"})
    return out


def label(record: dict) -> str:
    """The run as run, in one line, for the plots: the system, what ``--replace`` swapped, what ``--set``
    changed, the stop time and step as run (the system's own description says what it was made as)."""
    parts = [record["system"]["name"]]
    swapped = [f"{c['name']} = {os.path.basename(c['fmu'])}" for c in record["components"] if c.get("replaced")]
    if swapped:
        parts.append("replaced: " + ", ".join(swapped))
    changed = [p for p in record["parameters"] if p["origin"] == "--set"]
    if changed:
        shown = ", ".join(f"{p['component']}.{p['variable']} = {p['value']}" for p in changed[:3])
        parts.append("set: " + shown + (f" and {len(changed) - 3} more" if len(changed) > 3 else ""))
    m = record["master"]
    parts.append(f"{m['algorithm']}, step {m['step_s']:g} s, stop time {m['stop_time_s']:g} s")
    if record.get("reproduces"):
        parts.append(f"reproduces {record['reproduces']}")
    return " | ".join(parts)


def run_record(system, execution, result, out_dir, files, started, command=None, replaced=None, fmus=None,
               settings=None) -> dict:
    """The record of one run (the module's documentation lists its fields).

    Parameters
    ----------
    system : orchestrator.system.System
        The loaded system, as run (``--replace`` and ``--set`` applied).
    execution : orchestrator.engine.Execution
        The execution that ran (its algorithm, step and stop time).
    result : orchestrator.engine.RunResult
        How it ended.
    out_dir : str
        The results folder; ``files`` are recorded relative to it.
    files : list of str
        The files written, before this record.
    started : str
        The start, from :func:`now_utc`.
    command : list of str, optional
        The command line (``sys.argv``), when the run came from the CLI.
    replaced : dict, optional
        ``{component: --replace argument}``.
    fmus : dict, optional
        ``{component: path}`` of the FMUs copied beside the record (``--copy-fmus``).
    settings : orchestrator.run.RunSettings, optional
        What the run was asked (``reproduces``: the results folder it reproduces, if any).
    """
    spec = system.spec
    comps = components(system, dict(replaced or {}))
    for c in comps:
        if fmus and c["name"] in fmus:
            c["copy"] = os.path.relpath(fmus[c["name"]], out_dir) if out_dir else fmus[c["name"]]
    return {
        "record_version": 1,
        "command": list(command) if command else None,
        "system": {"name": spec.name, "description": spec.description, "file": os.path.abspath(spec.file),
                   "sha256": sha256_of(spec.file)},
        "components": comps,
        "reproduces": getattr(settings, "reproduces", None),
        "parameters": parameters(system),
        "master": {"algorithm": execution.algorithm.name, "step_s": execution.step_size,
                   "stop_time_s": execution.stop_time, "order": list(result.order or []),
                   "stop_when_docked": bool(getattr(settings, "stop_when_docked", False)),
                   "decimation": int(getattr(settings, "decimation", 1))},
        "versions": versions(),
        "platform": platform.platform(),
        "executable": sys.executable,
        "started": started,
        "ended": now_utc(),
        "status": result.status,
        "error": result.error,
        "end_time_s": result.end_time,
        "macro_steps": result.steps,
        "files": [os.path.relpath(f, out_dir) for f in files if os.path.basename(f) != RECORD] + [RECORD]
        if out_dir else [],
    }


def _flatten(obj, prefix=""):
    """A scenario's fields as ``(name, value)``: nested dataclasses by dotted names, arrays as lists."""
    import dataclasses

    import numpy as np

    out = []
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(v):
            out += _flatten(v, name + ".")
        elif isinstance(v, np.ndarray):
            out.append((name, v.tolist()))
        elif isinstance(v, (tuple, list)):
            out.append((name, [x.tolist() if isinstance(x, np.ndarray) else x for x in v]))
        elif v is None or isinstance(v, (bool, int, float, str)):
            out.append((name, v))
        else:
            out.append((name, repr(v)))
    return out


def monolithic_record(scenario, summary, out_dir, files, started, command=None, changed=()) -> dict:
    """The record of ``rendezvous monolithic`` (no FMI: the models in this process): the fields of
    :func:`run_record` that apply; ``parameters`` are the scenario's values (:class:`models.closedloop.Scenario`,
    ``origin`` ``scenario``, or the option that changed it, ``changed``: ``{field: option}``)."""
    changed = dict(changed)
    return {
        "record_version": 1,
        "command": list(command) if command else None,
        "system": {"name": scenario.name, "description": scenario.description, "file": None, "sha256": None,
                   "kind": "monolithic (models/closedloop.py, no FMI)"},
        "components": [],
        "reproduces": None,
        "parameters": [{"component": None, "variable": n, "value": v, "type": type(v).__name__,
                        "origin": changed.get(n, "scenario")} for n, v in _flatten(scenario)],
        "master": {"algorithm": "monolithic", "step_s": summary["step_s"], "stop_time_s": summary["stop_time_s"],
                   "order": None},
        "versions": versions(),
        "platform": platform.platform(),
        "executable": sys.executable,
        "started": started,
        "ended": now_utc(),
        "status": summary["status"],
        "error": summary["error"],
        "end_time_s": summary["end_time_s"],
        "macro_steps": summary["macro_steps"],
        "files": [os.path.relpath(f, out_dir) for f in files if os.path.basename(f) != RECORD] + [RECORD],
    }

