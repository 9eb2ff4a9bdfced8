"""Generate docs/fmus.md, the FMUs' reference, from the component declarations and the shipped scenarios.

Run ``python -m tools.generate`` after changing a declaration or a scenario; a test checks the committed
file is up to date. Everything in it comes from data: the variable tables from the declarations in
``models/components.py``; the scenarios' wiring, parameter bindings and master settings from their
SSD files (``orchestrator/scenarios/*.ssd``, read as the master reads them); the Gauss-Seidel order
from :func:`orchestrator.engine.execution_order` over the model descriptions generated from the same
declarations (no FMU needs to be built). The fmpy example at the end is run by
``tests/fmus/test_docs.py`` and compared with the master's results.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

from models.components import COMPONENTS
from models.elements import split_element
from orchestrator.system.spec import summarise_names

from fmus.modeldescription import model_description, variables_table

OUT = Path(__file__).resolve().parent.parent / "docs" / "fmus.md"

#: The scenario the fmpy example runs.
EXAMPLE_SCENARIO = "paper-attitude-thrusters"
#: The Gauss-Seidel order the example's step loop is written for (checked against the computed one).
EXAMPLE_ORDER = ("controller", "actuator", "plant")
#: The stop time ``tests/fmus/test_docs.py`` runs the example to.
EXAMPLE_TEST_STOP_TIME = 2.0

HEADER = """# The FMUs

Generated from the declarations in `models/components.py` and the scenarios in `orchestrator/scenarios/`
by `python -m tools.generate`; do not edit.

All five are FMI 2.0 co-simulation FMUs built by `rendezvous build` (default `build/fmus/`). Units are
SI; vectors use FMI structured names (`r[1]`, `I_C[1,2]`, row-major). `tau` is the control torque
on the chaser body in the chaser frame; a wheel assembly produces it as -d(h_w)/dt. Outputs
marked "state only" do not depend on the inputs at the same communication point (no algebraic
loop through them); the others are computed from the inputs at the communication point
(sample-and-hold).

