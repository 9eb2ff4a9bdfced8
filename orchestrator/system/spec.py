"""The system as data: components, connections, parameter bindings and the master's settings, as read
from SSP (:mod:`.ssd`), the SSP type of every FMI type (:func:`base_type`), and the error that lists
every problem found in it."""

from __future__ import annotations

from ..errors import InputError

from dataclasses import dataclass, field
from models.elements import split_element

#: FMI 3.0 types -> the FMI 2.0 (and SSP) type their values are exchanged as.
FMI3_BASE_TYPES = {"Float64": "Real", "Float32": "Real", "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer",
                   "UInt16": "Integer", "Int32": "Integer", "UInt32": "Integer", "Int64": "Integer",
                   "UInt64": "Integer"}


def base_type(typ: str) -> str:
    """The FMI 2.0 / SSP type of a model-description type: ``Float64`` -> ``Real``, ``Int32`` -> ``Integer``, ...

    FMI 2.0 types, ``Enumeration`` and types without an FMI 2.0 counterpart
    (``Binary``, ``Clock``) are returned unchanged.
    """
    return FMI3_BASE_TYPES.get(typ, typ)


def group_indexed(lines) -> list:
    """``lines`` with the lines that differ only in one element index merged, the indices as a range:
    ``... 'r[1]' ...``, ``... 'r[2]' ...``, ``... 'r[3]' ...`` -> ``... 'r[1..3]' ...``; a matrix's
    ``I_C[1,1]`` ... ``I_C[3,3]`` -> ``I_C[1,1..3,3]``; identical lines once."""
    import re

    groups, order = {}, []
    for line in lines:
        idx = set(re.findall(r"\[(\d+(?:,\d+)*)\]", line))
        key = re.sub(r"\[\d+(?:,\d+)*\]", "[#]", line) if len(idx) == 1 else line
        if key not in groups:
            groups[key] = []
            order.append(key)
        if len(idx) == 1:
            groups[key].append(tuple(int(i) for i in idx.pop().split(",")))
    out = []
    for key in order:
        found = sorted(set(groups[key]))
        if not found:
            out.append(key)
            continue
        text = [",".join(map(str, f)) for f in found]
        if len(found) > 2 and len(found[0]) == 1 and [f[0] for f in found] == list(range(found[0][0], found[-1][0] + 1)):
            span = f"{text[0]}..{text[-1]}"
        elif len(found) > 2 and len(found[0]) > 1 and len(found) == _count(found[0], found[-1]) \
                and all(len(f) == len(found[0]) for f in found):
            span = f"{text[0]}..{text[-1]}"  # every element of the block, row by row
        else:
            span = ",".join(text) if len(found[0]) == 1 else "; ".join(text)
        out.append(key.replace("[#]", f"[{span}]"))
    return out


def _count(first, last) -> int:
    """The number of index tuples in the block from ``first`` to ``last`` (``(1, 1)`` to ``(3, 3)``: 9)."""
    n = 1
    for a, b in zip(first, last):
        n *= b - a + 1 if b >= a else 0
    return n


def summarise_names(names) -> list:
    """Names with each vector's elements as one: ``I_C[1,1]``, ..., ``I_C[3,3]`` -> ``I_C[1,1..3,3]``."""
    out = {}
    for n in names:
        base, idx = split_element(n)
        if idx:
            text = ",".join(map(str, idx))
            first, _ = out.get(base, (text, None))
            out[base] = (first, text)
        else:
            out.setdefault(n, None)
    return [b if r is None else (f"{b}[{r[0]}]" if r[0] == r[1] else f"{b}[{r[0]}..{r[1]}]") for b, r in out.items()]


def did_you_mean(name: str, names) -> str:
    """``" (did you mean a, b?)"``: the names among ``names`` closest to the mistyped ``name`` (``""``: none
    is close); a vector's elements count as its name too (``w0`` for ``w0[1]``)."""
    import difflib

    names = list(dict.fromkeys(list(names) + [split_element(n)[0] for n in names if split_element(n)[1]]))
    close = difflib.get_close_matches(name, names, n=3)
    return f" (did you mean {', '.join(close)}?)" if close else ""


class SystemSpecError(InputError):
    """The system description is invalid; ``problems`` lists every problem found (one line each)."""


def fmi_major(version) -> int | None:
    """2 or 3: the FMI major version of a model description's ``fmiVersion`` (``"2.0"``, ``"3.x"``);
    None for any other (FMI 1.0, a typo): the master runs FMI 2.0 and 3.0 co-simulation FMUs only."""
    version = str(version)
    return 2 if version == "2.0" else 3 if version.startswith("3.") else None


@dataclass
class Parameter:
    """A parameter value from a binding: FMI type name, value (as text) and optional unit."""

    type: str
    value: str
    unit: str | None = None
    origin: str = ""


@dataclass
class ComponentSpec:
    """One component: its name, its FMU, its parameter values and its rate."""

    name: str
    source: str
    parameters: dict = field(default_factory=dict)  # variable name -> Parameter
    step_multiple: int = 1
    source_text: str = ""  # the source attribute as written


@dataclass
class ConnectionSpec:
    """A connection from ``start_element.start_connector`` to ``end_element.end_connector``."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0

    def __str__(self):
        return f"{self.start_element}.{self.start_connector} -> {self.end_element}.{self.end_connector}"


@dataclass
class SystemParameter:
    """A system-level parameter: an SSP ``Connector kind="parameter"`` of the system itself.

    Its value (from the system's own ``ParameterBindings``, or a ``--set NAME=VALUE``) is given to every
    component variable that a :class:`ParameterConnection` connects it to.
    """

    name: str
    type: str  # SSP type: Real, Integer, Boolean, String, Enumeration
    value: str | None = None  # as text; None: no binding (each component keeps its own value)
    unit: str | None = None
    origin: str = ""  # the file that holds the value
    description: str = ""


@dataclass
class ParameterConnection:
    """A connection from the system parameter ``parameter`` to ``component.variable`` (an SSP connection
    without ``startElement``): the variable takes ``factor * value + offset`` (Real; else the value)."""

    parameter: str
    component: str
    variable: str
    factor: float = 1.0
    offset: float = 0.0

    def __str__(self):
        return f"{self.parameter} -> {self.component}.{self.variable}"


@dataclass
class SystemSpec:
    """A system read from SSP."""

    name: str
    file: str
    description: str = ""
    components: dict = field(default_factory=dict)  # name -> ComponentSpec
    connections: list = field(default_factory=list)
    parameters: dict = field(default_factory=dict)  # name -> SystemParameter (the system's own)
    parameter_connections: list = field(default_factory=list)  # ParameterConnection
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    algorithm: str | None = None
    base_dir: str = ""
    extracted: str | None = None  # temporary folder of an .ssp's contents
    problems: list = field(default_factory=list)  # what read_system(strict=False) found

    def cleanup(self):
        """Remove the temporary folder an ``.ssp`` was unpacked into (its FMUs must be freed first)."""
        if self.extracted:
            from ..interrupts import remove_tree

            remove_tree(self.extracted)
            self.extracted = None
