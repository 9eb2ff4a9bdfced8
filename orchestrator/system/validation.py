"""Validating a system against its FMUs' model descriptions, before any step.

Every problem is collected and reported together (:class:`~orchestrator.system.spec.SystemSpecError`),
one line each, naming the file, the component, the variable and the value.

FMI 2.0 and FMI 3.0 co-simulation FMUs are accepted. Types are compared as
FMI 2.0 / SSP types (:func:`orchestrator.system.spec.base_type`): an FMI 3.0
``Float64`` is a ``Real``, an ``Int32`` an ``Integer``, so FMI 2.0 and 3.0
FMUs connect to each other and take the same SSP parameter bindings.
"""

from __future__ import annotations

import os

import zipfile
from dataclasses import dataclass, field
from types import SimpleNamespace
from pathlib import Path


from .spec import base_type, did_you_mean, fmi_major, group_indexed, summarise_names
from .parameters import ParameterValue, Setting, convert, parse_vector, shorten, vector_elements
from .spec import ComponentSpec, SystemSpec, SystemSpecError
#: The types the master exchanges over connections (as FMI 2.0 / SSP types).
_CONNECTABLE = ("Real", "Integer", "Enumeration", "Boolean", "String")


def read_fmu(path, where: str):
    """``(model description, None)`` of the FMU at ``path``, or ``(None, problem)``: the FMU read as untrusted
    input (the archive vetted, its XML checked: :mod:`.archive`, :mod:`.xmlsafe`), FMI 2.0 or 3.0,
    co-simulation, with a binary for this platform. ``where`` starts the problem's line."""
    import re

    from lxml import etree

    from . import archive, xmlsafe

    p = Path(path)
    if not p.is_file():
        return None, f"{where}: FMU {p} not found"
    if not zipfile.is_zipfile(p):
        return None, f"{where}: {p} is not an FMU (not a zip file)"
    try:
        head = archive.read_member(str(p), "modelDescription.xml")[:4096].decode("utf-8", "replace")
        declared = re.search(r'fmiVersion\s*=\s*"([^"]*)"', head)
        if declared and fmi_major(declared.group(1)) is None:
            return None, f"{where}: {p} is FMI {shorten(declared.group(1), 20)}; FMI 2.0 or 3.0 is needed"
        md = xmlsafe.read_model_description(str(p), validate=False)
    except (archive.ArchiveError, archive.LimitsError, xmlsafe.UnsafeXMLError) as exc:
        return None, f"{where}: {exc}"
    except etree.XMLSyntaxError as exc:
        return None, f"{where}: {p}: cannot read its modelDescription.xml: not well-formed XML: {exc}"
    except Exception as exc:  # noqa: BLE001 - fmpy refuses the description: say what it declares
        what = f"a valid FMI {shorten(declared.group(1), 20)} model description" if declared else "a valid model description"
        return None, (f"{where}: {p}: cannot read its modelDescription.xml: it is not {what} "
                      f"({type(exc).__name__}: {shorten(str(exc))})")
    version = str(md.fmiVersion)
    if fmi_major(version) is None:
        return None, f"{where}: {p} is FMI {shorten(version, 20)}; FMI 2.0 or 3.0 is needed"
    if md.coSimulation is None:
        return None, f"{where}: {p} does not support co-simulation"
    import fmpy

    folder = fmpy.platform if fmi_major(version) == 2 else fmpy.platform_tuple
    binary = f"binaries/{folder}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    with zipfile.ZipFile(p) as z:
        names = z.namelist()
    if binary not in names:
        have = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2
                       and n.split("/")[1]})
        return None, (f"{where}: {p} has no binary for this platform ({binary}); it has "
                      + (", ".join(shorten(h, 40) for h in have[:8]) if have else "none"))
    return md, None


