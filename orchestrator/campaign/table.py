"""``runs.csv``, the resumable table of runs: cells written exactly (floats with ``repr``), one flushed,
fsynced line per finished run, a line cut by a crash repaired on load, and rewritten sorted when complete."""

from __future__ import annotations

import csv
import os

from .common import CampaignError
from ..files import replacing


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return " | ".join(v.splitlines())
    return str(v)


def parse_cell(column: str, text: str):
    """A table cell back as a value (``None`` for an empty cell)."""
    if text == "":
        return None
    if column in ("run", "seed", "riccati_fallback_steps"):
        return int(text)
    if column == "success":
        return text == "true"
    if column in ("status", "error", "worker"):
        return text
    try:
        return float(text)
    except ValueError:
        return text


def read_table(path) -> tuple:
    """``(header, rows)`` of a runs table, rows as ``{column: value}`` sorted by run."""
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        header = next(r)
        rows = [{c: parse_cell(c, x) for c, x in zip(header, line)} for line in r if len(line) == len(header)]
    return header, sorted(rows, key=lambda row: row["run"])


class RunTable:
    """``runs.csv``: append-only while the campaign runs (one flushed, fsynced line per run)."""

    def __init__(self, path, columns, log):
        self.path, self.columns, self.log = path, list(columns), log
        self.rows = {}  # run -> {column: text}
        self._fh = None

    def load(self) -> dict:
        """Read the finished runs, repairing a line cut by a crash; return ``{run: row texts}``."""
        if not os.path.exists(self.path):
            return self.rows
        with open(self.path, "rb") as fh:
            data = fh.read()
        if data and not data.endswith(b"\n"):  # a crash in the middle of a line: that run is redone
            cut = data.rfind(b"\n") + 1
            self.log(f"montecarlo: {self.path}: dropping an incomplete last line ({len(data) - cut} bytes)")
            with open(self.path, "r+b") as fh:
                fh.truncate(cut)
            data = data[:cut]
        lines = list(csv.reader(data.decode("utf-8").splitlines()))
        if not lines:
            return self.rows
        if lines[0] != self.columns:
            raise CampaignError([f"{self.path}: its columns are not this campaign's; use another --out"])
        for k, line in enumerate(lines[1:], start=2):
            if len(line) != len(self.columns):
                self.log(f"montecarlo: {self.path}:{k}: {len(line)} fields instead of {len(self.columns)}: ignored")
                continue
            try:
                run = int(line[0])
            except ValueError:
                self.log(f"montecarlo: {self.path}:{k}: run {line[0]!r} is not an integer: ignored")
                continue
            self.rows.setdefault(run, dict(zip(self.columns, line)))
        return self.rows

    def open(self):
        new = not os.path.exists(self.path) or os.path.getsize(self.path) == 0
        self._fh = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh, lineterminator="\n")
        if new:
            self._write(self.columns)

    def _write(self, cells):
        self._w.writerow(cells)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, row: dict):
        """Append a run's row to the file (flushed and synced) and to :attr:`rows`: both or, if the user
        interrupts, both all the same (the interrupt waits)."""
        from ..interrupts import deferred

        texts = {c: _cell(row.get(c)) for c in self.columns}
        with deferred():
            self._write([texts[c] for c in self.columns])
            self.rows[row["run"]] = texts

    def close(self):
        if self._fh:
            self._fh.close()
            self._fh = None

    def rewrite_sorted(self):
        """Rewrite the file sorted by run (atomically)."""
        with replacing(self.path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.columns)
            for run in sorted(self.rows):
                w.writerow([self.rows[run][c] for c in self.columns])
            fh.flush()
            os.fsync(fh.fileno())

    def values(self) -> list:
        """The rows as values, sorted by run."""
        return [{c: parse_cell(c, t[c]) for c in self.columns} for _, t in sorted(self.rows.items())]
