"""Systems as data: reading (and writing) SSP 1.0 system structure descriptions.

A system is a ``SystemStructure.ssd`` (a plain ``.ssd`` file, with FMU
sources and ``.ssv`` parameter files relative to its folder) or an ``.ssp``
archive (the same, zipped, FMUs usually under ``resources/``). This module
reads the components (name, FMU source, parameter bindings inline or from
``.ssv``), the connections, the ``DefaultExperiment`` and this project's
master annotation (communication step, algorithm, per-component rates), and
checks the XML against the SSP 1.0 schemas that fmpy ships.

Problems are collected and reported together (:class:`SystemSpecError`),
each naming the file and the element.
"""

from __future__ import annotations

import math
import os
import tempfile
import zipfile
from pathlib import Path

from lxml import etree

from . import archive, xmlsafe
from .spec import (ComponentSpec, ConnectionSpec, Parameter, ParameterConnection, SystemParameter, SystemSpec,
                   SystemSpecError)

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
}
#: Namespace and annotation type of this project's master settings.
RDV_NS = "https://github.com/rendezvous-fmu/master"
ANNOTATION_TYPE = "org.rendezvous-fmu.master"
_SCHEMA_DIR = None


def _schema(name):
    global _SCHEMA_DIR
    if _SCHEMA_DIR is None:
        import fmpy

        _SCHEMA_DIR = os.path.join(os.path.dirname(fmpy.__file__), "ssp", "schema")
    return etree.XMLSchema(file=os.path.join(_SCHEMA_DIR, name))


def _parse(path, display, problems, schema):
    """Parse an untrusted SSD or SSV (:mod:`.xmlsafe`: no DOCTYPE, no entities, no network, size cap) and
    check it against its SSP 1.0 schema; None (and the problem recorded) when it cannot be used."""
    try:
        tree = xmlsafe.parse(str(path), display)
    except OSError as exc:
        problems.append(f"{display}: cannot read: {exc.strerror or exc}")
        return None
    except etree.XMLSyntaxError as exc:
        problems.append(f"{display}: malformed XML: {exc}")
        return None
    except xmlsafe.UnsafeXMLError as exc:
        problems.append(str(exc))
        return None
    if schema:
        s = _schema(schema)
        if not s.validate(tree):
            for e in s.error_log:
                problems.append(f"{display}:{e.line}: not valid SSP 1.0: {e.message}")
            return None
    return tree.getroot()


def _float(text, what, problems, display):
    try:
        v = float(text)
    except (TypeError, ValueError):
        problems.append(f"{display}: {what} = {text!r} is not a number")
        return None
    if not math.isfinite(v):
        problems.append(f"{display}: {what} = {text!r} is not a finite number")
        return None
    return v


def _parameter_set(ps, origin):
    out = {}
    for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        for typ in ("Real", "Integer", "Boolean", "String", "Enumeration"):
            e = p.find(f"ssv:{typ}", NS)
            if e is not None:
                out[name] = Parameter(typ, e.get("value"), e.get("unit"), origin)
                break
    return out


def _bindings(element, what, path, base, display, extracted, problems) -> dict:
    """``{name: Parameter}`` of an element's ``ParameterBindings`` (inline sets and ``.ssv`` files)."""
    out = {}
    for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if b.find("ssd:ParameterMapping", NS) is not None:
            problems.append(f"{display}: {what}: parameter mappings (.ssm) are not supported")
        prefix = b.get("prefix") or ""
        srcv = b.get("source")
        sets = []
        if srcv:
            ssv = base / srcv
            ssv_display = f"{path}!{srcv}" if extracted else str(ssv)
            r = _parse(ssv, f"{display}: parameter values {srcv}", problems, "SystemStructureParameterValues.xsd")
            if r is not None:
                sets.append((r, ssv_display))
        for ps in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
            sets.append((ps, display))
        for ps, origin in sets:
            for pname, par in _parameter_set(ps, origin).items():
                if prefix and pname.startswith(prefix):
                    pname = pname[len(prefix):]
                out[pname] = par
    return out