def load_model_descriptions(spec: SystemSpec, problems: list) -> dict:
    """``{component: ModelDescription}`` for every component whose FMU can be read (:func:`read_fmu`)."""
    mds = {}
    for name, comp in spec.components.items():
        p = Path(comp.source)
        where = f"{spec.file}: component {name!r}"
        if not p.exists():
            problems.append(f"{where}: FMU {comp.source_text or comp.source!r} not found (looked at {p})")
            continue
        md, problem = read_fmu(p, where)
        if problem:
            problems.append(problem)
            continue
        mds[name] = md
    return mds


@dataclass
class Validation:
    """What :func:`validate` found valid.

    Attributes
    ----------
    model_descriptions : dict
        ``{component: fmpy ModelDescription}``.
    values : dict
        ``{component: {variable: ParameterValue}}``, each converted once to its variable's type, in this
        order (a later one replaces an earlier one): the component's SSP bindings; the values of the
        system parameters connected to it (their SSP bindings, or ``--set NAME=VALUE``); its
        ``--set COMPONENT.VARIABLE=VALUE`` values.
    system_values : dict
        ``{name: ParameterValue}`` of the system's own parameters that have a value (component ``""``).
    mismatches : list of str
        One line per system parameter whose connected variables start with different values (a
        ``--set`` of one of them, or FMUs that differ when the parameter has no value), saying how to
        set them together.
    """

    model_descriptions: dict
    values: dict
    system_values: dict = field(default_factory=dict)
    mismatches: list = field(default_factory=list)


def validate(spec: SystemSpec, settings=(), replaced=()) -> Validation:
    """Check the system against its FMUs, and convert every binding and ``--set`` value to its type.

    Parameters
    ----------
    settings : sequence of Setting, optional
        The ``--set`` values (:func:`~orchestrator.system.parameters.parse_binding`).
    replaced : collection of str, optional
        Components given another FMU by ``--replace``, whose connected ports that the new FMU lacks
        :func:`replace_component` has reported already (not reported again).

    Raises
    ------
    SystemSpecError
        With every problem found.
    """
    problems = []
    mds = load_model_descriptions(spec, problems)
    vars_ = {n: {v.name: v for v in md.modelVariables} for n, md in mds.items()}
    values = {n: {} for n in spec.components}
    f = spec.file
    for name, comp in spec.components.items():
        if name not in vars_:
            continue
        for pname, par in comp.parameters.items():
            where = (f"{par.origin or f}: component {name!r}: parameter binding {shorten(pname)} = "
                     f"{shorten(repr(par.value))}")
            v = vars_[name].get(pname)
            if v is None:
                problems.append(f"{where}: the FMU has no variable {pname!r}")
                continue
            problem = _not_a_parameter_of(v, par.type, repr(pname))
            if problem:
                problems.append(f"{where}: {problem}")
                continue
            if par.unit and v.unit and par.unit != v.unit:
                problems.append(f"{where}: unit {par.unit!r} does not match the FMU's {v.unit!r}")
            try:
                values[name][pname] = ParameterValue(name, pname, convert(v, par.value, where), par.type,
                                                     par.origin or f, par.origin or f)
            except ValueError as exc:
                problems.append(str(exc))
    expanded = _expand_vectors(settings, {**vars_, "": spec.parameters}, problems)
    system_values = _system_values(spec, [s for s in expanded if not s.component], problems)
    _connect_parameters(spec, vars_, system_values, values, replaced, problems)
    set_names = set()
    for s in expanded:
        cname, vname = s.component, s.variable
        if not cname:
            continue
        if cname not in spec.components:
            problems.append(f"{s.where}: no component {shorten(repr(cname))}{did_you_mean(cname, spec.components)} "
                            f"(components: {', '.join(spec.components)})")
            continue
        if cname not in vars_:
            continue
        v = vars_[cname].get(vname)
        if v is None:
            problems.append(f"{s.where}: component {cname!r} has no variable {shorten(repr(vname))}"
                            + did_you_mean(vname, vars_[cname]))
            continue
        if v.causality not in ("parameter", "input"):
            problems.append(f"{s.where}: {vname!r} is an {v.causality}; only parameters and inputs can be set")
            continue
        try:
            values[cname][vname] = ParameterValue(cname, vname, convert(v, s.text, s.where), base_type(v.type),
                                                  "--set", s.where)
            set_names.add((cname, vname))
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
                if elem not in replaced:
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
                    (name, v.name) not in set_names:
                problems.append(f"{f}: component {name!r}: input {v.name!r} is not connected and has no start value")
    if problems:
        raise SystemSpecError(problems)
    return Validation(mds, values, system_values, _mismatches(spec, vars_, values, set_names))


