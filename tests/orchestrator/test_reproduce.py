"""A results folder reproduces itself (orchestrator/results/reproduce.py): ``rendezvous run RUN_DIR`` gives
results.csv byte for byte, for every shipped scenario with a --set and a --replace; the FMUs are found by sha256
(beside the record with --copy-fmus, in --fmu-dir), and a missing or changed FMU is named."""

import json
import shutil
from pathlib import Path

import pytest
from lxml import etree

from orchestrator.cli import main
from orchestrator.scenarios import SCENARIOS

ROOT = Path(__file__).resolve().parents[2]

#: Per scenario: a --set and a --replace (one of this project's FMUs given by name: a replacement all the same).
CASES = {
    "paper-position": ("chaser_mass=1100", "controller=LQRController", "20"),
    "paper-attitude-thrusters": ("chaser_mass=1100", "controller=LQRController", "3"),
    "paper-attitude-hr0610": ("chaser_mass=1100", "actuator=ThrusterActuator", "3"),
    "paper-attitude-hr12": ("chaser_mass=1100", "actuator=ThrusterActuator", "3"),
    "docking-6dof": ("chaser_mass=1100", "actuator=ReactionWheelActuator", "2"),
}


def rendezvous(*args, capsys=None):
    status = main([str(a) for a in args])
    out = capsys.readouterr() if capsys else None
    return status, out


def test_every_shipped_scenario_is_a_case():
    assert set(CASES) == set(SCENARIOS)


@pytest.mark.parametrize("scenario", sorted(CASES))
def test_a_results_folder_reproduces_its_results_byte_for_byte(scenario, fmu_dir, tmp_path, capsys):
    sets, replace, stop = CASES[scenario]
    first, again = tmp_path / "first", tmp_path / "again"
    status, _ = rendezvous("run", scenario, "--set", sets, "--replace", replace, "--stop-time", stop, "--out", first,
                           "--quiet", "--no-plots", "--fmu-dir", fmu_dir, capsys=capsys)
    assert status == 0
    status, out = rendezvous("run", first, "--out", again, "--quiet", "--no-plots", "--fmu-dir", fmu_dir,
                             capsys=capsys)
    assert status == 0, out.err
    assert (again / "results.csv").read_bytes() == (first / "results.csv").read_bytes()
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (first, again))
    assert a["metrics"] == b["metrics"] and a["macro_steps"] == b["macro_steps"] > 0
    ra, rb = (json.loads((d / "run.json").read_text()) for d in (first, again))
    assert rb["reproduces"] == str(first) and ra["reproduces"] is None
    assert [c["sha256"] for c in ra["components"]] == [c["sha256"] for c in rb["components"]]
    assert {p["origin"] for p in ra["parameters"] if p["variable"] == "chaser_mass"} == {"--set"}
    # the values as run: the same in both records (the reproduction has them from system.ssd)
    assert [(p["component"], p["variable"], p["value"]) for p in ra["parameters"]] == \
        [(p["component"], p["variable"], p["value"]) for p in rb["parameters"]]
    assert (again / "system.ssd").read_bytes() == (first / "system.ssd").read_bytes()


def test_the_files_beside_the_record_are_ssp_files(fmu_dir, tmp_path, capsys):
    """system.ssd and parameters.ssv against the SSP 1.0 schemas; the --set value is in both, its origin said."""
    from orchestrator.system.ssd import _parse

    out = tmp_path / "run"
    assert rendezvous("run", "paper-position", "--set", "chaser_mass=1234.5", "--replace", "controller=LQRController",
                      "--stop-time", "20", "--out", out, "--quiet", "--no-plots", "--fmu-dir", fmu_dir,
                      capsys=capsys)[0] == 0
    problems = []
    ssv = _parse(out / "parameters.ssv", "parameters.ssv", problems, "SystemStructureParameterValues.xsd")
    ssd = _parse(out / "system.ssd", "system.ssd", problems, "SystemStructureDescription.xsd")
    assert problems == [] and ssv is not None and ssd is not None
    ns = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    masses = {p.get("name"): (p.find("ssv:Real", ns).get("value"), p.get("description"))
              for p in etree.parse(str(out / "parameters.ssv")).findall(".//ssv:Parameter", ns)
              if p.get("name").endswith(".chaser_mass")}
    assert masses["plant.chaser_mass"] == ("1234.5", "from --set")
    assert set(masses.values()) == {("1234.5", "from --set")}  # the controller's model of it too, if it has one
    sources = [c.get("source") for c in etree.parse(str(out / "system.ssd")).iter("{*}Component")]
    assert "fmus/LQRController.fmu" in sources