_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")


def _system_parameters(system, spec, path, base, display, extracted, problems):
    """The system's own parameter connectors, and their values from the system's parameter bindings."""
    for c in system.findall("ssd:Connectors/ssd:Connector", NS):
        name, kind = c.get("name"), c.get("kind")
        if kind != "parameter":
            problems.append(f"{display}: system connector {name!r} is of kind {kind!r}: the system's own "
                            "connectors can only be parameters here (kind=\"parameter\")")
            continue
        if name in spec.parameters:
            problems.append(f"{display}: system parameter {name!r} is declared twice")
            continue
        typ, unit = None, None
        for t in _TYPES:
            e = c.find(f"ssc:{t}", NS)
            if e is not None:
                typ, unit = t, e.get("unit")
                break
        if typ is None:
            problems.append(f"{display}: system parameter {name!r} has no type (give it <ssc:Real/>, ...)")
            continue
        if typ == "Binary":
            problems.append(f"{display}: system parameter {name!r}: Binary parameters are not supported")
            continue
        spec.parameters[name] = SystemParameter(name, typ, unit=unit, description=c.get("description") or "")
    for pname, par in _bindings(system, "the system", path, base, display, extracted, problems).items():
        sp = spec.parameters.get(pname)
        where = f"{par.origin or display}: the system's parameter binding {pname} = {par.value!r}"
        comp, _, var = pname.partition(".")
        if sp is None and var and comp in spec.components:
            spec.components[comp].parameters[var] = par  # a component's parameter, by its full name
            continue
        if sp is None:
            problems.append(f"{where}: the system has no parameter connector {pname!r}"
                            + (f" (its parameters: {', '.join(spec.parameters)})" if spec.parameters else ""))
        elif par.type != sp.type:
            problems.append(f"{where}: type {par.type} does not match the connector's {sp.type}")
        elif par.unit and sp.unit and par.unit != sp.unit:
            problems.append(f"{where}: unit {par.unit!r} does not match the connector's {sp.unit!r}")
        else:
            sp.value, sp.origin = par.value, par.origin or display


def _conn_text(conn):
    a = f"{conn.start_element}.{conn.start_connector}" if conn.start_element else f"(system).{conn.start_connector}"
    b = f"{conn.end_element}.{conn.end_connector}" if conn.end_element else f"(system).{conn.end_connector}"
    return f"{a} -> {b}"


def read_system(path, strict=True) -> SystemSpec:
    """Read an ``.ssd`` file or an ``.ssp`` archive.

    With ``strict=False``, the problems found in a description that could be read (a missing or invalid
    ``.ssv``, a bad number, an unknown component in a rate, ...) do not raise: they are kept in
    ``spec.problems``, for the caller to report together with the problems it finds next (the FMUs').

    Raises
    ------
    SystemSpecError
        With every problem found: missing file, not a zip, malformed XML,
        schema violations, unreadable ``.ssv``, bad numbers in the master
        annotation.
    """
    path = Path(path)
    problems = []
    if not path.exists():
        raise SystemSpecError([f"{path}: no such file"])
    extracted = None
    if path.suffix.lower() == ".ssp" or zipfile.is_zipfile(path):
        if not zipfile.is_zipfile(path):
            raise SystemSpecError([f"{path}: not an SSP archive (not a zip file)"])
        from ..interrupts import remove_tree

        from ..interrupts import deferred

        try:
            with deferred():  # the folder is made and known at once: an interrupt cannot come between
                extracted = tempfile.mkdtemp(prefix=f"rdv_ssp_{os.getpid()}_")
            archive.extract(path, extracted, what="SSP archive")  # vetted whole before anything is written
        except archive.ArchiveError as exc:
            remove_tree(extracted)
            raise SystemSpecError([str(exc)]) from None
        except BaseException:
            if extracted:
                remove_tree(extracted)
            raise
        ssd = Path(extracted) / "SystemStructure.ssd"
        if not ssd.exists():
            remove_tree(extracted)
            raise SystemSpecError([f"{path}: the archive has no SystemStructure.ssd"])
        base, display = Path(extracted), f"{path}!SystemStructure.ssd"
    else:
        ssd, base, display = path, path.parent, str(path)
    try:
        return _read(path, ssd, base, display, extracted, problems, strict)
    except BaseException:  # an interrupt or a bug while reading: the unpacked archive goes too
        if extracted:
            from ..interrupts import remove_tree

            remove_tree(extracted)
        raise


