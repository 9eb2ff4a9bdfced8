"""The FMI Cross-Check layout (fmus.crosscheck): the rules' files, fmpy's validator, and references that
the models reproduce bit for bit (and, independently, momentum and clipping laws)."""

import importlib.metadata
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import read_csv as fmpy_read_csv
from fmpy.cross_check.validate_vendor_repo import validate_repo, validate_test_fmu
from fmpy.util import read_ref_opt_file

from fmus.build import FMUS
from fmus.crosscheck import EXPERIMENTS, write_cross_check
from models.components import COMPONENTS
from models.plant import PlantParams, RelativeMotionPlant

ROOT = Path(__file__).resolve().parents[2]
NAMES = list(FMUS)
# fmpy.cross_check imports scipy.ndimage.filters (deprecated in SciPy): not ours to fix
pytestmark = pytest.mark.filterwarnings("ignore:Please import:DeprecationWarning")


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    """The layout as ``rendezvous build --cross-check`` writes it: every FMU built into its folder."""
    root = tmp_path_factory.mktemp("xc")
    return root, write_cross_check(root)


def model_dir(tree, name):
    return tree[1] / name


def read(path):
    """(names, rows) with our own reader: the header's quoted names, then float rows."""
    lines = Path(path).read_text().splitlines()
    assert all(not line.endswith(",") for line in lines), path
    header = lines[0].split(",")
    assert all(re.fullmatch(r'"[^"]+"', h) for h in header), header  # quoted names
    names = [h[1:-1] for h in header]
    rows = [[float(x) for x in line.split(",")] for line in lines[1:]]
    assert all(len(r) == len(names) for r in rows)
    return names, np.array(rows)


def held_inputs(names, rows):
    """The input vector that holds from each communication point: the last row of each time."""
    out = {}
    for r in rows:
        out[r[0]] = dict(zip(names[1:], r[1:]))
    return sorted(out), [out[t] for t in sorted(out)]


def test_layout_and_files(tree):
    root, base = tree
    version = importlib.metadata.version("rendezvous-fmu")
    assert version == tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert base == root / "fmus" / "2.0" / "cs" / "linux64" / "rendezvous-fmu" / version
    assert sorted(p.name for p in base.iterdir()) == sorted(NAMES) and len(NAMES) == 5
    for name in NAMES:
        files = sorted(p.name for p in model_dir(tree, name).iterdir())
        assert files == sorted([f"{name}.fmu", f"{name}_in.csv", f"{name}_ref.csv", f"{name}_ref.opt",
                                "README.txt"]), files
        assert "notCompliantWithLatestRules" not in files and "passed" not in files
        md = read_model_description(str(model_dir(tree, name) / f"{name}.fmu"))
        assert md.fmiVersion == "2.0" and md.coSimulation is not None and md.modelName == name
        readme = (model_dir(tree, name) / "README.txt").read_text()
        assert name in readme and version in readme and "CPython 3.11" in readme


def test_fmpy_validate_vendor_repo_reports_no_problems(tree):
    root, base = tree
    fmus, results, problems = validate_repo(str(root))
    assert (fmus, results, problems) == (5, 0, [])
    for name in NAMES:
        assert validate_test_fmu(str(model_dir(tree, name))) == []


def test_the_validator_would_see_a_bad_file(tree, tmp_path):
    """The check above can fail: a reference column that is no variable of the FMU is reported."""
    import shutil

    d = tmp_path / "fmus" / "2.0" / "cs" / "linux64" / "rendezvous-fmu" / "0" / "ThrusterActuator"
    shutil.copytree(model_dir(tree, "ThrusterActuator"), d)
    ref = d / "ThrusterActuator_ref.csv"
    ref.write_text(ref.read_text().replace('"tau[1]"', '"torque[1]"', 1))
    _, _, problems = validate_repo(str(tmp_path))
    assert len(problems) == 1 and "Variable 'torque[1]' does not exist" in problems[0]


