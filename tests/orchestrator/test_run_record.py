"""The run record, run.json (orchestrator/results/record.py): every field checked against an independent
reading of what it describes (the files' own sha256, the FMUs' model descriptions through fmpy, the
results.csv rows, the installed packages)."""

import csv
import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy
from fmpy import read_model_description

ROOT = Path(__file__).resolve().parents[2]
SSD = ROOT / "orchestrator" / "scenarios" / "paper-attitude-thrusters.ssd"


def sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def run(fmu_dir, tmp_path_factory):
    """``rendezvous run paper-attitude-thrusters`` with a --set, a --replace and both formats: (folder, record,
    command)."""
    out = tmp_path_factory.mktemp("record") / "run"
    cmd = ["run", "paper-attitude-thrusters", "--stop-time", "2", "--step", "0.1", "--out", str(out), "--quiet",
           "--no-plots", "--format", "csv,mat", "--set", "plant.chaser_mass=1100", "--replace",
           "controller=LQRController", "--fmu-dir", str(fmu_dir)]
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", *cmd], cwd=ROOT, capture_output=True, text=True,
                       timeout=300, env=dict(os.environ, MPLBACKEND="Agg"))
    assert r.returncode == 0, r.stdout + r.stderr
    return out, json.loads((out / "run.json").read_text()), cmd


def test_the_record_names_the_command_the_system_and_every_file_written(run):
    out, rec, cmd = run
    assert rec["command"] == ["rendezvous", *cmd]
    assert rec["system"]["name"] == "paper-attitude-thrusters"
    assert Path(rec["system"]["file"]) == SSD and rec["system"]["sha256"] == sha256(SSD)
    assert rec["files"] == ["results.csv", "results.mat", "system.ssd", "parameters.ssv", "metrics.json", "run.json"]
    assert sorted(rec["files"]) == sorted(p.name for p in out.iterdir())  # nothing more, nothing less
    assert rec["status"] == "completed" and rec["error"] is None


def test_every_component_with_its_fmu_file_sha256_guid_build_and_replacement(run, fmu_dir):
    _, rec, _ = run
    comps = {c["name"]: c for c in rec["components"]}
    assert comps["controller"]["replaced"] == "LQRController"
    assert Path(comps["controller"]["fmu"]).name == "LQRController.fmu"
    assert all("replaced" not in c for n, c in comps.items() if n != "controller")
    for c in comps.values():
        md = read_model_description(c["fmu"])
        assert c["sha256"] == sha256(c["fmu"])
        assert c["guid"] == md.guid and c["model_identifier"] == md.coSimulation.modelIdentifier
        assert c["fmi_version"] == md.fmiVersion == "2.0" and c["build"] == "default"
        assert Path(c["fmu"]).parent == Path(fmu_dir)


def test_every_parameter_value_with_its_origin(run):
    _, rec, _ = run
    params = {(p["component"], p["variable"]): p for p in rec["parameters"]}
    assert params[("plant", "chaser_mass")] == {"component": "plant", "variable": "chaser_mass", "value": 1100.0,
                                                "type": "Real", "origin": "--set"}
    comps = {c["name"]: c for c in rec["components"]}
    for name, c in comps.items():  # one entry per parameter of every FMU, as its model description lists them
        md = read_model_description(c["fmu"])
        declared = [v for v in md.modelVariables if v.causality == "parameter"]
        assert {v for (n, v) in params if n == name} == {v.name for v in declared}, name
        for v in declared:
            p = params[(name, v.name)]
            if p["origin"] == "start":  # nothing set it: the FMU's own start value
                assert p["value"] == v.start, (name, v.name)
            else:
                assert p["origin"] == "--set" or ".ssd" in p["origin"] or ".ssv" in p["origin"], p
    assert any(p["origin"] == "start" for p in rec["parameters"])
    assert any(".ssd" in p["origin"] for p in rec["parameters"])


def test_master_settings_and_the_end_agree_with_metrics_and_results_csv(run):
    out, rec, _ = run
    metrics = json.loads((out / "metrics.json").read_text())
    assert rec["master"] == {"stop_when_docked": False, "decimation": 1,
                             "algorithm": metrics["algorithm"], "step_s": 0.1, "stop_time_s": 2.0,
                             "order": metrics["order"]}
    with open(out / "results.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert rec["end_time_s"] == metrics["end_time_s"] == float(rows[-1][0])
    assert rec["macro_steps"] == metrics["macro_steps"] == len(rows) - 2  # the header, and the row at t = 0


def test_versions_platform_and_times(run):
    _, rec, _ = run
    v = rec["versions"]
    assert v["numpy"] == np.__version__ and v["scipy"] == scipy.__version__
    assert v["python"] == ".".join(map(str, sys.version_info[:3]))
    if (ROOT / ".git").exists():
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        assert v["git_commit"] == head and isinstance(v["git_dirty"], bool)
    assert rec["platform"] and rec["started"] <= rec["ended"] and rec["started"].endswith("+00:00")


def test_the_run_as_run_labels_the_plots_and_the_summary_line(run, fmu_dir, tmp_path, capsys):
    """The plots' label and the CLI's "as run:" line come from the record: the component as replaced, the value
    as set, the stop time as run (not the system's description, which says 150 s and the SDRE controller)."""
    from orchestrator.results.record import label

    out, rec, cmd = run
    text = label(rec)
    assert text.startswith("paper-attitude-thrusters | replaced: controller = LQRController.fmu | set: ")
    assert "plant.chaser_mass = 1100" in text and text.endswith("step 0.1 s, stop time 2 s")
    from orchestrator.cli import main

    capsys.readouterr()
    assert main(["run", str(out), "--out", str(tmp_path / "again"), "--quiet", "--no-plots", "--fmu-dir",
                 str(fmu_dir)]) == 0
    stdout = capsys.readouterr().out
    # a reproduction says which folder it ran again (its values come from that folder's system.ssd)
    assert re.search(rf"^as run: paper-attitude-thrusters \| .*stop time 2 s \| reproduces {re.escape(str(out))}$",
                     stdout, flags=re.M), stdout
