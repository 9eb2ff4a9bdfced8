"""Parameter limits: declared once (models/components.py), written into the model descriptions as min/max,
checked by the master against any FMU's model description (not against this project's Python classes), and
refused by the FMU itself when a host sets a value outside them."""

import re
from pathlib import Path
from types import SimpleNamespace

import fmpy
import pytest

from fmus.modeldescription import model_description, model_description3
from models.components import COMPONENTS
from models.errors import ParameterError
from orchestrator.scenarios import SCENARIOS
from orchestrator.system import ParameterValue, SystemSpecError, load_system, read_spec
from orchestrator.system.validation import check_limits

FMI2 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Other" guid="{{x}}">
  <CoSimulation modelIdentifier="Other"/>
  <TypeDefinitions>
    <SimpleType name="Positive"><Real min="0.5"/></SimpleType>
    <SimpleType name="Mode"><Enumeration><Item name="off" value="1"/><Item name="slow" value="2"/>
      <Item name="fast" value="4"/></Enumeration></SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <ScalarVariable name="gain" valueReference="0" causality="parameter" variability="fixed" initial="exact"
      description="the loop gain"><Real min="-2" max="3" start="{gain}"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="1" causality="parameter" variability="fixed" initial="exact">
      <Real declaredType="Positive" start="1"/></ScalarVariable>
    <ScalarVariable name="mode" valueReference="2" causality="parameter" variability="fixed" initial="exact">
      <Enumeration declaredType="Mode" start="1"/></ScalarVariable>
    <ScalarVariable name="n" valueReference="3" causality="parameter" variability="fixed" initial="exact">
      <Integer min="1" max="100" start="5"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="4" causality="output"><Real min="0" max="1"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="5"/></Outputs></ModelStructure>
</fmiModelDescription>
"""

FMI3 = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Other3" instantiationToken="{x}">
  <CoSimulation modelIdentifier="Other3"/>
  <TypeDefinitions>
    <EnumerationType name="Mode"><Item name="off" value="0"/><Item name="on" value="1"/></EnumerationType>
  </TypeDefinitions>
  <ModelVariables>
    <Float64 name="mass" valueReference="0" causality="parameter" variability="fixed" min="0" start="2"/>
    <Enumeration name="mode" valueReference="1" causality="parameter" variability="fixed" declaredType="Mode"
      start="0"/>
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>
"""


def md_of(tmp_path, text, name="modelDescription.xml"):
    p = tmp_path / name
    p.write_text(text)
    return fmpy.read_model_description(str(p), validate=False)


def spec_of(**sources):
    return SimpleNamespace(file="/sys/s.ssd", components={c: SimpleNamespace(source=s) for c, s in sources.items()})


def given(comp, **vals):
    return {v: ParameterValue(comp, v, x, "Real", "--set", f"--set {comp}.{v}={x}") for v, x in vals.items()}


def test_a_foreign_fmi2_fmus_values_are_checked_against_its_min_max_and_items(tmp_path):
    md = md_of(tmp_path, FMI2.format(gain=1.0))
    spec = spec_of(c="other.fmu")
    assert check_limits(spec, {"c": md}, {"c": given("c", gain=3.0, k=0.5, mode=4, n=100)}) == []
    pr = check_limits(spec, {"c": md}, {"c": given("c", gain=3.5, k=0.25, mode=3, n=0)})
    assert pr == [
        "--set c.gain=3.5: component 'c' (Other): gain = 3.5: must be in [-2.0, 3.0] (the loop gain)",
        "--set c.k=0.25: component 'c' (Other): k = 0.25: must be >= 0.5",  # the declared type's min
        "--set c.mode=3: component 'c' (Other): mode = 3: must be 1 (off), 2 (slow) or 4 (fast)",
        "--set c.n=0: component 'c' (Other): n = 0: must be in [1, 100]",
    ]


def test_a_foreign_fmus_own_start_value_outside_its_limits_is_blamed_on_the_fmu(tmp_path):
    md = md_of(tmp_path, FMI2.format(gain=7.0))
    pr = check_limits(spec_of(c="other.fmu"), {"c": md}, {})
    assert pr == ["/sys/s.ssd: FMU other.fmu, its own start value: component 'c' (Other): gain = 7.0: must be in "
                  "[-2.0, 3.0] (the loop gain)"]
    assert check_limits(spec_of(c="other.fmu"), {"c": md}, {"c": given("c", gain=1.0)}) == []  # replaced


