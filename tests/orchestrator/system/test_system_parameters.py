"""System-level SSP parameters: read, validated, given to every connected variable, warned about when a
``--set`` makes the partners differ, packed so that other tools see the same values (issue 17 item 1)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from lxml import etree

from models import paper
from models.sdre import SDREPositionController
from models import constants
from orchestrator.system import load_system, pack
from orchestrator.system.spec import SystemSpecError
from orchestrator.system.ssd import NS, read_system, write_ssd

NOMINAL_MASS = paper.CHASER_MASS


def _load(system, sets=(), fmu_dir=None, **kw):
    logged = []
    loaded = load_system(system, sets, fmu_dir=str(fmu_dir), log=logged.append, **kw)
    return loaded, [m for m in logged if m.startswith("warning:")]


def test_the_scenarios_connect_mass_inertia_and_mu_to_plant_and_controller(fmu_dir):
    for name in ("paper-position", "paper-attitude-thrusters", "paper-attitude-hr0610", "paper-attitude-hr12",
                 "docking-6dof"):
        spec = read_system(f"orchestrator/scenarios/{name}.ssd")
        targets = {}
        for pc in spec.parameter_connections:
            targets.setdefault(pc.parameter, set()).add((pc.component, pc.variable))
        assert targets["chaser_mass"] == {("plant", "chaser_mass"), ("controller", "mass")}
        for i in (1, 2, 3):
            for j in (1, 2, 3):
                assert targets[f"chaser_inertia[{i},{j}]"] == {("plant", f"I_C[{i},{j}]"),
                                                               ("controller", f"I_C[{i},{j}]")}
        assert targets["mu"] == {("plant", "mu"), ("controller", "mu")}
        assert spec.parameters["chaser_mass"].unit == "kg" and float(spec.parameters["chaser_mass"].value) == 1000.0


def test_set_of_a_system_parameter_changes_every_partner_without_a_warning(fmu_dir):
    system, warnings = _load("paper-position", ["chaser_mass=1100", "chaser_inertia=[[600,0,0],[0,500,0],[0,0,400]]"],
                             fmu_dir)
    with system:
        assert system.value("plant", "chaser_mass") == system.value("controller", "mass") == 1100.0
        for comp in ("plant", "controller"):
            assert [system.value(comp, f"I_C[{i},{i}]") for i in (1, 2, 3)] == [600.0, 500.0, 400.0]
            assert system.value(comp, "I_C[1,2]") == 0.0
        assert system.system_values["chaser_mass"].value == 1100.0
        assert system.values["controller"]["mass"].origin == "--set"
    assert warnings == []


def test_set_of_one_copy_warns_naming_both_and_the_fix(fmu_dir):
    system, warnings = _load("paper-position", ["plant.chaser_mass=1100"], fmu_dir)
    with system:
        assert system.value("plant", "chaser_mass") == 1100.0
        assert system.value("controller", "mass") == 1000.0
    assert len(warnings) == 1
    w = warnings[0]
    for part in ("plant.chaser_mass = 1100.0", "controller.mass = 1000.0", "system parameter chaser_mass",
                 "--set chaser_mass=VALUE", "--allow-mismatch"):
        assert part in w, (part, w)
    # a matrix's elements in one warning
    system, warnings = _load("paper-attitude-thrusters", ["plant.I_C=[[600,0,0],[0,600,0],[0,0,600]]"], fmu_dir)
    system.close()
    assert len(warnings) == 1 and "I_C[1,1]" in warnings[0] and "2 more of the elements of chaser_inertia" in warnings[0]


def test_allow_mismatch_silences_the_warning_not_the_value(fmu_dir):
    system, warnings = _load("paper-position", ["plant.chaser_mass=1100"], fmu_dir, allow_mismatch=True)
    with system:
        assert (system.value("plant", "chaser_mass"), system.value("controller", "mass")) == (1100.0, 1000.0)
    assert warnings == []
    # the same value on both copies is no mismatch
    system, warnings = _load("paper-position", ["plant.chaser_mass=1100", "controller.mass=1100"], fmu_dir)
    system.close()
    assert warnings == []


def _system(path, fmu_dir, plant_binding=None, system_value="950", connections="standard", factor=None):
    """paper-position's plant and controller with a system parameter ``m``: the precedence test's system."""
    res = path.parent / "resources"
    res.mkdir(exist_ok=True)
    for n in ("RelativeMotionPlant", "SDREController", "ThrusterActuator"):
        shutil.copy(fmu_dir / f"{n}.fmu", res / f"{n}.fmu")
    from orchestrator.scenarios import CONNECTIONS, SCENARIOS, fmu_settings

    controller = fmu_settings(SCENARIOS["paper-position"])["controller"][1]
    plant = {} if plant_binding is None else {"chaser_mass": ("Real", plant_binding)}
    comps = [("plant", "resources/RelativeMotionPlant.fmu", plant, 1),
             ("controller", "resources/SDREController.fmu", dict(controller, mass=("Real", 990.0)), 1),
             ("actuator", "resources/ThrusterActuator.fmu", {}, 1)]
    pc = [("m", "plant", "chaser_mass"), ("m", "controller", "mass")]
    if factor is not None:
        pc[1] = ("m", "controller", "mass", factor, 0.0)
    write_ssd(path, "precedence", comps, CONNECTIONS, "", 0.0, 100.0, 10.0, "gauss-seidel",
              parameters=[("m", "Real", system_value, "kg", "mass")], parameter_connections=pc,
              parameter_connections_in="connections" if connections == "standard" else "annotation")
    return path


def test_precedence_binding_then_system_parameter_then_set_name_then_set_component(fmu_dir, tmp_path):
    ssd = _system(tmp_path / "p.ssd", fmu_dir, plant_binding=900.0)

    def masses(*sets):
        system, _ = _load(str(ssd), sets, fmu_dir, allow_mismatch=True)
        with system:
            return system.value("plant", "chaser_mass"), system.value("controller", "mass")

    assert masses() == (950.0, 950.0)  # the system parameter beats both components' own bindings
    assert masses("m=1000") == (1000.0, 1000.0)
    assert masses("m=1000", "plant.chaser_mass=1050") == (1050.0, 1000.0)
    assert masses("plant.chaser_mass=1050", "m=1000") == (1050.0, 1000.0)  # not the order given: the level
    # no value on the system parameter: each keeps its own binding, and the difference is a warning
    (tmp_path / "q").mkdir()
    ssd2 = _system(tmp_path / "q" / "p.ssd", fmu_dir, plant_binding=900.0, system_value=None)
    system, warnings = _load(str(ssd2), (), fmu_dir)
    with system:
        assert (system.value("plant", "chaser_mass"), system.value("controller", "mass")) == (900.0, 990.0)
    assert len(warnings) == 1 and "has no value: each keeps its own" in warnings[0]


def test_a_linear_transformation_on_a_parameter_connection(fmu_dir, tmp_path):
    ssd = _system(tmp_path / "p.ssd", fmu_dir, factor=2.0)
    system, warnings = _load(str(ssd), (), fmu_dir)
    with system:
        assert (system.value("plant", "chaser_mass"), system.value("controller", "mass")) == (950.0, 1900.0)
    assert warnings == []  # the partners agree, as values of the system parameter
    # the annotation form (pack's) reads back the same
    (tmp_path / "a").mkdir()
    ssd = _system(tmp_path / "a" / "p.ssd", fmu_dir, factor=2.0, connections="annotation")
    system, _ = _load(str(ssd), ["m=500"], fmu_dir)
    with system:
        assert (system.value("plant", "chaser_mass"), system.value("controller", "mass")) == (500.0, 1000.0)


def _ssd_text(tmp_path, fmu_dir, system_xml="", connections_xml="", name="bad.ssd"):
    """paper-position's SSD with extra system connectors/bindings and connections spliced in."""
    ssd = _system(tmp_path / name, fmu_dir)
    text = ssd.read_text()
    text = text.replace("</ssd:Connectors>\n    <ssd:ParameterBindings>", f"{system_xml}</ssd:Connectors>\n    "
                        "<ssd:ParameterBindings>", 1)
    text = text.replace("<ssd:Connections>", "<ssd:Connections>" + connections_xml, 1)
    ssd.write_text(text)
    return ssd


