"""Parameter values: a ``--set`` or an SSP binding is parsed and checked once, into a typed value.

The path of a value, from the user to the physics:

1. ``--set plant.chaser_mass=1100`` is split by :func:`parse_binding` into a
   :class:`Setting` (component, variable, text), and ``--set chaser_mass=1100``
   (no component) into the system parameter's (component ``""``); an SSP binding is read by
   :mod:`.ssd` as a :class:`~.spec.Parameter` (type, text, unit, origin).
2. :func:`orchestrator.system.validation.validate` checks each against its FMU
   variable and converts it, once, with :func:`convert`, into a
   :class:`ParameterValue` (a Python ``float``, ``int``, ``bool`` or ``str``).
3. The loaded system carries them (:attr:`orchestrator.system.System.values`);
   the engine sets them into the FMUs, the metrics and the campaign read them,
   and ``pack`` writes them, without parsing any text again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import QUOTE_LIMIT, shorten  # noqa: F401 - shorten: also for the modules that quote values
from .spec import base_type
from models.elements import split_element

#: Bits of the FMI 3.0 integer types (negative: unsigned), whose values are range-checked.
_INT_RANGE = {"Integer": 32, "Enumeration": 32, "Int8": 8, "Int16": 16, "Int32": 32, "Int64": 64, "UInt8": -8, "UInt16": -16,
              "UInt32": -32, "UInt64": -64}


@dataclass(frozen=True)
class Setting:
    """A ``--set COMPONENT.VARIABLE=VALUE`` as the user gave it, not yet checked against the FMU."""

    component: str
    variable: str
    text: str

    @property
    def where(self) -> str:
        if not self.component:
            return f"--set {shorten(self.variable)}={shorten(self.text)}"
        return f"--set {shorten(self.component)}.{shorten(self.variable)}={shorten(self.text)}"


@dataclass(frozen=True)
class ParameterValue:
    """A value checked against its FMU variable and converted to its type.

    Attributes
    ----------
    value : float, int, bool or str
        The value, as the FMI setter of :attr:`type` takes it.
    type : str
        The SSP type: a binding's own, or the variable's FMI 2.0 / SSP type
        (:func:`~orchestrator.system.spec.base_type`) for a ``--set``.
    origin : str
        ``"--set"``, or the file that holds the binding.
    where : str
        What gave the value, as a message starts with it (``--set plant.chaser_mass=-5``, or the
        binding's file, component and text); not compared.
    """

    component: str
    variable: str
    value: object
    type: str
    origin: str = ""
    where: str = field(default="", compare=False)


def convert(var, text, where):
    """Convert a binding's or a ``--set`` value (text) to the FMU variable's type; raise ValueError.

    FMI 3.0 types convert as their FMI 2.0 counterparts (``Float64`` as ``Real``, ``Int32`` as
    ``Integer``); integers are checked against the range of their FMI type.
    """
    t = base_type(var.type)
    s = str(text).strip()
    q = repr(s) if len(s) <= QUOTE_LIMIT else shorten(repr(s))  # the value as the message quotes it
    if t == "Real":
        try:
            v = float(s)
        except ValueError:
            raise ValueError(f"{where}: {q} is not a number (Real expected)") from None
        if not math.isfinite(v):
            raise ValueError(f"{where}: {q} is not a finite number")
        return v
    if t in ("Integer", "Enumeration"):
        try:
            f = float(s)
        except (ValueError, OverflowError):
            raise ValueError(f"{where}: {q} is not an integer") from None
        if not f.is_integer():
            raise ValueError(f"{where}: {q} is not an integer")
        bits = _INT_RANGE.get(var.type)
        if bits is not None:
            lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if bits > 0 else (0, 2 ** -bits - 1)
            if not lo <= int(f) <= hi:
                raise ValueError(f"{where}: {q} is out of the range of {var.type} ({lo} to {hi})")
        return int(f)
    if t == "Boolean":
        low = s.lower()
        if low in ("true", "1"):
            return True
        if low in ("false", "0"):
            return False
        raise ValueError(f"{where}: {q} is not a Boolean (true/false)")
    return s


def parse_binding(text: str) -> Setting:
    """``"comp.var[1]=value"`` -> ``Setting(comp, var[1], value)``; ``"name=value"`` (no ``.``) -> the system
    parameter's ``Setting("", name, value)``; raise ValueError naming the problem."""
    q = shorten(repr(text))
    if "=" not in text:
        raise ValueError(f"--set {q}: expected NAME=VALUE or COMPONENT.VARIABLE=VALUE")
    lhs, value = text.split("=", 1)
    comp, dot, var = lhs.strip().partition(".")
    if not dot:  # no component: a system parameter
        comp, var = "", comp
    if (dot and not comp) or not var or not value.strip():
        raise ValueError(f"--set {q}: expected NAME=VALUE or COMPONENT.VARIABLE=VALUE")
    return Setting(comp.strip(), var.strip(), value.strip())


def vector_elements(variables, base: str) -> list:
    """The names of the elements of the vector (or matrix) ``base`` among ``variables`` (names), in index
    order, row by row: ``r0`` -> ``["r0[1]", "r0[2]", "r0[3]"]``; ``[]`` when there is no such vector."""
    found = []
    for name in variables:
        b, idx = split_element(name)
        if idx and b == base:
            found.append((idx, name))
    return [name for _, name in sorted(found)]


def parse_vector(text: str) -> list:
    """``"[1, 2, 3]"`` (or a matrix, row by row: ``"[[1,0],[0,1]]"``) -> the element texts ``["1", "2", "3"]``;
    raise ValueError naming the problem.

    The literal is read by Python's own parser (:func:`ast.parse`): a list of values, or a list of rows of the
    same length; each value's text is left to :func:`convert` (which checks it against the variable's type).
    """
    import ast

    t = text.strip()
    q = shorten(repr(t))
    expected = f"{q} is not a vector: expected [x, y, z] (a matrix row by row: [[a, b], [c, d]])"
    try:
        tree = ast.parse(t, mode="eval").body
    except (SyntaxError, ValueError, RecursionError, MemoryError):  # ValueError: a NUL character
        raise ValueError(expected) from None
    if not isinstance(tree, ast.List):
        raise ValueError(expected)
    rows = tree.elts
    if rows and all(isinstance(r, ast.List) for r in rows):
        lengths = [len(r.elts) for r in rows]
        if len(set(lengths)) > 1:
            raise ValueError(f"{q} is not a matrix: its rows have {', '.join(map(str, lengths))} values")
        items = [e for r in rows for e in r.elts]
    else:
        items = rows
    if not items:
        raise ValueError(f"{q}: an empty vector")
    if any(isinstance(e, (ast.List, ast.Tuple)) for e in items):
        raise ValueError(expected)
    return [ast.get_source_segment(t, e) for e in items]


def repeated_settings(settings) -> list:
    """One warning line per ``--set NAME`` given more than once (the last one is used)."""
    seen = {}
    for s in settings:
        seen.setdefault((s.component, s.variable), []).append(s)
    out = []
    for (comp, var), ss in seen.items():
        if len(ss) > 1:
            name = f"{comp}.{var}" if comp else var
            out.append(f"--set {shorten(name)} is given {len(ss)} times ("
                       + ", then ".join(shorten(s.text, 40) for s in ss) + f"): the last one, "
                       f"{shorten(ss[-1].text, 40)}, is used")
    return out


def parse_settings(texts, problems: list) -> list:
    """Every ``--set`` text as a :class:`Setting`; the malformed ones are added to ``problems``."""
    out = []
    for text in texts:
        try:
            out.append(parse_binding(text))
        except ValueError as exc:
            problems.append(str(exc))
    return out
