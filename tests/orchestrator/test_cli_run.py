"""The co-simulation command line, end to end, as a subprocess: ``python -m orchestrator.cli run|validate``.

Every run uses ``--fmu-dir`` pointing at FMUs built for this module, so the
repository's build/ folder is never touched.
"""

import csv
import math
import re
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fmus.build import build_all
from models.metrics import METRIC_DOCS

ROOT = Path(__file__).resolve().parents[2]
PNG = b"\x89PNG\r\n\x1a\n"
POSITION_KEYS = ("time_to_1km_s", "time_to_10m_s", "time_to_1m_s", "target_periods_at_1m", "final_range_m",
                 "final_speed_mps", "max_force_N", "max_force_axis_N", "force_effort_kNs", "delta_v_mps")
ATTITUDE_KEYS = ("max_torque_Nm", "max_torque_axis_Nm", "torque_effort_Nms")


@pytest.fixture(scope="module")
def fmu_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_fmus")
    build_all(d)
    return d


def cli(*args, fmu_dir=None, env=None, timeout=120):
    args = [str(a) for a in args]
    if fmu_dir is not None:
        args += ["--fmu-dir", str(fmu_dir)]
    e = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    e.update(env or {})
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], cwd=ROOT, env=e,
                          capture_output=True, text=True, timeout=timeout)


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    data = np.array([[float(x) for x in r] for r in rows[1:]], dtype=float).reshape(len(rows) - 1, len(header))
    return header, {n: data[:, i] for i, n in enumerate(header)}


def attitude_run(fmu_dir, out, *extra, stop=2, plots=False):
    args = ["run", "paper-attitude-thrusters", "--stop-time", stop, "--out", out, "--quiet", *extra]
    if "--step" not in extra:
        args += ["--step", 0.1]  # these tests were written for a 0.1 s step (the scenario's is 0.04 s)
    if not plots:
        args.append("--no-plots")
    return cli(*args, fmu_dir=fmu_dir)


# ----------------------------------------------------------------------------
# A good run
# ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def gs_run(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("gs")
    p = attitude_run(fmu_dir, out, plots=True)
    return p, out


def test_run_exit_status_and_output(gs_run):
    p, out = gs_run
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stdout + p.stderr
    assert "completed: 20 macro steps to t = 2 s" in p.stdout
    assert "order controller -> actuator -> plant" in p.stdout
    assert "torque_effort_Nms" in p.stdout
    assert str(out / "results.csv") in p.stdout