def test_bad_system_parameters_are_all_reported_together(fmu_dir, tmp_path):
    ssd = _ssd_text(
        tmp_path, fmu_dir,
        system_xml='<ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>'
                   '<ssd:Connector name="flag" kind="parameter"><ssc:Boolean/></ssd:Connector>'
                   '<ssd:Connector name="k" kind="parameter"><ssc:Real unit="N"/></ssd:Connector>',
        connections_xml='<ssd:Connection startConnector="u" endElement="plant" endConnector="F[1]"/>'
                        '<ssd:Connection startConnector="flag" endElement="plant" endConnector="chaser_mass"/>'
                        '<ssd:Connection startConnector="k" endElement="plant" endConnector="r[1]"/>'
                        '<ssd:Connection startConnector="k" endElement="ghost" endConnector="x"/>'
                        '<ssd:Connection startConnector="k" endElement="plant" endConnector="nosuch"/>'
                        '<ssd:Connection startConnector="m" endElement="plant" endConnector="mu"/>')
    with pytest.raises(SystemSpecError) as e:
        load_system(str(ssd), fmu_dir=str(fmu_dir), log=lambda m: None)
    text = "\n".join(e.value.problems)
    for part in ("system connector 'u' is of kind 'input'",
                 "(system).u -> plant.F[1]: the system connector 'u' is not one of its parameters",
                 "flag -> plant.chaser_mass: type Boolean does not match the FMU's Real",
                 "k -> plant.r[1]: plant.r[1] is not a parameter (causality output)",
                 "k -> ghost.x: no component 'ghost'",
                 "k -> plant.nosuch: component 'plant' has no variable 'nosuch'",
                 "m -> plant.mu: unit mismatch, kg -> m3/s2"):
        assert part in text, (part, text)
    assert len(e.value.problems) == 7, text