def _not_a_parameter_of(v, typ: str, what: str):
    """Why the FMU variable ``v`` cannot take a parameter value of SSP type ``typ`` (None: it can)."""
    if v.causality != "parameter":
        return f"{what} is not a parameter (causality {v.causality})"
    vt = base_type(v.type)
    if typ not in (vt, "Enumeration" if vt == "Integer" else vt):
        return f"type {typ} does not match the FMU's {v.type}"
    return None


def _system_values(spec: SystemSpec, settings, problems) -> dict:
    """``{name: ParameterValue}``: each system parameter's binding, replaced by its ``--set NAME=VALUE``."""
    out = {}
    for name, sp in spec.parameters.items():
        if sp.value is None:
            continue
        where = f"{sp.origin or spec.file}: the system's parameter binding {shorten(name)} = {shorten(repr(sp.value))}"
        try:
            out[name] = ParameterValue("", name, convert(SimpleNamespace(type=sp.type), sp.value, where), sp.type,
                                       sp.origin or spec.file, f"{sp.origin or spec.file}: the system's parameter "
                                       f"binding {shorten(name)}")
        except ValueError as exc:
            problems.append(str(exc))
    for s in settings:
        sp = spec.parameters.get(s.variable)
        if sp is None:
            have = summarise_names(spec.parameters)
            problems.append(f"{s.where}: the system has no parameter {shorten(repr(s.variable))}"
                            + did_you_mean(s.variable, spec.parameters) + " "
                            + (f"(its parameters: {', '.join(have)}); " if have else "(it declares none); ")
                            + f"a component's variable is set as COMPONENT.VARIABLE=VALUE (components: "
                            f"{', '.join(spec.components)})")
            continue
        try:
            out[s.variable] = ParameterValue("", s.variable, convert(SimpleNamespace(type=sp.type), s.text, s.where),
                                             sp.type, "--set", s.where)
        except ValueError as exc:
            problems.append(str(exc))
    return out


def _connect_parameters(spec: SystemSpec, vars_, system_values, values, replaced, problems):
    """Check every connection from a system parameter, and give its value to the connected variable."""
    for pc in spec.parameter_connections:
        where = f"{spec.file}: parameter connection {pc}"
        sp = spec.parameters[pc.parameter]
        if pc.component not in spec.components:
            problems.append(f"{where}: no component {pc.component!r}")
            continue
        if pc.component not in vars_:
            continue  # its FMU could not be read: reported
        v = vars_[pc.component].get(pc.variable)
        if v is None:
            if pc.component not in replaced:  # replace_component dropped it, with a warning
                problems.append(f"{where}: component {pc.component!r} has no variable {pc.variable!r}")
            continue
        problem = _not_a_parameter_of(v, sp.type, f"{pc.component}.{pc.variable}")
        if problem:
            problems.append(f"{where}: {problem}")
            continue
        vt = base_type(v.type)
        transformed = (pc.factor, pc.offset) != (1.0, 0.0)
        if transformed and vt != "Real":
            problems.append(f"{where}: a linear transformation needs Real values, not {v.type}")
            continue
        if sp.unit and v.unit and sp.unit != v.unit and not transformed:
            problems.append(f"{where}: unit mismatch, {sp.unit} -> {v.unit}")
            continue
        pv = system_values.get(pc.parameter)
        if pv is None:
            continue  # no value: the component keeps its own
        x = pc.factor * pv.value + pc.offset if transformed else pv.value
        origin = "--set" if pv.origin == "--set" else f"{pv.origin}: system parameter {pc.parameter}"
        values[pc.component][pc.variable] = ParameterValue(pc.component, pc.variable, x, vt, origin,
                                                           f"{pv.where}, connected to {pc.component}.{pc.variable}")