def test_a_foreign_fmi3_fmus_values_are_checked(tmp_path):
    md = md_of(tmp_path, FMI3)
    pr = check_limits(spec_of(c="o3.fmu"), {"c": md}, {"c": given("c", mass=-1.0, mode=2)})
    assert pr == ["--set c.mass=-1.0: component 'c' (Other3): mass = -1.0: must be >= 0.0",
                  "--set c.mode=2: component 'c' (Other3): mode = 2: must be 0 (off) or 1 (on)"]


@pytest.mark.parametrize("name", sorted(COMPONENTS))
@pytest.mark.parametrize("fmi", [2, 3])
def test_our_model_descriptions_declare_the_limits_and_the_master_reads_them(tmp_path, name, fmi):
    comp = COMPONENTS[name]
    text = (model_description if fmi == 2 else model_description3)(comp)
    md = md_of(tmp_path, text)
    vs = {v.name: v for v in md.modelVariables}
    declared = [v for v in comp.VARIABLES if v.min is not None or v.max is not None]
    assert declared, name  # every component has some limit
    for var in declared:
        for e in var.element_names():
            lo, hi = vs[e].min, vs[e].max
            assert (None if lo is None else float(lo)) == var.min and (None if hi is None else float(hi)) == var.max
    # one value just outside each limit, one problem each, naming the variable, the value and the limit
    spec = spec_of(c=f"{name}.fmu")
    for var in declared:
        e = var.element_names()[0]
        for bound, step in ((var.min, -1), (var.max, 1)):
            if bound is None:
                continue
            x = bound + step if var.type == "Integer" else bound + step * max(1.0, abs(bound))
            pr = check_limits(spec, {"c": md}, {"c": given("c", **{e: x})})
            assert len(pr) == 1 and f"{e} = {x!r}: must be" in pr[0] and var.description in pr[0], pr
            with pytest.raises(ParameterError, match=re.escape(f"must be {var.limits_text()}")):
                var.check(e, x)  # and the FMU's setter refuses it, with the same limit
    assert check_limits(spec, {"c": md}, {}) == []  # the declared start values are inside


def test_a_choice_names_the_meaning_of_its_values(tmp_path):
    md = md_of(tmp_path, model_description(COMPONENTS["RelativeMotionPlant"]))
    pr = check_limits(spec_of(c="p.fmu"), {"c": md}, {"c": given("c", translation_model=2)})
    assert pr == ["--set c.translation_model=2: component 'c' (RelativeMotionPlant): translation_model = 2: must be 0 "
                  "or 1 (0 = exact nonlinear (eq. 3), 1 = Clohessy-Wiltshire (eq. 4))"]


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_shipped_scenarios_values_are_inside_the_declared_limits(scenario):
    spec = read_spec(scenario)
    fmus = {n: Path(c.source).stem for n, c in spec.components.items()}
    checked = 0
    for name, comp in spec.components.items():
        cls = COMPONENTS[fmus[name]]
        elements = {e: v for v in cls.VARIABLES for e in v.element_names()}
        for pname, par in comp.parameters.items():
            var = elements[pname]
            if var.type in ("Real", "Integer"):
                var.check(pname, float(par.value) if var.type == "Real" else int(par.value))
                checked += 1
    values = {pc.parameter: spec.parameters[pc.parameter].value for pc in spec.parameter_connections}
    for pc in spec.parameter_connections:
        if values[pc.parameter] is not None:
            cls = COMPONENTS[fmus[pc.component]]
            var = {e: v for v in cls.VARIABLES for e in v.element_names()}[pc.variable]
            var.check(pc.variable, pc.factor * float(values[pc.parameter]) + pc.offset)
            checked += 1
    assert checked > 0


def test_a_set_value_is_blamed_on_the_set_argument_not_the_shipped_file(fmu_dir):
    with pytest.raises(SystemSpecError) as e:
        load_system("docking-6dof", ["plant.translation_model=2", "chaser_mass=-5"], fmu_dir=str(fmu_dir),
                    log=lambda m: None)
    pr = e.value.problems
    assert "--set plant.translation_model=2: component 'plant' (RelativeMotionPlant): translation_model = 2: must " \
           "be 0 or 1 (0 = exact nonlinear (eq. 3), 1 = Clohessy-Wiltshire (eq. 4))" in pr
    # a system parameter's --set, for each variable it is connected to
    assert [p for p in pr if p.startswith("--set chaser_mass=-5, connected to plant.chaser_mass: ")], pr
    assert [p for p in pr if p.startswith("--set chaser_mass=-5, connected to controller.mass: ")], pr
    assert not [p for p in pr if ".ssd" in p], pr