def _read(path, ssd, base, display, extracted, problems, strict) -> SystemSpec:
    root = _parse(ssd, display, problems, "SystemStructureDescription.xsd")
    if root is None:
        raise SystemSpecError(problems)  # read_system removes the unpacked archive
    system = root.find("ssd:System", NS)
    spec = SystemSpec(name=root.get("name") or system.get("name"), file=str(path),
                      description=system.get("description") or "", base_dir=str(base), extracted=extracted)
    for c in system.findall("ssd:Elements/ssd:Component", NS):
        name = c.get("name")
        if name in spec.components:
            problems.append(f"{display}: component {name!r} is defined twice")
            continue
        src = c.get("source")
        typ = c.get("type")
        if typ not in (None, "application/x-fmu-sharedlibrary"):
            problems.append(f"{display}: component {name!r}: type {typ!r} is not an FMU")
        comp = ComponentSpec(name=name, source=str(base / src), source_text=src)
        comp.parameters.update(_bindings(c, f"component {name!r}", path, base, display, extracted, problems))
        spec.components[name] = comp
    _system_parameters(system, spec, path, base, display, extracted, problems)
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        conn = ConnectionSpec(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                              c.get("endConnector"))
        t = c.find("ssc:LinearTransformation", NS)
        if t is None:
            t = c.find("ssd:LinearTransformation", NS)
        if t is not None:
            fac = _float(t.get("factor", "1"), "factor", problems, display)
            off = _float(t.get("offset", "0"), "offset", problems, display)
            conn.factor = 1.0 if fac is None else fac
            conn.offset = 0.0 if off is None else off
        if conn.start_element is None and conn.end_element is not None and conn.start_connector in spec.parameters:
            spec.parameter_connections.append(ParameterConnection(conn.start_connector, conn.end_element,
                                                                  conn.end_connector, conn.factor, conn.offset))
            continue
        if conn.start_element is None or conn.end_element is None:
            what = (f"the system connector {conn.start_connector!r} is not one of its parameters"
                    if conn.start_element is None and conn.end_element is not None
                    else "connections to the system's own inputs and outputs are not supported")
            problems.append(f"{display}: connection {_conn_text(conn)}: {what} (connect components directly, "
                            "or from a system connector of kind parameter)")
            continue
        spec.connections.append(conn)
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        if de.get("startTime") is not None:
            spec.start_time = _float(de.get("startTime"), "startTime", problems, display) or 0.0
        if de.get("stopTime") is not None:
            spec.stop_time = _float(de.get("stopTime"), "stopTime", problems, display)
        if spec.stop_time is not None and spec.start_time is not None and not spec.stop_time > spec.start_time:
            problems.append(f"{display}: DefaultExperiment stopTime {spec.stop_time!r} is not after startTime "
                            f"{spec.start_time!r}")
    for a in root.findall("ssd:Annotations/ssc:Annotation", NS):
        if a.get("type") != ANNOTATION_TYPE:
            continue
        m = a.find(f"{{{RDV_NS}}}Master")
        if m is None:
            continue
        if m.get("step") is not None:
            spec.step = _float(m.get("step"), "master step", problems, display)
            if spec.step is not None and not spec.step > 0:
                problems.append(f"{display}: master step = {m.get('step')!r} must be > 0")
                spec.step = None
        spec.algorithm = m.get("algorithm")
        for r in m.findall(f"{{{RDV_NS}}}Rate"):
            cname, mult = r.get("component"), r.get("multiple")
            if cname not in spec.components:
                problems.append(f"{display}: master rate for unknown component {cname!r}")
                continue
            try:
                k = int(mult)
                if k < 1:
                    raise ValueError
                spec.components[cname].step_multiple = k
            except (TypeError, ValueError):
                problems.append(f"{display}: master rate of {cname!r}: multiple = {mult!r} is not an integer >= 1")
        for x in m.findall(f"{{{RDV_NS}}}ParameterConnection"):
            pc = ParameterConnection(x.get("parameter"), x.get("component"), x.get("variable"))
            if pc.parameter not in spec.parameters:
                problems.append(f"{display}: master annotation: parameter connection {pc}: the system has no "
                                f"parameter {pc.parameter!r}")
                continue
            fac = _float(x.get("factor", "1"), "factor", problems, display)
            off = _float(x.get("offset", "0"), "offset", problems, display)
            pc.factor = 1.0 if fac is None else fac
            pc.offset = 0.0 if off is None else off
            spec.parameter_connections.append(pc)
    if problems and strict:
        spec.cleanup()
        raise SystemSpecError(problems)
    spec.problems = problems
    return spec


