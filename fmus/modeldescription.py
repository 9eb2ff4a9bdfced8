"""The FMI 2.0 and FMI 3.0 model descriptions of a component, generated from its declaration.

pythonfmu 0.7's own description lacks ``ModelStructure/InitialUnknowns``,
output ``dependencies`` (read as "depends on every input": false algebraic
loops for a master) and units, and carries a random GUID and a date. This one
is complete, declares SI units, and is deterministic: its GUID is a hash of
its own content and of the bundled sources. The FMI 3.0 description
(:func:`model_description3`) declares the same variables with the same value
references, plus the independent variable ``time``.
"""

from __future__ import annotations

import hashlib
import html
import uuid

from .slave import fmi_attributes

#: SI base-unit exponents of every unit the components use.
UNITS = {
    "m": dict(m=1), "m/s": dict(m=1, s=-1), "m3/s2": dict(m=3, s=-2),
    "rad": dict(rad=1), "rad/s": dict(rad=1, s=-1), "rad/s2": dict(rad=1, s=-2),
    "N": dict(kg=1, m=1, s=-2), "N.m": dict(kg=1, m=2, s=-2), "N.m.s": dict(kg=1, m=2, s=-1),
    "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1), "kg": dict(kg=1), "kg.m2": dict(kg=1, m=2),
    "s": dict(s=1), "1": {},
}

#: pythonfmu's log categories (the ones its runtime uses).
LOG_CATEGORIES = {
    "logStatusWarning": "Log messages with fmi2Warning status.",
    "logStatusDiscard": "Log messages with fmi2Discard status.",
    "logStatusError": "Log messages with fmi2Error status.",
    "logStatusFatal": "Log messages with fmi2Fatal status.",
    "logAll": "Log all messages.",
}


def quoteattr(data: str) -> str:
    """``xml.sax.saxutils.quoteattr``, the same characters escaped and the same quotes chosen (that
    module imports urllib.request: 25 ms at every command's start)."""
    data = data.replace("&", "&amp;").replace(">", "&gt;").replace("<", "&lt;")
    data = data.replace("\n", "&#10;").replace("\r", "&#13;").replace("\t", "&#9;")
    if '"' in data:
        return "'%s'" % data if "'" not in data else '"%s"' % data.replace('"', "&quot;")
    return '"%s"' % data


def _fmt(v, typ):
    if typ == "Real":
        return repr(float(v))
    if typ == "Boolean":
        return "true" if v else "false"
    if typ == "Integer":
        return str(int(v))
    return str(v)


def _limits(var) -> list:
    """The ``min``/``max`` attributes of a declared variable (its limits, :class:`models.components.Var`).

    A choice (``items``) stays an Integer with ``min``/``max``, its items' meanings in its description,
    not an FMI Enumeration: FMI 3.0 reads and writes an Enumeration with ``fmi3GetInt64``/``fmi3SetInt64``,
    which this project's binary does not implement, pythonfmu has no Enumeration variable, and an SSP binding
    of an Enumeration takes an item's name (``ssv:Enumeration``), not the Integer the shipped scenarios give.
    """
    return [f"{k}={quoteattr(_fmt(b, var.type))}" for k, b in (("min", var.min), ("max", var.max)) if b is not None]


def scalar_variables(component):
    """``[(index, name, var, element_index)]`` in value-reference order (index = vr + 1)."""
    rows = []
    for var in component.VARIABLES:
        for i, name in enumerate(var.element_names()):
            rows.append((len(rows) + 1, name, var, i))
    return rows