def _start_value(spec, vars_, values, comp, var):
    pv = values.get(comp, {}).get(var)
    if pv is not None:
        return pv.value
    v = vars_[comp][var]
    try:
        return None if v.start is None else convert(v, v.start, f"{comp}.{var}")
    except ValueError:
        return None


def _mismatches(spec: SystemSpec, vars_, values, set_names) -> list:
    """Lines for the system parameters whose connected variables start with different values."""
    import math

    groups = {}  # (vector base, the connected variables' bases) -> [(parameter, [(comp, var, value)])]
    for name in spec.parameters:
        targets = [pc for pc in spec.parameter_connections if pc.parameter == name and pc.component in vars_
                   and pc.variable in vars_[pc.component]]
        if len(targets) < 2:
            continue
        seen = []
        for pc in targets:
            x = _start_value(spec, vars_, values, pc.component, pc.variable)
            if isinstance(x, float) and (pc.factor, pc.offset) != (1.0, 0.0):
                x = (x - pc.offset) / pc.factor  # as a value of the system parameter
            seen.append((pc.component, pc.variable, x))
        first = seen[0][2]
        same = all((math.isclose(x, first, rel_tol=1e-12, abs_tol=0.0) if isinstance(x, float)
                    and isinstance(first, float) else x == first) for _, _, x in seen)
        if same:
            continue
        key = (name.split("[", 1)[0], tuple(f"{c}.{v.split('[', 1)[0]}" for c, v, _ in seen))
        groups.setdefault(key, []).append((name, seen))
    out = []
    for (base, _), items in groups.items():
        name, seen = items[0]
        set_by = sorted({f"{c}.{v}" for _, s in items for c, v, _ in s if (c, v) in set_names})
        vals = " but ".join(f"{c}.{v} = {x!r}" for c, v, x in seen)
        more = f" (and {len(items) - 1} more of the elements of {base})" if len(items) > 1 else ""
        why = (f"--set {', '.join(set_by)}: now {vals}{more}" if set_by else
               f"{vals}{more} (the system parameter {name} has no value: each keeps its own)")
        out.append(f"{why}, although the system parameter {name} connects them; set them together with "
                   f"--set {base}=VALUE, or give --allow-mismatch when the difference is meant (a model-error "
                   "study)")
    return out


def _expand_vectors(settings, vars_, problems) -> list:
    """``--set comp.r0=[1,2,3]`` as the settings of ``r0[1]``, ``r0[2]``, ``r0[3]``; a vector's name set to
    one value is a problem that says how to set it. ``vars_``: ``{component: variable names}``, the system's
    own parameters under ``""``."""
    out = []
    for s in settings:
        names = vars_.get(s.component)
        if names is None or s.variable in names:
            out.append(s)
            continue
        elements = vector_elements(names, s.variable)
        if not elements:
            out.append(s)  # validate reports the unknown variable
            continue
        span = f"{s.variable}[{elements[0][len(s.variable) + 1:-1]}..{elements[-1][len(s.variable) + 1:-1]}]"
        if not s.text.strip().startswith("["):
            owner, prefix = ((f"component {s.component!r}", f"{s.component}.") if s.component
                             else ("the system's parameters", ""))
            problems.append(f"{s.where}: {s.variable!r} is the vector {span} of {owner} "
                            f"({len(elements)} values): set it whole as {prefix}{s.variable}=[...] or "
                            f"element by element as {prefix}{elements[0]}=...")
            continue
        try:
            values = parse_vector(s.text)
        except ValueError as exc:
            problems.append(f"{s.where}: {exc}")
            continue
        if len(values) != len(elements):
            problems.append(f"{s.where}: {len(values)} value{'s' if len(values) != 1 else ''} for the "
                            f"{len(elements)} elements of {span}")
            continue
        out += [Setting(s.component, e, v) for e, v in zip(elements, values)]
    return out