@pytest.mark.parametrize("name", NAMES)
def test_csv_and_opt_follow_the_rules(tree, name):
    d = model_dir(tree, name)
    exp = EXPERIMENTS[name]
    md = read_model_description(str(d / f"{name}.fmu"))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    outputs = {v.name: v.type for v in md.modelVariables if v.causality == "output"}
    # _ref.opt: exactly the rules' "Key, value" lines, read by fmpy as the cross-check does
    opt_lines = (d / f"{name}_ref.opt").read_text().splitlines()
    assert [line.split(", ")[0] for line in opt_lines] == ["StartTime", "StopTime", "StepSize", "RelTol",
                                                           "OutputIntervalLength"]
    opt = read_ref_opt_file(str(d / f"{name}_ref.opt"))
    assert (opt["StartTime"], opt["StopTime"], opt["StepSize"], opt["OutputIntervalLength"]) == \
        (exp.start, exp.stop, exp.step, exp.step)
    assert 0 < opt["RelTol"] <= 1e-4
    # _in.csv: every input of the model description, a row at every communication point
    names, rows = read(d / f"{name}_in.csv")
    assert names == ["time"] + inputs
    times, _ = held_inputs(names, rows)
    assert times == [exp.start + k * exp.step for k in range(exp.n + 1)]
    assert np.all(np.diff(rows[:, 0]) >= 0)
    # _ref.csv: at most 10 outputs, StartTime to StopTime, a few hundred rows at most
    names, ref = read(d / f"{name}_ref.csv")
    assert names[0] == "time" and 1 <= len(names) - 1 <= 10 and set(names[1:]) <= set(outputs)
    assert ref[0, 0] == exp.start and ref[-1, 0] == exp.stop and np.all(np.diff(ref[:, 0]) > 0)
    assert 50 <= len(ref) <= 500
    for j, n in enumerate(names[1:], 1):
        if outputs[n] == "Boolean":
            assert set(ref[:, j]) <= {0.0, 1.0}
    assert np.all(np.isfinite(ref))
    for f in (f"{name}_in.csv", f"{name}_ref.csv"):
        assert (d / f).stat().st_size < 1_000_000
        fmpy_read_csv(str(d / f), variable_names=[v.name for v in md.modelVariables])  # fmpy's own reader


def test_plant_reference_is_the_models_run_bit_for_bit(tree):
    d = model_dir(tree, "RelativeMotionPlant")
    names, rows = read(d / "RelativeMotionPlant_in.csv")
    times, held = held_inputs(names, rows)
    rnames, ref = read(d / "RelativeMotionPlant_ref.csv")
    p = RelativeMotionPlant(PlantParams())
    vec = lambda u, port: np.array([u[f"{port}[{i}]"] for i in (1, 2, 3)])  # noqa: E731
    for k, t in enumerate(times):
        o = p.outputs(t)
        want = np.concatenate((o["r"], o["v"], o["q"]))
        assert ref[k, 0] == t and np.array_equal(ref[k, 1:], want), (k, t)
        if k + 1 < len(times):
            u = held[k]
            p.do_step(t, EXPERIMENTS["RelativeMotionPlant"].step, F=vec(u, "F"), tau=vec(u, "tau"), h_w=vec(u, "h_w"),
                      F_dist=vec(u, "F_dist"), tau_dist=vec(u, "tau_dist"))
    # the inputs are what the README says: the burn ends at 500 s (two rows there), the torque stays
    assert held[49]["F[1]"] == 25.0 and held[50]["F[1]"] == 0.0 and held[50]["tau[1]"] == 0.05
    assert list(rows[:, 0]).count(500.0) == 2
    assert np.allclose(np.linalg.norm(ref[:, 7:11], axis=1), 1.0, rtol=0, atol=1e-14)


@pytest.mark.parametrize("name", ["SDREController", "LQRController", "ReactionWheelActuator",
                                  "ThrusterActuator"])
def test_reference_is_the_component_run_bit_for_bit(tree, name):
    """The FMU's reference equals models.components' computation: at t_k the inputs of t_k, the outputs,
    then the step."""
    d = model_dir(tree, name)
    names, rows = read(d / f"{name}_in.csv")
    times, held = held_inputs(names, rows)
    rnames, ref = read(d / f"{name}_ref.csv")
    c = COMPONENTS[name]()
    c.initialize(0.0)
    for k, t in enumerate(times):
        for n, x in held[k].items():
            base, idx = (n.split("[")[0], int(n.split("[")[1][:-1]) - 1) if "[" in n else (n, None)
            if idx is None:
                c.values[base] = np.array(x)
            else:
                c.values[base].flat[idx] = x
        c.compute_outputs(t)
        got = [float(c.values[n.split("[")[0]].flat[int(n.split("[")[1][:-1]) - 1]) if "[" in n
               else float(bool(c.values[n])) for n in rnames[1:]]
        assert ref[k, 0] == t and list(ref[k, 1:]) == got, (name, k, t)
        if k + 1 < len(times):
            c.step(t, EXPERIMENTS[name].step)  # the communication step, as the FMU got it


