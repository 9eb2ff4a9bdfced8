"""Tests of the ``rendezvous`` command line, run as a subprocess (python -m orchestrator.cli)."""

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ("paper-position", "paper-attitude-thrusters", "paper-attitude-hr0610", "paper-attitude-hr12",
             "docking-6dof")


def run_cli(*args, timeout=120):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *map(str, args)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    data = np.array([[float(x) for x in row] for row in rows[1:]])
    return header, data


def test_scenarios_lists_the_shipped_cases():
    p = run_cli("scenarios")
    assert p.returncode == 0, p.stderr
    names = [line.split()[0] for line in p.stdout.splitlines() if line.strip()]
    assert names == list(SCENARIOS)
    assert "Traceback" not in p.stdout + p.stderr


@pytest.fixture(scope="module")
def thrusters_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("thrusters")
    p = run_cli("monolithic", "paper-attitude-thrusters", "--out", out, "--stop-time", 20, "--quiet")
    return p, out


def test_monolithic_exit_and_files(thrusters_run):
    p, out = thrusters_run
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stdout + p.stderr
    assert (out / "results.csv").is_file()
    assert (out / "metrics.json").is_file()
    pngs = sorted(out.glob("*.png"))
    assert len(pngs) >= 1
    for f in pngs:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "torque_effort_Nms" in p.stdout


def test_monolithic_csv(thrusters_run):
    p, out = thrusters_run
    header, data = read_csv(out / "results.csv")
    assert header[0] == "time"
    for col in ("plant.q[1]", "plant.q[4]", "plant.w[3]", "actuator.tau[1]", "actuator.tau[3]",
                "controller.tau[1]", "actuator.h_w[1]"):
        assert col in header
    assert len(set(header)) == len(header)
    assert data.shape[1] == len(header)
    t = data[:, 0]
    # default attitude step 0.04 s over 20 s: 501 samples, t_k = k h
    assert len(t) == 501
    np.testing.assert_allclose(t, 0.04 * np.arange(501), rtol=0, atol=1e-12)
    col = {name: data[:, i] for i, name in enumerate(header)}
    q = np.column_stack([col[f"plant.q[{i}]"] for i in range(1, 5)])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    # Table 2 start: q = (0, 0, 0, 1), w = (-0.3, 0.5, 0.1) deg/s
    np.testing.assert_allclose(q[0], [0, 0, 0, 1], atol=1e-15)
    np.testing.assert_allclose([col[f"plant.w[{i}]"][0] for i in (1, 2, 3)],
                               np.radians([-0.3, 0.5, 0.1]), rtol=1e-12)
    # ideal, unlimited thrusters: applied torque == commanded torque, no wheel momentum
    for i in (1, 2, 3):
        np.testing.assert_array_equal(col[f"actuator.tau[{i}]"], col[f"controller.tau[{i}]"])
        np.testing.assert_array_equal(col[f"actuator.h_w[{i}]"], 0.0)


def test_monolithic_metrics_json(thrusters_run):
    p, out = thrusters_run
    doc = json.loads((out / "metrics.json").read_text())
    m = doc["metrics"]
    assert isinstance(m, dict)
    assert m["torque_effort_Nms"] > 0
    assert doc["system"] == "paper-attitude-thrusters" and doc["algorithm"] == "monolithic"
    from orchestrator.results.sinks import METRICS_KEYS  # the schema of rendezvous run's metrics.json

    assert list(doc) == [*METRICS_KEYS, "metrics", "definitions"]
    assert doc["end_time_s"] == 20.0 and doc["macro_steps"] == 500
    rec = json.loads((out / "run.json").read_text())  # what produced it, as for rendezvous run
    assert rec["command"][:3] == ["rendezvous", "monolithic", "paper-attitude-thrusters"]
    assert rec["master"] == {"algorithm": "monolithic", "step_s": 0.04, "stop_time_s": 20.0, "order": None}
    assert {p["variable"]: p["origin"] for p in rec["parameters"]}["stop_time"] == "--stop-time"
    assert set(rec["files"]) == {p.name for p in out.iterdir()} and rec["files"][-1] == "run.json"
    assert rec["versions"]["numpy"] == np.__version__ and rec["end_time_s"] == 20.0
    assert doc["stop_time_s"] == 20.0
    assert doc["step_s"] == 0.04
    # independent check against the CSV: rectangle (hold) rule over ||tau||
    header, data = read_csv(out / "results.csv")
    idx = [header.index(f"actuator.tau[{i}]") for i in (1, 2, 3)]
    nt = np.linalg.norm(data[:, idx], axis=1)
    effort = float(np.sum(nt[:-1] * np.diff(data[:, 0])))
    assert m["torque_effort_Nms"] == pytest.approx(effort, rel=1e-9)
    assert m["max_torque_Nm"] == pytest.approx(nt.max(), rel=1e-12)
    # attitude only: the position metrics do not apply
    assert m["time_to_1m_s"] is None and m["force_effort_kNs"] is None
    assert set(doc["definitions"]) <= set(m)