def test_bad_set_of_a_system_parameter_names_the_parameters(fmu_dir):
    with pytest.raises(SystemSpecError) as e:
        load_system("paper-position", ["nosuch=3", "chaser_inertia=5", "chaser_mass=heavy"], fmu_dir=str(fmu_dir),
                    log=lambda m: None)
    text = "\n".join(e.value.problems)
    assert ("--set nosuch=3: the system has no parameter 'nosuch' (its parameters: chaser_mass, "
            "chaser_inertia[1,1..3,3], mu)") in text
    assert "COMPONENT.VARIABLE=VALUE (components: plant, controller, actuator)" in text
    assert "'chaser_inertia' is the vector chaser_inertia[1,1..3,3] of the system's parameters (9 values)" in text
    assert "--set chaser_mass=heavy: 'heavy' is not a number (Real expected)" in text


def test_pack_keeps_the_system_parameters_and_writes_their_values_into_the_bindings(fmu_dir, tmp_path):
    ssp = pack("paper-position", tmp_path / "pp.ssp", str(fmu_dir), sets=["chaser_mass=1100"], log=lambda m: None)
    with zipfile.ZipFile(ssp) as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    # no standard connection from a system connector (libcosim and Ecos refuse them): the annotation has them
    assert not [c for c in root.iterfind(".//ssd:Connection", NS) if c.get("startElement") is None]
    assert len(root.findall(".//{https://github.com/rendezvous-fmu/master}ParameterConnection")) == 22
    bound = {(c.get("name"), p.get("name")): p.find("ssv:Real", NS).get("value")
             for c in root.iterfind(".//ssd:Component", NS) for p in c.iterfind(".//ssv:Parameter", NS)
             if p.find("ssv:Real", NS) is not None}
    assert float(bound[("plant", "chaser_mass")]) == float(bound[("controller", "mass")]) == 1100.0
    # the archive is a system with the same parameters: --set on it still changes both
    system, warnings = _load(str(ssp), ["chaser_mass=1200"], fmu_dir)
    with system:
        assert system.value("plant", "chaser_mass") == system.value("controller", "mass") == 1200.0
    assert warnings == []