# ----------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------
def _fmt_value(typ, v):
    if typ == "Real":
        return repr(float(v))
    if typ == "Boolean":
        return "true" if (v if isinstance(v, bool) else str(v).lower() in ("1", "true")) else "false"
    if typ == "Integer":
        return str(int(v))
    return str(v)


PARAMETER_SET_NAME = "default"
"""The name of every parameter set this project writes (Ecos applies only the sets it is told by name)."""


def _parameter_values(parent, params):
    """``parent``'s ``ParameterBindings`` with one inline set of ``{name: (type, value)}``."""
    ssd_, ssv_ = "{%s}" % NS["ssd"], "{%s}" % NS["ssv"]
    pb = etree.SubElement(etree.SubElement(parent, ssd_ + "ParameterBindings"), ssd_ + "ParameterBinding")
    pv = etree.SubElement(pb, ssd_ + "ParameterValues")
    # one name for every set: Ecos applies the sets of the name it is given
    # (`ecos simulate --parameterSet default`, `EcosSimulation.init(parameter_set="default")`)
    ps = etree.SubElement(pv, ssv_ + "ParameterSet", version="1.0", name=PARAMETER_SET_NAME)
    pars = etree.SubElement(ps, ssv_ + "Parameters")
    for pname, (typ, val) in params.items():
        p = etree.SubElement(pars, ssv_ + "Parameter", name=pname)
        etree.SubElement(p, ssv_ + typ, value=_fmt_value(typ, val))


def _transform(connection, factor=1.0, offset=0.0):
    """A connection's ``ssc:LinearTransformation`` (none for the identity)."""
    if (float(factor), float(offset)) != (1.0, 0.0):
        etree.SubElement(connection, "{%s}LinearTransformation" % NS["ssc"], factor=repr(float(factor)),
                         offset=repr(float(offset)))