"Valid values" are the `min`/`max` of the model descriptions (inclusive; a choice is an Integer with
`min`/`max`, its values' meanings in its description). The master checks every value against them before
it instantiates anything, and the FMU refuses a value outside them when a host sets it. What only the
model can check (a strict `> 0`, a relation between parameters, such as the apogee above the perigee)
the FMU checks when it is initialised.

Drop-in alternatives have exactly the same ports: `LQRController` for `SDREController`,
`ThrusterActuator` for `ReactionWheelActuator`.

After the FMUs: [the shipped scenarios](#the-shipped-scenarios) (their wiring, parameter bindings and
master settings), [how the master runs them](#how-the-master-runs-a-scenario), and
[a complete fmpy master loop](#a-complete-fmpy-master-loop), tested against the master.
"""


# ----------------------------------------------------------------------------
# The scenarios as data
# ----------------------------------------------------------------------------
def scenario_systems() -> dict:
    """``{scenario name: SystemSpec}``, read from the shipped SSD files as the master reads them."""
    from orchestrator.scenarios import SCENARIOS, ssd_path
    from orchestrator.system import read_system

    return {name: read_system(ssd_path(name)) for name in SCENARIOS}


def fmu_name(component_spec) -> str:
    """The FMU a component uses: ``resources/SDREController.fmu`` -> ``SDREController``."""
    return Path(component_spec.source_text or component_spec.source).stem


def generated_model_description(name: str):
    """fmpy's model description of the FMU ``name``, from the generated XML (no FMU needed)."""
    from fmpy import read_model_description

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("modelDescription.xml", model_description(COMPONENTS[name]))
    buf.seek(0)
    return read_model_description(buf, validate=False)


def model_descriptions(spec) -> dict:
    """``{component: model description}`` of a scenario (generated, as the built FMUs carry them)."""
    return {c: generated_model_description(fmu_name(cs)) for c, cs in spec.components.items()}


def gauss_seidel_order(spec) -> list:
    """The order the master steps the scenario's components in (:func:`orchestrator.engine.execution_order`)."""
    from orchestrator.engine import execution_order

    return execution_order(spec, model_descriptions(spec))


def _split(name):
    base, idx = split_element(name)
    return (base, idx[0]) if len(idx) == 1 else (name, None)


def _join(base, first, last):
    if first is None:
        return base
    return f"{base}[{first}]" if first == last else f"{base}[{first}..{last}]"


def wires(connections) -> list:
    """The connections with vector elements grouped: ``[(src, "r[1..3]", dst, "r[1..3]", factor, offset)]``.

    Consecutive connections ``x[i] -> y[i]``, ``x[i+1] -> y[i+1]``... between the same components (with the
    same factor and offset) make one wire; anything else stays a wire of its own.
    """
    out = []
    for c in connections:
        (sb, si), (db, di) = _split(c.start_connector), _split(c.end_connector)
        key = (c.start_element, sb, c.end_element, db, c.factor, c.offset)
        if out and si is not None and di is not None:
            last = out[-1]
            if last[0] == key and last[2] + 1 == si and last[4] + 1 == di:
                last[2], last[4] = si, di
                continue
        out.append([key, si, si, di, di])
    return [(k[0], _join(k[1], a, b), k[2], _join(k[3], c, d), k[4], k[5]) for k, a, b, c, d in out]


def elements(name) -> list:
    """``"r[1..3]"`` -> ``["r[1]", "r[2]", "r[3]"]``; any other name -> ``[name]``."""
    base, sep, rest = name.partition("[")
    if not sep or ".." not in rest:
        return [name]
    a, b = rest.rstrip("]").split("..")
    return [f"{base}[{i}]" for i in range(int(a), int(b) + 1)]


def bindings(component_spec) -> list:
    """The component's parameter bindings, vector elements grouped: ``[(name, type, [value text, ...])]``."""
    out = []
    for name, p in component_spec.parameters.items():
        base, i = _split(name)
        if out and i is not None:
            last = out[-1]
            if last[0] == base and last[1] == p.type and last[3] + 1 == i:
                last[3] = i
                last[4].append(p.value)
                continue
        out.append([base, p.type, i, i, [p.value]])
    return [(_join(b, i, j), t, vals) for b, t, i, j, vals in out]


def _binding_text(name, vals):
    return f"`{name} = {', '.join(vals)}`"


def unconnected_inputs(spec, component) -> list:
    """The inputs of ``component`` that no connection sets (grouped per declared variable)."""
    comp = COMPONENTS[fmu_name(spec.components[component])]
    connected = {c.end_connector for c in spec.connections if c.end_element == component}
    out = []
    for v in comp.variables("input"):
        names = v.element_names()
        if not connected.intersection(names):
            out.append(v.name)
        else:
            out += [n for n in names if n not in connected]
    return out


def _py_value(typ, text):
    """A binding's value text (as in the SSD) as the Python value an fmpy setter takes."""
    if typ == "Real":
        return float(text)
    if typ == "Integer":
        return int(text)
    if typ == "Boolean":
        return text.strip().lower() in ("1", "true")
    return text


def scenario_fmus(spec) -> dict:
    """``{component: FMU name}`` of a scenario (the example's ``FMUS``)."""
    return {c: fmu_name(cs) for c, cs in spec.components.items()}


def scenario_bindings(spec) -> dict:
    """``{component: {parameter: Python value}}`` of a scenario's bindings (the example's ``BINDINGS``):
    each component's own, then the values of the system parameters connected to it."""
    out = {c: {n: _py_value(p.type, p.value) for n, p in cs.parameters.items()} for c, cs in spec.components.items()}
    for pc in spec.parameter_connections:
        sp = spec.parameters[pc.parameter]
        if sp.value is not None:
            x = _py_value(sp.type, sp.value)
            out[pc.component][pc.variable] = pc.factor * x + pc.offset if (pc.factor, pc.offset) != (1.0, 0.0) else x
    return {c: b for c, b in out.items() if b}


def system_parameters(spec) -> list:
    """The system's own parameters, the elements of a vector or matrix as one row: ``[(name, unit,
    [value text, ...], [target, ...], description)]``, a target as ``component.variable`` (``I_C[1,1..3,3]``)."""
    def parts(name):
        base, idx = split_element(name)
        return base, (",".join(map(str, idx)) if idx else None)

    groups = []
    for name, sp in spec.parameters.items():
        base, idx = parts(name)
        targets = [(pc.component, *parts(pc.variable)) for pc in spec.parameter_connections if pc.parameter == name]
        value = "" if sp.value is None else sp.value
        if groups and idx is not None and groups[-1]["base"] == base:
            g = groups[-1]
            g["last"], g["values"] = idx, g["values"] + [value]
            g["targets_last"] = targets
            continue
        groups.append({"base": base, "first": idx, "last": idx, "unit": sp.unit, "values": [value],
                       "targets": targets, "targets_last": targets, "description": sp.description})

    def span(base, a, b):
        return base if a is None else (f"{base}[{a}]" if a == b else f"{base}[{a}..{b}]")

    rows = []
    for g in groups:
        tg = [f"{c}.{span(b, i, j)}" for (c, b, i), (_c, _b, j) in zip(g["targets"], g["targets_last"])]
        rows.append((span(g["base"], g["first"], g["last"]), g["unit"], g["values"], tg, g["description"]))
    return rows


def _md(text):
    return str(text).replace("|", "/")


def _code(text):
    return f"`{text}`"


def _fmt_time(x):
    return repr(float(x))


# ----------------------------------------------------------------------------
# The sections
# ----------------------------------------------------------------------------
def components_section() -> str:
    parts = []
    for name, comp in COMPONENTS.items():
        parts.append(f"## {name}\n\n{comp.DESCRIPTION}\n\n{variables_table(comp)}\n")
    return "\n".join(parts)


def scenarios_section(systems) -> str:
    L = ["## The shipped scenarios", "",
         "`rendezvous run <scenario>` runs them; each is an SSP system description, "
         "`orchestrator/scenarios/<scenario>.ssd` (generated from `orchestrator/scenarios.py`). Every scenario has "
         "three components, named `plant`, `controller` and `actuator`, each an instance of the FMU below. "
         "Times are in seconds; the start time is the FMUs' `setupExperiment` start time, and the step is "
         "the communication step H of every `doStep`.", ""]
    names = list(next(iter(systems.values())).components)
    multiples = any(cs.step_multiple != 1 for s in systems.values() for cs in s.components.values())
    head = ["scenario", *names, "start", "step", "stop time", "algorithm", "description"]
    if multiples:
        head.insert(len(names) + 1, "rate multiples")
    L += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for sname, s in systems.items():
        row = [_code(sname), *[_code(fmu_name(s.components[c])) for c in names]]
        if multiples:
            row.append(", ".join(f"{c}: {cs.step_multiple}" for c, cs in s.components.items()))
        row += [_fmt_time(s.start_time), _fmt_time(s.step), _fmt_time(s.stop_time), s.algorithm or "gauss-seidel",
                _md(s.description)]
        L.append("| " + " | ".join(row) + " |")
    if not multiples:
        L += ["", "Every component steps at every communication point (rate multiple 1)."]

    # the wiring: one table per distinct set of connections
    L += ["", "### Wiring", "",
          "Which output feeds which input: `r[1..3] -> r[1..3]` stands for the three connections "
          "`r[1] -> r[1]`, `r[2] -> r[2]`, `r[3] -> r[3]` (element by element). Every connection is Real."]
    groups = {}
    for sname, s in systems.items():
        groups.setdefault(tuple(wires(s.connections)), []).append(sname)
    for ws, snames in groups.items():
        n = sum(len(elements(w[1])) for w in ws)
        who = ("every scenario" if len(snames) == len(systems)
               else "scenarios " + ", ".join(_code(x) for x in snames))
        L += ["", f"Connections of {who} ({n} scalar connections):", ""]
        scaled = any(w[4] != 1.0 or w[5] != 0.0 for w in ws)
        head = ["from", "output", "to", "input"] + (["factor", "offset"] if scaled else [])
        L += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
        for src, out, dst, inp, f, o in ws:
            row = [_code(src), _code(out), _code(dst), _code(inp)] + ([repr(f), repr(o)] if scaled else [])
            L.append("| " + " | ".join(row) + " |")
        if not scaled:
            L += ["", "No connection converts its value (SSP linear transformation factor 1, offset 0)."]
    uncon = {}
    for sname, s in systems.items():
        key = tuple((c, fmu_name(s.components[c]), tuple(unconnected_inputs(s, c))) for c in s.components)
        uncon.setdefault(key, []).append(sname)
    L += ["", "Inputs that no connection sets keep their start values (see the FMUs' tables):", ""]
    for key, snames in uncon.items():
        who = "every scenario" if len(snames) == len(systems) else ", ".join(_code(x) for x in snames)
        items = "; ".join(f"`{c}` ({fmu}): " + (", ".join(_code(x) for x in ins) if ins else "none")
                          for c, fmu, ins in key)
        L.append(f"* {who}: {items}")

    # the system parameters
    L += ["", "### System parameters", "",
          "Each scenario declares the system's own parameters (SSP connectors of kind `parameter` of the "
          "system, with the system's parameter bindings) and connects each to every component variable that "
          "must hold the same value. `--set NAME=VALUE` changes a system parameter and so all its partners "
          "(`rendezvous run paper-position --set chaser_mass=1100` changes the plant's mass and the "
          "controller's model of it); `--set COMPONENT.VARIABLE=VALUE` changes one component's copy only, "
          "which is a warning unless `--allow-mismatch` says that the difference is meant (a model-error "
          "study, such as the Monte Carlo dispersion of the plant alone). Precedence, lowest first: a "
          "component's own binding, the connected system parameter, `--set NAME=`, `--set COMPONENT.VARIABLE=`. "
          "`rendezvous pack` keeps them; as libcosim and Ecos cannot load an SSD with connections from the "
          "system's connectors, the archive holds those connections in this project's master annotation, and "
          "the values in each component's bindings too, so every tool runs the same values.", ""]
    psets = {}
    for sname, s in systems.items():
        psets.setdefault(tuple((n, u, tuple(v), tuple(t), d) for n, u, v, t, d in system_parameters(s)), []).append(sname)
    for rows, snames in psets.items():
        if not rows:
            continue
        who = "Every scenario" if len(snames) == len(systems) else ", ".join(_code(x) for x in snames)
        L += [f"{who}:", "", "| system parameter | unit | value | connected to | description |",
              "| --- | --- | --- | --- | --- |"]
        for n, u, v, t, d in rows:
            L.append(f"| `{n}` | {u or ''} | {_md(', '.join(v))} | {', '.join(_code(x) for x in t)} | {_md(d)} |")
        L.append("")

    # the parameter bindings
    L += ["### Parameter bindings", "",
          "The parameter values each scenario sets on its components (SSP parameter bindings, as written in the "
          "SSD: Booleans as `true`/`false`), besides the system parameters above; every other parameter keeps "
          "its start value. `r0[1..3] = a, b, c` sets `r0[1] = a`, `r0[2] = b`, `r0[3] = c`.", ""]
    head = ["scenario", *names]
    L += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for sname, s in systems.items():
        cells = []
        for c in names:
            bs = bindings(s.components[c])
            cells.append(", ".join(_binding_text(n, vals) for n, _t, vals in bs) if bs else "(start values)")
        L.append("| " + " | ".join([_code(sname), *cells]) + " |")
    return "\n".join(L) + "\n"


def replacement_ports(spec, component) -> dict:
    """What a replacement of ``component`` in ``spec`` must have, may have, and is given (grouped names):
    ``outputs`` ``[(port, "dst.input, ...")]`` (required: each drives an input), ``inputs`` ``[(port, "src.output")]``
    (optional: one the new FMU lacks is left unconnected), ``parameters`` (set by the system: kept when the new FMU
    has them, else dropped with a warning)."""
    outs, ins = {}, {}
    for src, out, dst, inp, _f, _o in wires(spec.connections):
        if src == component:
            outs.setdefault(out, []).append(f"{dst}.{inp}")
        if dst == component:
            ins.setdefault(inp, []).append(f"{src}.{out}")
    raw = list(spec.components[component].parameters) + [pc.variable for pc in spec.parameter_connections
                                                         if pc.component == component]
    params = summarise_names(raw)
    return {"outputs": [(k, ", ".join(v)) for k, v in outs.items()],
            "inputs": [(k, ", ".join(v)) for k, v in ins.items()], "parameters": params}


def replacement_section(systems) -> str:
    L = ["### Replacing a component", "",
         "`rendezvous run <scenario> --replace COMPONENT=FMU` (and `validate`, `pack`, `montecarlo`) swaps one "
         "component's FMU. What the new FMU needs, from the SSDs:", "",
         "* **outputs** (required): each drives an input of another component; a replacement without one is "
         "refused, naming the port, because the input it feeds would silently keep its start value;",
         "* **inputs** (optional): an input the new FMU does not have is left unconnected: the connection into it "
         "is dropped, and the run says so (`controller is now PDController.fmu; ...; it has no input r_T, omega_T: "
         "those connections are left out`). No dummy inputs are needed;",
         "* **parameters** (optional): the values the scenario sets (bindings, system parameters) are kept for "
         "those the new FMU has and dropped, with a warning, for the others. When a dropped Boolean switched a "
         "loop off (`control_position = false`), the run warns that the new FMU's outputs now drive that loop.",
         "", "Names must match the SSD's (`r[1]`, not `r_1`); types must agree (a Real output to a Real input).", ""]
    groups = {}
    for sname, s in systems.items():
        key = tuple((c, repr(replacement_ports(s, c))) for c in s.components)
        groups.setdefault(key, []).append(sname)
    for key, snames in groups.items():
        s = systems[snames[0]]
        who = "every scenario" if len(snames) == len(systems) else ", ".join(_code(x) for x in snames)
        L += [f"In {who}:", "", "| component | outputs it must have (what each drives) | inputs it may have "
              "(what feeds each) | parameters the scenario sets |", "| --- | --- | --- | --- |"]
        for c in s.components:
            p = replacement_ports(s, c)
            L.append("| " + " | ".join([
                f"`{c}` ({fmu_name(s.components[c])})",
                "; ".join(f"`{k}` -> {v}" for k, v in p["outputs"]) or "none",
                "; ".join(f"`{k}` <- {v}" for k, v in p["inputs"]) or "none",
                ", ".join(_code(x) for x in p["parameters"]) or "none"]) + " |")
        L.append("")
    return "\n".join(L)


def _edges(spec, mds):
    """The connections that order Gauss-Seidel (source output depends on its inputs) and the others,
    each as ``{(src, dst): [output, ...]}`` grouped like :func:`wires`."""
    ordering, free = {}, {}
    deps = {c: {u.variable.name: u.dependencies for u in md.outputs} for c, md in mds.items()}
    for src, out, dst, _inp, _f, _o in wires(spec.connections):
        d = deps[src].get(elements(out)[0])
        target = ordering if (d is None or len(d) > 0) else free
        target.setdefault((src, dst), []).append(out)
    return ordering, free


def master_section(systems) -> str:
    L = ["## How the master runs a scenario", "",
         "What `rendezvous run` does (`orchestrator/engine/execution.py`, `orchestrator/engine/algorithms.py`), "
         "in FMI 2.0 calls:", "",
         "1. Instantiate every FMU (`fmi2Instantiate`); for each: `fmi2SetupExperiment(start time, stop time)`, "
         "then its parameter bindings (`fmi2SetReal`/`fmi2SetBoolean`/`fmi2SetInteger`/`fmi2SetString`).",
         "2. `fmi2EnterInitializationMode` on every FMU.",
         "3. Propagate the connected values: for each component in the Gauss-Seidel order below, set its inputs "
         "from its sources' outputs (outputs are computed in initialisation mode); the master repeats this pass "
         "until no value changes (here the second pass changes nothing: the plant's outputs depend only on its "
         "state).",
         "4. `fmi2ExitInitializationMode` on every FMU (the parameters are checked when a component is built: "
         "here, or at its first output read in initialisation mode).",
         "5. The macro steps k = 0, 1, ..., n - 1 with t_k = t0 + k H computed from the integer k (never "
         "accumulated), n = (stop time - t0) / H. Gauss-Seidel: each component in the order, in turn, gets its "
         "inputs from the components already stepped in this macro step (their values at t_k+1), then "
         "`fmi2DoStep(t_k, H)`. Then the values at t_k+1 are made consistent before anything reads them: each "
         "component gets its inputs from the components that come after it in the order, and from the ones "
         "before it when one of its outputs depends on them (the actuator's `tau_cmd`; the plant's inputs are "
         "left as they were, since none of its outputs depends on them).",
         "6. `fmi2Terminate`, `fmi2FreeInstance`.",
         "",
         "The outputs are recorded (`results.csv`) at t0 and after every macro step, after step 5's consistent "
         "values.", "",
         "### Gauss-Seidel order", ""]
    orders = {}
    for sname, s in systems.items():
        mds = model_descriptions(s)
        ordering, free = _edges(s, mds)
        key = (tuple(gauss_seidel_order(s)), tuple((k, tuple(v)) for k, v in ordering.items()),
               tuple((k, tuple(v)) for k, v in free.items()))
        orders.setdefault(key, []).append(sname)
    for (order, ordering, free), snames in orders.items():
        who = "Every scenario" if len(snames) == len(systems) else ", ".join(_code(x) for x in snames)
        L.append(f"{who}: **{' -> '.join(order)}**, computed by `orchestrator.engine.execution_order` from the "
                 "connections and the outputs' declared dependencies (a component whose outputs feed another "
                 "directly, through outputs that depend on its own inputs, comes first).")
        L += ["", "* Connections from outputs that depend on the source's inputs (they order the components): "
              + "; ".join(f"`{a}` -> `{b}` ({', '.join(_code(x) for x in outs)})" for (a, b), outs in ordering)
              + ".",
              "* Connections from state-only outputs (no order, no algebraic loop through them): "
              + "; ".join(f"`{a}` -> `{b}` ({', '.join(_code(x) for x in outs)})" for (a, b), outs in free)
              + ".", ""]
    L.append("The reason for this order: the plant's outputs depend only on its state, so at t_k they are known "
             "before anything steps; the controller computes its command from them (and from the wheel momentum, "
             "also a state), the actuator turns the command into the torque applied, and the plant steps last "
             "with the force and the torque of this communication point.")
    return "\n".join(L) + "\n"


EXAMPLE_INTRO = """## A complete fmpy master loop

A plain [fmpy](https://github.com/CATIA-Systems/FMPy) script that runs `{name}` with the FMUs alone, making
the master's calls in the master's order (above); its tables (`FMUS`, `BINDINGS`, `WIRES`, the times) are
generated from the scenario. It gives the master's numbers bit for bit: `tests/fmus/test_docs.py` runs this
block for {stop} s and compares every output at the end with the master's
(`orchestrator.run.run_system("{name}", stop_time={stop!r})`). Build the FMUs first (`rendezvous build`);
`RENDEZVOUS_FMU_DIR` (this script's own variable) says where they are, default `build/fmus`.
{others}"""

EXAMPLE = '''"""{name} with fmpy alone: the master's calls, in the master's order."""

import os
import shutil

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

FMU_DIR = os.environ.get("RENDEZVOUS_FMU_DIR", "build/fmus")

# the scenario (orchestrator/scenarios/{name}.ssd)
FMUS = {fmus}
BINDINGS = {bindings}
#: (source, output, destination, input): "r[1..3]" is r[1], r[2], r[3], element by element
WIRES = [
{wires}
]
T0, H, STOP_TIME = {t0}, {h}, {stop}


def elements(name):
    """The elements a wire's name stands for: "r[1..3]" -> ["r[1]", "r[2]", "r[3]"], "r_T" -> ["r_T"]."""
    base, sep, rest = name.partition("[")
    if not sep or ".." not in rest:
        return [name]
    a, b = rest.rstrip("]").split("..")
    return [f"{{base}}[{{i}}]" for i in range(int(a), int(b) + 1)]


def simulate(fmu_dir=FMU_DIR, stop_time=STOP_TIME, h=H):
    """Run the scenario from T0 to stop_time; return every output at stop_time, {{"plant.r[1]": value, ...}}."""
    md, var, fmu, dirs = {{}}, {{}}, {{}}, []
    try:
        for c, model in FMUS.items():
            path = os.path.join(fmu_dir, model + ".fmu")
            md[c] = read_model_description(path)
            var[c] = {{v.name: v for v in md[c].modelVariables}}
            dirs.append(extract(path))
            fmu[c] = FMU2Slave(guid=md[c].guid, unzipDirectory=dirs[-1],
                               modelIdentifier=md[c].coSimulation.modelIdentifier, instanceName=c)
            fmu[c].instantiate()

        def transfer(src, dst):
            """Set dst's inputs from src's outputs (every wire src -> dst: one getReal, one setReal)."""
            outs = [var[src][n].valueReference for s, o, d, i in WIRES if (s, d) == (src, dst) for n in elements(o)]
            ins = [var[dst][n].valueReference for s, o, d, i in WIRES if (s, d) == (src, dst) for n in elements(i)]
            fmu[dst].setReal(ins, fmu[src].getReal(outs))

        # initialisation: start time, parameters, then the connected values at T0
        for c, f in fmu.items():
            f.setupExperiment(startTime=T0, stopTime=stop_time)
            for name, value in BINDINGS.get(c, {{}}).items():
                v = var[c][name]
                setter = {{"Real": f.setReal, "Integer": f.setInteger, "Boolean": f.setBoolean,
                          "String": f.setString}}[v.type]
                setter([v.valueReference], [value])
        for f in fmu.values():
            f.enterInitializationMode()
        # each component's inputs from its sources, in the Gauss-Seidel order controller, actuator, plant; the
        # plant's outputs depend only on its state, so one pass settles every value
        transfer("plant", "controller")
        transfer("actuator", "controller")
        transfer("controller", "actuator")  # the controller's outputs, computed from the inputs just set
        transfer("controller", "plant")
        transfer("actuator", "plant")
        for f in fmu.values():
            f.exitInitializationMode()

        # the Gauss-Seidel macro steps: controller, actuator, plant
        n_steps = round((stop_time - T0) / h)  # h must divide the run
        for k in range(n_steps):
            t = T0 + k * h  # from the integer counter: no accumulated round-off
            # the controller's inputs hold the values at t (plant, wheel momentum); its outputs follow from them
            fmu["controller"].doStep(currentCommunicationPoint=t, communicationStepSize=h)
            transfer("controller", "actuator")  # the command (sample-and-hold: the one computed at t)
            fmu["actuator"].doStep(currentCommunicationPoint=t, communicationStepSize=h)
            transfer("controller", "plant")  # the force
            transfer("actuator", "plant")  # the torque applied and the wheel momentum, after the actuator's step
            fmu["plant"].doStep(currentCommunicationPoint=t, communicationStepSize=h)
            # the values at t + h: the plant's (state only) and the actuator's h_w into the controller, then
            # the controller's new command into the actuator; the plant's inputs are set again at the next step
            transfer("plant", "controller")
            transfer("actuator", "controller")
            transfer("controller", "actuator")

        result = {{}}
        for c, f in fmu.items():
            outs = [v for v in md[c].modelVariables if v.causality == "output"]
            for typ, getter in (("Real", f.getReal), ("Boolean", f.getBoolean)):
                vs = [v for v in outs if v.type == typ]
                for v, x in zip(vs, getter([v.valueReference for v in vs])):
                    result[f"{{c}}.{{v.name}}"] = x
        for f in fmu.values():
            f.terminate()
        return result
    finally:
        for f in fmu.values():
            f.freeInstance()
        for d in dirs:
            shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    out = simulate()
    print({{k: out[k] for k in ("plant.q[1]", "plant.q[2]", "plant.q[3]", "plant.q[4]", "controller.tau[1]")}})
'''

#: The (source, destination) pairs the example's loop transfers between.
EXAMPLE_PAIRS = {("plant", "controller"), ("actuator", "controller"), ("controller", "actuator"),
                 ("controller", "plant"), ("actuator", "plant")}


def example_code(systems) -> str:
    """The fmpy example for :data:`EXAMPLE_SCENARIO`, its tables filled from the scenario's data.

    Raises
    ------
    RuntimeError
        The scenario's Gauss-Seidel order or its pairs of connected components are no longer those the
        example's loop is written for (the example must then be updated).
    """
    s = systems[EXAMPLE_SCENARIO]
    order = tuple(gauss_seidel_order(s))
    if order != EXAMPLE_ORDER:
        raise RuntimeError(f"{EXAMPLE_SCENARIO}: Gauss-Seidel order {order}, the example is written for "
                           f"{EXAMPLE_ORDER}: update tools/fmus_md.py's EXAMPLE")
    ws = wires(s.connections)
    if any(w[4] != 1.0 or w[5] != 0.0 for w in ws):
        raise RuntimeError(f"{EXAMPLE_SCENARIO}: a connection converts its value; the example does not")
    pairs = {(w[0], w[2]) for w in ws}
    if pairs != EXAMPLE_PAIRS:
        raise RuntimeError(f"{EXAMPLE_SCENARIO}: connected pairs {sorted(pairs)}, the example transfers "
                           f"{sorted(EXAMPLE_PAIRS)}: update tools/fmus_md.py's EXAMPLE")
    fmus = repr(scenario_fmus(s))
    bindings_text = repr(scenario_bindings(s))
    wires_text = "\n".join(f"    ({a!r}, {b!r}, {c!r}, {d!r})," for a, b, c, d, _f, _o in ws)
    return EXAMPLE.format(name=EXAMPLE_SCENARIO, fmus=fmus, bindings=bindings_text,
                          wires=wires_text, t0=repr(float(s.start_time)), h=repr(float(s.step)),
                          stop=repr(float(s.stop_time)))


def same_loop(systems) -> list:
    """The scenarios the example's loop runs unchanged but for ``FMUS``, ``BINDINGS`` and the times: those
    with the example scenario's wiring and Gauss-Seidel order."""
    ref = systems[EXAMPLE_SCENARIO]
    return [n for n, s in systems.items()
            if wires(s.connections) == wires(ref.connections) and tuple(gauss_seidel_order(s)) == EXAMPLE_ORDER]


def example_section(systems) -> str:
    others = [n for n in same_loop(systems) if n != EXAMPLE_SCENARIO]
    text = ""
    if others:
        who = "every other scenario" if len(others) == len(systems) - 1 else ", ".join(_code(n) for n in others)
        text = (f"\nThe same loop runs {who} (same wiring, same order; the test runs each for a few steps): "
                "set `FMUS`, `BINDINGS`, `H` and `STOP_TIME` from its rows of the tables above.\n")
    intro = EXAMPLE_INTRO.format(name=EXAMPLE_SCENARIO, stop=EXAMPLE_TEST_STOP_TIME, others=text)
    return intro + "\n```python\n" + example_code(systems) + "```\n"


def markdown() -> str:
    systems = scenario_systems()
    return "\n".join([HEADER, components_section(), scenarios_section(systems), replacement_section(systems),
                      master_section(systems), example_section(systems)])