def replace_component(spec: SystemSpec, name: str, source: str, warn, label=None, note=None) -> list[str]:
    """Point component ``name`` at another FMU, keeping the bindings the new FMU also has.

    Bindings the new FMU lacks are listed through ``warn`` and dropped; so are the connections into an input
    it lacks (the input is left unconnected: a replacement needs no dummy inputs). ``note`` (default: none)
    says, in one line, how the new FMU closes the loops: what its outputs drive, which inputs are
    left unconnected, and, through ``warn``, a loop the shipped component had switched off (a Boolean
    binding ``false`` the new FMU does not take) that its outputs now drive. Returns the problems (an unknown
    component, an unreadable FMU, a connected output the new FMU lacks: the input it feeds would keep its
    start value). ``label`` is the FMU as the user wrote it, for messages.
    """
    label = label or source
    note = note or (lambda m: None)
    if name not in spec.components:
        return [f"--replace {name}={label}: no component {name!r} (components: {', '.join(spec.components)})"]
    old = spec.components[name]
    new = ComponentSpec(name=name, source=str(source), parameters=dict(old.parameters),
                        step_multiple=old.step_multiple, source_text=str(source))
    problems = []
    md, problem = read_fmu(source, f"--replace {name}={label}")
    if problem:
        return [problem]
    names = {v.name: v for v in md.modelVariables}
    dropped = [p for p in new.parameters if p not in names or names[p].causality != "parameter"]
    switched_off = [p for p in dropped if old.parameters[p].type == "Boolean"
                    and str(old.parameters[p].value).strip().lower() in ("false", "0")]
    for p in dropped:
        del new.parameters[p]
    if dropped:
        warn(f"--replace {name}: the new FMU has no parameter {', '.join(dropped)}; "
             f"{'this binding is' if len(dropped) == 1 else 'these bindings are'} dropped")
    lost = [pc for pc in spec.parameter_connections if pc.component == name and
            (pc.variable not in names or names[pc.variable].causality != "parameter")]
    if lost:
        spec.parameter_connections = [pc for pc in spec.parameter_connections if pc not in lost]
        warn(f"--replace {name}: the new FMU has no parameter " + ", ".join(group_indexed(pc.variable for pc in lost))
             + f" for the system parameter{'s' if len(lost) > 1 else ''} "
             + ", ".join(dict.fromkeys(pc.parameter.split("[", 1)[0] for pc in lost)) + "; not connected")
    unconnected, drives, kept = [], [], []
    for c in spec.connections:
        if c.end_element == name and c.end_connector not in names:  # an input it has not: left unconnected
            unconnected.append(f"{c.end_connector} <- {c.start_element}.{c.start_connector}")
            continue
        if c.start_element == name and c.start_connector not in names:
            problems.append(f"--replace {name}={label}: the new FMU has no output {c.start_connector!r}, "
                            f"which the system connects ({c}): that input would keep its start value")
        elif c.start_element == name:
            drives.append(f"{c.start_connector} -> {c.end_element}.{c.end_connector}")
        kept.append(c)
    spec.connections = kept
    spec.components[name] = new
    if not problems:
        shown = os.path.basename(str(label))
        text = f"{name} is now {shown}"
        if drives:
            text += "; " + ", ".join(f"its output {x.replace(' -> ', ' drives ')}" for x in group_indexed(drives))
        if unconnected:
            text += "; it has no input " + ", ".join(x.split(" <- ")[0] for x in group_indexed(unconnected)) + \
                    ": those connections are left out"
        if switched_off:
            loops = [p[len("control_"):] + " loop" if p.startswith("control_") else p for p in switched_off]
            warn(text + f" (the shipped {name}'s {', '.join(loops)} was off in this scenario: "
                 + ", ".join(f"{p} = false" for p in switched_off) + ", which the new FMU does not take)")
        else:
            note(text)
    return problems


