"""From a system (a name, a file, or a results folder to reproduce) to results: the one results pipeline.

:func:`run` is the one place that wires a system to an execution and the
execution to the sinks (:mod:`orchestrator.results.sinks`), for every command
that runs a co-simulation (``run``, each campaign run, ``report``'s runs) from
one :class:`RunSettings`: load (:func:`orchestrator.system.load_system`: read,
replace, set, validate, type the values), execute
(:class:`orchestrator.engine.Execution` with the recorder, a progress bar and,
if asked, the docking stop condition), then the after-run sinks: ``results.mat``,
the plots, and last ``metrics.json`` and the run record ``run.json``. A run
without an output folder keeps its columns in memory only (a campaign's run).
``rendezvous monolithic`` feeds its columns to the same sinks
(:func:`write_results`). The loaded system owns every temporary folder and is
closed on every path.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field, replace

from .errors import UsageError
from .files import output_folder
from .system import DEFAULT_FMU_DIR, SystemSpec, load_system


@dataclass(frozen=True)
class RunSettings:
    """Everything a run is asked, resolved once (the CLI's options, a campaign's task, a report's case).

    ``system``: a name, an ``.ssd``/``.ssp`` file, or a results folder (its ``run.json``: see
    :mod:`orchestrator.results.reproduce`). ``out_dir``: the results folder (default ``results/<system>``);
    ``None`` with ``files=False``: nothing written, the columns in memory. ``formats``: the file sinks
    (``csv``, ``mat``: :data:`orchestrator.results.sinks.FORMATS`). ``command``: the command line for the record.
    ``replace_previous``: clear what the previous run in ``out_dir`` wrote (:func:`clear_previous`), refusing
    unknown files unless ``force``. ``copy_fmus``: copy the FMUs into ``out_dir/fmus`` (a folder that
    reproduces itself anywhere).
    """

    system: object = None
    out_dir: str | None = None
    stop_time: float | None = None
    step: float | None = None
    algorithm: str | None = None
    sets: tuple = ()
    replaces: tuple = ()
    fmu_dir: str = DEFAULT_FMU_DIR
    fmi_version: int | None = None
    allow_mismatch: bool = False
    progress: bool = True
    plots: bool = True
    stop_when_docked: bool = False
    decimation: int = 1
    logging_on: bool = False
    files: bool = True
    formats: tuple = ("csv",)
    command: tuple | None = None
    replace_previous: bool = False
    force: bool = False
    copy_fmus: bool = False
    reproduces: str | None = None  # the results folder whose run.json this run reproduces
    sources: tuple = ()  # ((component, FMU path), ...): where a reproduction found the recorded FMUs
    log: object = field(default=None, compare=False)

    def logger(self):
        return self.log or (lambda m: print(m, file=sys.stderr))

    def replaced(self) -> dict:
        """``{component: --replace argument}``."""
        out = {}
        for r in self.replaces:
            if "=" in r:
                k, v = r.split("=", 1)
                out[k.strip()] = v.strip()
        return out


@dataclass
class RunOutput:
    spec: SystemSpec
    result: object
    metrics: dict
    files: list
    out_dir: str | None
    columns: dict
    docked_at_s: float | None = None
    record: dict | None = None
    errors: list = field(default_factory=list)  # the outputs that could not be written (sinks that failed)


def run(settings: RunSettings) -> RunOutput:
    """Load ``settings.system``, run it and write its results (:class:`RunSettings`).

    Raises
    ------
    InputError
        On bad input, before any FMU is stepped: a :class:`~orchestrator.system.SystemSpecError` lists every
        problem of the system (also for a results folder that cannot be reproduced: its record names what is
        missing); a :class:`~orchestrator.errors.UsageError`, an ``--out`` that cannot be used.
    """
    from .results import reproduce

    settings = reproduce.resolve(settings)  # a results folder: its system, values and settings
    log = settings.logger()
    with load_system(settings.system, settings.sets, settings.replaces, settings.fmu_dir, log,
                     allow_mismatch=settings.allow_mismatch, fmi_version=settings.fmi_version,
                     sources=dict(settings.sources)) as loaded:
        return execute(loaded, settings)


def run_system(system, out_dir=None, stop_time=None, step=None, algorithm=None, sets=(), replaces=(),
               fmu_dir=DEFAULT_FMU_DIR, progress=True, plots=True, stop_when_docked=False, decimation=1,
               logging_on=False, log=None, allow_mismatch=False, write_csv=True,
               fmi_version=None, formats=("csv",), command=None, replace_previous=False, force=False,
               copy_fmus=False) -> RunOutput:
    """:func:`run` with the settings as keywords (``write_csv=False``: nothing written, columns in memory)."""
    return run(RunSettings(
        system=system, out_dir=out_dir if write_csv else None, stop_time=stop_time, step=step, algorithm=algorithm,
        sets=tuple(sets), replaces=tuple(replaces), fmu_dir=fmu_dir, fmi_version=fmi_version,
        allow_mismatch=allow_mismatch, progress=progress, plots=plots, stop_when_docked=stop_when_docked,
        decimation=decimation, logging_on=logging_on,
        files=bool(write_csv), formats=tuple(formats), command=tuple(command) if command else None,
        replace_previous=replace_previous, force=force, copy_fmus=copy_fmus, log=log))


def execute(system, settings: RunSettings | None = None, **options) -> RunOutput:
    """Run a loaded system and write its results (``settings``, or its fields as keywords).

    The files, in this order: ``results.csv`` (as the run goes), ``results.mat`` (``"mat"`` in ``formats``),
    the plots, ``metrics.json``, and last the run record ``run.json``
    (:func:`orchestrator.results.record.run_record`), which lists them all. Whatever ends the run
    (completion, an error, an interrupt), ``metrics.json`` and ``run.json`` are written, whole, and their
    ``end_time_s`` and ``macro_steps`` are the last row's.
    """
    from .engine import Execution, ProgressObserver
    from .interrupts import deferred
    from .results import compute_metrics, docked_condition, loops
    from .results.docking import monitor_for
    from .results.record import RECORD, label, now_utc, run_record
    from .results.recorder import Recorder
    from .results.sinks import (FORMATS, MetricsSink, Outcome, ParametersSink, PlotsSink, RecordSink, SystemSink,
                                write_after_run)

    s = replace(settings or RunSettings(), **options)
    log = s.logger()
    spec = system.spec
    docked = docked_condition() if s.stop_when_docked else None
    monitor = None if docked else monitor_for(system)  # docking measured in every run that can dock
    ex = Execution(system, s.step, s.stop_time, s.algorithm, [monitor] if monitor else [],
                   [docked] if docked else [], s.logging_on)
    out_dir = None
    if s.files:
        out_dir = s.out_dir or os.path.join("results", spec.name)
        output_folder(out_dir, make=False)  # before the FMUs start: a file there is refused at once
    path = (lambda name: os.path.join(out_dir, name)) if out_dir else None
    started = now_utc()
    rec = Recorder(path("results.csv") if out_dir and "csv" in s.formats else None, s.decimation)
    ex.observers.append(rec)
    if s.progress:
        ex.observers.append(ProgressObserver(spec.name))
    copied = {}

    def prepare():  # once the FMUs have accepted their values: values they refuse leave the folder as it was
        if out_dir and "done" not in copied:
            copied["done"] = True
            try:
                _prepare(out_dir, s, log)
            except OSError as exc:
                raise UsageError(f"--out {out_dir}: {exc.strerror or exc}") from None
            if s.copy_fmus:
                copied["fmus"] = _copy_fmus(system, out_dir)

    res = ex.run(initialised=prepare)
    prepare()  # an interrupt before it: the folder still gets the run's record
    fmus = copied.get("fmus")
    if rec.error and res.status != "failed":  # rows could not be written: the file is not the run's
        res.status, res.error = "failed", f"results.csv is incomplete: {rec.error}"
    cols = rec.columns()
    replaced = s.replaced()
    closed = loops(system)
    found = (docked or monitor).time if (docked or monitor) else None

    def record(files):
        return run_record(system, ex, res, out_dir, files, started, s.command, replaced, fmus=fmus,
                          settings=s)

    outcome = Outcome(out_dir, cols, {}, system=system, loops=closed, files=list(rec.csv.close() if rec.csv else []),
                      record=record if out_dir else None, errors=list(res.observer_errors))
    try:  # an interrupt from here on keeps what is written, and still writes metrics.json and the record
        outcome.metrics = compute_metrics(cols, closed) if len(cols["time"]) > 1 else {}
        if out_dir:
            outcome.label = label(record([]))
            sinks = [FORMATS[f][0](path(FORMATS[f][1])) for f in s.formats if f != "csv"]
            write_after_run(sinks + ([PlotsSink(out_dir)] if s.plots else []), outcome, log)
    except KeyboardInterrupt:
        res.status, res.error = "interrupted", f"interrupted at t = {res.end_time!r} s, while writing the results"
    outcome.summary = _summary(spec, ex, res, found, outcome.errors)
    if out_dir:
        with deferred():  # last and whole, whatever ended the run
            write_after_run([SystemSink(path("system.ssd")), ParametersSink(path("parameters.ssv")),
                             MetricsSink(path("metrics.json")), RecordSink(path(RECORD))], outcome, log)
    return RunOutput(spec, res, outcome.metrics, outcome.files, out_dir, cols, found,
                     outcome.record_doc or record(outcome.files if out_dir else []), outcome.errors)


def _summary(spec, ex, res, docked_at, errors) -> dict:
    """The run's facts, for ``metrics.json`` (:data:`orchestrator.results.sinks.METRICS_KEYS`)."""
    return {"system": spec.name, "file": spec.file, "status": res.status, "error": res.error,
            "algorithm": ex.algorithm.name, "step_s": ex.step_size, "stop_time_s": ex.stop_time,
            "end_time_s": res.end_time, "macro_steps": res.steps, "order": res.order,
            "wall_time_s": res.wall_time_s, "docked_at_s": docked_at, "observer_errors": list(errors)}


def _prepare(out_dir, s: RunSettings, log):
    """The results folder made, and emptied of the previous run's files (``replace_previous``)."""
    from .results.record import RECORD

    output_folder(out_dir)
    if s.replace_previous:
        clear_previous(out_dir, s.force, log)
    for name in ("results.csv", "metrics.json", RECORD):  # never leave old results looking like this run's
        p = os.path.join(out_dir, name)
        if os.path.isfile(p):
            os.remove(p)


def _copy_fmus(system, out_dir) -> dict:
    """``--copy-fmus``: every component's FMU into ``out_dir/fmus`` (by its file name); ``{component: path}``."""
    import shutil

    from .results.reproduce import FMU_FOLDER

    folder = os.path.join(out_dir, FMU_FOLDER)
    os.makedirs(folder, exist_ok=True)
    out = {}
    for name, comp in system.spec.components.items():
        dst = os.path.join(folder, os.path.basename(comp.source))
        if not os.path.exists(dst) or os.path.getsize(dst) != os.path.getsize(comp.source):
            shutil.copyfile(comp.source, dst)
        out[name] = dst
    return out


def write_results(out_dir, columns, summary, metrics, loops, plots=True, label=None, log=None, record=None) -> list:
    """Columns computed elsewhere (``rendezvous monolithic``) through the same sinks: ``results.csv``, the
    plots, ``metrics.json`` (one schema) and, given ``record`` (a function of the files written), ``run.json``.
    Returns the files written."""
    from .results.record import RECORD
    from .results.sinks import MetricsSink, Outcome, PlotsSink, RecordSink, write_after_run, write_rows_csv

    import numpy as np

    os.makedirs(out_dir, exist_ok=True)
    clear_previous(out_dir, log=log or (lambda m: print(m, file=sys.stderr)), keep_unknown=True)
    names = list(columns)
    files = write_rows_csv(os.path.join(out_dir, "results.csv"), names,
                           np.column_stack([np.asarray(columns[n], dtype=float) for n in names]))
    outcome = Outcome(out_dir, columns, summary, metrics=metrics, loops=loops, label=label, files=files,
                      record=record)
    write_after_run(([PlotsSink(out_dir)] if plots else []) + [MetricsSink(os.path.join(out_dir, "metrics.json")),
                                                               RecordSink(os.path.join(out_dir, RECORD))],
                    outcome, log)
    return outcome.files


def clear_previous(out_dir, force=False, log=print, keep_unknown=False):
    """Make ``out_dir`` ready for a new run: remove the files the run before wrote there, as its ``run.json`` lists
    them, and nothing else.

    Raises
    ------
    UsageError
        When the folder holds anything that no ``run.json`` there lists (another run's files from before
        records, a user's own files, an unreadable record), naming them; unless ``force``, which keeps them and
        says so. ``keep_unknown`` (``rendezvous monolithic``): keep them, silently.
    """
    from .results.record import RECORD
    from .results.reproduce import FMU_FOLDER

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
    unknown = [f for f in present if f not in listed and not (f == FMU_FOLDER and listed)]
    if unknown and not force and not keep_unknown:
        shown = ", ".join(unknown[:8]) + (f" and {len(unknown) - 8} more" if len(unknown) > 8 else "")
        raise UsageError(f"--out {out_dir}: holds files that no earlier run there wrote{why}: {shown}. "
                         "Choose another --out, remove them, or pass --force to run there anyway (they "
                         "are kept, but for those named as this run's files)")
    removed = []
    for f in listed:
        p = os.path.join(out_dir, f)
        if os.path.isfile(p) and not os.path.islink(p):
            os.remove(p)
            removed.append(f)
    if removed:
        log(f"rendezvous: removed the previous run's files from {out_dir}: {', '.join(removed)}")
    if unknown and not keep_unknown:
        log(f"rendezvous: --force: kept files that no earlier run in {out_dir} wrote: {', '.join(unknown)} (one "
            "named as a file this run writes, results.csv say, is replaced)")
