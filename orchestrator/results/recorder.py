"""The recorder: an observer that reads the outputs at every communication point and hands the rows to the sinks.

It only observes (:class:`orchestrator.engine.Observer`, through the run's
read-only view). The rows go, a block at a time, to the *rows* sinks of
:mod:`.sinks`: always the columns in memory (:class:`~.sinks.MemorySink`),
and ``results.csv`` when given a path (:class:`~.sinks.CsvSink`).
"""

from __future__ import annotations

import numpy as np

from ..engine.observers import Observer
from ..system.spec import base_type
from .csvwriter import PROCESS_ROWS
from .sinks import CsvSink, MemorySink


def column_kind(typ):
    """What a recorded column is read as: ``Real``, ``Boolean``, ``Integer`` (with Enumeration), or other."""
    b = base_type(typ)
    return "Integer" if b == "Enumeration" else b


class Recorder(Observer):
    """Records every output every ``decimation`` macro steps.

    Each row is read by the execution (:meth:`~orchestrator.engine.RunView.watch`: one read per component and
    FMI accessor, shared with the read of its connected outputs) and copied into a block of ``flush_every``
    rows (a numpy array); each full block, and the rest when the run ends however it ends, goes to every
    rows sink (:mod:`.sinks`): the columns in memory (:meth:`columns`, :attr:`rows`), ``results.csv`` when
    ``path`` is given (``time``, then ``component.variable``; :class:`~.sinks.CsvSink`, by a writer process
    beside the run when it records at least ``process_rows`` rows, None: never), and any ``sinks`` given.
    :attr:`error` says why rows could not be written to the file: the run goes on, and
    :func:`orchestrator.run.run` reports it at the end.
    """

    def __init__(self, path=None, decimation=1, flush_every=200, process_rows=PROCESS_ROWS,
                 sinks=()):
        if decimation < 1:
            raise ValueError(f"decimation = {decimation!r}: must be an integer >= 1")
        self.path = path
        self.decimation = int(decimation)
        self.flush_every = max(1, int(flush_every))
        self.names = []
        self.memory = MemorySink()
        self.csv = CsvSink(path, process_rows) if path else None
        self.sinks = [self.memory] + ([self.csv] if self.csv else []) + list(sinks)
        self._block = None  # the block being filled
        self._n = 0  # rows in it

    @property
    def error(self):
        """Why rows could not be written to ``results.csv`` (the file or the writer process), or None."""
        return self.csv.error if self.csv else None

    def start(self, view):
        groups = []
        names = []
        col = 1
        for cname in view.components:
            outs = [v for v in view.variables(cname) if v.causality == "output"]
            # Real (FMI 3.0 Float64, ...) columns, then Boolean, then Integer and Enumeration ones; one read
            # per FMI accessor (FMI 2.0: getReal, getBoolean, getInteger)
            for kind in ("Real", "Boolean", "Integer"):
                by_accessor = {}
                for v in outs:
                    if column_kind(v.type) == kind:
                        by_accessor.setdefault(view.accessor(cname, v.type), []).append(v)
                for vs in by_accessor.values():
                    vrs = [v.valueReference for v in vs]
                    groups.append((view.watch(cname, vs[0].type, vrs), kind == "Boolean", col, col + len(vrs)))
                    names += [f"{cname}.{v.name}" for v in vs]
                    col += len(vrs)
        self.groups = groups
        self.names = names
        self._width = len(names) + 1
        rows = view.n_steps // self.decimation + 1
        for sink in self.sinks:
            sink.start(["time"] + names, rows)
        self._new_block()

    def _new_block(self):
        self._block = np.empty((self.flush_every, self._width))
        self._n = 0

    def observe(self, view, k, t):
        if k % self.decimation and not view.last_step:
            return
        row = self._block[self._n]
        row[0] = t
        for w, boolean, a, b in self.groups:
            row[a:b] = (w.values != 0) if boolean else w.values  # any non-zero fmi2Boolean is true: 1.0
        self._n += 1
        if self._n == self.flush_every:
            block = self._block
            self._new_block()
            for sink in self.sinks:
                sink.rows(block)

    def finish(self, view, status):
        """Hand over the rest and close the sinks (wait until the writer process has written every row)."""
        if self._block is None:
            return
        block, self._block, n = self._block, None, self._n
        self._n = 0
        for sink in self.sinks:
            sink.rows(block[:n])
        for sink in self.sinks:
            sink.close()

    def _array(self) -> np.ndarray:
        return self.memory.array(self._block[: self._n] if self._block is not None else None)

    @property
    def rows(self) -> list:
        """The recorded rows, ``[time, value, ...]`` each, as lists of floats."""
        return self._array().tolist()

    def columns(self) -> dict:
        """``{"time": array, "component.variable": array, ...}``."""
        a = self._array()
        out = {"time": a[:, 0] if a.shape[1] else np.empty(0)}
        for i, n in enumerate(self.names):
            out[n] = a[:, i + 1]
        return out
