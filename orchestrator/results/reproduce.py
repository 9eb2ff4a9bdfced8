"""A results folder reproduces itself: ``rendezvous run RUN_DIR`` runs what its ``run.json`` records.

A folder that ``rendezvous run`` wrote holds the system as run (``system.ssd``:
``--replace`` applied, every value inline) and the record (``run.json``: each
component's FMU by file name and sha256, the master settings). Run again, it
loads that ``system.ssd`` with each component's FMU found by its recorded
sha256, in this order:

1. ``RUN_DIR/fmus/`` (``rendezvous run ... --copy-fmus`` puts them there: the
   folder is then self-contained);
2. ``--fmu-dir`` (default ``build/fmus``; this project's FMUs are built there);
3. the file the record names, if it is still there.

and runs it with the recorded algorithm, step and stop time (options given on
the command line win). The new ``results.csv`` is byte for byte the old one.
``rendezvous validate RUN_DIR`` and ``rendezvous pack RUN_DIR`` take the same
folder as a system.
"""

from __future__ import annotations

import glob
import json
import os
from dataclasses import replace

from ..system.spec import SystemSpecError
from .record import RECORD, sha256_of

#: The folder beside the record that ``--copy-fmus`` fills and a reproduction searches first.
FMU_FOLDER = "fmus"


def is_results_folder(path) -> bool:
    """Whether ``path`` is a folder holding a run record."""
    return isinstance(path, (str, os.PathLike)) and os.path.isdir(path) and os.path.isfile(
        os.path.join(path, RECORD))


def read_record(run_dir) -> dict:
    """``RUN_DIR/run.json``, checked to hold what a reproduction needs.

    Raises
    ------
    SystemSpecError
        Naming the file and what is wrong with it.
    """
    path = os.path.join(run_dir, RECORD)
    try:
        with open(path) as fh:
            rec = json.load(fh)
    except (OSError, ValueError) as exc:
        raise SystemSpecError([f"{path}: cannot be read as a run record: {exc}"]) from None
    problems = []
    if not isinstance(rec, dict):
        raise SystemSpecError([f"{path}: not a run record (a JSON object)"])
    if not isinstance(rec.get("components"), list) or not all(
            isinstance(c, dict) and isinstance(c.get("name"), str) and isinstance(c.get("sha256"), str)
            for c in rec["components"]):
        problems.append(f"{path}: 'components' must list every component with its 'name' and 'sha256'")
    m = rec.get("master")
    if not isinstance(m, dict) or not all(isinstance(m.get(k), (int, float)) for k in ("step_s", "stop_time_s")) \
            or not isinstance(m.get("algorithm"), str):
        problems.append(f"{path}: 'master' must give 'algorithm', 'step_s' and 'stop_time_s'")
    if not os.path.isfile(os.path.join(run_dir, "system.ssd")):
        problems.append(f"{run_dir}: no system.ssd beside {RECORD} (the system as run; a folder written before "
                        "records held it cannot be reproduced)")
    if problems:
        raise SystemSpecError(problems)
    return rec


def _candidates(run_dir, fmu_dir, entry):
    """Where the FMU of one recorded component may be, in the order they are searched."""
    out = sorted(glob.glob(os.path.join(run_dir, FMU_FOLDER, "*.fmu")))
    if fmu_dir and os.path.isdir(fmu_dir):
        out += sorted(glob.glob(os.path.join(fmu_dir, "*.fmu")))
    if isinstance(entry.get("fmu"), str):
        out.append(entry["fmu"])
    seen, unique = set(), []
    for p in out:
        key = os.path.abspath(p)
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique


def find_fmus(run_dir, record, fmu_dir) -> dict:
    """``{component: path}``: each recorded component's FMU, found by its sha256 (the module's order).

    Raises
    ------
    SystemSpecError
        For every component whose FMU is not found, naming the component, the FMU and sha256 expected, where
        it was looked for, and a file of that name whose sha256 differs.
    """
    digests = {}

    def digest(p):
        key = os.path.abspath(p)
        if key not in digests:
            digests[key] = sha256_of(p)
        return digests[key]

    found, problems = {}, []
    for c in record["components"]:
        want = c["sha256"]
        places = _candidates(run_dir, fmu_dir, c)
        hit = next((p for p in places if os.path.isfile(p) and digest(p) == want), None)
        if hit:
            found[c["name"]] = os.path.abspath(hit)
            continue
        name = os.path.basename(str(c.get("fmu") or "?"))
        differ = [p for p in places if os.path.basename(p) == name and os.path.isfile(p)]
        where = [os.path.join(run_dir, FMU_FOLDER)] + ([fmu_dir] if fmu_dir else []) + \
            ([c["fmu"]] if isinstance(c.get("fmu"), str) else [])
        problems.append(f"component {c['name']!r}: no FMU with the recorded sha256 {want} ({name}) in "
                        + ", ".join(where))
        problems += [f"component {c['name']!r}: {p} has sha256 {digest(p)} (rebuilt or changed since the run)"
                     for p in differ]
    if problems:
        problems = [f"{os.path.join(run_dir, RECORD)}: {p}" for p in problems]
        problems.append("give --fmu-dir a folder that holds the FMUs the run used, or make a results folder "
                        "self-contained with rendezvous run ... --copy-fmus")
    if problems:
        raise SystemSpecError(problems)
    return found


def resolve(settings):
    """``settings`` (:class:`orchestrator.run.RunSettings`) whose system is a results folder: the system as run
    (``system.ssd``), its FMUs by sha256, the recorded master settings where none is given. Any other
    system: ``settings`` as they are."""
    run_dir = settings.system
    if not is_results_folder(run_dir):
        return settings
    run_dir = str(run_dir)
    rec = read_record(run_dir)
    found = find_fmus(run_dir, rec, settings.fmu_dir)
    m = rec["master"]
    return replace(settings, system=os.path.join(run_dir, "system.ssd"), sources=tuple(found.items()),
                   algorithm=settings.algorithm or m["algorithm"],
                   step=settings.step if settings.step is not None else m["step_s"],
                   stop_time=settings.stop_time if settings.stop_time is not None else m["stop_time_s"],
                   stop_when_docked=settings.stop_when_docked or bool(m.get("stop_when_docked")),
                   decimation=settings.decimation if settings.decimation != 1 else int(m.get("decimation") or 1),
                   reproduces=os.path.abspath(run_dir))


def load_arguments(system, fmu_dir):
    """For ``validate`` and ``pack``: ``(system, sources)`` to load; a results folder becomes its
    ``system.ssd`` and the FMUs found by sha256."""
    if not is_results_folder(system):
        return system, None
    rec = read_record(str(system))
    return os.path.join(str(system), "system.ssd"), find_fmus(str(system), rec, fmu_dir)