def test_run_results_csv(gs_run):
    p, out = gs_run
    header, col = read_csv(out / "results.csv")
    assert header[0] == "time"
    assert len(set(header)) == len(header)
    for name in ["plant.q[1]", "plant.q[4]", "plant.w[1]", "plant.w[3]", "plant.r[1]", "plant.range",
                 "controller.tau[1]", "controller.tau[3]", "controller.F[1]", "controller.riccati_ok",
                 "actuator.tau[1]", "actuator.tau[3]", "actuator.h_w[1]", "actuator.saturated"]:
        assert name in header, name
    # only outputs are recorded
    assert not [h for h in header if h in ("plant.F[1]", "actuator.tau_cmd[1]", "plant.chaser_mass")]
    t = col["time"]
    assert len(t) == 21
    # integer-counted: t_k = k * h exactly (not accumulated), last row exactly the stop time
    assert [float(x) for x in t] == [k * 0.1 for k in range(21)]
    assert t[-1] == 2.0
    # Table 2 start: q = (0, 0, 0, 1), w = (-0.3, 0.5, 0.1) deg/s
    np.testing.assert_array_equal([col[f"plant.q[{i}]"][0] for i in (1, 2, 3, 4)], [0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose([col[f"plant.w[{i}]"][0] for i in (1, 2, 3)], np.radians([-0.3, 0.5, 0.1]),
                               rtol=1e-12)
    q = np.column_stack([col[f"plant.q[{i}]"] for i in (1, 2, 3, 4)])
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    # ideal thrusters, Gauss-Seidel (controller before actuator): applied = commanded, at the same row
    for i in (1, 2, 3):
        np.testing.assert_array_equal(col[f"actuator.tau[{i}]"], col[f"controller.tau[{i}]"])
        np.testing.assert_array_equal(col[f"actuator.h_w[{i}]"], 0.0)
        np.testing.assert_array_equal(col[f"controller.F[{i}]"], 0.0)  # attitude only
    assert np.all(np.abs(col["controller.tau[1]"]) > 0)
    np.testing.assert_array_equal(col["controller.riccati_ok"], 1.0)
    # the control damps the initial rate
    w = np.linalg.norm(np.column_stack([col[f"plant.w[{i}]"] for i in (1, 2, 3)]), axis=1)
    assert w[-1] < w[0]


def test_run_metrics_json(gs_run):
    p, out = gs_run
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["status"] == "completed"
    assert doc["error"] is None
    assert doc["system"] == "paper-attitude-thrusters"
    assert doc["algorithm"] == "gauss-seidel"
    assert doc["order"] == ["controller", "actuator", "plant"]
    assert doc["step_s"] == 0.1 and doc["stop_time_s"] == 2.0 and doc["end_time_s"] == 2.0
    assert doc["macro_steps"] == 20
    assert doc["docked_at_s"] is None
    m = doc["metrics"]
    assert set(m) == set(METRIC_DOCS)
    assert doc["definitions"] == METRIC_DOCS
    for k in POSITION_KEYS:
        assert m[k] is None, k
    assert m["final_wheel_momentum_Nms"] is None  # thrusters: no wheels
    for k in ATTITUDE_KEYS:
        assert m[k] is not None and m[k] > 0, k
    # independent check against the CSV: rectangle rule over ||tau||, maximum of ||tau||
    _, col = read_csv(out / "results.csv")
    nt = np.linalg.norm(np.column_stack([col[f"actuator.tau[{i}]"] for i in (1, 2, 3)]), axis=1)
    assert m["max_torque_Nm"] == pytest.approx(nt.max(), rel=1e-12)
    assert m["torque_effort_Nms"] == pytest.approx(float(np.sum(nt[:-1] * np.diff(col["time"]))), rel=1e-9)


def test_run_plots(gs_run):
    p, out = gs_run
    for name in ("quaternions.png", "angular_velocity.png", "control_torque.png"):
        f = out / name
        assert f.is_file(), sorted(x.name for x in out.iterdir())
        assert f.read_bytes()[:8] == PNG
        assert f.stat().st_size > 1000
    # attitude only: no position plots
    assert not (out / "relative_position.png").exists()
    assert "3 plots" in p.stdout


def test_no_plots(fmu_dir, tmp_path):
    p = attitude_run(fmu_dir, tmp_path, stop=0.5)
    assert p.returncode == 0, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["metrics.json", "parameters.ssv", "results.csv", "run.json",
                                                        "system.ssd"]


def test_a_folder_with_files_of_unknown_origin_is_refused_unless_forced(fmu_dir, tmp_path):
    (tmp_path / "results.csv").write_text("time,old\n0,1\n")  # no run.json says which run wrote it
    p = attitude_run(fmu_dir, tmp_path, stop=0.3)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
    assert f"--out {tmp_path}: holds files that no earlier run there wrote: results.csv" in p.stderr
    assert (tmp_path / "results.csv").read_text() == "time,old\n0,1\n"  # untouched
    p = attitude_run(fmu_dir, tmp_path, "--force", stop=0.3)
    assert p.returncode == 0, p.stderr
    assert "--force: kept files that no earlier run" in p.stderr
    header, col = read_csv(tmp_path / "results.csv")
    assert "old" not in header and col["time"][-1] == pytest.approx(0.3, abs=1e-12)


def test_a_rerun_removes_the_files_of_the_run_before_and_says_so(fmu_dir, tmp_path):
    """The stale-file case of issue 27: a csv,mat run with plots, then a 1 s run without them into the same
    folder. Before run records, the old results.mat (and the plots) stayed beside the new results.csv."""
    p = attitude_run(fmu_dir, tmp_path, "--format", "csv,mat", stop=0.3, plots=True)
    assert p.returncode == 0, p.stderr
    first = sorted(x.name for x in tmp_path.iterdir())
    assert "results.mat" in first and any(n.endswith(".png") for n in first)
    p = attitude_run(fmu_dir, tmp_path, stop=0.2)
    assert p.returncode == 0, p.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["metrics.json", "parameters.ssv", "results.csv", "run.json",
                                                        "system.ssd"]
    said = re.search(r"removed the previous run's files from \S+: (.*)", p.stderr)
    assert said and set(said.group(1).split(", ")) == set(first), p.stderr
    (tmp_path / "notes.txt").write_text("mine")  # never removed: no run wrote it
    assert attitude_run(fmu_dir, tmp_path, stop=0.2).returncode == 2 and (tmp_path / "notes.txt").exists()


def test_jacobi_is_different_but_close(gs_run, fmu_dir, tmp_path):
    _, gs_out = gs_run
    p = attitude_run(fmu_dir, tmp_path, "--algorithm", "jacobi")
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["algorithm"] == "jacobi" and doc["status"] == "completed"
    assert doc["order"] == ["plant", "controller", "actuator"]  # SSD order
    _, j = read_csv(tmp_path / "results.csv")
    _, g = read_csv(gs_out / "results.csv")
    np.testing.assert_array_equal(j["time"], g["time"])
    # same start
    for n in ("plant.q[1]", "plant.w[1]", "plant.w[2]"):
        assert j[n][0] == g[n][0]
    for n in ("plant.q[1]", "plant.q[2]", "plant.w[1]", "plant.w[2]", "plant.w[3]"):
        diff = np.abs(j[n] - g[n]).max()
        scale = np.abs(g[n]).max()
        assert diff > 1e-9 * scale, n          # different ...
        assert diff < 0.1 * scale, (n, diff)    # ... but close
    # Jacobi: every input comes from the previous communication point, so the actuator lags the
    # controller by one step
    for i in (1, 2, 3):
        np.testing.assert_array_equal(j[f"actuator.tau[{i}]"][1:], j[f"controller.tau[{i}]"][:-1])


def test_set_changes_the_result(gs_run, fmu_dir, tmp_path):
    _, gs_out = gs_run
    p = attitude_run(fmu_dir, tmp_path, "--set", "plant.w0[1]=0.01")
    assert p.returncode == 0, p.stderr
    _, s = read_csv(tmp_path / "results.csv")
    _, g = read_csv(gs_out / "results.csv")
    assert s["plant.w[1]"][0] == 0.01
    assert g["plant.w[1]"][0] == pytest.approx(np.radians(-0.3), rel=1e-12)
    # the other components of w0 keep their defaults
    assert s["plant.w[2]"][0] == g["plant.w[2]"][0]
    assert not np.allclose(s["controller.tau[1]"], g["controller.tau[1]"])


def test_replace_controller_by_lqr(gs_run, fmu_dir, tmp_path):
    _, gs_out = gs_run
    p = attitude_run(fmu_dir, tmp_path, "--replace", "controller=LQRController")
    assert p.returncode == 0, p.stderr
    assert "warning" not in p.stderr  # LQRController has every parameter the scenario binds
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["status"] == "completed"
    assert doc["metrics"]["torque_effort_Nms"] > 0
    _, lqr = read_csv(tmp_path / "results.csv")
    _, g = read_csv(gs_out / "results.csv")
    assert len(lqr["time"]) == 21
    assert not np.array_equal(lqr["controller.tau[1]"], g["controller.tau[1]"])  # another controller ...
    np.testing.assert_allclose(lqr["plant.w[1]"], g["plant.w[1]"], rtol=1e-3, atol=1e-7)  # ... close to SDRE


def test_replace_warns_about_dropped_bindings(fmu_dir, tmp_path):
    # paper-attitude-hr12 binds actuator.preset = HR12; ThrusterActuator has no preset
    p = cli("run", "paper-attitude-hr12", "--stop-time", 0.5, "--step", 0.1, "--out", tmp_path, "--quiet", "--no-plots",
            "--replace", "actuator=ThrusterActuator", fmu_dir=fmu_dir)
    assert p.returncode == 0, p.stderr
    warnings = [x for x in p.stderr.splitlines() if "warning" in x]
    assert len(warnings) == 1, p.stderr
    assert "--replace actuator" in warnings[0] and "preset" in warnings[0] and "dropped" in warnings[0]
    _, col = read_csv(tmp_path / "results.csv")
    np.testing.assert_array_equal(col["actuator.h_w[1]"], 0.0)  # thrusters now: no wheel momentum


def test_paper_position(fmu_dir, tmp_path):
    p = cli("run", "paper-position", "--stop-time", 100, "--step", 10, "--out", tmp_path, "--quiet",
            fmu_dir=fmu_dir)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stdout + p.stderr
    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["status"] == "completed" and doc["step_s"] == 10.0 and doc["macro_steps"] == 10
    m = doc["metrics"]
    assert set(m) == set(METRIC_DOCS)
    assert m["max_force_N"] > 0 and m["max_force_axis_N"] > 0 and m["force_effort_kNs"] > 0
    assert m["delta_v_mps"] > 0 and m["final_range_m"] > 1e6 and m["final_speed_mps"] > 0
    for k in ATTITUDE_KEYS:
        assert m[k] is None, k
    header, col = read_csv(tmp_path / "results.csv")
    assert [float(x) for x in col["time"]] == [10.0 * k for k in range(11)]
    np.testing.assert_allclose([col[f"plant.r[{i}]"][0] for i in (1, 2, 3)], [960000.0, -590000.0, 3290000.0])
    F = np.column_stack([col[f"controller.F[{i}]"] for i in (1, 2, 3)])
    assert m["max_force_N"] == pytest.approx(np.linalg.norm(F, axis=1).max(), rel=1e-12)
    assert (tmp_path / "relative_position.png").read_bytes()[:8] == PNG
    assert not (tmp_path / "quaternions.png").exists()


def test_decimation(fmu_dir, tmp_path):
    p = attitude_run(fmu_dir, tmp_path, "--decimation", 3)
    assert p.returncode == 0, p.stderr
    _, col = read_csv(tmp_path / "results.csv")
    # every 3rd of the 20 steps, and always the last one
    np.testing.assert_allclose(col["time"], [0.0, 0.3, 0.6, 0.9, 1.2, 1.5, 1.8, 2.0], atol=1e-12)


def test_validate_paper_position(fmu_dir):
    p = cli("validate", "paper-position", fmu_dir=fmu_dir)
    assert p.returncode == 0, p.stderr
    assert "valid" in p.stdout
    assert "3 components, 31 connections" in p.stdout
    assert "paper-position.ssd" in p.stdout


def test_validate_reports_problems(fmu_dir):
    p = cli("validate", "paper-position", "--set", "plant.nosuch=1", "--set", "controller.wheels=maybe",
            fmu_dir=fmu_dir)
    assert p.returncode == 2
    assert "Traceback" not in p.stdout + p.stderr
    assert "2 problems" in p.stderr
    assert "valid" not in p.stdout
    lines = p.stderr.splitlines()
    assert any("plant.nosuch" in x and "no variable 'nosuch'" in x for x in lines)
    assert any("controller.wheels=maybe" in x and "not a Boolean" in x for x in lines)


# ----------------------------------------------------------------------------
# Bad input: exit 2, one line per problem, no traceback, nothing run
# ----------------------------------------------------------------------------
MALFORMED = "malformed.ssd"

BAD = {
    "unknown scenario": (["run", "no-such-scenario"], [["no-such-scenario", "neither a scenario",
                                                        "paper-position"]]),
    "missing ssd": (["run", "{tmp}/missing.ssd"], [["missing.ssd", "neither a scenario", "nor an existing file"]]),
    "malformed xml": (["run", "{tmp}/" + MALFORMED], [[MALFORMED, "malformed XML"]]),
    "unknown variable": (["run", "paper-attitude-thrusters", "--set", "plant.nosuch=1"],
                         [["--set plant.nosuch=1", "component 'plant'", "no variable 'nosuch'"]]),
    "non-numeric value": (["run", "paper-attitude-thrusters", "--set", "plant.chaser_mass=abc"],
                          [["--set plant.chaser_mass=abc", "'abc'", "not a number"]]),
    "no equals": (["run", "paper-attitude-thrusters", "--set", "noequals"],
                  [["--set 'noequals'", "COMPONENT.VARIABLE=VALUE"]]),
    "replace by missing fmu": (["run", "paper-attitude-thrusters", "--replace", "controller=nosuch.fmu"],
                               [["--replace", "'nosuch.fmu'", "neither an FMU file", "LQRController"]]),
    "replace unknown component": (["run", "paper-attitude-thrusters", "--replace", "nosuch=LQRController"],
                                  [["--replace nosuch=", "no component 'nosuch'"]]),
    "replace without equals": (["run", "paper-attitude-thrusters", "--replace", "LQRController"],
                               [["--replace 'LQRController'", "COMPONENT=FMU"]]),
    "step 0": (["run", "paper-attitude-thrusters", "--step", "0"], [["--step", "'0'", "> 0"]]),
    "step negative": (["run", "paper-attitude-thrusters", "--step", "-0.1"], [["--step", "'-0.1'", "> 0"]]),
    "stop-time nan": (["run", "paper-attitude-thrusters", "--stop-time", "nan"], [["--stop-time", "'nan'"]]),
    "not a whole number of steps": (["run", "paper-attitude-thrusters", "--step", "0.3", "--stop-time", "1"],
                                    [["paper-attitude-thrusters", "whole number of steps", "0.3"]]),
    "step longer than the run": (["run", "paper-attitude-thrusters", "--step", "5", "--stop-time", "1"],
                                 [["step", "longer than the run"]]),
    "decimation 0": (["run", "paper-attitude-thrusters", "--decimation", "0"], [["--decimation 0", ">= 1"]]),
    "unknown algorithm": (["run", "paper-attitude-thrusters", "--algorithm", "newton"],
                          [["--algorithm", "newton", "gauss-seidel", "jacobi"]]),
    "two bad --set": (["run", "paper-attitude-thrusters", "--set", "plant.nosuch=1", "--set",
                       "plant.chaser_mass=abc"],
                      [["--set plant.nosuch=1", "no variable 'nosuch'"],
                       ["--set plant.chaser_mass=abc", "not a number"]]),
    "bad --set and bad --replace": (["run", "paper-attitude-thrusters", "--set", "noequals", "--replace",
                                     "controller=nosuch.fmu", "--replace", "nosuch=LQRController"],
                                    [["--set 'noequals'"], ["'nosuch.fmu'", "neither an FMU file"],
                                     ["no component 'nosuch'"]]),
    "three bad --set": (["run", "paper-attitude-thrusters", "--set", "plant.range=1", "--set",
                         "nosuch.x=1", "--set", "controller.riccati_method=1.5"],
                        [["--set plant.range=1", "is an output"], ["--set", "no component 'nosuch'"],
                         ["--set controller.riccati_method=1.5", "not an integer"]]),
}


def problem_lines(stderr):
    """The reported problems: the lines under 'error: N problem(s):', else the 'error:' lines."""
    lines = stderr.splitlines()
    for i, x in enumerate(lines):
        if x.startswith("rendezvous: error: ") and x.rstrip().endswith(("problem:", "problems:")):
            n = int(x.split("error: ")[1].split()[0])
            body = [y for y in lines[i + 1:] if y.startswith("  ")]
            assert len(body) == n, stderr
            return body
    return [x for x in lines if "error:" in x]


def check_bad(p, out, groups):
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stdout + p.stderr
    problems = problem_lines(p.stderr)
    assert len(problems) == len(groups), p.stderr  # one line per problem, all of them
    for words in groups:
        hits = [x for x in problems if all(w in x for w in words)]
        assert len(hits) == 1, (words, p.stderr)
    assert not (Path(out) / "results.csv").exists()
    assert not (Path(out) / "metrics.json").exists()


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input(fmu_dir, tmp_path, case):
    args, groups = BAD[case]
    (tmp_path / MALFORMED).write_text("<ssd:SystemStructureDescription>\n  <ssd:System>\n")
    out = tmp_path / "out"
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    p = cli(*args, "--out", out, "--quiet", "--no-plots", fmu_dir=fmu_dir)
    check_bad(p, out, groups)


def test_malformed_and_unknown_set_are_both_listed(fmu_dir, tmp_path):
    p = cli("run", "paper-attitude-thrusters", "--set", "noequals", "--set", "plant.nosuch=1", "--out", tmp_path,
            "--quiet", "--no-plots", fmu_dir=fmu_dir)
    check_bad(p, tmp_path, [["--set 'noequals'"], ["--set plant.nosuch=1", "no variable 'nosuch'"]])


def test_validate_lists_set_and_replace_problems(fmu_dir, tmp_path):
    p = cli("validate", "paper-attitude-thrusters", "--set", "noequals", "--replace", "controller=nosuch.fmu",
            fmu_dir=fmu_dir)
    check_bad(p, tmp_path, [["--set 'noequals'"], ["'nosuch.fmu'", "neither an FMU file"]])


def test_unknown_fmu_name_is_not_built(fmu_dir, tmp_path):
    before = sorted(p.name for p in fmu_dir.iterdir())
    p = cli("run", "paper-attitude-thrusters", "--replace", "controller=NoSuchController", "--out", tmp_path,
            "--quiet", fmu_dir=fmu_dir)
    assert p.returncode == 2
    assert sorted(p.name for p in fmu_dir.iterdir()) == before


# ----------------------------------------------------------------------------
# A third-party FMU (pythonfmu) that fails in the middle of the run
# ----------------------------------------------------------------------------
BOOM = '''
import os

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class UReal(Real):
    """A pythonfmu Real with a unit attribute (pythonfmu 0.7 cannot declare one)."""

    def __init__(self, name, unit=None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self):
        node = super().to_xml()
        if self.unit:
            node.find("Real").set("unit", self.unit)
        return node


UNITS = {UNITS!r}


class {NAME}(Fmi2Slave):
    """An actuator that passes tau_cmd through and fails once the time reaches 1 s."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.vals = {{f"{{n}}[{{i}}]": 0.0 for n in ("tau_cmd", "tau", "h_w") for i in (1, 2, 3)}}
        self.sat = False
        for base, caus in (("tau_cmd", Fmi2Causality.input), ("tau", Fmi2Causality.output),
                           ("h_w", Fmi2Causality.output)):
            for i in (1, 2, 3):
                n = f"{{base}}[{{i}}]"
                kw = dict(start=0.0) if caus == Fmi2Causality.input else {{}}
                self.register_variable(UReal(n, unit=UNITS.get(base), causality=caus,
                                             variability=Fmi2Variability.continuous,
                                             getter=self._getter(n), setter=self._setter(n), **kw))
        self.register_variable(Boolean("saturated", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: self.sat, setter=lambda v: setattr(self, "sat", v)))

    def _getter(self, n):
        return lambda: self.vals[n]

    def _setter(self, n):
        def set_(v):
            self.vals[n] = v
        return set_

    def do_step(self, current_time, step_size):
        if current_time >= 1.0:
            raise RuntimeError("boom")
        for i in (1, 2, 3):
            self.vals[f"tau[{{i}}]"] = self.vals[f"tau_cmd[{{i}}]"]
        return True

    def terminate(self):
        marker = os.environ.get("BOOM_MARKER")
        if marker:
            with open(marker, "a") as fh:
                fh.write("fmi2Terminate\\n")
'''


def build_boom(folder, name, units):
    from pythonfmu.builder import FmuBuilder

    script = folder / f"{name}.py"
    script.write_text(textwrap.dedent(BOOM).format(NAME=name, UNITS=units))
    return Path(FmuBuilder.build_FMU(script, dest=folder))


@pytest.fixture(scope="module")
def boom(tmp_path_factory):
    """The failing actuator, with the same units as ThrusterActuator."""
    return build_boom(tmp_path_factory.mktemp("boom"), "BoomActuator",
                      {"tau_cmd": "N.m", "tau": "N.m", "h_w": "N.m.s"})


@pytest.fixture(scope="module")
def unitless_boom(tmp_path_factory):
    """The failing actuator as pythonfmu builds it: no units."""
    return build_boom(tmp_path_factory.mktemp("boom_nounit"), "UnitlessActuator", {})


@pytest.fixture(scope="module")
def failed_run(fmu_dir, boom, tmp_path_factory):
    out = tmp_path_factory.mktemp("failed")
    marker = out.parent / (out.name + ".marker")
    # jacobi: the FMU declares no output dependencies (= all), so Gauss-Seidel sees an algebraic loop
    p = cli("run", "paper-attitude-thrusters", "--stop-time", 2, "--step", 0.1, "--out", out, "--quiet", "--no-plots",
            "--algorithm", "jacobi", "--replace", f"actuator={boom}", fmu_dir=fmu_dir,
            env={"BOOM_MARKER": str(marker)})
    return p, out, marker


def test_the_third_party_fmu_is_valid(fmu_dir, boom):
    p = cli("validate", "paper-attitude-thrusters", "--replace", f"actuator={boom}", fmu_dir=fmu_dir)
    assert p.returncode == 0, p.stderr
    assert "valid" in p.stdout


def test_failing_fmu_is_reported(failed_run):
    p, out, _ = failed_run
    assert p.returncode not in (0, 2), p.stderr  # a failed run, not bad input (exit status: see below)
    assert "Traceback" not in p.stdout + p.stderr
    err = [x for x in p.stderr.splitlines() if "error:" in x]
    assert len(err) == 1, p.stderr
    assert "the run failed" in err[0]
    assert "actuator" in err[0] and "fmi2DoStep" in err[0] and "t = 1.0" in err[0]
    assert "results up to t = 1 s" in p.stderr and str(out / "results.csv") in p.stderr
    assert "failed: 10 macro steps to t = 1 s" in p.stdout


def test_failing_fmu_keeps_the_results_so_far(failed_run):
    p, out, _ = failed_run
    _, col = read_csv(out / "results.csv")
    assert [float(x) for x in col["time"]] == [k * 0.1 for k in range(11)]  # up to t = 1.0, the failing step
    # the actuator did pass the torque through until then (one step behind the controller: jacobi)
    np.testing.assert_array_equal(col["actuator.tau[1]"][1:], col["controller.tau[1]"][:-1])
    assert np.any(col["actuator.tau[1]"] != 0)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["status"] == "failed"
    assert "actuator" in doc["error"] and "fmi2DoStep" in doc["error"] and "t = 1.0" in doc["error"]
    assert doc["end_time_s"] == 1.0 and doc["macro_steps"] == 10 and doc["algorithm"] == "jacobi"
    assert doc["metrics"]["torque_effort_Nms"] > 0  # metrics of what was recorded


def test_failing_fmu_exit_status_is_1(failed_run):
    p, out, marker = failed_run
    # no FMI call on the instance after its fatal error (FMI 2.0, 2.1.3: fmi2Fatal)
    assert not marker.exists(), marker.read_text()
    assert p.returncode == 1, (p.returncode, p.stderr)


def test_failing_fmu_debug_shows_its_log(fmu_dir, boom, tmp_path):
    p = cli("--debug", "run", "paper-attitude-thrusters", "--stop-time", 2, "--step", 0.1, "--out", tmp_path, "--quiet",
            "--no-plots", "--algorithm", "jacobi", "--replace", f"actuator={boom}", fmu_dir=fmu_dir)
    assert "fmi2DoStep" in p.stderr and "boom" in p.stderr
    assert json.loads((tmp_path / "metrics.json").read_text())["status"] == "failed"


def test_algebraic_loop_needs_jacobi(fmu_dir, boom, tmp_path):
    p = cli("run", "paper-attitude-thrusters", "--stop-time", 2, "--step", 0.1, "--out", tmp_path, "--quiet", "--no-plots",
            "--replace", f"actuator={boom}", fmu_dir=fmu_dir)
    check_bad(p, tmp_path, [["algebraic loop", "actuator", "--algorithm jacobi"]])


def test_unitless_third_party_fmu_can_replace_the_actuator(fmu_dir, unitless_boom):
    p = cli("validate", "paper-attitude-thrusters", "--replace", f"actuator={unitless_boom}", fmu_dir=fmu_dir)
    assert p.returncode == 0, p.stderr
    assert "valid" in p.stdout


def test_docking_is_measured_in_every_run_and_said(fmu_dir, tmp_path):
    """Without --stop-when-docked, metrics.json's docked_at_s is the first recorded time at which the range is
    below 0.05 m and the speed below 1 mm/s (recomputed here from results.csv), and the console says it."""
    import json

    p = cli("run", "docking-6dof", "--out", str(tmp_path), "--quiet", "--no-plots", fmu_dir=fmu_dir)
    assert p.returncode == 0, p.stderr
    doc = json.loads((tmp_path / "metrics.json").read_text())
    with open(tmp_path / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    first = next(float(r["time"]) for r in rows
                 if math.hypot(*[float(r[f"plant.r[{i}]"]) for i in (1, 2, 3)]) < 0.05
                 and math.hypot(*[float(r[f"plant.v[{i}]"]) for i in (1, 2, 3)]) < 1e-3)
    assert doc["docked_at_s"] == first and doc["status"] == "completed"
    assert f"docked at t = {first:g} s" in p.stdout
    # a start inside 1 km says so
    assert "time_to_1km_s                0 (the run started inside 1 km: initial range 59.16 m)" in p.stdout


def test_thresholds_never_reached_are_printed_as_not_reached(fmu_dir, tmp_path):
    p = cli("run", "paper-position", "--stop-time", "100", "--out", str(tmp_path), "--quiet", "--no-plots",
            fmu_dir=fmu_dir)
    assert p.returncode == 0, p.stderr
    for k in ("time_to_1km_s", "time_to_10m_s", "time_to_1m_s", "target_periods_at_1m"):
        assert re.search(rf"^  {k} +not reached$", p.stdout, flags=re.M), (k, p.stdout)
    assert "settling_time_s" not in p.stdout  # no attitude control: does not apply


def test_a_replacement_lacking_ports_reports_each_once_with_vectors_grouped(fmu_dir):
    p = cli("validate", "paper-attitude-thrusters", "--replace", "plant=ThrusterActuator", fmu_dir=fmu_dir)
    assert p.returncode == 2
    lines = [x.strip() for x in p.stderr.splitlines() if x.startswith("  ")]
    assert p.stderr.count("error: 9 problems") == 1 and len(lines) == 9, p.stderr
    assert len(set(lines)) == len(lines)
    assert ("--replace plant=ThrusterActuator: the new FMU has no output 'q[1..4]', which the system connects "
            "(plant.q[1..4] -> controller.q[1..4]): that input would keep its start value") in lines
    assert not any("has no variable" in x for x in lines)  # not a second time, from the connections' check


def test_plots_drawn_later_and_results_for_matlab(fmu_dir, tmp_path):
    """run --no-plots --format csv,mat, then rendezvous plot: the plots a run draws, and results.mat holding
    results.csv's data under MATLAB names with the FMI names beside them."""
    import scipy.io

    out, again = tmp_path / "run", tmp_path / "drawn"
    p = cli("run", "paper-attitude-hr12", "--stop-time", "4", "--no-plots", "--format", "csv,mat", "--out", out,
            "--quiet", fmu_dir=fmu_dir)
    assert p.returncode == 0, p.stderr
    assert not list(out.glob("*.png")) and \
        f"results: {out}/results.csv, {out}/results.mat, {out}/metrics.json\n" in p.stdout
    header, cols = read_csv(out / "results.csv")
    mat = scipy.io.loadmat(out / "results.mat", squeeze_me=True)
    names = {str(k): str(v) for k, v in zip(mat["fmi_names"].dtype.names, mat["fmi_names"].item())}
    for matlab, fmi in names.items():
        if fmi in cols:
            assert np.array_equal(np.ravel(mat[matlab]), cols[fmi]), fmi
    assert set(header) <= set(names.values())
    q = cli("plot", out / "results.csv", "--out", again)
    assert q.returncode == 0, q.stderr
    ref = tmp_path / "ref"
    r = cli("run", "paper-attitude-hr12", "--stop-time", "4", "--out", ref, "--quiet", fmu_dir=fmu_dir)
    assert r.returncode == 0
    assert sorted(x.name for x in again.glob("*.png")) == sorted(x.name for x in ref.glob("*.png")) != []
    bad = cli("plot", tmp_path / "nothing-here")
    assert bad.returncode == 2 and "nothing-here" in bad.stderr and "Traceback" not in bad.stderr
