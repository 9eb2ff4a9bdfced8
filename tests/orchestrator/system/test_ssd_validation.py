"""Systems as data, in process: reading/writing SSP (orchestrator.system.ssd), validating against the FMUs
(orchestrator.system.validation) and typing the values (orchestrator.system.parameters), with every problem
named and reported together."""

import os
import shutil
import tempfile
import zipfile
from pathlib import Path

import pytest

from fmus.build import build_all
from orchestrator.run import run_system
from orchestrator.scenarios import CONNECTIONS, SCENARIOS, ssd_path
from orchestrator.system import (Parameter, Setting, SystemSpecError, convert, parse_binding, read_system,
                                 replace_component, resolve_sources, write_ssd)
from orchestrator.system import validate as validate_system


def validate(spec, overrides=None):
    """The model descriptions :func:`orchestrator.system.validate` finds; ``overrides``:
    ``{component: {variable: text}}`` given as ``--set`` values."""
    sets = [Setting(c, v, t) for c, vals in (overrides or {}).items() for v, t in vals.items()]
    return validate_system(spec, sets).model_descriptions

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
OURS = ("RelativeMotionPlant", "SDREController", "ThrusterActuator")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """Every FMU of this project, built once for this module."""
    d = tmp_path_factory.mktemp("fmus")
    build_all(d)
    return d


@pytest.fixture(autouse=True)
def own_tempdir(tmp_path, monkeypatch):
    """Keep the folders read_system extracts .ssp archives into inside this test's tmp_path."""
    d = tmp_path / "systemp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


def problems_of(excinfo):
    return list(excinfo.value.problems)


def find(problems, *words):
    """The one problem line that contains every word (fails if none does)."""
    hits = [p for p in problems if all(w in p for w in words)]
    assert hits, f"no problem mentions {words}: {problems}"
    return hits[0]


def simple_system(path, fmus, conns=(), params=None, mults=(1, 1, 1), sources=None, step=0.1, stop_time=1.0):
    """plant/controller/actuator with absolute FMU sources; returns the written path."""
    params = params or {}
    sources = sources or {n: str(fmus / f"{f}.fmu") for n, f in zip(("plant", "controller", "actuator"), OURS)}
    comps = [(n, sources[n], params.get(n, {}), m) for n, m in zip(("plant", "controller", "actuator"), mults)]
    write_ssd(path, "simple", comps, list(conns), stop_time=stop_time, step=step)
    return path


# ----------------------------------------------------------------------------
# The shipped scenarios
# ----------------------------------------------------------------------------
EXPECTED = {  # name: (stop time, step, actuator FMU)
    "paper-position": (30000.0, 10.0, "ThrusterActuator"),
    "paper-attitude-thrusters": (150.0, 0.04, "ThrusterActuator"),
    "paper-attitude-hr0610": (150.0, 0.04, "ReactionWheelActuator"),
    "paper-attitude-hr12": (150.0, 0.04, "ReactionWheelActuator"),
    "docking-6dof": (600.0, 0.04, "ReactionWheelActuator"),
}


def test_the_five_scenarios_are_shipped():
    assert sorted(SCENARIOS) == sorted(EXPECTED)
    for name in EXPECTED:
        assert ssd_path(name).is_file()