def test_replace_keeps_the_connections_a_new_fmu_has_and_drops_the_others_with_a_warning(fmu_dir):
    system, warnings = _load("paper-position", ["chaser_mass=1100"], fmu_dir, replaces=["controller=LQRController"])
    with system:
        assert system.value("controller", "mass") == 1100.0  # the LQR has the same parameters
    assert warnings == []
    logged = []
    with pytest.raises(SystemSpecError):
        load_system("paper-position", (), ["controller=ThrusterActuator"], fmu_dir=str(fmu_dir), log=logged.append)
    lost = [m for m in logged if "for the system parameters" in m]
    assert len(lost) == 1 and "no parameter mass, I_C[1,1..3,3], mu for the system parameters chaser_mass, " \
        "chaser_inertia, mu; not connected" in lost[0], logged


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


def test_cli_run_with_a_system_parameter_uses_it_in_the_controller(fmu_dir, tmp_path):
    """Through the CLI: --set chaser_mass=1100 reaches the controller, whose first force is the SDRE command
    computed here for a 1100 kg chaser (models/, independently of the FMUs); --set plant.chaser_mass=1100
    warns and leaves the controller's force unchanged."""
    out = {}
    for label, sets in (("both", ["--set", "chaser_mass=1100"]), ("plant", ["--set", "plant.chaser_mass=1100"])):
        p = _cli("run", "paper-position", "--stop-time", "100", "--no-plots", "--quiet", "--fmu-dir", str(fmu_dir),
                 "--out", str(tmp_path / label), *sets)
        assert p.returncode == 0, p.stderr
        out[label] = p
    assert "warning" not in out["both"].stderr
    assert "warning: --set plant.chaser_mass: now plant.chaser_mass = 1100.0 but controller.mass = 1000.0" \
        in out["plant"].stderr
    import csv

    def first_force(label):
        with open(tmp_path / label / "results.csv") as fh:
            row = next(csv.DictReader(fh))
        return np.array([float(row[f"controller.F[{i}]"]) for i in (1, 2, 3)]), row

    F_both, row = first_force("both")
    F_plant, _ = first_force("plant")
    x = [float(row[f"plant.{v}[{i}]"]) for v in ("r", "v") for i in (1, 2, 3)]
    Q = np.diag([paper.Q_R] * 3 + [paper.Q_V] * 3)
    R = paper.R_F * np.eye(3)
    nav = [float(row[f"plant.{n}"]) for n in ("r_T", "omega_T", "omegadot_T")]
    for mass, F in ((1100.0, F_both), (1000.0, F_plant)):
        want = SDREPositionController(mass, Q, R).command(x, *nav, constants.MU_EARTH).u
        np.testing.assert_allclose(F, want, rtol=1e-9)
    assert not np.allclose(F_both, F_plant, rtol=1e-6)


def test_cli_allow_mismatch_and_validate_report(fmu_dir):
    p = _cli("validate", "paper-position", "--set", "plant.chaser_mass=1100", "--allow-mismatch", "--fmu-dir",
             str(fmu_dir))
    assert p.returncode == 0 and p.stderr.count("warning") == 0, p.stderr
    assert "3 system parameters connected 22 times" in p.stdout
    p = _cli("validate", "paper-position", "--set", "plant.chaser_mass=1100", "--fmu-dir", str(fmu_dir))
    assert p.returncode == 0 and "warning: --set plant.chaser_mass" in p.stderr
    h = _cli("run", "--help")
    assert "--allow-mismatch" in h.stdout and "chaser_mass=1100" in h.stdout.replace("\n", " ").replace("  ", " ")