BAD = [
    (("monolithic", "no-such-scenario"), ["no-such-scenario"]),
    (("monolithic", "paper-attitude-thrusters", "--step", "-1"), ["--step", "-1"]),
    (("monolithic", "paper-attitude-thrusters", "--step", "abc"), ["--step", "abc"]),
    (("monolithic", "paper-attitude-thrusters", "--step", "nan"), ["--step", "nan"]),
    (("monolithic", "paper-attitude-thrusters", "--stop-time", "0"), ["--stop-time", "0"]),
    (("monolithic", "paper-attitude-thrusters", "--stop-time", "inf"), ["--stop-time", "inf"]),
    (("monolithic", "paper-attitude-thrusters", "--stop-time", "1", "--step", "5"), ["--step", "longer"]),
]


@pytest.mark.parametrize("args,words", BAD, ids=[" ".join(a[1:]) for a, _ in BAD])
def test_bad_input(tmp_path, args, words):
    out = tmp_path / "out"
    p = run_cli(*args, "--out", out, "--quiet", "--no-plots")
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stdout + p.stderr
    errors = [line for line in p.stderr.splitlines() if "error:" in line]
    assert len(errors) == 1, p.stderr           # one line for the one problem
    for w in words:
        assert w in errors[0], errors[0]
    assert not (out / "results.csv").exists()   # nothing run


def test_stop_time_not_multiple_of_step_is_rejected(tmp_path):
    """A stop time that is not a whole number of steps is bad input: exit status 2, one error line that names
    the option and both values (and the nearest whole number of steps), and nothing is run or written."""
    out = tmp_path / "out"
    p = run_cli("monolithic", "paper-attitude-thrusters", "--out", out, "--stop-time", 1, "--step", 0.6,
                "--quiet", "--no-plots")
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "Traceback" not in p.stdout + p.stderr
    errors = [line for line in p.stderr.splitlines() if "error:" in line]
    assert errors == ["rendezvous: error: --stop-time 1.0 is not a whole number of steps of 0.6 s "
                      "(nearest: 1.2 s)"], p.stderr
    assert not out.exists()  # nothing run, nothing written


def test_build_help_lists_every_fmu_and_the_export_options():
    from fmus.build import FMUS
    from orchestrator.cli import FMU_NAMES

    p = run_cli("build", "--help")
    assert p.returncode == 0, p.stderr
    text = " ".join(p.stdout.split())
    assert all(n in text for n in FMUS) and "--standalone" in text and "--cross-check DIR" in text
    assert FMU_NAMES not in text  # the names are filled in from the declaration, the stand-in never shows


@pytest.mark.parametrize("args, message", [
    (("--out", "/etc/hostname", "ThrusterActuator"), "--out /etc/hostname: exists and is not a folder"),
    (("--cross-check", "/etc/hostname/x"), "cannot write /etc/hostname/x/"),
    (("--cross-check", "x", "--standalone"), "--cross-check writes the five default FMI 2.0 FMUs"),
    (("NoSuchFMU",), "unknown FMU 'NoSuchFMU'"),
])
def test_build_bad_input_is_exit_2_with_the_path_and_the_reason(args, message):
    p = run_cli("build", *args)
    assert p.returncode == 2, p.stdout + p.stderr
    assert message in p.stderr and "Traceback" not in p.stderr


def test_an_output_folder_that_cannot_be_written_is_exit_2_with_the_path_and_the_reason(fmu_dir, tmp_path,
                                                                                          monkeypatch, capsys):
    """An immutable output folder (root ignores file modes, so the refusal is simulated where the run makes
    its folder): exit status 2, the path and the OS's reason, no traceback, nothing left in TMPDIR."""
    import errno
    import tempfile

    from orchestrator import cli, run

    target = tmp_path / "immutable" / "out"
    real = os.makedirs

    def makedirs(path, *a, **kw):
        if Path(path) == target:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
        return real(path, *a, **kw)

    systmp = tmp_path / "tmp"
    systmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(systmp))
    monkeypatch.setattr(run.os, "makedirs", makedirs)
    code = cli.main(["run", "paper-attitude-thrusters", "--out", str(target), "--stop-time", "0.4", "--quiet",
                     "--no-plots", "--fmu-dir", str(fmu_dir)])
    err = capsys.readouterr().err
    assert code == 2
    assert f"rendezvous: error: --out {target}: cannot make the folder: Permission denied" in err and "Traceback" not in err
    assert list(systmp.iterdir()) == []


