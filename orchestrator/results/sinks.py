"""The outputs of a run, one sink each, behind one small interface (:class:`Sink`).

Two kinds, by when they work:

*rows* sinks take the recorded rows as the run goes (the recorder,
:class:`.recorder.Recorder`, hands them every block of rows):
    :class:`MemorySink` (the columns in memory: what the metrics, the plots and
    a campaign's row are computed from) and :class:`CsvSink` (``results.csv``,
    written as the run goes, so that a run that fails or is interrupted keeps
    every row recorded before);
*after-run* sinks take the run's :class:`Outcome` once it has ended:
    :class:`MatSink` (``results.mat``), :class:`MetricsSink` (``metrics.json``),
    :class:`PlotsSink` (the PNG files) and :class:`RecordSink` (``run.json``,
    :mod:`.record`), in that order; the record last, listing every file.

``rendezvous run --format`` chooses among the file sinks (``csv``, ``mat``);
:func:`orchestrator.run.run` wires them. A new output format is one new sink
class here and one name in :data:`FORMATS`. A sink that fails does not end the
run: its error is reported at the end, with the other sinks' files kept.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

import numpy as np

from .. import interrupts
from .csvwriter import PROCESS_ROWS, CsvWriterError, InlineWriter, ProcessWriter
from ..errors import RendezvousError
from ..files import replacing, write_replacing


class Sink:
    """One output of a run.

    ``name``: what ``--format`` and an error message call it. A rows sink implements :meth:`start`,
    :meth:`rows` and :meth:`close`; an after-run sink :meth:`write`. Each returns, from :meth:`close` or
    :meth:`write`, the files it wrote (absolute paths).
    """

    name = ""

    def start(self, names, expected_rows: int):
        """The columns (``time`` first) and about how many rows will come."""

    def rows(self, block: np.ndarray):
        """A block of recorded rows (``len(names)`` columns); the sink may keep it (it is not reused)."""

    def close(self) -> list:
        """The run has ended, however it ended: the rest is written."""
        return []

    def write(self, outcome) -> list:
        """An after-run sink's output, from the run's :class:`Outcome`."""
        return []


class SinkError(RendezvousError):
    """A sink could not write its output (it names its file and the reason)."""


class MemorySink(Sink):
    """The recorded rows in memory (:meth:`columns`, :meth:`array`)."""

    name = "memory"

    def __init__(self):
        self.names, self._blocks = [], []

    def start(self, names, expected_rows):
        self.names, self._blocks = list(names), []

    def rows(self, block):
        self._blocks.append(block)

    def array(self, pending=None) -> np.ndarray:
        """Every row kept, then ``pending`` (rows not handed over yet)."""
        blocks = self._blocks + ([pending] if pending is not None and len(pending) else [])
        if not blocks:
            return np.empty((0, max(1, len(self.names))))
        return np.concatenate(blocks) if len(blocks) > 1 else blocks[0].copy()


class CsvSink(Sink):
    """``results.csv``: ``time``, then ``component.variable`` columns; each value Python's ``repr`` of the float,
    rows ended by ``\\r\\n``. Written as the run goes, by a writer process beside the run for a long run
    (:mod:`.csvwriter`; the file is the same byte for byte). :attr:`error` says why rows could not be written:
    the run goes on (the rows are still in memory) and reports it at the end."""

    name = "csv"

    def __init__(self, path, process_rows=PROCESS_ROWS):
        self.path, self.process_rows = path, process_rows
        self.error = None
        self._fh = None

    def start(self, names, expected_rows):
        import csv

        self.error = None
        with open(self.path, "w", newline="") as fh:
            csv.writer(fh).writerow(list(names))
        self._fh = (ProcessWriter(self.path, len(names))
                    if self.process_rows is not None and expected_rows >= self.process_rows
                    else InlineWriter(self.path))

    def rows(self, block):
        if self._fh is None or not len(block):
            return
        try:
            with interrupts.deferred():  # a block is sent whole
                self._fh.write(block)
        except CsvWriterError as exc:
            self.error = str(exc)
            self._fh = None  # the writer process has ended: the file stops here

    def close(self):
        if self._fh is not None:
            fh, self._fh = self._fh, None
            try:
                with interrupts.deferred():  # wait until the writer has written every row
                    fh.close()
            except CsvWriterError as exc:
                self.error = str(exc)
        return [self.path]


def write_rows_csv(path, names, array):
    """``results.csv`` of rows computed elsewhere (``rendezvous monolithic``), through :class:`CsvSink`."""
    sink = CsvSink(path, process_rows=None)
    sink.start(names, len(array))
    sink.rows(np.asarray(array, dtype=float))
    files = sink.close()
    if sink.error:
        raise SinkError(sink.error)
    return files


@dataclass
class Outcome:
    """A run once it has ended: what the after-run sinks read.

    ``columns``: ``{"time": array, "component.variable": array, ...}``; ``summary``: the run's facts for
    ``metrics.json`` and the record (``status``, ``error``, ``end_time_s``, ``macro_steps``, ``algorithm``,
    ``step_s``, ``stop_time_s``, ``order``, ``wall_time_s``, ``docked_at_s``, ...); ``loops``: which loops the
    controller closed (:func:`.signals.loops`); ``label``: the run as run, for the plots (:func:`.record.label`);
    ``record``: a function of the files written that gives the run record (None: no record).
    """

    out_dir: str
    columns: dict
    summary: dict
    system: object = None  # the loaded system, as run
    metrics: dict = field(default_factory=dict)
    loops: dict | None = None
    label: str | None = None
    files: list = field(default_factory=list)
    record: object = None
    errors: list = field(default_factory=list)
    record_doc: dict | None = None  # the record as written (by RecordSink)


def _write_json(path, doc):
    """Write ``doc`` to ``path`` whole or not at all (beside it, then moved into place)."""
    write_replacing(path, json.dumps(doc, indent=2))


class MatSink(Sink):
    """``results.mat`` (:mod:`.matfile`): the same columns as ``results.csv``, for MATLAB."""

    name = "mat"

    def __init__(self, path):
        self.path = path

    def write(self, outcome):
        from .matfile import write_mat

        if not len(outcome.columns.get("time", ())):
            return []
        write_mat(outcome.columns, self.path)
        return [self.path]


#: ``metrics.json``'s keys, in order: one schema for ``rendezvous run`` and ``rendezvous monolithic``.
METRICS_KEYS = ("system", "file", "status", "error", "algorithm", "step_s", "stop_time_s", "end_time_s",
                "macro_steps", "order", "wall_time_s", "docked_at_s", "docked_when", "observer_errors")


class MetricsSink(Sink):
    """``metrics.json``: the run's summary (:data:`METRICS_KEYS`), its metrics and their definitions; written
    whole or not at all."""

    name = "metrics"

    def __init__(self, path):
        self.path = path

    def write(self, outcome):
        from models.metrics import METRIC_DOCS

        doc = {k: outcome.summary.get(k) for k in METRICS_KEYS}
        doc["docked_when"] = "range < 0.05 m and relative speed < 0.001 m/s"
        doc["metrics"] = outcome.metrics
        doc["definitions"] = METRIC_DOCS
        _write_json(self.path, doc)
        return [self.path]


class PlotsSink(Sink):
    """The paper's figures for the loops the run closed (:func:`.plots.run_plots`), labelled with the run as
    run; none for an interrupted run or one of fewer than two rows."""

    name = "plots"

    def __init__(self, out_dir):
        self.out_dir = out_dir

    def write(self, outcome):
        from .plots import run_plots

        if len(outcome.columns.get("time", ())) < 2 or outcome.summary.get("status") == "interrupted":
            return []
        before = self._pngs()
        try:
            return run_plots(outcome.columns, outcome.loops, self.out_dir, label=outcome.label)
        except KeyboardInterrupt:  # the plots drawn so far are this run's: the record lists them
            outcome.files += [p for p, m in self._pngs().items() if before.get(p) != m]
            raise

    def _pngs(self) -> dict:
        import glob

        return {p: os.stat(p).st_mtime_ns for p in sorted(glob.glob(os.path.join(self.out_dir, "*.png")))}


class RecordSink(Sink):
    """``run.json`` (:mod:`.record`), last: it lists every file written before it, and itself."""

    name = "record"

    def __init__(self, path):
        self.path = path

    def write(self, outcome):
        if outcome.record is None:
            return []
        doc = outcome.record([*outcome.files, self.path])
        with interrupts.deferred():  # whole, whatever ends the run
            _write_json(self.path, doc)
        outcome.record_doc = doc
        return [self.path]


class SystemSink(Sink):
    """``system.ssd``: the system as run, in SSP's own format: ``--replace`` applied, every value the run was
    given inline, each component's source ``fmus/<file>.fmu`` (where ``--copy-fmus`` puts them; a
    reproduction finds them by sha256 otherwise, :mod:`.reproduce`)."""

    name = "system"

    def __init__(self, path):
        self.path = path

    def write(self, outcome):
        from ..system.pack import write_system_ssd
        from .reproduce import FMU_FOLDER

        with replacing(self.path) as tmp:
            write_system_ssd(outcome.system, tmp, FMU_FOLDER)
        return [self.path]


class ParametersSink(Sink):
    """``parameters.ssv``: every parameter value the run used (:func:`.record.parameters`), as an SSP parameter
    set named ``component.variable``: bound to the system, any SSP tool applies it to the components."""

    name = "parameters"

    def __init__(self, path):
        self.path = path

    def write(self, outcome):
        from lxml import etree

        from ..system.spec import base_type
        from ..system.ssd import NS, PARAMETER_SET_NAME, _fmt_value
        from .record import parameters

        ssv = "{%s}" % NS["ssv"]
        root = etree.Element(ssv + "ParameterSet", nsmap={"ssv": NS["ssv"]}, version="1.0",
                             name=PARAMETER_SET_NAME)
        pars = etree.SubElement(root, ssv + "Parameters")
        for p in parameters(outcome.system):
            if p["value"] is None:
                continue
            typ = base_type(p["type"])
            typ = typ if typ in ("Real", "Integer", "Boolean", "String", "Enumeration") else "Real"
            e = etree.SubElement(pars, ssv + "Parameter", name=f"{p['component']}.{p['variable']}",
                                 description=f"from {p['origin']}")
            etree.SubElement(e, ssv + typ, value=_fmt_value(typ, p["value"]))
        with replacing(self.path) as tmp:
            etree.ElementTree(root).write(tmp, xml_declaration=True, encoding="UTF-8", pretty_print=True)
        return [self.path]


#: ``--format`` names -> the file sink and its file name.
FORMATS = {"csv": (CsvSink, "results.csv"), "mat": (MatSink, "results.mat")}


def write_after_run(sinks, outcome, log=None):
    """Run the after-run sinks in order; one that fails is reported in ``outcome.errors`` and the others still
    write. An interrupt (``KeyboardInterrupt``) stops here, after the files written so far: the caller still
    writes the record."""
    for sink in sinks:
        try:
            outcome.files += sink.write(outcome)
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - one output lost is reported, not the end of the others
            outcome.errors.append(f"{sink.name}: {type(exc).__name__}: {exc}")
            if log:
                log(f"rendezvous: error: could not write the {sink.name} output: {type(exc).__name__}: {exc}")
    return outcome.files
