"""Structured names of vector and matrix elements (FMI's ``r[1]``, ``I_C[1,2]``, row-major, 1-based).

The one place that writes (:func:`element_names`) and reads (:func:`split_element`) them: the
declarations (:mod:`models.components`), the master, the results files and the docs. Standard library only.
"""

from __future__ import annotations

from itertools import product


def element_names(base: str, shape: tuple) -> list[str]:
    """The names of the elements of variable ``base`` of ``shape``, row-major: ``("I_C", (2, 2))`` ->
    ``["I_C[1,1]", "I_C[1,2]", "I_C[2,1]", "I_C[2,2]"]``; a scalar (``shape == ()``): ``[base]``."""
    if not shape:
        return [base]
    return [f"{base}[{','.join(str(i + 1) for i in idx)}]" for idx in product(*(range(n) for n in shape))]


def split_element(name: str) -> tuple[str, tuple[int, ...]]:
    """The base name and the 1-based index of a structured name: the inverse of :func:`element_names`.

    ``"I_C[1,2]"`` -> ``("I_C", (1, 2))``, ``"plant.r[3]"`` -> ``("plant.r", (3,))``, ``"mu"`` -> ``("mu", ())``.
    The index is the last bracket (``"a[1].b[2]"`` -> ``("a[1].b", (2,))``); a name whose last bracket does not
    hold integers >= 1 is a scalar's: ``(name, ())``.
    """
    base, br, rest = name.rpartition("[")
    if br and base and rest.endswith("]"):
        parts = rest[:-1].split(",")
        if all(p.isascii() and p.isdigit() and int(p) >= 1 for p in parts):
            return base, tuple(int(p) for p in parts)
    return name, ()