def model_description(component, guid: str = "{00000000-0000-0000-0000-000000000000}",
                      generation_tool: str = "rendezvous-fmu", version: str = "",
                      needs_execution_tool: bool = True) -> str:
    """The modelDescription.xml text of ``component`` (a :class:`models.components.Component` class).

    ``needs_execution_tool``: the default FMU needs a CPython 3.11 or newer with numpy and scipy where it
    runs (``"true"``); a standalone FMU carries its own and needs nothing (``"false"``).
    """
    rows = scalar_variables(component)
    index_of = {}
    for idx, name, var, i in rows:
        index_of.setdefault(var.name, []).append(idx)
    units = sorted({v.unit for v in component.VARIABLES if v.type == "Real" and v.unit})
    unknown = [u for u in units if u not in UNITS]
    if unknown:
        raise ValueError(f"{component.NAME}: no unit definition for {unknown}")
    L = ['<?xml version="1.0" encoding="UTF-8"?>']
    attrs = dict(fmiVersion="2.0", modelName=component.NAME, guid=guid,
                 description=component.DESCRIPTION, generationTool=generation_tool,
                 variableNamingConvention="structured", numberOfEventIndicators="0")
    if version:
        attrs["version"] = version
    L.append("<fmiModelDescription " + " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items()) + ">")
    L.append(f'  <CoSimulation modelIdentifier={quoteattr(component.NAME)} '
             f'needsExecutionTool="{"true" if needs_execution_tool else "false"}" '
             'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
             'canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" '
             'canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>')
    L.append("  <UnitDefinitions>")
    for u in units:
        exps = " ".join(f'{k}="{e}"' for k, e in UNITS[u].items())
        L.append(f"    <Unit name={quoteattr(u)}>" + (f"<BaseUnit {exps}/>" if exps else "") + "</Unit>")
    L.append("  </UnitDefinitions>")
    L.append("  <LogCategories>")
    for k, d in LOG_CATEGORIES.items():
        L.append(f"    <Category name={quoteattr(k)} description={quoteattr(d)}/>")
    L.append("  </LogCategories>")
    t0, t1, h = component.DEFAULT_EXPERIMENT
    L.append(f'  <DefaultExperiment startTime="{t0!r}" stopTime="{t1!r}" stepSize="{h!r}"/>')
    L.append("  <ModelVariables>")
    for idx, name, var, i in rows:
        caus, variab, initial = fmi_attributes(var)
        a = f"name={quoteattr(name)} valueReference=\"{idx - 1}\" description={quoteattr(var.description)} " \
            f"causality=\"{caus}\" variability=\"{variab}\""
        if initial:
            a += f' initial="{initial}"'
        t = []
        if var.type == "Real" and var.unit:
            t.append(f"unit={quoteattr(var.unit)}")
        t += _limits(var)
        if var.causality != "output":
            t.append(f"start={quoteattr(_fmt(var.start_values()[i], var.type))}")
        L.append(f"    <ScalarVariable {a}><{var.type} {' '.join(t)}/></ScalarVariable>"
                 if t else f"    <ScalarVariable {a}><{var.type}/></ScalarVariable>")
    L.append("  </ModelVariables>")
    L.append("  <ModelStructure>")
    outs = [(idx, var) for idx, name, var, i in rows if var.causality == "output"]
    L.append("    <Outputs>")
    for idx, var in outs:
        deps = sorted(j for d in var.depends for j in index_of[d])
        L.append(f'      <Unknown index="{idx}" dependencies="{" ".join(map(str, deps))}"/>')
    L.append("    </Outputs>")
    L.append("    <InitialUnknowns>")
    for idx, var in outs:
        L.append(f'      <Unknown index="{idx}"/>')
    L.append("    </InitialUnknowns>")
    L.append("  </ModelStructure>")
    L.append("</fmiModelDescription>")
    return "\n".join(L) + "\n"


#: FMI 2.0 type -> FMI 3.0 type of the declared variables.
FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def model_description3(component, token: str = "{00000000-0000-0000-0000-000000000000}",
                       generation_tool: str = "rendezvous-fmu", version: str = "",
                       needs_execution_tool: bool = True) -> str:
    """The FMI 3.0 modelDescription.xml text of ``component`` (a :class:`models.components.Component` class).

    Every declared variable as in :func:`model_description` (the same names, value references,
    causalities, variabilities, units and exact start values; a unit through a type of that unit,
    ``declaredType``), typed Float64, Int32, Boolean or String, every one a scalar (vector and matrix elements as ``r[1]``, ``I_C[1,2]``, as in FMI 2.0 and
    the SSP connections); then ``time``, the independent variable. The co-simulation capabilities are
    the binary's (:file:`fmus/native/fmi3_python.c`): FMU states and their serialization, variable
    steps; no event mode needed, no early return, no intermediate update.
    """
    rows = scalar_variables(component)
    index_of = {}
    for idx, name, var, i in rows:
        index_of.setdefault(var.name, []).append(idx - 1)  # value references
    units = sorted({v.unit for v in component.VARIABLES if v.type == "Real" and v.unit} | {"s"})
    unknown = [u for u in units if u not in UNITS]
    if unknown:
        raise ValueError(f"{component.NAME}: no unit definition for {unknown}")
    L = ['<?xml version="1.0" encoding="UTF-8"?>']
    attrs = dict(fmiVersion="3.0", modelName=component.NAME, instantiationToken=token,
                 description=component.DESCRIPTION, generationTool=generation_tool,
                 variableNamingConvention="structured")
    if version:
        attrs["version"] = version
    L.append("<fmiModelDescription " + " ".join(f"{k}={quoteattr(v)}" for k, v in attrs.items()) + ">")
    L.append(f'  <CoSimulation modelIdentifier={quoteattr(component.NAME)} '
             f'needsExecutionTool="{"true" if needs_execution_tool else "false"}" '
             'canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUState="true" canSerializeFMUState="true" '
             'canHandleVariableCommunicationStepSize="true" hasEventMode="false" '
             'canReturnEarlyAfterIntermediateUpdate="false" providesIntermediateUpdate="false" '
             'maxOutputDerivativeOrder="0"/>')
    L.append("  <UnitDefinitions>")
    for u in units:
        exps = " ".join(f'{k}="{e}"' for k, e in UNITS[u].items())
        L.append(f"    <Unit name={quoteattr(u)}>" + (f"<BaseUnit {exps}/>" if exps else "<BaseUnit/>") + "</Unit>")
    L.append("  </UnitDefinitions>")
    # a variable's unit through a type of that unit (declaredType): the same meaning as a unit attribute
    # (FMI 3.0: a variable without one has its declared type's), and the form every host tried reads (fmi-sim
    # 0.7's parser refuses a unit attribute on a Float64 variable)
    L.append("  <TypeDefinitions>")
    for u in units:
        L.append(f"    <Float64Type name={quoteattr(u)} unit={quoteattr(u)}/>")
    L.append("  </TypeDefinitions>")
    L.append("  <LogCategories>")
    for k, d in LOG_CATEGORIES.items():
        L.append(f"    <Category name={quoteattr(k)} description={quoteattr(d.replace('fmi2', 'fmi3'))}/>")
    L.append("  </LogCategories>")
    t0, t1, h = component.DEFAULT_EXPERIMENT
    L.append(f'  <DefaultExperiment startTime="{t0!r}" stopTime="{t1!r}" stepSize="{h!r}"/>')
    L.append("  <ModelVariables>")
    for idx, name, var, i in rows:
        caus, variab, initial = fmi_attributes(var)
        tag = FMI3_TYPES[var.type]
        a = f"name={quoteattr(name)} valueReference=\"{idx - 1}\" description={quoteattr(var.description)} " \
            f"causality=\"{caus}\" variability=\"{variab}\""
        if initial:
            a += f' initial="{initial}"'
        start = None if var.causality == "output" else _fmt(var.start_values()[i], var.type)
        if var.type == "Real" and var.unit:
            a += f" declaredType={quoteattr(var.unit)}"
        for x in _limits(var):
            a += f" {x}"
        if start is not None and var.type != "String":
            a += f" start={quoteattr(start)}"
        if var.type == "String" and start is not None:
            L.append(f"    <{tag} {a}><Start value={quoteattr(start)}/></{tag}>")
        else:
            L.append(f"    <{tag} {a}/>")
    L.append(f'    <Float64 name="time" valueReference="{len(rows)}" description="simulation time" '
             'causality="independent" variability="continuous" declaredType="s"/>')
    L.append("  </ModelVariables>")
    L.append("  <ModelStructure>")
    outs = [(idx - 1, var) for idx, name, var, i in rows if var.causality == "output"]
    for vr, var in outs:
        deps = sorted(j for d in var.depends for j in index_of[d])
        L.append(f'    <Output valueReference="{vr}" dependencies="{" ".join(map(str, deps))}"/>')
    for vr, var in outs:
        L.append(f'    <InitialUnknown valueReference="{vr}"/>')
    L.append("  </ModelStructure>")
    L.append("</fmiModelDescription>")
    return "\n".join(L) + "\n"


def deterministic_guid(*parts: bytes) -> str:
    """A GUID that is a hash of the given bytes (same content, same GUID)."""
    h = hashlib.sha256()
    for p in parts:
        h.update(hashlib.sha256(p).digest())
    return "{" + str(uuid.UUID(bytes=h.digest()[:16], version=5)) + "}"


def variables_table(component, fmt: str = "markdown") -> str:
    """The component's variables as a table (``"markdown"`` or ``"html"``)."""
    head = ("name", "causality", "type", "unit", "start", "valid values", "description")
    rows = []
    for v in component.VARIABLES:
        name = v.name + (f"[{','.join(str(n) for n in v.shape)}]" if v.shape else "")
        start = "" if v.start is None else str(v.start)
        extra = ""
        if v.causality == "output":
            extra = f" (depends on {', '.join(v.depends)})" if v.depends else " (state only)"
        rows.append((name, v.causality, v.type, v.unit or "", start, v.limits_text(), v.description + extra))
    if fmt == "html":
        out = ["<table>", "<tr>" + "".join(f"<th>{h}</th>" for h in head) + "</tr>"]
        for r in rows:
            out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>")
        out.append("</table>")
        return "\n".join(out)
    out = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in rows:
        out.append("| " + " | ".join(str(c).replace("|", "/") for c in r) + " |")
    return "\n".join(out)
