"""``rendezvous run``: from a system name or file to results on disk.

The pipeline: load (:func:`orchestrator.system.load_system`: read, replace,
set, validate, type the values), execute (:class:`orchestrator.engine.Execution`
with a recorder, a progress bar and, if asked, the docking stop condition),
then the results (:mod:`orchestrator.results`: metrics and plots) into
``results.csv``, ``metrics.json`` and PNG files. The loaded system owns every
temporary folder and is closed on every path.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass

from .system import DEFAULT_FMU_DIR, SystemSpec, SystemSpecError, load_system


@dataclass
class RunOutput:
    spec: SystemSpec
    result: object
    metrics: dict
    files: list
    out_dir: str
    columns: dict
    docked_at_s: float | None = None


def run_system(system, out_dir=None, stop_time=None, step=None, algorithm=None, sets=(), replaces=(),
               fmu_dir=DEFAULT_FMU_DIR, progress=True, plots=True, stop_when_docked=False, decimation=1,
               record=None, logging_on=False, log=None, allow_mismatch=False, write_csv=True,
               fmi_version=None, formats=("csv",), command=None, replace_previous=False, force=False) -> RunOutput:
    """Run a system end to end and write ``results.csv``, ``metrics.json``, plots and the run record into ``out_dir``.

    ``write_csv=False`` keeps the recorded values in memory only (:attr:`RunOutput.columns`; a Monte Carlo
    run, whose folder is removed, needs no file). ``fmi_version`` (2 or 3): the version of this project's FMUs
    the system uses, built into ``fmu_dir`` when missing (:func:`orchestrator.system.load_system`).
    ``formats``: ``"csv"`` and/or ``"mat"`` (``results.mat``); ``command``: the command line, for the record
    (:mod:`orchestrator.results.record`). ``replace_previous`` (``rendezvous run``): see :func:`clear_previous`,
    with ``force``.

    Raises
    ------
    SystemSpecError
        On bad input (every problem listed), before any FMU is stepped.
    """
    log = log or (lambda m: print(m, file=sys.stderr))
    with load_system(system, sets, replaces, fmu_dir, log, allow_mismatch=allow_mismatch,
                     fmi_version=fmi_version) as loaded:
        replaced = dict(r.split("=", 1) for r in replaces if "=" in r)
        return execute(loaded, out_dir, stop_time, step, algorithm, progress, plots, stop_when_docked, decimation,
                       record, logging_on, write_csv, formats=formats, command=command,
                       replaced={k.strip(): v.strip() for k, v in replaced.items()},
                       replace_previous=replace_previous, force=force, log=log)


def execute(system, out_dir=None, stop_time=None, step=None, algorithm=None, progress=True, plots=True,
            stop_when_docked=False, decimation=1, record=None, logging_on=False, write_csv=True,
            formats=("csv",), command=None, replaced=None, replace_previous=False, force=False,
            log=None) -> RunOutput:
    """Run a loaded system and write its results into ``out_dir`` (default ``results/<system name>``).

    The files, in this order: ``results.csv`` (as the run goes), ``results.mat`` (``"mat"`` in ``formats``),
    ``metrics.json``, the plots, and last the run record ``run.json``
    (:func:`orchestrator.results.record.run_record`, with ``command`` and ``replaced``), which lists them all.
    """
    from models.metrics import METRIC_DOCS

    from .engine import Execution, ProgressObserver, Recorder
    from .results import compute_metrics, docked_condition, loops, run_plots
    from .results.docking import monitor_for
    from .results.record import RECORD, now_utc, run_record

    spec = system.spec
    docked = docked_condition() if stop_when_docked else None
    monitor = None if docked else monitor_for(system)  # docking measured in every run that can dock
    ex = Execution(system, step, stop_time, algorithm, [monitor] if monitor else [], [docked] if docked else [],
                   logging_on)
    out_dir = out_dir or os.path.join("results", spec.name)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise SystemSpecError([f"--out {out_dir}: exists and is not a folder"])
    os.makedirs(out_dir, exist_ok=True)
    if replace_previous:
        clear_previous(out_dir, force, log or (lambda m: print(m, file=sys.stderr)))
    csv_path = os.path.join(out_dir, "results.csv")
    metrics_path = os.path.join(out_dir, "metrics.json")
    mat_path = os.path.join(out_dir, "results.mat")
    record_path = os.path.join(out_dir, RECORD)
    for p in (csv_path, metrics_path, record_path):  # never leave old results looking like this run's
        if os.path.exists(p):
            os.remove(p)
    started = now_utc()
    rec = Recorder(csv_path if write_csv else None, record, decimation)
    ex.observers.append(rec)
    if progress:
        ex.observers.append(ProgressObserver(spec.name))
    res = ex.run()
    if rec.error and res.status != "failed":  # the last rows could not be written as the run ended
        res.status, res.error = "failed", f"results.csv is incomplete: {rec.error}"
    cols = rec.columns()
    files, metrics = [csv_path] if write_csv else [], {}
    try:  # an interrupt from here on keeps what is written: results.csv, then metrics.json, then the plots
        closed = loops(system)
        metrics = compute_metrics(cols, closed) if len(cols["time"]) > 1 else {}
        doc = {"system": spec.name, "file": spec.file, "status": res.status, "error": res.error,
               "algorithm": ex.algorithm.name, "step_s": ex.step_size, "stop_time_s": ex.stop_time,
               "end_time_s": res.end_time, "macro_steps": res.steps, "order": res.order,
               "wall_time_s": res.wall_time_s, "docked_at_s": (docked or monitor).time if (docked or monitor) else None,
               "docked_when": "range < 0.05 m and relative speed < 0.001 m/s", "metrics": metrics,
               "definitions": METRIC_DOCS}
        if write_csv and "mat" in formats and len(cols["time"]):
            from .results.matfile import write_mat

            write_mat(cols, mat_path)
            files.append(mat_path)
        _write_json(metrics_path, doc)
        files.append(metrics_path)
        if plots and len(cols["time"]) > 1 and res.status != "interrupted":
            files += run_plots(cols, closed, out_dir)
    except KeyboardInterrupt:
        res.status, res.error = "interrupted", f"interrupted at t = {res.end_time!r} s, while writing the results"
    if write_csv:  # the record, last and whole, whatever ended the run
        from .interrupts import deferred

        with deferred():
            _write_json(record_path, run_record(system, ex, res, out_dir, files, started, command, replaced))
        files.append(record_path)
    return RunOutput(spec, res, metrics, files, out_dir, cols, (docked or monitor).time if (docked or monitor) else None)


def clear_previous(out_dir, force=False, log=print):
    """Make ``out_dir`` ready for a new run: remove the files the run before wrote there, as its ``run.json`` lists
    them, and nothing else.

    Raises
    ------
    SystemSpecError
        When the folder holds anything that no ``run.json`` there lists (another run's files from before
        records, a user's own files, an unreadable record), naming them; unless ``force``, which keeps them and
        says so.
    """
    from .results.record import RECORD

    listed, why = [], ""
    record = os.path.join(out_dir, RECORD)
    if os.path.isfile(record):
        try:
            with open(record) as fh:
                files = json.load(fh).get("files", [])
            listed = [f for f in files if isinstance(f, str) and f and os.path.basename(f) == f and f not in ".."]
        except (OSError, ValueError, AttributeError) as exc:
            why = f" ({RECORD} cannot be read: {exc})"
    present = sorted(os.listdir(out_dir))
    unknown = [f for f in present if f not in listed]
    if unknown and not force:
        shown = ", ".join(unknown[:8]) + (f" and {len(unknown) - 8} more" if len(unknown) > 8 else "")
        raise SystemSpecError([f"--out {out_dir}: holds files that no earlier run there wrote{why}: {shown}. "
                               "Choose another --out, remove them, or pass --force to run there anyway (they "
                               "are kept, but for those named as this run's files)"])
    removed = []
    for f in listed:
        p = os.path.join(out_dir, f)
        if os.path.isfile(p) and not os.path.islink(p):
            os.remove(p)
            removed.append(f)
    if removed:
        log(f"rendezvous: removed the previous run's files from {out_dir}: {', '.join(removed)}")
    if unknown:
        log(f"rendezvous: --force: kept files that no earlier run in {out_dir} wrote: {', '.join(unknown)} (one "
            "named as a file this run writes, results.csv say, is replaced)")


def _write_json(path, doc):
    """Write ``doc`` to ``path`` whole or not at all (beside it, then moved into place)."""
    tmp = path + ".tmp"
    try:
        with open(tmp, "w") as fh:
            json.dump(doc, fh, indent=2)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