@pytest.mark.parametrize("name", list(EXPECTED))
def test_shipped_scenario_reads_and_validates(name, fmus):
    stop, step, act = EXPECTED[name]
    spec = read_system(ssd_path(name))
    assert spec.name == name
    assert list(spec.components) == ["plant", "controller", "actuator"]
    assert spec.components["plant"].source_text == "resources/RelativeMotionPlant.fmu"
    assert spec.components["controller"].source_text == "resources/SDREController.fmu"
    assert spec.components["actuator"].source_text == f"resources/{act}.fmu"
    assert len(spec.connections) == len(CONNECTIONS) == 31
    got = [(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in spec.connections]
    assert got == list(CONNECTIONS)
    assert all((c.factor, c.offset) == (1.0, 0.0) for c in spec.connections)
    assert spec.start_time == 0.0
    assert spec.stop_time == stop
    assert spec.step == step
    assert spec.algorithm == "gauss-seidel"
    assert all(c.step_multiple == 1 for c in spec.components.values())
    # the sources are not beside the SSD: resolve_sources points them at the built FMUs
    resolve_sources(spec, fmus)
    for c in spec.components.values():
        assert Path(c.source).parent == Path(fmus)
    mds = validate(spec)
    assert sorted(mds) == ["actuator", "controller", "plant"]
    assert mds["plant"].modelName == "RelativeMotionPlant"
    assert mds["controller"].modelName == "SDREController"
    assert mds["actuator"].modelName == act
    assert all(md.fmiVersion == "2.0" and md.coSimulation is not None for md in mds.values())


def test_shipped_scenario_bindings():
    spec = read_system(ssd_path("paper-attitude-hr12"))
    cp = spec.components["controller"].parameters
    assert (cp["control_position"].type, cp["control_position"].value) == ("Boolean", "false")
    assert (cp["control_attitude"].type, cp["control_attitude"].value) == ("Boolean", "true")
    assert cp["wheels"].value == "true"
    assert float(cp["Q_q"].value) == 100.0 and float(cp["Q_w"].value) == 100.0
    assert float(cp["tau_max"].value) == pytest.approx(0.2)
    ap = spec.components["actuator"].parameters
    assert (ap["preset"].type, ap["preset"].value) == ("String", "HR12")
    assert spec.components["plant"].parameters == {}


# ----------------------------------------------------------------------------
# write_ssd round trip
# ----------------------------------------------------------------------------
def test_write_ssd_round_trip(tmp_path, fmus):
    comps = [
        ("plant", "resources/RelativeMotionPlant.fmu",
         {"chaser_mass": ("Real", 1500.0), "translation_model": ("Integer", 1), "w0[1]": ("Real", 0.02)}, 1),
        ("controller", "resources/SDREController.fmu",
         {"control_position": ("Boolean", False), "control_attitude": ("Boolean", True), "Q_q": ("Real", 100)}, 2),
        ("actuator", "resources/ReactionWheelActuator.fmu", {"preset": ("String", "HR12")}, 1),
    ]
    conns = [("controller", f"tau[{i}]", "actuator", f"tau_cmd[{i}]") for i in (1, 2, 3)] + \
            [("actuator", f"tau[{i}]", "plant", f"tau[{i}]") for i in (1, 2, 3)] + \
            [("plant", "q[1]", "controller", "q[1]")]
    kinds = {("controller", "tau[1]"): ("output", "Real"), ("actuator", "tau_cmd[1]"): ("input", "Real")}
    p = tmp_path / "rt.ssd"
    assert write_ssd(p, "round-trip", comps, conns, "a small system", 0.0, 12.0, 0.5, "jacobi", kinds) == p
    spec = read_system(p)
    assert spec.name == "round-trip"
    assert spec.description == "a small system"
    assert spec.file == str(p)
    assert list(spec.components) == ["plant", "controller", "actuator"]
    for name, src, params, mult in comps:
        c = spec.components[name]
        assert c.source_text == src
        assert c.source == str(tmp_path / src)
        assert c.step_multiple == mult
        assert sorted(c.parameters) == sorted(params)
        for pname, (typ, _val) in params.items():
            assert c.parameters[pname].type == typ
    pp = {n: par.value for n, par in spec.components["plant"].parameters.items()}
    assert float(pp["chaser_mass"]) == 1500.0 and pp["translation_model"] == "1" and float(pp["w0[1]"]) == 0.02
    cp = {n: par.value for n, par in spec.components["controller"].parameters.items()}
    assert cp["control_position"] == "false" and cp["control_attitude"] == "true" and float(cp["Q_q"]) == 100.0
    assert spec.components["actuator"].parameters["preset"].value == "HR12"
    got = [(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in spec.connections]
    assert got == conns
    assert (spec.start_time, spec.stop_time, spec.step, spec.algorithm) == (0.0, 12.0, 0.5, "jacobi")
    # and the written system is valid against the FMUs
    resolve_sources(spec, fmus)
    assert sorted(validate(spec)) == ["actuator", "controller", "plant"]


def test_write_ssd_of_a_shipped_scenario_reads_back_the_same(tmp_path):
    a = read_system(ssd_path("paper-attitude-hr0610"))
    comps = [(n, c.source_text, {k: (p.type, p.value) for k, p in c.parameters.items()}, c.step_multiple)
             for n, c in a.components.items()]
    conns = [(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in a.connections]
    write_ssd(tmp_path / "copy.ssd", a.name, comps, conns, a.description, a.start_time, a.stop_time, a.step,
              a.algorithm)
    b = read_system(tmp_path / "copy.ssd")
    assert (b.name, b.description, b.stop_time, b.step, b.algorithm) == \
        (a.name, a.description, a.stop_time, a.step, a.algorithm)
    assert [str(c) for c in b.connections] == [str(c) for c in a.connections]
    for n in a.components:
        assert b.components[n].source_text == a.components[n].source_text
        assert {k: (p.type, p.value) for k, p in b.components[n].parameters.items()} == \
            {k: (p.type, p.value if p.type != "Real" else repr(float(p.value)))
             for k, p in a.components[n].parameters.items()}


def test_write_ssd_rates(tmp_path, fmus):
    p = simple_system(tmp_path / "r.ssd", fmus, mults=(1, 5, 2))
    spec = read_system(p)
    assert [c.step_multiple for c in spec.components.values()] == [1, 5, 2]


# ----------------------------------------------------------------------------
# .ssv parameter files and .ssp archives
# ----------------------------------------------------------------------------
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="p">
  <ssv:Parameters>
    <ssv:Parameter name="chaser_mass"><ssv:Real value="{mass}" unit="{unit}"/></ssv:Parameter>
    <ssv:Parameter name="w0[1]"><ssv:Real value="0.02" unit="rad/s"/></ssv:Parameter>
    <ssv:Parameter name="translation_model"><ssv:Integer value="1"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def ssd_with_ssv_binding(scenario="paper-attitude-thrusters", ssv="params.ssv"):
    """The scenario's SSD with a ParameterBinding source=ssv on the plant."""
    text = ssd_path(scenario).read_text()
    marker = '      </ssd:Component>\n      <ssd:Component name="controller"'
    assert marker in text
    return text.replace(marker, f'        <ssd:ParameterBindings><ssd:ParameterBinding source="{ssv}"/>'
                                f'</ssd:ParameterBindings>\n' + marker, 1)


def copy_fmus(fmus, folder):
    folder.mkdir(parents=True, exist_ok=True)
    for n in OURS:
        shutil.copy(fmus / f"{n}.fmu", folder / f"{n}.fmu")


def test_ssv_beside_the_ssd_is_honoured(tmp_path, fmus):
    (tmp_path / "params.ssv").write_text(SSV.format(mass="1234.5", unit="kg"))
    (tmp_path / "sys.ssd").write_text(ssd_with_ssv_binding())
    spec = read_system(tmp_path / "sys.ssd")
    pp = spec.components["plant"].parameters
    assert sorted(pp) == ["chaser_mass", "translation_model", "w0[1]"]
    assert (pp["chaser_mass"].type, pp["chaser_mass"].value, pp["chaser_mass"].unit) == ("Real", "1234.5", "kg")
    assert (pp["translation_model"].type, pp["translation_model"].value) == ("Integer", "1")
    assert "params.ssv" in pp["chaser_mass"].origin
    # the inline bindings of the controller are still there
    assert spec.components["controller"].parameters["control_position"].value == "false"
    resolve_sources(spec, fmus)
    assert sorted(validate(spec)) == ["actuator", "controller", "plant"]


def make_ssp(path, fmus, ssd_text, ssv_text=None, with_fmus=True):
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("SystemStructure.ssd", ssd_text)
        if ssv_text is not None:
            z.writestr("params.ssv", ssv_text)
        if with_fmus:
            for n in OURS:
                z.write(fmus / f"{n}.fmu", f"resources/{n}.fmu")
    return path


def test_ssp_archive_reads_validates_and_honours_the_ssv(tmp_path, fmus, own_tempdir):
    ssp = make_ssp(tmp_path / "sys.ssp", fmus, ssd_with_ssv_binding(), SSV.format(mass="1234.5", unit="kg"))
    spec = read_system(ssp)
    assert spec.file == str(ssp)
    assert spec.extracted and Path(spec.extracted).is_dir()
    assert Path(spec.extracted).parent == own_tempdir
    for n, f in zip(("plant", "controller", "actuator"), OURS):
        c = spec.components[n]
        assert c.source_text == f"resources/{f}.fmu"
        assert Path(c.source) == Path(spec.extracted) / "resources" / f"{f}.fmu"
        assert Path(c.source).is_file()
    pp = spec.components["plant"].parameters
    assert pp["chaser_mass"].value == "1234.5" and pp["w0[1]"].value == "0.02"
    # the FMUs inside the archive are used as they are (no need for the build folder)
    mds = validate(spec)
    assert sorted(mds) == ["actuator", "controller", "plant"]


def test_ssp_binding_reaches_the_fmu(tmp_path, fmus):
    ssp = make_ssp(tmp_path / "sys.ssp", fmus, ssd_with_ssv_binding(), SSV.format(mass="1234.5", unit="kg"))
    out = run_system(str(ssp), tmp_path / "out", stop_time=0.2, fmu_dir=fmus, progress=False, plots=False,
                     log=lambda m: None)
    assert out.result.status == "completed"
    # w0[1] = 0.02 rad/s from params.ssv is the plant's initial angular velocity
    assert out.columns["plant.w[1]"][0] == 0.02
    assert out.columns["time"][-1] == pytest.approx(0.2, abs=1e-12)


def test_ssp_run_leaves_no_extracted_folder(tmp_path, fmus, own_tempdir):
    ssp = make_ssp(tmp_path / "sys.ssp", fmus, ssd_with_ssv_binding(), SSV.format(mass="1234.5", unit="kg"))
    out = run_system(str(ssp), tmp_path / "out", stop_time=0.12, fmu_dir=fmus, progress=False, plots=False,
                     log=lambda m: None)
    assert out.result.status == "completed"
    assert list(own_tempdir.iterdir()) == []


def test_ssv_problems_name_the_ssv_file_the_component_and_the_value(tmp_path, fmus):
    (tmp_path / "params.ssv").write_text(SSV.format(mass="INF", unit="g"))
    (tmp_path / "sys.ssd").write_text(ssd_with_ssv_binding())
    spec = read_system(tmp_path / "sys.ssd")
    resolve_sources(spec, fmus)
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    pr = problems_of(ei)
    assert len(pr) == 2, pr  # both problems of the one binding
    find(pr, "params.ssv", "'plant'", "parameter binding chaser_mass = 'INF'", "unit 'g'", "'kg'")
    find(pr, "params.ssv", "'plant'", "parameter binding chaser_mass = 'INF'", "not a finite number")


def test_ssv_unit_mismatch_alone(tmp_path, fmus):
    (tmp_path / "params.ssv").write_text(SSV.format(mass="1234.5", unit="g"))
    (tmp_path / "sys.ssd").write_text(ssd_with_ssv_binding())
    spec = read_system(tmp_path / "sys.ssd")
    resolve_sources(spec, fmus)
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    pr = problems_of(ei)
    assert len(pr) == 1, pr
    find(pr, "params.ssv", "'plant'", "chaser_mass = '1234.5'", "unit 'g' does not match the FMU's 'kg'")


def test_missing_ssv_file(tmp_path):
    (tmp_path / "sys.ssd").write_text(ssd_with_ssv_binding(ssv="nosuch.ssv"))
    with pytest.raises(SystemSpecError) as ei:
        read_system(tmp_path / "sys.ssd")
    find(problems_of(ei), str(tmp_path / "sys.ssd"), "nosuch.ssv", "cannot read")


def test_non_numeric_value_in_ssv(tmp_path):
    (tmp_path / "params.ssv").write_text(SSV.format(mass="abc", unit="kg"))
    (tmp_path / "sys.ssd").write_text(ssd_with_ssv_binding())
    with pytest.raises(SystemSpecError) as ei:
        read_system(tmp_path / "sys.ssd")
    find(problems_of(ei), "params.ssv", "not valid SSP 1.0", "'abc'")


# ----------------------------------------------------------------------------
# Bad files
# ----------------------------------------------------------------------------
def test_missing_file(tmp_path):
    p = tmp_path / "nosuch.ssd"
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    assert problems_of(ei) == [f"{p}: no such file"]


def test_ssp_that_is_not_a_zip(tmp_path):
    p = tmp_path / "sys.ssp"
    p.write_bytes(b"this is not a zip archive\n" * 10)
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    pr = problems_of(ei)
    assert len(pr) == 1
    find(pr, str(p), "not an SSP archive", "not a zip")


def test_ssp_without_system_structure(tmp_path, fmus):
    p = tmp_path / "sys.ssp"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("Other.ssd", ssd_path("paper-position").read_text())
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    find(problems_of(ei), str(p), "no SystemStructure.ssd")


def test_ssp_with_malformed_ssd(tmp_path, fmus):
    p = make_ssp(tmp_path / "sys.ssp", fmus, "<ssd:SystemStructureDescription>", with_fmus=False)
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    find(problems_of(ei), f"{p}!SystemStructure.ssd", "malformed XML")


def test_ssp_with_problems_leaves_no_extracted_folder(tmp_path, fmus, own_tempdir):
    p = make_ssp(tmp_path / "sys.ssp", fmus, "<not-closed>", with_fmus=True)
    with pytest.raises(SystemSpecError):
        read_system(p)
    assert list(own_tempdir.iterdir()) == []


def test_malformed_xml(tmp_path):
    p = tmp_path / "bad.ssd"
    p.write_text('<?xml version="1.0"?>\n<ssd:SystemStructureDescription xmlns:ssd="%s">\n  <ssd:System>\n'
                 % NS_SSD)
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    pr = problems_of(ei)
    assert len(pr) == 1
    find(pr, str(p), "malformed XML")


def test_wrong_namespace_is_not_ssp(tmp_path):
    p = tmp_path / "ns.ssd"
    p.write_text(ssd_path("paper-position").read_text().replace(NS_SSD, "http://example.com/not-ssp"))
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    find(problems_of(ei), str(p), "not valid SSP 1.0", "not-ssp")


def test_schema_violations_are_all_reported(tmp_path):
    text = ssd_path("paper-position").read_text()
    text = text.replace('<ssd:Component name="plant" type="application/x-fmu-sharedlibrary" ',
                        '<ssd:Component name="plant" type="application/x-fmu-sharedlibrary" bogus="1" ', 1)
    text = text.replace('<ssd:DefaultExperiment startTime="0.0" stopTime="30000.0"/>',
                        '<ssd:DefaultExperiment startTime="zero" stopTime="30000.0"/>', 1)
    p = tmp_path / "schema.ssd"
    p.write_text(text)
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    pr = problems_of(ei)
    assert all(x.startswith(f"{p}:") and "not valid SSP 1.0" in x for x in pr), pr
    find(pr, "bogus")
    find(pr, "startTime", "zero")


def test_duplicate_component(tmp_path, fmus):
    text = simple_system(tmp_path / "d.ssd", fmus).read_text()
    text = text.replace('name="actuator"', 'name="plant"', 1)
    (tmp_path / "d.ssd").write_text(text)
    with pytest.raises(SystemSpecError) as ei:
        read_system(tmp_path / "d.ssd")
    find(problems_of(ei), "component 'plant' is defined twice")


def test_linear_transformation_is_read(tmp_path):
    text = ssd_path("paper-position").read_text()
    old = '<ssd:Connection startElement="plant" startConnector="r[2]" endElement="controller" endConnector="r[2]"/>'
    assert old in text
    text = text.replace(old, old[:-2] + '><ssc:LinearTransformation factor="2.5" offset="-1"/></ssd:Connection>')
    (tmp_path / "lt.ssd").write_text(text)
    c = read_system(tmp_path / "lt.ssd").connections[1]
    assert str(c) == "plant.r[2] -> controller.r[2]"
    assert (c.factor, c.offset) == (2.5, -1.0)


def test_linear_transformation_factor_zero(tmp_path):
    text = ssd_path("paper-position").read_text()
    old = '<ssd:Connection startElement="plant" startConnector="r[1]" endElement="controller" endConnector="r[1]"/>'
    text = text.replace(old, old[:-2] + '><ssc:LinearTransformation factor="0" offset="5"/></ssd:Connection>')
    (tmp_path / "lt0.ssd").write_text(text)
    c = read_system(tmp_path / "lt0.ssd").connections[0]
    assert c.offset == 5.0
    assert c.factor == 0.0


# -- FMUs ----------------------------------------------------------------------
def test_component_whose_fmu_is_missing(tmp_path, fmus):
    p = simple_system(tmp_path / "m.ssd", fmus, sources={"plant": "resources/Missing.fmu",
                                                           "controller": str(fmus / "SDREController.fmu"),
                                                           "actuator": str(fmus / "ThrusterActuator.fmu")})
    spec = read_system(p)
    resolve_sources(spec, fmus)  # not one of ours: stays missing
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    pr = problems_of(ei)
    assert len(pr) == 1
    find(pr, str(p), "component 'plant'", "resources/Missing.fmu", "not found", str(tmp_path / "resources"))


def test_missing_fmus_without_the_build_folder_are_all_reported():
    spec = read_system(ssd_path("paper-position"))  # resources/*.fmu are not beside the shipped SSDs
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    pr = problems_of(ei)
    assert len(pr) == 3
    for comp, fmu in zip(("plant", "controller", "actuator"), OURS):
        find(pr, f"component '{comp}'", f"resources/{fmu}.fmu", "not found")


def corrupt_fmus(folder, fmus):
    """plant: random bytes; controller: truncated zip; actuator: a zip with a broken modelDescription.xml."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "Plant.fmu").write_bytes(os.urandom(4096))
    data = (fmus / "SDREController.fmu").read_bytes()
    (folder / "Controller.fmu").write_bytes(data[: len(data) // 2])
    with zipfile.ZipFile(folder / "Actuator.fmu", "w") as z:
        z.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'")
    return {"plant": "resources/Plant.fmu", "controller": "resources/Controller.fmu",
            "actuator": "resources/Actuator.fmu"}


def test_corrupted_fmus_are_all_reported(tmp_path, fmus):
    sources = corrupt_fmus(tmp_path / "resources", fmus)
    p = simple_system(tmp_path / "c.ssd", fmus, sources=sources)
    spec = read_system(p)
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    pr = problems_of(ei)
    assert len(pr) == 3, pr
    find(pr, str(p), "component 'plant'", "Plant.fmu", "not an FMU", "not a zip")
    find(pr, str(p), "component 'controller'", "Controller.fmu", "not an FMU", "not a zip")
    find(pr, str(p), "component 'actuator'", "Actuator.fmu", "cannot read its modelDescription.xml")


def test_fmu_that_is_a_zip_without_model_description(tmp_path, fmus):
    (tmp_path / "resources").mkdir()
    with zipfile.ZipFile(tmp_path / "resources" / "Empty.fmu", "w") as z:
        z.writestr("readme.txt", "no model description here")
    p = simple_system(tmp_path / "e.ssd", fmus, sources={"plant": str(fmus / "RelativeMotionPlant.fmu"),
                                                           "controller": str(fmus / "SDREController.fmu"),
                                                           "actuator": "resources/Empty.fmu"})
    with pytest.raises(SystemSpecError) as ei:
        validate(read_system(p))
    find(problems_of(ei), "component 'actuator'", "Empty.fmu", "modelDescription.xml")


# -- connections -----------------------------------------------------------------
BAD_CONNECTIONS = {
    "unknown component": (("nosuch", "r[1]", "controller", "r[1]"), ["nosuch.r[1] -> controller.r[1]",
                                                                     "no component 'nosuch'"]),
    "unknown variable": (("plant", "nosuchvar", "controller", "r[1]"), ["plant.nosuchvar -> controller.r[1]",
                                                                       "component 'plant'",
                                                                       "no variable 'nosuchvar'"]),
    "unknown end variable": (("plant", "r[1]", "controller", "x[9]"), ["component 'controller'",
                                                                      "no variable 'x[9]'"]),
    "output to output": (("actuator", "tau[1]", "controller", "tau[1]"), ["actuator.tau[1] -> controller.tau[1]",
                                                                         "the end controller.tau[1]",
                                                                         "is an output, not an input"]),
    "input as a start": (("plant", "tau[1]", "actuator", "tau_cmd[2]"), ["the start plant.tau[1]",
                                                                        "is an input, not an output"]),
    "type mismatch": (("controller", "riccati_ok", "actuator", "tau_cmd[1]"),
                      ["controller.riccati_ok -> actuator.tau_cmd[1]", "type mismatch", "Boolean -> Real"]),
    "unit mismatch": (("plant", "range", "controller", "omega_T"),
                      ["plant.range -> controller.omega_T", "unit mismatch", "m -> rad/s"]),
}


@pytest.mark.parametrize("case", list(BAD_CONNECTIONS))
def test_bad_connection(tmp_path, fmus, case):
    conn, words = BAD_CONNECTIONS[case]
    p = simple_system(tmp_path / "c.ssd", fmus, conns=[conn])
    spec = read_system(p)
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    pr = problems_of(ei)
    assert len(pr) == 1, pr
    find(pr, str(p), "connection", *words)


def test_input_fed_twice(tmp_path, fmus):
    p = simple_system(tmp_path / "c.ssd", fmus, conns=[("plant", "r[1]", "controller", "r[1]"),
                                                       ("plant", "r[2]", "controller", "r[1]")])
    with pytest.raises(SystemSpecError) as ei:
        validate(read_system(p))
    pr = problems_of(ei)
    assert len(pr) == 1, pr
    find(pr, str(p), "plant.r[2] -> controller.r[1]", "input controller.r[1] is already fed by plant.r[1]")


def test_all_connection_problems_are_reported_together(tmp_path, fmus):
    conns = [c for c, _ in BAD_CONNECTIONS.values()] + [("plant", "r[2]", "controller", "r[2]"),
                                                        ("plant", "r[3]", "controller", "r[2]"),
                                                        ("plant", "q[1]", "controller", "q[1]")]  # one good
    p = simple_system(tmp_path / "c.ssd", fmus, conns=conns)
    with pytest.raises(SystemSpecError) as ei:
        validate(read_system(p))
    pr = problems_of(ei)
    for _conn, words in BAD_CONNECTIONS.values():
        find(pr, *words)
    find(pr, "input controller.r[2] is already fed by plant.r[2]")
    assert not [x for x in pr if "q[1]" in x]
    assert len(pr) == len(BAD_CONNECTIONS) + 1, pr


def test_unit_mismatch_is_accepted_with_a_linear_transformation(tmp_path, fmus):
    p = simple_system(tmp_path / "c.ssd", fmus, conns=[("plant", "range", "controller", "omega_T")])
    text = p.read_text()
    old = 'startConnector="range" endElement="controller" endConnector="omega_T"/>'
    assert old in text
    p.write_text(text.replace(old, old[:-2] + '><ssc:LinearTransformation factor="1e-6"/></ssd:Connection>'))
    spec = read_system(p)
    assert spec.connections[0].factor == 1e-6
    assert sorted(validate(spec)) == ["actuator", "controller", "plant"]


# -- parameter bindings ------------------------------------------------------------
BAD_BINDINGS = {
    "an input": (("plant", "F[1]", ("Real", 1.0)), ["component 'plant'", "F[1]", "not a parameter",
                                                     "causality input"]),
    "an output": (("plant", "range", ("Real", 2.0)), ["component 'plant'", "range", "not a parameter",
                                                       "causality output"]),
    "unknown variable": (("controller", "nosuch", ("Real", 1.0)), ["component 'controller'", "nosuch",
                                                                    "has no variable 'nosuch'"]),
    "wrong type": (("controller", "riccati_method", ("Real", 1.0)), ["component 'controller'", "riccati_method",
                                                                      "type Real", "Integer"]),
    "Boolean as Real": (("controller", "control_position", ("Real", 0.0)), ["control_position", "type Real",
                                                                             "Boolean"]),
}


@pytest.mark.parametrize("case", list(BAD_BINDINGS))
def test_bad_binding(tmp_path, fmus, case):
    (comp, var, val), words = BAD_BINDINGS[case]
    p = simple_system(tmp_path / "b.ssd", fmus, params={comp: {var: val}})
    with pytest.raises(SystemSpecError) as ei:
        validate(read_system(p))
    pr = problems_of(ei)
    assert len(pr) == 1, pr
    find(pr, str(p), "parameter binding", *words)


def test_all_binding_problems_are_reported_together(tmp_path, fmus):
    params = {}
    for (comp, var, val), _ in BAD_BINDINGS.values():
        params.setdefault(comp, {})[var] = val
    params["plant"]["chaser_mass"] = ("Real", 900.0)  # a good one
    p = simple_system(tmp_path / "b.ssd", fmus, params=params)
    with pytest.raises(SystemSpecError) as ei:
        validate(read_system(p))
    pr = problems_of(ei)
    assert len(pr) == len(BAD_BINDINGS), pr
    for _b, words in BAD_BINDINGS.values():
        find(pr, *words)
    assert not [x for x in pr if "chaser_mass" in x]


def test_non_numeric_real_binding_in_the_ssd(tmp_path, fmus):
    p = simple_system(tmp_path / "b.ssd", fmus, params={"plant": {"chaser_mass": ("Real", 900.0)}})
    p.write_text(p.read_text().replace('value="900.0"', 'value="heavy"'))
    spec = read_system(p)  # inline ParameterValues are not typed by the SSD schema
    assert spec.components["plant"].parameters["chaser_mass"].value == "heavy"
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    pr = problems_of(ei)
    assert pr == [f"{p}: component 'plant': parameter binding chaser_mass = 'heavy': 'heavy' is not a number "
                  "(Real expected)"]


@pytest.mark.parametrize("typ,var,text,words", [
    ("Real", ("plant", "chaser_mass"), "heavy", ["'heavy' is not a number (Real expected)"]),
    ("Real", ("plant", "chaser_mass"), "nan", ["'nan' is not a finite number"]),
    ("Integer", ("plant", "translation_model"), "1.5", ["'1.5' is not an integer"]),
    ("Boolean", ("controller", "wheels"), "maybe", ["'maybe' is not a Boolean"]),
])
def test_bad_binding_values(tmp_path, fmus, typ, var, text, words):
    p = simple_system(tmp_path / "b.ssd", fmus)
    spec = read_system(p)
    comp, name = var
    spec.components[comp].parameters[name] = Parameter(typ, text)
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    pr = problems_of(ei)
    assert len(pr) == 1, pr
    find(pr, str(p), f"component '{comp}'", f"parameter binding {name} = {text!r}", *words)


# -- --set overrides ---------------------------------------------------------------
BAD_SETS = {
    "unknown component": ({"nosuch": {"x": "1"}}, ["--set", "no component 'nosuch'", "plant, controller, actuator"]),
    "unknown variable": ({"plant": {"nosuch": "1"}}, ["--set plant.nosuch=1", "component 'plant'",
                                                      "no variable 'nosuch'"]),
    "an output": ({"plant": {"range": "3"}}, ["--set plant.range=3", "'range' is an output",
                                              "only parameters and inputs"]),
    "non-numeric Real": ({"plant": {"chaser_mass": "abc"}}, ["--set plant.chaser_mass=abc", "'abc'",
                                                             "not a number"]),
    "non-integer": ({"controller": {"riccati_method": "1.5"}}, ["--set controller.riccati_method=1.5",
                                                                 "not an integer"]),
    "non-Boolean": ({"controller": {"wheels": "maybe"}}, ["--set controller.wheels=maybe", "not a Boolean"]),
}


@pytest.fixture(scope="module")
def thrusters(fmus):
    def make():
        spec = read_system(ssd_path("paper-attitude-thrusters"))
        resolve_sources(spec, fmus)
        return spec

    return make


@pytest.mark.parametrize("case", list(BAD_SETS))
def test_bad_override(thrusters, case):
    overrides, words = BAD_SETS[case]
    with pytest.raises(SystemSpecError) as ei:
        validate(thrusters(), overrides)
    pr = problems_of(ei)
    assert len(pr) == 1, pr
    find(pr, *words)


def test_all_override_problems_are_reported_together(thrusters):
    overrides = {}
    for o, _ in BAD_SETS.values():
        for c, vals in o.items():
            overrides.setdefault(c, {}).update(vals)
    overrides["plant"]["w0[1]"] = "0.01"   # good: a parameter
    overrides["plant"]["F_dist[1]"] = "2"  # good: an input
    with pytest.raises(SystemSpecError) as ei:
        validate(thrusters(), overrides)
    pr = problems_of(ei)
    assert len(pr) == len(BAD_SETS), pr
    for _o, words in BAD_SETS.values():
        find(pr, *words)


def test_good_overrides(thrusters):
    mds = validate(thrusters(), {"plant": {"w0[1]": "0.01", "F_dist[2]": "-3", "translation_model": "1"},
                                 "controller": {"wheels": "TRUE", "riccati_method": "2.0"}})
    assert sorted(mds) == ["actuator", "controller", "plant"]


# -- master annotation ---------------------------------------------------------------
@pytest.mark.parametrize("mult", [0, -2, "x", "1.5"])
def test_bad_rate_multiple(tmp_path, fmus, mult):
    p = simple_system(tmp_path / "r.ssd", fmus, mults=(1, mult, 1))
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    pr = problems_of(ei)
    assert pr == [f"{p}: master rate of 'controller': multiple = {str(mult)!r} is not an integer >= 1"]


def test_all_master_annotation_problems_are_reported_together(tmp_path, fmus):
    p = simple_system(tmp_path / "r.ssd", fmus, mults=(0, "x", 3))
    text = p.read_text()
    assert 'step="0.1"' in text
    text = text.replace('step="0.1"', 'step="fast"')
    text = text.replace('<rdv:Rate component="actuator" multiple="3"/>',
                        '<rdv:Rate component="nosuch" multiple="3"/>')
    p.write_text(text)
    with pytest.raises(SystemSpecError) as ei:
        read_system(p)
    pr = problems_of(ei)
    assert len(pr) == 4, pr
    find(pr, str(p), "master step", "'fast'", "not a number")
    find(pr, str(p), "'plant'", "multiple = '0'", "not an integer >= 1")
    find(pr, str(p), "'controller'", "multiple = 'x'", "not an integer >= 1")
    find(pr, str(p), "master rate for unknown component 'nosuch'")


def test_other_annotations_are_ignored(tmp_path, fmus):
    p = simple_system(tmp_path / "a.ssd", fmus, mults=(1, 2, 1))
    text = p.read_text().replace('<ssc:Annotation type="org.rendezvous-fmu.master">',
                                 '<ssc:Annotation type="com.example.other"><x step="bad"/></ssc:Annotation>'
                                 '<ssc:Annotation type="org.rendezvous-fmu.master">')
    p.write_text(text)
    spec = read_system(p)
    assert spec.step == 0.1 and spec.components["controller"].step_multiple == 2


# ----------------------------------------------------------------------------
# replace_component
# ----------------------------------------------------------------------------
def test_replace_controller_by_lqr(thrusters, fmus):
    spec = thrusters()
    spec.components["controller"].parameters["riccati_method"] = Parameter("Integer", "2")
    spec.components["controller"].parameters["Q_q"] = Parameter("Real", "500")
    spec.components["controller"].step_multiple = 2
    validate(spec)  # valid with the SDRE controller
    conns = [str(c) for c in spec.connections]
    warnings = []
    lqr = fmus / "LQRController.fmu"
    assert replace_component(spec, "controller", lqr, warnings.append) == []
    c = spec.components["controller"]
    assert c.source == str(lqr)
    assert c.step_multiple == 2
    assert sorted(c.parameters) == ["Q_q", "control_attitude", "control_position"]
    assert c.parameters["Q_q"].value == "500"
    assert c.parameters["control_position"].value == "false"
    assert [str(x) for x in spec.connections] == conns
    assert len(warnings) == 1, warnings
    assert "--replace controller" in warnings[0] and "riccati_method" in warnings[0] and "dropped" in warnings[0]
    # the other components are untouched
    assert spec.components["plant"].source == str(fmus / "RelativeMotionPlant.fmu")
    mds = validate(spec)
    assert mds["controller"].modelName == "LQRController"


def test_replace_without_dropped_bindings_does_not_warn(thrusters, fmus):
    spec = thrusters()
    warnings = []
    assert replace_component(spec, "actuator", fmus / "ReactionWheelActuator.fmu", warnings.append) == []
    assert warnings == []
    assert validate(spec)["actuator"].modelName == "ReactionWheelActuator"


def test_replace_drops_bindings_that_are_not_parameters_in_the_new_fmu(thrusters, fmus):
    spec = thrusters()
    spec.components["actuator"].parameters["tau_max"] = Parameter("Real", "1.0")
    warnings = []
    # the plant FMU has no tau_max at all
    replace_component(spec, "actuator", fmus / "RelativeMotionPlant.fmu", warnings.append)
    assert spec.components["actuator"].parameters == {}
    assert len(warnings) == 1 and "tau_max" in warnings[0]


def test_replace_by_an_fmu_lacking_a_connected_input_leaves_it_unconnected(thrusters, fmus):
    spec = thrusters()
    notes = []
    n = len(spec.connections)
    pr = replace_component(spec, "actuator", fmus / "RelativeMotionPlant.fmu", lambda m: None, note=notes.append)
    # the plant has tau[i] and h_w[i] (as inputs), but no input tau_cmd[i]: the three connections into it go
    assert pr == [] and len(spec.connections) == n - 3
    assert not [c for c in spec.connections if c.end_element == "actuator"]
    assert notes == ["actuator is now RelativeMotionPlant.fmu; its output tau[1..3] drives plant.tau[1..3], its output "
                     "h_w[1..3] drives plant.h_w[1..3], its output h_w[1..3] drives controller.h_w[1..3]; it has no "
                     "input tau_cmd[1..3]: those connections are left out"]
    # and validation then finds the ports with the wrong causality
    with pytest.raises(SystemSpecError) as ei:
        validate(spec)
    find(problems_of(ei), "the start actuator.tau[1]", "is an input, not an output")


def test_replace_by_an_fmu_lacking_a_connected_output_is_refused(thrusters, fmus):
    """An output the system connects is required: the input it feeds would silently keep its start value."""
    spec = thrusters()
    pr = replace_component(spec, "plant", fmus / "ThrusterActuator.fmu", lambda m: None)
    find(pr, "--replace plant=", "no output 'r[1]'", "plant.r[1] -> controller.r[1]", "would keep its start value")
    assert len([p for p in pr if "no output" in p]) == len([c for c in spec.connections if c.start_element == "plant"])


def test_a_replacement_that_closes_a_loop_the_shipped_component_had_off_says_so(thrusters, tmp_path):
    """A PD controller (its model description, and a stand-in binary: nothing is run) in the attitude-only
    scenario: its F drives plant.F, where the SDRE controller's position loop was off (control_position = false,
    a binding it does not take); the inputs it lacks are left unconnected, without dummy inputs."""
    import zipfile

    vs, vr = [], 0
    for name, causality in [(f"{x}[{i}]", "input") for x in "rv" for i in (1, 2, 3)] + \
            [(f"{x}[{i}]", "output") for x in ("F", "tau") for i in (1, 2, 3)] + [("Kp", "parameter")]:
        vr += 1
        extra = ' variability="fixed" initial="exact"><Real start="1.0"/>' if causality == "parameter" else \
            (' variability="continuous"><Real start="0.0"/>' if causality == "input" else ' variability="continuous"><Real/>')
        vs.append(f'<ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}"{extra}</ScalarVariable>')
    outs = "".join(f'<Unknown index="{i}"/>' for i in range(7, 13))
    md = ('<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="2.0" modelName="PDController" '
          'guid="{11111111-2222-3333-4444-555555555555}"><CoSimulation modelIdentifier="PDController"/>'
          f"<ModelVariables>{''.join(vs)}</ModelVariables><ModelStructure><Outputs>{outs}</Outputs>"
          "</ModelStructure></fmiModelDescription>")
    fmu = tmp_path / "PDController.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", md)
        z.writestr("binaries/linux64/PDController.so", b"")
        z.writestr("binaries/win64/PDController.dll", b"")
    spec = thrusters()
    warnings, notes = [], []
    assert replace_component(spec, "controller", fmu, warnings.append, note=notes.append) == []
    assert notes == []
    assert warnings[-1].startswith("controller is now PDController.fmu; its output F[1..3] drives plant.F[1..3], its "
                                   "output tau[1..3] drives actuator.tau_cmd[1..3]; it has no input q[1..4], "
                                   "w[1..3], r_T, omega_T, omegadot_T, h_w[1..3]: those connections are left out")
    assert warnings[-1].endswith("(the shipped controller's position loop was off in this scenario: "
                                 "control_position = false, which the new FMU does not take)")
    validate(spec)  # valid as it is: no dummy input needed


def test_replace_unknown_component(thrusters, fmus):
    spec = thrusters()
    pr = replace_component(spec, "nosuch", fmus / "LQRController.fmu", lambda m: None)
    assert len(pr) == 1
    find(pr, "--replace nosuch=", "no component 'nosuch'", "plant, controller, actuator")
    assert "nosuch" not in spec.components


@pytest.mark.parametrize("kind", ["missing", "random"])
def test_replace_by_an_unreadable_fmu(thrusters, tmp_path, kind):
    spec = thrusters()
    f = tmp_path / "Broken.fmu"
    if kind == "random":
        f.write_bytes(os.urandom(1000))
    before = spec.components["controller"].source
    pr = replace_component(spec, "controller", f, lambda m: None)
    assert len(pr) == 1
    find(pr, "--replace controller=", str(f), "not found" if kind == "missing" else "not an FMU (not a zip file)")
    assert spec.components["controller"].source == before


# ----------------------------------------------------------------------------
# parse_binding and convert
# ----------------------------------------------------------------------------
@pytest.mark.parametrize("text,expected", [
    ("plant.w0[1]=0.01", ("plant", "w0[1]", "0.01")),
    ("controller.Q_q = 100 ", ("controller", "Q_q", "100")),
    (" plant . chaser_mass=1e3", ("plant", "chaser_mass", "1e3")),
    ("plant.I_C[1,2]=0.5", ("plant", "I_C[1,2]", "0.5")),
    ("a.b.c=1", ("a", "b.c", "1")),
    ("actuator.preset=x=y", ("actuator", "preset", "x=y")),
    ("controller.wheels=true", ("controller", "wheels", "true")),
    ("chaser_mass=1100", ("", "chaser_mass", "1100")),  # no component: a system parameter
    ("chaser_inertia[1,1]=600", ("", "chaser_inertia[1,1]", "600")),
])
def test_parse_binding_good(text, expected):
    assert parse_binding(text) == Setting(*expected)


@pytest.mark.parametrize("text", ["noequals", "=1", " =1", ".x=1", "plant.=1", "plant.x=", "plant.x=   ",
                                  "plant.chaser_mass"])
def test_parse_binding_malformed(text):
    with pytest.raises(ValueError) as ei:
        parse_binding(text)
    msg = str(ei.value)
    assert msg.startswith(f"--set {text!r}:")
    assert "COMPONENT.VARIABLE=VALUE" in msg


class _Var:
    def __init__(self, type):
        self.type = type


@pytest.mark.parametrize("typ,text,value", [
    ("Real", "1e3", 1000.0), ("Real", " -2.5 ", -2.5), ("Integer", "2", 2), ("Integer", "2.0", 2),
    ("Enumeration", "3", 3), ("Boolean", "TRUE", True), ("Boolean", "0", False), ("Boolean", "false", False),
    ("String", " HR12 ", "HR12"),
])
def test_convert_good(typ, text, value):
    v = convert(_Var(typ), text, "here")
    assert v == value and type(v) is type(value)


@pytest.mark.parametrize("typ,text,words", [
    ("Real", "abc", "not a number"), ("Real", "inf", "not a finite number"), ("Real", "nan", "not a finite"),
    ("Integer", "1.5", "not an integer"), ("Integer", "two", "not an integer"), ("Boolean", "yes", "not a Boolean"),
])
def test_convert_bad(typ, text, words):
    with pytest.raises(ValueError) as ei:
        convert(_Var(typ), text, "WHERE")
    msg = str(ei.value)
    assert msg.startswith("WHERE: ") and repr(text) in msg and words in msg


@pytest.mark.parametrize("name", list(EXPECTED))
def test_shipped_ssd_is_the_generated_one(name, tmp_path):
    """The committed SSD is what ``tools.scenario_ssds.write`` makes of the one definition of the case."""
    from tools.scenario_ssds import write

    assert write(name, tmp_path).read_bytes() == ssd_path(name).read_bytes(), \
        f"{ssd_path(name)} is stale: run .venv/bin/python -m tools.generate"


def test_fmu_settings_follow_the_monolithic_definition():
    from models.closedloop import scenarios
    from orchestrator.scenarios import fmu_settings

    sc = scenarios()["paper-attitude-hr12"].with_(tau_max=0.1)
    s = fmu_settings(sc)
    assert s["controller"][1]["tau_max"] == ("Real", 0.1)
    assert s["controller"][1]["Q_q"] == ("Real", 100.0) and "Q_r" not in s["controller"][1]
    assert s["actuator"] == ("ReactionWheelActuator", {"preset": ("String", "HR12")})


def test_fmu_settings_refuse_what_the_fmus_cannot_express():
    import numpy as np
    from models.closedloop import scenarios
    from orchestrator.scenarios import fmu_settings

    with pytest.raises(ValueError, match="Q_r.*not diagonal with one value per block"):
        fmu_settings(scenarios()["docking-6dof"].with_(Q_pos=np.diag([1.0, 2.0, 1.0, 10, 10, 10])))
    with pytest.raises(ValueError, match="F_max = 3.0 has no FMU parameter"):
        fmu_settings(scenarios()["docking-6dof"].with_(F_max=3.0))