def test_every_command_option_and_argument_has_a_help_text():
    import argparse

    from orchestrator.cli import _parser

    missing = []

    def walk(parser, path):
        for a in parser._actions:
            if isinstance(a, argparse._SubParsersAction):
                helps = {c.dest: c.help for c in a._choices_actions}
                missing.extend(" ".join(path + [n]) for n in a.choices if not helps.get(n))
                for name, sub in a.choices.items():
                    walk(sub, path + [name])
            elif not isinstance(a, argparse._HelpAction) and not a.help:
                missing.append(" ".join(path + [a.option_strings[0] if a.option_strings else a.dest]))

    walk(_parser(), ["rendezvous"])
    assert missing == []


def test_report_writes_to_a_results_folder_unless_told_to_regenerate_the_docs():
    from orchestrator.cli import _parser

    assert _parser().parse_args(["report"]).out == os.path.join("results", "report")
    assert _parser().parse_args(["report", "--out", "docs/results"]).out == "docs/results"


def test_the_quick_start_says_exactly_which_fmus_its_first_command_builds():
    """The README names the FMUs `rendezvous run paper-position` builds: those its SSD's components use."""
    import re

    from orchestrator.scenarios import ssd_path
    from orchestrator.system import read_system

    text = (ROOT / "README.md").read_text()
    said = re.search(r"builds the three FMUs this case uses \((.*?), into `build/fmus/`", text, flags=re.S)
    assert said, "the Quick start no longer says which FMUs it builds"
    named = set(re.findall(r"`(\w+)`", said.group(1)))
    spec = read_system(ssd_path("paper-position"))
    assert named == {Path(c.source_text).stem for c in spec.components.values()}
    assert "libtbb12" in text.split("## Layout")[0]  # the set-up's one system package is said


@pytest.mark.parametrize("command", [["run"], ["montecarlo", "--runs", "1", "--serial"]])
def test_quiet_hides_the_progress_bar_only_never_a_warning(fmu_dir, tmp_path, command):
    """``--quiet``: no progress bar; the warnings (here: a --replace that drops a binding, a --set of one copy of a
    system parameter) and notes are printed all the same."""
    args = [*command, "paper-attitude-hr12", "--replace", "actuator=ThrusterActuator", "--set", "plant.chaser_mass=1100",
            "--stop-time", "0.4", "--fmu-dir", fmu_dir, "--no-plots"]
    outputs = []
    for quiet in ((), ("--quiet",)):
        p = run_cli(*args, *quiet, "--out", tmp_path / f"out{len(quiet)}")
        assert p.returncode == 0, p.stderr
        lines = [ln for ln in p.stderr.splitlines() if ln.startswith(("warning:", "note:"))]
        outputs.append(lines)
    assert any("--replace actuator: the new FMU has no parameter preset" in ln for ln in outputs[1]), outputs[1]
    assert any(ln.startswith("warning: --set plant.chaser_mass") for ln in outputs[1]), outputs[1]
    assert outputs[1] == outputs[0]
    assert "montecarlo [" not in p.stderr and "%" not in p.stderr  # no bar


def test_an_fmu_dir_that_does_not_exist_is_an_error_naming_it_and_nothing_is_made(tmp_path):
    """A mistyped --fmu-dir is not made and built into (issue 28): exit 2, the folder named; only the default
    folder is made when missing (and the build's message says so)."""
    missing = tmp_path / "no" / "fmsu"
    ssp = tmp_path / "x.ssp"
    for cmd in (("run", "paper-position", "--out", tmp_path / "out"), ("validate", "paper-position"),
                ("pack", "paper-position", "--out", ssp), ("montecarlo", "paper-position", "--runs", 1),
                ("crosscheck", "paper-position")):
        p = run_cli(*cmd, "--fmu-dir", missing)
        assert p.returncode == 2, (cmd, p.stderr)
        assert p.stderr.strip() == (f"rendezvous: error: --fmu-dir {missing}: no such folder (only the default one, "
                                    "build/fmus, is made when missing: create it, or correct the name)"), p.stderr
    assert not (tmp_path / "no").exists() and not ssp.exists() and not (tmp_path / "out").exists()