def test_with_copy_fmus_the_folder_reproduces_itself_anywhere(fmu_dir, tmp_path, capsys):
    first = tmp_path / "first"
    assert rendezvous("run", "paper-attitude-thrusters", "--stop-time", "2", "--copy-fmus", "--out", first, "--quiet",
                      "--no-plots", "--fmu-dir", fmu_dir, capsys=capsys)[0] == 0
    rec = json.loads((first / "run.json").read_text())
    assert sorted(p.name for p in (first / "fmus").iterdir()) == sorted(Path(c["fmu"]).name for c in rec["components"])
    moved = tmp_path / "elsewhere" / "run"
    shutil.copytree(first, moved)
    empty = tmp_path / "no-fmus"
    empty.mkdir()
    rec = json.loads((moved / "run.json").read_text())
    for c in rec["components"]:  # the original FMU files are gone: only the copies beside the record remain
        c["fmu"] = str(tmp_path / "gone" / Path(c["fmu"]).name)
        assert c["copy"].startswith("fmus/")
    (moved / "run.json").write_text(json.dumps(rec))
    status, out = rendezvous("run", moved, "--out", tmp_path / "again", "--quiet", "--no-plots", "--fmu-dir", empty,
                             capsys=capsys)
    assert status == 0, out.err
    assert (tmp_path / "again" / "results.csv").read_bytes() == (first / "results.csv").read_bytes()
    # validate and pack take the folder as a system
    assert rendezvous("validate", moved, "--fmu-dir", empty, capsys=capsys)[0] == 0
    assert rendezvous("pack", moved, "--out", tmp_path / "run.ssp", "--fmu-dir", empty, capsys=capsys)[0] == 0
    assert (tmp_path / "run.ssp").stat().st_size > 0


def test_a_missing_or_changed_fmu_is_named_with_its_component_and_the_sha256_expected(fmu_dir, tmp_path, capsys):
    first = tmp_path / "first"
    assert rendezvous("run", "paper-attitude-thrusters", "--stop-time", "1", "--out", first, "--quiet", "--no-plots",
                      "--fmu-dir", fmu_dir, capsys=capsys)[0] == 0
    rec = json.loads((first / "run.json").read_text())
    plant = next(c for c in rec["components"] if c["name"] == "plant")
    # changed: the recorded file is there, but it is not the FMU the run used
    changed = tmp_path / "changed"
    changed.mkdir()
    shutil.copy(plant["fmu"], changed / Path(plant["fmu"]).name)
    with open(changed / Path(plant["fmu"]).name, "ab") as fh:
        fh.write(b"\0")
    wanted = plant["sha256"]
    plant["fmu"] = str(changed / Path(plant["fmu"]).name)
    (first / "run.json").write_text(json.dumps(rec))
    empty = tmp_path / "empty"
    empty.mkdir()
    status, out = rendezvous("run", first, "--out", tmp_path / "again", "--quiet", "--fmu-dir", empty, capsys=capsys)
    assert status == 2
    assert f"component 'plant': no FMU with the recorded sha256 {wanted}" in out.err
    assert "RelativeMotionPlant.fmu has sha256" in out.err and "rebuilt or changed since the run" in out.err, out.err
    assert "--copy-fmus" in out.err and "Traceback" not in out.err
    assert not (tmp_path / "again").exists()  # nothing run, nothing written
    # missing: no file of that sha256 anywhere searched; and a folder without a record is not a results folder
    (changed / Path(plant["fmu"]).name).unlink()
    status, out = rendezvous("validate", first, "--fmu-dir", empty, capsys=capsys)
    assert status == 2 and f"no FMU with the recorded sha256 {wanted}" in out.err
    (first / "run.json").unlink()
    status, out = rendezvous("run", first, "--quiet", capsys=capsys)
    assert status == 2 and "a folder without run.json" in out.err