def check_limits(spec: SystemSpec, mds: dict, values: dict) -> list[str]:
    """Every parameter and start value against its FMU's model description: its ``min``/``max`` (the
    variable's own, else its declared type's) and, for an Enumeration, its items.

    ``values``: ``{component: {variable: ParameterValue}}`` (bindings, system parameters, ``--set``). A value
    is blamed on what gave it (the ``--set`` argument, or the binding's file); an FMU's own start value on the
    FMU. Returns one line per value outside its limits, naming the component, the variable, the value and
    the valid values (with the variable's description, which says what a choice's values mean). Any FMU,
    this project's or another's: what only the model can check (a relation between parameters) it checks
    itself when it is initialised.
    """
    problems = []
    for name, md in mds.items():
        given = values.get(name, {})
        for v in md.modelVariables:
            if v.causality not in ("parameter", "input"):
                continue
            pv = given.get(v.name)
            if pv is not None:
                x, where = pv.value, pv.where or pv.origin
            elif v.start is not None:
                try:  # the FMU's own start value (not a value of the system: not converted as one)
                    x = float(v.start)
                    x = int(x) if base_type(v.type) != "Real" and x.is_integer() else x
                except (TypeError, ValueError, OverflowError):
                    continue
                where = f"{spec.file}: FMU {spec.components[name].source}, its own start value"
            else:
                continue
            reason = _outside(v, x)
            if reason:
                problems.append(f"{where}: component {name!r} ({shorten(md.modelName, 60)}): {v.name} = {x!r}: "
                                f"{reason}")
    return problems


def _outside(v, x):
    """Why ``x`` is outside the limits of the model-description variable ``v`` (None: it is inside)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    declared = getattr(v, "declaredType", None)
    items = list(getattr(declared, "items", None) or [])
    about = f" ({shorten(v.description, 300)})" if v.description else ""
    if base_type(v.type) == "Enumeration" and items:
        allowed = []
        for it in items:
            try:
                allowed.append((int(it.value), it.name))
            except (TypeError, ValueError):
                continue
        if allowed and x not in {a for a, _ in allowed}:
            names = [f"{a} ({shorten(n, 40)})" for a, n in allowed[:12]]
            more = f" or one of {len(allowed) - 12} more" if len(allowed) > 12 else ""
            return "must be " + (", ".join(names[:-1]) + " or " + names[-1] if len(names) > 1 else names[0]) + \
                more + about
        return None
    integer = base_type(v.type) in ("Integer", "Enumeration") or base_type(v.type).startswith(("Int", "UInt"))
    bounds = []
    for key in ("min", "max"):
        b = getattr(v, key, None)
        if b is None and declared is not None:
            b = getattr(declared, key, None)
        try:
            b = None if b is None else (int(float(b)) if integer else float(b))
        except (TypeError, ValueError, OverflowError):
            b = None  # a bound that is no number: fmpy's validation reports it, not ours
        bounds.append(b)
    lo, hi = bounds
    if (lo is None or x >= lo) and (hi is None or x <= hi):
        return None
    if integer and lo is not None and hi is not None and 0 <= hi - lo < 8:
        vals = [str(k) for k in range(lo, hi + 1)]
        return "must be " + (", ".join(vals[:-1]) + " or " + vals[-1] if len(vals) > 1 else vals[0]) + about
    if lo is not None and hi is not None:
        return f"must be in [{lo!r}, {hi!r}]{about}"
    return (f"must be >= {lo!r}" if lo is not None else f"must be <= {hi!r}") + about


__all__ = ["Validation", "check_limits", "load_model_descriptions", "replace_component", "validate"]
