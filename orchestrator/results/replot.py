"""Re-plotting a run from its files: ``results.csv`` (and ``metrics.json``) to the plots ``rendezvous run``
draws (:func:`.plots.run_plots`), without running anything.

>>> plot_results("results/docking-6dof")                      # doctest: +SKIP
['results/docking-6dof/relative_position.png', ...]
"""

from __future__ import annotations

import csv
import json
import os
import warnings

import numpy as np
from ..errors import InputError

#: The results file of a run folder (:func:`orchestrator.run.execute`).
RESULTS_CSV = "results.csv"
#: The run's facts and metrics, beside it.
METRICS_JSON = "metrics.json"


class ResultsFileError(InputError):
    """A results file that cannot be read or plotted; the message names the file (:attr:`path`)."""

    def __init__(self, path, problem):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}", file=self.path)


def results_path(source) -> str:
    """The ``results.csv`` of ``source``: a run folder or the file itself."""
    source = os.fspath(source)
    if os.path.isdir(source):
        path = os.path.join(source, RESULTS_CSV)
        if not os.path.isfile(path):
            raise ResultsFileError(path, f"no such file: the folder {source} holds no {RESULTS_CSV} "
                                         "(a folder written by `rendezvous run`, or a results.csv, is expected)")
        return path
    if not os.path.exists(source):
        raise ResultsFileError(source, "no such file or folder")
    return source


def read_results(path) -> dict:
    """The columns of a ``results.csv``: ``{"time": array, "component.variable": array, ...}`` (float64, the
    values exactly as written: each cell is Python's ``repr`` of the float).

    Raises
    ------
    ResultsFileError
        The file is missing, empty, not a CSV of numbers, has no ``time`` first column, or a row has the
        wrong number of cells.
    """
    path = os.fspath(path)
    try:
        fh = open(path, newline="")
    except OSError as exc:
        raise ResultsFileError(path, exc.strerror or str(exc)) from None
    with fh:
        try:
            header = next(csv.reader([fh.readline()]), [])
        except (UnicodeDecodeError, csv.Error) as exc:
            raise ResultsFileError(path, f"not a results.csv (not a CSV text file: {exc})") from None
        if not header or header == [""]:
            raise ResultsFileError(path, "not a results.csv: the file is empty")
        names = [h.strip() for h in header]
        if "time" not in names:
            raise ResultsFileError(path, "not a results.csv: no time column (its first line should be "
                                         f"'time,component.variable,...'; it is {_short(','.join(header))!r})")
        if names[0] != "time":
            raise ResultsFileError(path, f"not a results.csv: the time column is column {names.index('time') + 1},"
                                         " not the first")
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ResultsFileError(path, f"not a results.csv: repeated column(s) {', '.join(dupes)}")
        try:
            with warnings.catch_warnings():  # a header alone: no rows, not a warning
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(fh, delimiter=",", dtype=float, ndmin=2)
        except (ValueError, UnicodeDecodeError) as exc:
            raise ResultsFileError(path, f"not a results.csv: {_short(str(exc))}") from None
    if data.size == 0:
        data = np.empty((0, len(names)))
    if data.shape[1] != len(names):
        raise ResultsFileError(path, f"not a results.csv: {data.shape[1]} values a row for {len(names)} columns")
    return {n: data[:, i].copy() for i, n in enumerate(names)}


def _short(text, n=120):
    text = " ".join(text.split())
    return text if len(text) <= n else text[: n - 3] + "..."


def read_loops(folder) -> dict | None:
    """The loops the run closed, from its ``metrics.json`` (the metrics of a loop it did not close are
    null), or None (no such file, unreadable, or no metrics: :func:`.signals.closes` then decides from the
    recorded commands)."""
    path = os.path.join(folder, METRICS_JSON)
    try:
        with open(path) as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return None
    metrics = doc.get("metrics") if isinstance(doc, dict) else None
    if not isinstance(metrics, dict) or not metrics:
        return None
    # compute_metrics leaves a loop's metrics null when the loop is not closed; max_force_N and max_torque_Nm
    # are always computed when it is
    out = {}
    for loop, key in (("position", "max_force_N"), ("attitude", "max_torque_Nm")):
        if key in metrics:
            out[loop] = metrics[key] is not None
    return out or None


def plot_results(source, out_dir=None) -> list[str]:
    """Draw the plots of a recorded run again, the same as ``rendezvous run`` draws (:func:`.plots.run_plots`).

    Parameters
    ----------
    source : str or os.PathLike
        A run folder (holding ``results.csv`` and, usually, ``metrics.json``) or a ``results.csv`` file.
    out_dir : str, optional
        Where the PNG files go (default: the results' folder, replacing the run's plots).

    Returns
    -------
    list[str]
        The files written, named as ``source`` and ``out_dir`` name their folders (relative stays relative).

    Raises
    ------
    ResultsFileError
        Missing file, not a results.csv, no time column, fewer than two samples, or no plottable signals
        (the message names the file).
    """
    path = results_path(source)
    columns = read_results(path)
    folder = os.path.dirname(path) or os.curdir  # the files are named as the user named the results
    n = len(columns["time"])
    if n < 2:
        raise ResultsFileError(path, f"{n} sample(s): at least 2 are needed to plot")
    from ..files import output_folder
    from .plots import run_plots

    if out_dir is not None:
        output_folder(out_dir)  # a file there: "--out X: exists and is not a folder", as every command says
    files = run_plots(columns, read_loops(folder), out_dir if out_dir is not None else folder)
    if not files:
        from .signals import SIGNALS

        raise ResultsFileError(path, "no plottable signals: the plots need the standard components' position "
                                     "(plant.r, plant.v, controller.F, plant.rC_eci, plant.rT_eci) or attitude "
                                     "(plant.q, plant.w, actuator.tau) columns, with the loop's command acting; "
                                     f"known signals: {', '.join(p for p, _ in SIGNALS.values())}")
    return files


__all__ = ["METRICS_JSON", "RESULTS_CSV", "ResultsFileError", "plot_results", "read_loops", "read_results",
           "results_path"]
