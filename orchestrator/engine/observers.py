"""Observers: called by the execution at every communication point; they only observe.

An observer reads values (never sets one, never steps, never stops the run:
that is a stop condition's job, :mod:`.stop`). :class:`Recorder` keeps the
outputs in memory and in a CSV file; :class:`ProgressObserver` draws a
progress bar.
"""

from __future__ import annotations

import csv

import numpy as np

from .. import interrupts
from ..system.spec import SystemSpecError, base_type
from .csvwriter import PROCESS_ROWS, CsvWriterError, InlineWriter, ProcessWriter


class Observer:
    """Called by the execution; never changes the simulation.

    ``start`` is called once the FMUs are initialised, ``observe`` at every
    communication point (from t0; an observer that does not override it is not
    called per step), ``finish`` when the run ends, however it ends.
    """

    def start(self, execution):
        pass

    def observe(self, execution, k: int, t: float):
        pass

    def finish(self, execution, status: str):
        pass


def observes(ob) -> bool:
    """Whether the loop must call ``ob.observe`` (an :class:`Observer` that does not override it need not)."""
    return not isinstance(ob, Observer) or type(ob).observe is not Observer.observe


def column_kind(typ):
    """What a recorded column is read as: ``Real``, ``Boolean``, ``Integer`` (with Enumeration), or other."""
    b = base_type(typ)
    return "Integer" if b == "Enumeration" else b


class Recorder(Observer):
    """Records outputs (all by default, or a selection) every ``decimation`` macro steps.

    Rows are written to ``path`` (CSV, first column ``time``, then
    ``component.variable``, each value as Python's ``repr`` of the float) every
    ``flush_every`` rows and when the run ends, however it ends, so that a run
    that fails keeps everything recorded before it; they are also kept in memory
    (:meth:`columns`, :attr:`rows`).

    Each row is read by the execution (:meth:`~.execution.Execution.watch`: one read per component and FMI
    accessor, shared with the read of its connected outputs), copied into a block of rows (a numpy array) and
    formatted a block at a time: by a writer process beside the run when the run
    records at least ``process_rows`` rows (:mod:`.csvwriter`; None: never), else
    in this process; the file is the same byte for byte. :attr:`error` says why
    rows could not be written (the run then fails, or, when it happens as the run
    ends, :func:`orchestrator.run.execute` reports it).
    """

    def __init__(self, path=None, variables=None, decimation=1, flush_every=200, process_rows=PROCESS_ROWS):
        if decimation < 1:
            raise ValueError(f"decimation = {decimation!r}: must be an integer >= 1")
        self.path = path
        self.process_rows = process_rows
        self.error = None  # why rows could not be written (the file or the writer process), or None
        self.selection = variables
        self.decimation = int(decimation)
        self.flush_every = max(1, int(flush_every))
        self.names = []
        self._blocks = []  # full blocks of rows
        self._block = None  # the block being filled
        self._n = 0  # rows in it
        self._written = 0  # rows of it already in the file
        self._fh = None

    def start(self, execution):
        groups = []
        names = []
        col = 1
        for cname, inst in execution.instances.items():
            outs = [v for v in inst.md.modelVariables if v.causality == "output"]
            if self.selection is not None:
                outs = [v for v in outs if f"{cname}.{v.name}" in self.selection]
            # Real (FMI 3.0 Float64, ...) columns, then Boolean, then Integer and Enumeration ones; one read
            # per FMI accessor (FMI 2.0: getReal, getBoolean, getInteger)
            for kind in ("Real", "Boolean", "Integer"):
                by_accessor = {}
                for v in outs:
                    if column_kind(v.type) == kind:
                        by_accessor.setdefault(inst.accessor(v.type), []).append(v)
                for vs in by_accessor.values():
                    vrs = [v.valueReference for v in vs]
                    groups.append((execution.watch(cname, vs[0].type, vrs), kind == "Boolean", col, col + len(vrs)))
                    names += [f"{cname}.{v.name}" for v in vs]
                    col += len(vrs)
        if self.selection is not None:
            missing = sorted(set(self.selection) - set(names))
            if missing:
                raise SystemSpecError([f"--record: no output {m!r}" for m in missing])
        self.groups = groups
        self.names = names
        self._width = len(names) + 1
        self._new_block()
        if self.path:
            with open(self.path, "w", newline="") as fh:
                csv.writer(fh).writerow(["time"] + names)
            rows = execution.n_steps // self.decimation + 1
            self._fh = (ProcessWriter(self.path, self._width)
                        if self.process_rows is not None and rows >= self.process_rows else InlineWriter(self.path))

    def _new_block(self):
        self._block = np.empty((self.flush_every, self._width))
        self._n = self._written = 0

    def observe(self, execution, k, t):
        if k % self.decimation and not execution.last_step:
            return
        row = self._block[self._n]
        row[0] = t
        for w, boolean, a, b in self.groups:
            row[a:b] = (w.values != 0) if boolean else w.values  # any non-zero fmi2Boolean is true: 1.0
        self._n += 1
        if self._n == self.flush_every:
            self._write()
            self._blocks.append(self._block)
            self._new_block()

    def _write(self):
        """Write the rows of the current block not written yet (to the file, or to the writer process)."""
        if self._fh and self._n > self._written:
            block = self._block[self._written:self._n]
            self._written = self._n
            try:
                with interrupts.deferred():  # a block is sent whole
                    self._fh.write(block)
            except CsvWriterError as exc:
                self.error = str(exc)
                self._fh = None  # the writer process has ended
                raise
        self._written = self._n

    def finish(self, execution, status):
        """Write the rest and close the file (wait until the writer process has written every row)."""
        if self._fh:
            try:
                self._write()
                with interrupts.deferred():
                    self._fh.close()
            except CsvWriterError as exc:
                self.error = str(exc)
            finally:
                self._fh = None

    def _array(self) -> np.ndarray:
        blocks = self._blocks + ([self._block[: self._n]] if self._block is not None else [])
        if not blocks:
            return np.empty((0, len(self.names) + 1))
        return np.concatenate(blocks) if len(blocks) > 1 else blocks[0].copy()

    @property
    def rows(self) -> list:
        """The recorded rows, ``[time, value, ...]`` each, as lists of floats."""
        return self._array().tolist()

    def columns(self) -> dict:
        """``{"time": array, "component.variable": array, ...}``."""
        a = self._array()
        out = {"time": a[:, 0]}
        for i, n in enumerate(self.names):
            out[n] = a[:, i + 1]
        return out


class ProgressObserver(Observer):
    """A progress bar on stderr for runs longer than a second."""

    def __init__(self, label):
        from ..progress import ProgressBar

        self.bar = ProgressBar(label)

    def observe(self, execution, k, t):
        self.bar(k, execution.n_steps)

    def finish(self, execution, status):
        self.bar.close()
