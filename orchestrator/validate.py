"""Validating a system against its FMUs' model descriptions, before any step.

Every problem is collected and reported together (:class:`~orchestrator.ssp.SystemSpecError`),
one line each, naming the file, the component, the variable and the value.

FMI 2.0 and FMI 3.0 co-simulation FMUs are accepted. Types are compared as
FMI 2.0 / SSP types (:func:`orchestrator.fmu.base_type`): an FMI 3.0
``Float64`` is a ``Real``, an ``Int32`` an ``Integer``, so FMI 2.0 and 3.0
FMUs connect to each other and take the same SSP parameter bindings.
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np

from fmpy import read_model_description

from .fmu import base_type
from .ssp import ComponentSpec, Parameter, SystemSpec, SystemSpecError

#: Bits of the FMI 3.0 integer types (negative: unsigned), whose values are range-checked.
_INT_RANGE = {"Int8": 8, "Int16": 16, "Int32": 32, "Int64": 64, "UInt8": -8, "UInt16": -16,
              "UInt32": -32, "UInt64": -64}
#: The types the master exchanges over connections (as FMI 2.0 / SSP types).
_CONNECTABLE = ("Real", "Integer", "Enumeration", "Boolean", "String")


def convert(var, text, where):
    """Convert a binding's or a ``--set`` value (text) to the FMU variable's type; raise ValueError.

    FMI 3.0 types convert as their FMI 2.0 counterparts (``Float64`` as ``Real``, ``Int32`` as
    ``Integer``); integers are checked against the range of their FMI type.
    """
    t = base_type(var.type)
    s = str(text).strip()
    if t == "Real":
        try:
            v = float(s)
        except ValueError:
            raise ValueError(f"{where}: {s!r} is not a number (Real expected)") from None
        if not math.isfinite(v):
            raise ValueError(f"{where}: {s!r} is not a finite number")
        return v
    if t in ("Integer", "Enumeration"):
        try:
            f = float(s)
        except ValueError:
            raise ValueError(f"{where}: {s!r} is not an integer") from None
        if not f.is_integer():
            raise ValueError(f"{where}: {s!r} is not an integer")
        bits = _INT_RANGE.get(var.type)
        if bits is not None:
            lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if bits > 0 else (0, 2 ** -bits - 1)
            if not lo <= int(f) <= hi:
                raise ValueError(f"{where}: {s!r} is out of the range of {var.type} ({lo} to {hi})")
        return int(f)
    if t == "Boolean":
        low = s.lower()
        if low in ("true", "1"):
            return True
        if low in ("false", "0"):
            return False
        raise ValueError(f"{where}: {s!r} is not a Boolean (true/false)")
    return s


def load_model_descriptions(spec: SystemSpec, problems: list) -> dict:
    """``{component: ModelDescription}`` for every component whose FMU can be read."""
    mds = {}
    for name, comp in spec.components.items():
        p = Path(comp.source)
        where = f"{spec.file}: component {name!r}"
        if not p.exists():
            problems.append(f"{where}: FMU {comp.source_text or comp.source!r} not found (looked at {p})")
            continue
        if not zipfile.is_zipfile(p):
            problems.append(f"{where}: {p} is not an FMU (not a zip file)")
            continue
        try:
            md = read_model_description(str(p), validate=False)
        except Exception as exc:  # a corrupted FMU: name it, go on with the others
            problems.append(f"{where}: {p}: cannot read its modelDescription.xml: {exc}")
            continue
        if md.fmiVersion != "2.0" and not str(md.fmiVersion).startswith("3."):
            problems.append(f"{where}: {p} is FMI {md.fmiVersion}; FMI 2.0 or 3.0 is needed")
            continue
        if md.coSimulation is None:
            problems.append(f"{where}: {p} does not support co-simulation")
            continue
        mds[name] = md
    return mds


def validate(spec: SystemSpec, overrides: dict | None = None) -> dict:
    """Check the system against its FMUs; return ``{component: ModelDescription}``.

    Parameters
    ----------
    overrides : dict, optional
        ``{component: {variable: text}}`` from ``--set``.

    Raises
    ------
    SystemSpecError
        With every problem found.
    """
    problems = []
    mds = load_model_descriptions(spec, problems)
    vars_ = {n: {v.name: v for v in md.modelVariables} for n, md in mds.items()}
    f = spec.file
    for name, comp in spec.components.items():
        if name not in vars_:
            continue
        for pname, par in comp.parameters.items():
            where = f"{par.origin or f}: component {name!r}: parameter binding {pname} = {par.value!r}"
            v = vars_[name].get(pname)
            if v is None:
                problems.append(f"{where}: the FMU has no variable {pname!r}")
                continue
            if v.causality != "parameter":
                problems.append(f"{where}: {pname!r} is not a parameter (causality {v.causality})")
                continue
            vt = base_type(v.type)
            if par.type not in (vt, "Enumeration" if vt == "Integer" else vt):
                problems.append(f"{where}: type {par.type} does not match the FMU's {v.type}")
                continue
            if par.unit and v.unit and par.unit != v.unit:
                problems.append(f"{where}: unit {par.unit!r} does not match the FMU's {v.unit!r}")
            try:
                convert(v, par.value, where)
            except ValueError as exc:
                problems.append(str(exc))
    for cname, vals in (overrides or {}).items():
        if cname not in spec.components:
            problems.append(f"--set: no component {cname!r} (components: {', '.join(spec.components)})")
            continue
        if cname not in vars_:
            continue
        for vname, text in vals.items():
            where = f"--set {cname}.{vname}={text}"
            v = vars_[cname].get(vname)
            if v is None:
                problems.append(f"{where}: component {cname!r} has no variable {vname!r}")
                continue
            if v.causality not in ("parameter", "input"):
                problems.append(f"{where}: {vname!r} is an {v.causality}; only parameters and inputs can be set")
                continue
            try:
                convert(v, text, where)
            except ValueError as exc:
                problems.append(str(exc))
    fed = {}
    for c in spec.connections:
        where = f"{f}: connection {c}"
        ok = True
        for elem, conn, role in ((c.start_element, c.start_connector, "start"),
                                 (c.end_element, c.end_connector, "end")):
            if elem not in spec.components:
                problems.append(f"{where}: no component {elem!r}")
                ok = False
            elif elem in vars_ and conn not in vars_[elem]:
                problems.append(f"{where}: component {elem!r} has no variable {conn!r}")
                ok = False
        if not ok or c.start_element not in vars_ or c.end_element not in vars_:
            continue
        a = vars_[c.start_element][c.start_connector]
        b = vars_[c.end_element][c.end_connector]
        if a.causality != "output":
            problems.append(f"{where}: the start {c.start_element}.{c.start_connector} is an {a.causality}, "
                            "not an output")
        if b.causality != "input":
            problems.append(f"{where}: the end {c.end_element}.{c.end_connector} is an {b.causality}, "
                            "not an input")
        if base_type(a.type) != base_type(b.type):
            problems.append(f"{where}: type mismatch, {a.type} -> {b.type}")
        elif base_type(a.type) not in _CONNECTABLE:
            problems.append(f"{where}: values of type {a.type} cannot be exchanged by this master")
        elif a.unit and b.unit and a.unit != b.unit and (c.factor, c.offset) == (1.0, 0.0):
            problems.append(f"{where}: unit mismatch, {a.unit or 'no unit'} -> {b.unit or 'no unit'}")
        key = (c.end_element, c.end_connector)
        if key in fed:
            problems.append(f"{where}: input {c.end_element}.{c.end_connector} is already fed by {fed[key]}")
        else:
            fed[key] = f"{c.start_element}.{c.start_connector}"
    for name, vs in vars_.items():
        for v in vs.values():
            if v.causality == "input" and (name, v.name) not in fed and v.start is None and \
                    v.name not in (overrides or {}).get(name, {}):
                problems.append(f"{f}: component {name!r}: input {v.name!r} is not connected and has no start value")
    if problems:
        raise SystemSpecError(problems)
    return mds


def replace_component(spec: SystemSpec, name: str, source: str, warn, label=None) -> list[str]:
    """Point component ``name`` at another FMU, keeping the bindings the new FMU also has.

    Bindings the new FMU lacks are listed through ``warn`` and dropped. Returns
    the problems (an unknown component, an unreadable FMU, a connected port the
    new FMU lacks). ``label`` is the FMU as the user wrote it, for messages.
    """
    label = label or source
    if name not in spec.components:
        return [f"--replace {name}={label}: no component {name!r} (components: {', '.join(spec.components)})"]
    old = spec.components[name]
    new = ComponentSpec(name=name, source=str(source), parameters=dict(old.parameters),
                        step_multiple=old.step_multiple, source_text=str(source))
    problems = []
    try:
        md = read_model_description(str(source), validate=False)
    except Exception as exc:
        return [f"--replace {name}={label}: cannot read the FMU {source}: {exc}"]
    names = {v.name: v for v in md.modelVariables}
    dropped = [p for p in new.parameters if p not in names or names[p].causality != "parameter"]
    for p in dropped:
        del new.parameters[p]
    if dropped:
        warn(f"--replace {name}: the new FMU has no parameter {', '.join(dropped)}; "
             f"{'this binding is' if len(dropped) == 1 else 'these bindings are'} dropped")
    for c in spec.connections:
        for elem, conn in ((c.start_element, c.start_connector), (c.end_element, c.end_connector)):
            if elem == name and conn not in names:
                problems.append(f"--replace {name}={label}: the new FMU has no port {conn!r}, "
                                f"which the system connects ({c})")
    spec.components[name] = new
    return problems


def check_parameters(spec: SystemSpec, mds: dict, overrides: dict | None = None) -> list[str]:
    """This project's own parameter checks, in this process, before any FMU is instantiated.

    For every component whose FMU is one of this project's (its model name is
    in :data:`models.components.COMPONENTS` and it declares exactly that
    component's variables), the component is built here with the system's
    bindings and ``--set`` values, as the FMU would build it on leaving
    initialisation mode. Returns one problem per component that rejects its
    parameters (naming the parameter and the value), so that all of them are
    reported together and nothing is run. Other FMUs check their own
    parameters when they are initialised.
    """
    from models.components import COMPONENTS
    from models.errors import ParameterError

    problems = []
    overrides = overrides or {}
    for name, comp in spec.components.items():
        md = mds.get(name)
        cls = COMPONENTS.get(getattr(md, "modelName", None))
        if cls is None:
            continue
        elements = {e: (v, i) for v in cls.VARIABLES for i, e in enumerate(v.element_names())}
        vs = {v.name: v for v in md.modelVariables}
        if set(vs) - {"time"} != set(elements):
            continue  # same name, other variables: not our build of it
        c = cls()
        values = {k: p.value for k, p in comp.parameters.items()}
        values.update(overrides.get(name, {}))
        try:
            for elem, text in values.items():
                var, i = elements[elem]
                x = convert(vs[elem], text, f"{name}.{elem}")
                if var.shape:
                    a = np.array(c.values[var.name], dtype=float if var.type == "Real" else object)
                    a.reshape(-1)[i] = x
                    c.values[var.name] = a
                else:
                    c.values[var.name] = np.array(float(x)) if var.type == "Real" else x
            c.initialize(spec.start_time or 0.0)
        except ParameterError as exc:
            problems.append(f"{spec.file}: component {name!r} ({md.modelName}): {exc}")
        except Exception:  # noqa: BLE001 - anything else is the FMU's to report when it initialises
            continue
    return problems


def parse_binding(text: str) -> tuple[str, str, str]:
    """``"comp.var[1]=value"`` -> ``(comp, var[1], value)``; raise ValueError naming the problem."""
    if "=" not in text:
        raise ValueError(f"--set {text!r}: expected COMPONENT.VARIABLE=VALUE")
    lhs, value = text.split("=", 1)
    if "." not in lhs:
        raise ValueError(f"--set {text!r}: expected COMPONENT.VARIABLE=VALUE (no '.' in {lhs!r})")
    comp, var = lhs.split(".", 1)
    if not comp or not var or not value.strip():
        raise ValueError(f"--set {text!r}: expected COMPONENT.VARIABLE=VALUE")
    return comp.strip(), var.strip(), value.strip()


__all__ = ["validate", "convert", "replace_component", "parse_binding", "Parameter"]