def test_a_relation_between_parameters_is_the_fmus_to_report_at_initialisation(fmu_dir):
    from orchestrator.engine import Execution

    want = ["--set plant.apogee_altitude=100: component 'plant' (RelativeMotionPlant) refused its parameters when "
            "initialised: initialisation: invalid parameter: parameter apogee_altitude = 100.0: must be >= "
            "perigee_altitude (500000.0)"]
    with load_system("paper-attitude-thrusters", ["plant.apogee_altitude=100"], fmu_dir=str(fmu_dir)) as system:
        with pytest.raises(SystemSpecError) as e:
            Execution(system, stop_time=0.2).run()
        assert e.value.problems == want
        with pytest.raises(SystemSpecError) as e:  # rendezvous validate's check: the same, without a step
            Execution.check_initialisation(system)
        assert e.value.problems == want
    with load_system("paper-attitude-thrusters", fmu_dir=str(fmu_dir)) as system:
        Execution.check_initialisation(system)  # the shipped values: nothing refused


@pytest.mark.parametrize("version", [2, 3])
def test_the_fmu_refuses_an_out_of_range_value_a_host_sets(fmu_dir, fmu3_dir, version):
    from fmpy.fmi1 import FMICallException

    from orchestrator.engine.instance import FMUInstance

    fmu = Path(fmu_dir if version == 2 else fmu3_dir) / "RelativeMotionPlant.fmu"
    inst = FMUInstance(fmu, "plant")
    try:
        inst.setup_experiment(0.0)
        vr = inst.vr(["chaser_mass", "translation_model"])
        inst.set_real([vr[0]], [1100.0])  # inside: fine
        with pytest.raises(FMICallException):
            inst.set_real([vr[0]], [-5.0])  # fmpy's own call, straight to the FMU
        assert any("chaser_mass = -5.0: must be >= 0.0" in m for _, _, m in inst.log), inst.log
    finally:
        inst.free()
    inst = FMUInstance(fmu, "plant")
    try:
        inst.setup_experiment(0.0)
        with pytest.raises(FMICallException):
            inst.set_integer([inst.vr(["translation_model"])[0]], [2])
        assert any("translation_model = 2: must be 0 or 1" in m for _, _, m in inst.log), inst.log
    finally:
        inst.free()


def test_a_mistyped_name_gets_a_did_you_mean_and_a_repeated_set_a_warning(fmu_dir):
    with pytest.raises(SystemSpecError) as e:
        load_system("docking-6dfo", fmu_dir=str(fmu_dir))
    assert e.value.problems[0].endswith("(did you mean docking-6dof?)")
    warnings = []
    with pytest.raises(SystemSpecError) as e:
        load_system("docking-6dof", ["plant.chaser_mas=1100", "plant.chaser_mass=1100", "plant.chaser_mass=1200"],
                    fmu_dir=str(fmu_dir), log=warnings.append)
    assert e.value.problems == ["--set plant.chaser_mas=1100: component 'plant' has no variable 'chaser_mas' "
                                "(did you mean chaser_mass?)"]
    assert warnings == ["warning: --set plant.chaser_mass is given 2 times (1100, then 1200): the last one, 1200, "
                        "is used"]


def test_values_an_fmu_refuses_leave_the_previous_results_where_they_are(fmu_dir, tmp_path):
    from orchestrator.run import run_system

    out = tmp_path / "out"
    run_system("paper-attitude-thrusters", str(out), stop_time=0.4, fmu_dir=str(fmu_dir), progress=False, plots=False,
               log=lambda m: None)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert "results.csv" in before
    with pytest.raises(SystemSpecError, match="refused its parameters when initialised"):
        run_system("paper-attitude-thrusters", str(out), stop_time=0.4, fmu_dir=str(fmu_dir), progress=False,
                   plots=False, sets=["plant.apogee_altitude=100"], log=lambda m: None)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    with pytest.raises(SystemSpecError):
        run_system("paper-attitude-thrusters", str(tmp_path / "new"), stop_time=0.4, fmu_dir=str(fmu_dir),
                   progress=False, plots=False, sets=["plant.apogee_altitude=100"], log=lambda m: None)
    assert not (tmp_path / "new").exists()