def write_ssd(path, name, components, connections, description="", start_time=0.0, stop_time=None,
              step=None, algorithm=None, connector_kinds=None, parameters=(), parameter_connections=(),
              parameter_connections_in="connections"):
    """Write an SSP 1.0 ``SystemStructure.ssd``.

    Parameters
    ----------
    components : list of (name, source, {param: (type, value)}, step_multiple)
    connections : list of (start_element, start_connector, end_element, end_connector[, factor, offset])
        With ``factor`` and ``offset``, the connection's linear transformation.
    connector_kinds : dict, optional
        ``{(component, connector): (kind, type)}`` to declare the components' connectors.
    parameters : list of (name, type, value, unit, description), optional
        The system's own parameters (``Connector kind="parameter"`` of the system; ``value`` None: no
        binding).
    parameter_connections : list of (parameter, component, variable[, factor, offset]), optional
        Connections from a system parameter to a component's parameter.
    parameter_connections_in : {"connections", "annotation"}
        Where they are written: SSP 1.0 connections without ``startElement`` (the standard's form), or
        ``rdv:ParameterConnection`` elements in this project's master annotation, for tools that refuse
        the standard's form (libcosim 0.10 and Ecos cannot load an SSD that has it).
    """
    E = etree.Element
    ssd_ = "{%s}" % NS["ssd"]
    ssc_ = "{%s}" % NS["ssc"]
    root = E(ssd_ + "SystemStructureDescription", nsmap={k: NS[k] for k in ("ssd", "ssc", "ssv")},
             version="1.0", name=name)
    system = etree.SubElement(root, ssd_ + "System", name=name)
    if description:
        system.set("description", description)
    if parameters:
        cs = etree.SubElement(system, ssd_ + "Connectors")
        for pname, typ, _val, unit, pdesc in parameters:
            x = etree.SubElement(cs, ssd_ + "Connector", name=pname, kind="parameter")
            if pdesc:
                x.set("description", pdesc)
            t = etree.SubElement(x, ssc_ + typ)
            if unit and typ == "Real":
                t.set("unit", unit)
        bound = {pname: (typ, val) for pname, typ, val, _u, _d in parameters if val is not None}
        if bound:
            _parameter_values(system, bound)
    elems = etree.SubElement(system, ssd_ + "Elements")
    kinds = connector_kinds or {}
    for cname, source, params, _mult in components:
        ce = etree.SubElement(elems, ssd_ + "Component", name=cname, type="application/x-fmu-sharedlibrary",
                              source=source)
        conns = sorted(((c, k) for (comp, c), k in kinds.items() if comp == cname), key=lambda x: x[0])
        if conns:
            cs = etree.SubElement(ce, ssd_ + "Connectors")
            for cn, (kind, typ) in conns:
                x = etree.SubElement(cs, ssd_ + "Connector", name=cn, kind=kind)
                etree.SubElement(x, ssc_ + typ)
        if params:
            _parameter_values(ce, params)
    standard = parameter_connections_in == "connections"
    if connections or (parameter_connections and standard):
        cs = etree.SubElement(system, ssd_ + "Connections")
        for pname, c, d, *transform in (parameter_connections if standard else ()):
            _transform(etree.SubElement(cs, ssd_ + "Connection", startConnector=pname, endElement=c,
                                        endConnector=d), *transform)
        for a, b, c, d, *transform in connections:
            _transform(etree.SubElement(cs, ssd_ + "Connection", startElement=a, startConnector=b, endElement=c,
                                        endConnector=d), *transform)
    de = etree.SubElement(root, ssd_ + "DefaultExperiment", startTime=repr(float(start_time)))
    if stop_time is not None:
        de.set("stopTime", repr(float(stop_time)))
    if step is not None or algorithm or any(m != 1 for *_, m in components) or (parameter_connections and not standard):
        ann = etree.SubElement(etree.SubElement(root, ssd_ + "Annotations"), ssc_ + "Annotation",
                               type=ANNOTATION_TYPE)
        m = etree.SubElement(ann, "{%s}Master" % RDV_NS, nsmap={"rdv": RDV_NS})
        if step is not None:
            m.set("step", repr(float(step)))
        if algorithm:
            m.set("algorithm", algorithm)
        for cname, _s, _p, mult in components:
            if mult != 1:
                etree.SubElement(m, "{%s}Rate" % RDV_NS, component=cname, multiple=str(mult))
        for pname, c, d, *transform in (() if standard else parameter_connections):
            x = etree.SubElement(m, "{%s}ParameterConnection" % RDV_NS, parameter=pname, component=c, variable=d)
            factor, offset = (list(transform) + [1.0, 0.0][len(transform):])[:2]
            if (float(factor), float(offset)) != (1.0, 0.0):
                x.set("factor", repr(float(factor)))
                x.set("offset", repr(float(offset)))
    data = etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
    Path(path).write_bytes(data)
    return path
