"""A run's results as a MATLAB file, ``results.mat`` (:func:`write_mat`).

The file holds the same data as ``results.csv``, under names MATLAB accepts:

* every column as an N x 1 double, ``time`` and ``plant_r_1`` for ``plant.r[1]``
  (each character other than a letter, a digit or ``_`` becomes ``_``; at most
  63 characters; ``_2``, ``_3``... when two columns would get the same name);
* every vector recorded whole (``x[1]`` ... ``x[n]``, n >= 2) also as an
  N x n double, ``plant_r`` for ``plant.r[1..3]`` (column k is ``plant.r[k]``);
* ``fmi_names``, a struct: ``fmi_names.plant_r_1 = 'plant.r[1]'``,
  ``fmi_names.plant_r = 'plant.r'``, one field for every variable above, in
  the order of the CSV's columns then the vectors.

In MATLAB: ``S = load('results.mat'); plot(S.time, S.plant_r)``.
"""

from __future__ import annotations

import os
import re

import numpy as np
from ..files import replacing
from models.elements import split_element

#: MATLAB's ``namelengthmax``.
MAX_NAME = 63
#: A name MATLAB accepts as a variable or struct field name.
VALID_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")
#: The file's name in a run folder.
RESULTS_MAT = "results.mat"
#: The struct mapping the file's names back to the FMI names.
FMI_NAMES = "fmi_names"



def _base(fmi_name: str) -> str:
    """``plant.r[1]`` -> ``plant_r_1``: a valid name, not yet unique."""
    s = re.sub(r"[^A-Za-z0-9_]+", "_", fmi_name).strip("_")
    if not s or not s[0].isalpha():
        s = "v_" + s if s else "v"
    return s[:MAX_NAME]


class _Names:
    """Unique MATLAB names (case-sensitive, as MATLAB is)."""

    def __init__(self, reserved=()):
        self.used = set(reserved)

    def take(self, fmi_name: str) -> str:
        base = _base(fmi_name)
        name, k = base, 1
        while name in self.used:
            k += 1
            suffix = f"_{k}"
            name = base[: MAX_NAME - len(suffix)] + suffix
        self.used.add(name)
        return name


def _vectors(names) -> dict:
    """``{prefix: [column names in index order]}`` for the vectors recorded whole (indices 1..n, n >= 2)."""
    groups = {}
    for n in names:
        base, idx = split_element(n)
        if len(idx) == 1:
            groups.setdefault(base, {})[idx[0]] = n
    return {p: [g[i] for i in range(1, len(g) + 1)] for p, g in groups.items()
            if len(g) >= 2 and set(g) == set(range(1, len(g) + 1))}


def mat_variables(columns: dict) -> tuple[dict, dict]:
    """``(variables, fmi_names)``: the arrays :func:`write_mat` writes, by MATLAB name, and each MATLAB
    name's FMI name (a column's name, or a vector's prefix)."""
    names = _Names(reserved=(FMI_NAMES,))
    variables, fmi = {}, {}
    n_rows = None
    for col, values in columns.items():
        a = np.asarray(values, dtype=np.float64).reshape(-1)
        if n_rows is None:
            n_rows = a.size
        elif a.size != n_rows:
            raise ValueError(f"column {col!r}: {a.size} values, the others {n_rows}")
        m = names.take(col)
        variables[m], fmi[m] = a, col
    for prefix, cols in _vectors(list(columns)).items():
        m = names.take(prefix)
        variables[m] = np.column_stack([np.asarray(columns[c], dtype=np.float64).reshape(-1) for c in cols])
        fmi[m] = prefix
    return variables, fmi


def write_mat(columns: dict, path) -> dict:
    """Write ``columns`` (``{"time": array, "component.variable": array, ...}``, e.g.
    :meth:`orchestrator.results.recorder.Recorder.columns` or :func:`.replot.read_results`) as a MATLAB file.

    Parameters
    ----------
    columns : dict
        Equal-length 1-D arrays by FMI name.
    path : str or os.PathLike
        The file to write, or a folder (then ``folder/results.mat``). Written whole or not at all.

    Returns
    -------
    dict
        ``{MATLAB name: FMI name}`` of every variable written (also stored in the file as the struct
        ``fmi_names``); for a vector's N x n matrix, the FMI name is the vector's prefix (``plant.r``).
    """
    from scipy.io import savemat

    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, RESULTS_MAT)
    variables, fmi = mat_variables(columns)
    with replacing(path) as tmp, open(tmp, "wb") as fh:
        savemat(fh, {**variables, FMI_NAMES: dict(fmi)}, long_field_names=True, oned_as="column",
                do_compression=True)
    return fmi


__all__ = ["FMI_NAMES", "MAX_NAME", "RESULTS_MAT", "VALID_NAME", "mat_variables", "write_mat"]