def test_actuator_references_obey_their_laws(tree):
    """Independent of the models' code: unlimited thrusters apply the command, wheels' momentum is minus the
    time integral of the applied torque (piecewise constant), and 6 N.m is beyond the HR0610's 5 N.m."""
    names, cmd = read(model_dir(tree, "ThrusterActuator") / "ThrusterActuator_in.csv")
    _, held = held_inputs(names, cmd)
    u = np.array([[h[f"tau_cmd[{i}]"] for i in (1, 2, 3)] for h in held])
    rn, thr = read(model_dir(tree, "ThrusterActuator") / "ThrusterActuator_ref.csv")
    assert np.array_equal(thr[:, 1:4], u) and not thr[:, 4:8].any()
    rn, rw = read(model_dir(tree, "ReactionWheelActuator") / "ReactionWheelActuator_ref.csv")
    h = EXPERIMENTS["ReactionWheelActuator"].step
    momentum = -np.concatenate(([np.zeros(3)], np.cumsum(rw[:-1, 1:4] * h, axis=0)))
    assert np.allclose(rw[:, 4:7], momentum, rtol=0, atol=1e-9)
    sat = rw[:, 7] == 1.0
    assert sat.any() and np.array_equal(sat, np.any(np.abs(u) > 5.0, axis=1))
    assert np.all(np.abs(rw[:, 1:4]) <= 5.0 + 1e-12)


def test_controller_inputs_are_the_plants_free_motion(tree):
    names, rows = read(model_dir(tree, "SDREController") / "SDREController_in.csv")
    times, held = held_inputs(names, rows)
    p = RelativeMotionPlant(PlantParams())
    for k, t in enumerate(times):
        o = p.outputs(t)
        assert [held[k][f"r[{i}]"] for i in (1, 2, 3)] == list(o["r"])
        assert [held[k][f"q[{i}]"] for i in (1, 2, 3, 4)] == list(o["q"]) and held[k]["r_T"] == o["r_T"]
        if k + 1 < len(times):
            p.do_step(t, EXPERIMENTS["SDREController"].step)
    assert held[0]["r[1]"] == 960000.0 and held[-1]["r[1]"] != held[0]["r[1]"]
    _, a = read(model_dir(tree, "LQRController") / "LQRController_in.csv")
    assert np.array_equal(a, rows)


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_as_importer_passes_the_reference(tree, name):
    """What an importing tool does: fmpy's simulate_fmu with the _in.csv and the _ref.opt, compared with
    the cross-check's own comparison."""
    d = model_dir(tree, name)
    opt = read_ref_opt_file(str(d / f"{name}_ref.opt"))
    reference = fmpy_read_csv(str(d / f"{name}_ref.csv"))
    signals = fmpy_read_csv(str(d / f"{name}_in.csv"))
    result = simulate_fmu(str(d / f"{name}.fmu"), start_time=opt["StartTime"], stop_time=opt["StopTime"],
                          step_size=opt["StepSize"], output_interval=opt["StepSize"], input=signals,
                          output=list(reference.dtype.names[1:]))
    assert validate_result(result, reference, opt["StartTime"], opt["StopTime"]) is None
    # and the comparison can fail: a reference column 50 % off is outside its band
    worse = reference.copy()
    col = next(n for n in reference.dtype.names[1:] if np.ptp(reference[n]) > 0)
    worse[col] = reference[col] * 1.5 + np.ptp(reference[col])
    assert "outside epsilon band" in validate_result(result, worse, opt["StartTime"], opt["StopTime"])


def test_copies_given_fmus_and_names_a_missing_one(tree, fmu_dir, tmp_path):
    base = write_cross_check(tmp_path / "copy", fmu_dir=fmu_dir)
    for name in NAMES:
        assert (base / name / f"{name}.fmu").read_bytes() == (fmu_dir / f"{name}.fmu").read_bytes()
        for f in (f"{name}_in.csv", f"{name}_ref.csv", f"{name}_ref.opt", "README.txt"):
            assert (base / name / f).read_bytes() == (model_dir(tree, name) / f).read_bytes(), f
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "RelativeMotionPlant.fmu").write_bytes((fmu_dir / "RelativeMotionPlant.fmu").read_bytes())
    with pytest.raises(FileNotFoundError, match=r"has no SDREController\.fmu, .*ThrusterActuator\.fmu"):
        write_cross_check(tmp_path / "x", fmu_dir=empty)
    assert not (tmp_path / "x").exists()


def test_row_counts_are_small():
    for name, exp in EXPERIMENTS.items():
        assert exp.n + 1 <= 500 and len(exp.outputs) <= 10, name
        assert math.isclose(exp.start + exp.n * exp.step, exp.stop, rel_tol=0, abs_tol=1e-12)
