"""The packed scenarios in other FMI tools: libcosim, Ecos (in process and its native CLI), fmpy.

Every tool here uses Jacobi exchange, so each is compared with this master's
``jacobi`` run at the same step (tight: the same FMUs and the same exchange),
and with its ``gauss-seidel`` run (within the co-simulation error, which is
first order in the step). No mocks: the tools are the PyPI packages.
"""

import os
import subprocess
import sys

import numpy as np
import pytest

from orchestrator import interop
from orchestrator.run import run_system
from orchestrator.system import load_system, pack


def _missing(tool):
    """Why ``tool`` cannot run here (None when it can): each test skips for the tools it needs, no others."""
    import importlib.util

    if tool == "libcosim":
        if importlib.util.find_spec("libcosimpy") is None:
            return "libcosimpy is not installed (it is in the test extra: run .ci/setup)"
    elif tool == "ecos":
        try:
            interop.import_ecospy()  # also loads the native library: libtbb
        except interop.ToolUnavailableError as exc:
            return f"{exc} (ecospy is in the test extra: run .ci/setup)"
    elif tool == "ecos-cli":
        spec = importlib.util.find_spec("ecospy")
        if spec is None or not spec.submodule_search_locations:
            return "ecospy is not installed: no native ecos program (run .ci/setup)"
        if not os.path.isfile(os.path.join(list(spec.submodule_search_locations)[0], "binaries", "ecos")):
            return "this ecospy wheel has no native ecos program"
    elif tool == "fmpy":
        if importlib.util.find_spec("fmpy") is None:
            return "fmpy is not installed"
    else:
        raise ValueError(tool)
    return None


def needs(*tools):
    """Skip the test, with the reason, when any of ``tools`` is unavailable."""
    reasons = [r for r in map(_missing, tools) if r]
    return pytest.mark.skipif(bool(reasons), reason="; ".join(reasons))


#: scenario, stop time [s] (short: the tools and this master are compared step by step)
CASES = {"paper-attitude-hr12": 4.0, "paper-position": 2000.0, "docking-6dof": 20.0}
TIGHT = 1e-12  # relative to each variable's largest magnitude, plus this absolute floor
FLOOR = 1e-12


class Case:
    def __init__(self, name, stop, fmu_dir, root):
        self.name, self.stop = name, stop
        self.ssp = pack(name, root / f"{name}.ssp", str(fmu_dir), log=lambda m: None)
        with load_system(self.ssp, fmu_dir=str(fmu_dir), log=lambda m: None) as system:
            mds = system.model_descriptions
            self.step = system.spec.step
        self.variables = interop.real_outputs(mds)
        self.feedthrough = interop.feedthrough_outputs(mds)
        self.ours = {}
        for algo in ("jacobi", "gauss-seidel"):
            self.ours[algo] = run_system(self.ssp, out_dir=str(root / f"{name}-{algo}"), stop_time=stop,
                                         algorithm=algo, fmu_dir=str(fmu_dir), progress=False,
                                         plots=False, log=lambda m: None).columns
        self.runs = {}

    def tool(self, tool):
        if tool not in self.runs:
            self.runs[tool] = interop.run_tool(tool, self.ssp, self.stop, self.step, self.variables)
        return self.runs[tool]

    def diffs(self, tool, algo="jacobi"):
        ahead = self.feedthrough if tool in interop.SHOWS_FEEDTHROUGH_AHEAD else ()
        tr = self.tool(tool)
        return interop.compare(self.ours[algo], tr.columns, [v for v in self.variables if v in tr.columns],
                               self.step, ahead)


@pytest.fixture(scope="module")
def cases(fmu_dir, tmp_path_factory):
    root = tmp_path_factory.mktemp("interop")
    return {name: Case(name, stop, fmu_dir, root) for name, stop in CASES.items()}


def _worst(diffs, floor):
    bad = {v: d for v, d in diffs.items() if not v.startswith("_") and d["max_abs"] > floor + TIGHT * d["scale"]}
    return sorted(bad.items(), key=lambda kv: -kv[1]["max_abs"])[:5]


@pytest.mark.parametrize("tool", [pytest.param(t, marks=needs(t)) for t in ("libcosim", "ecos")])
@pytest.mark.parametrize("case", list(CASES))
def test_tool_matches_our_jacobi_tightly(cases, case, tool):
    c = cases[case]
    d = c.diffs(tool)
    n = int(round(c.stop / c.step))
    assert d["_samples"] >= n  # every step compared (libcosim has no t = 0 row)
    assert len([v for v in d if not v.startswith("_")]) == len(c.variables)
    assert _worst(d, FLOOR) == []


@needs("ecos-cli")
@pytest.mark.parametrize("case", list(CASES))
def test_ecos_native_program_matches_to_its_print_precision(cases, case):
    """``ecos simulate`` (C++), run with no LD_PRELOAD and no PYTHONPATH, agrees to its 6 printed decimals."""
    c = cases[case]
    d = c.diffs("ecos-cli")
    assert d["_samples"] >= int(round(c.stop / c.step)) - 1
    # half a unit in the 6th decimal, plus the rounding of a double near 1e7 m
    assert _worst(d, 5.0e-7 + 1e-9) == []


@needs("libcosim", "ecos", "ecos-cli")
def test_bindings_are_applied_by_libcosim_and_ecos(cases):
    """The HR12 archive's bindings: wheels limited to 0.2 N.m, position control off."""
    c = cases["paper-attitude-hr12"]
    for tool in ("libcosim", "ecos", "ecos-cli"):
        cols = c.tool(tool).columns
        assert np.max(np.abs(cols["actuator.tau[1]"])) == pytest.approx(0.2, abs=1e-6), tool
        assert np.max(np.abs(cols["controller.F[1]"])) == 0.0, tool


@needs("libcosim")
def test_gauss_seidel_differs_by_the_first_order_cosimulation_error(cases, fmu_dir, tmp_path):
    """Against our Gauss-Seidel the tools differ by the splitting error: small, and halved with the step."""
    c = cases["paper-attitude-hr12"]
    plant = [v for v in c.variables if v.startswith("plant.w[")]
    err = {}
    for h in (c.step, c.step / 2):
        jac = interop.run_libcosim(c.ssp, 2.0, h, plant).columns
        gs = run_system(c.ssp, out_dir=str(tmp_path / f"gs{h}"), stop_time=2.0, step=h, fmu_dir=str(fmu_dir),
                        progress=False, plots=False, log=lambda m: None).columns
        d = interop.compare(gs, jac, plant, h)
        err[h] = max(d[v]["max_abs"] for v in plant)
        scale = max(d[v]["scale"] for v in plant)
        assert err[h] < 0.02 * scale
    ratio = err[c.step / 2] / err[c.step]
    assert 0.4 < ratio < 0.6, ratio


@needs("fmpy")
def test_fmpy_ssp_ignores_the_bindings(cases):
    """fmpy.ssp runs the archive, but with each FMU's own start values: position control stays on."""
    c = cases["paper-attitude-hr12"]
    tr = c.tool("fmpy")
    assert "bindings ignored" in tr.note
    assert np.max(np.abs(tr.columns["controller.F[1]"])) > 1.0  # the binding control_position=false is not applied
    assert np.all(np.isfinite(tr.columns["plant.w[1]"]))


@needs("fmpy")
@pytest.mark.parametrize("name", ["RelativeMotionPlant", "SDREController", "ReactionWheelActuator",
                                  "LQRController", "ThrusterActuator"])
def test_each_fmu_alone_in_the_fmpy_command(fmu_dir, tmp_path, name):
    out = tmp_path / f"{name}.csv"
    fmpy = os.path.join(os.path.dirname(sys.executable), "fmpy")
    p = subprocess.run([fmpy, "simulate", str(fmu_dir / f"{name}.fmu"), "--stop-time", "2",
                        "--output-file", str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    lines = out.read_text().splitlines()
    assert len(lines) >= 3 and lines[0].startswith('"time"')
    assert "nan" not in out.read_text().lower()


@needs("ecos-cli")
def test_ecos_native_program_reports_a_bad_archive(tmp_path):
    bad = tmp_path / "broken.ssp"
    bad.write_bytes(b"not a zip archive")
    with pytest.raises(interop.ToolRunError, match="ecos-cli exited"):
        interop.run_ecos_cli(str(bad), 1.0, 0.5, ["plant.r[1]"])


def _with_stale_fmu(ssp, out, member="resources/ThrusterActuator.fmu"):
    """A copy of the archive ``ssp`` whose ``member`` FMU has a model description of another GUID."""
    import io
    import zipfile

    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == member:
                buf = io.BytesIO()
                with zipfile.ZipFile(io.BytesIO(data)) as f, zipfile.ZipFile(buf, "w") as g:
                    for i in f.infolist():
                        d = f.read(i)
                        if i.filename == "modelDescription.xml":
                            guid = d.decode().split(' guid="', 1)[1].split('"', 1)[0]
                            d = d.replace(guid.encode(), b"{00000000-0000-5000-8000-000000000bad}")
                        g.writestr(i, d)
                data = buf.getvalue()
            dst.writestr(info, data)
    return out


@pytest.mark.parametrize("tool", [pytest.param(t, marks=needs(t)) for t in ("ecos", "ecos-cli")])
def test_ecos_with_an_fmu_that_cannot_start_is_an_error_not_a_run_of_zeros(fmu_dir, tmp_path, tool):
    """Ecos (in process and its program) carries on after a failed fmi2Instantiate and exits 0 with the
    instance's outputs at zero; the FMU's stderr line makes the run fail with the FMU's reason."""
    ssp = pack("paper-attitude-thrusters", tmp_path / "pat.ssp", str(fmu_dir), log=lambda m: None)
    stale = _with_stale_fmu(ssp, tmp_path / "stale.ssp")
    with pytest.raises(interop.ToolRunError, match=r"could not start:\n.*is not this FMU's GUID"):
        interop.run_tool(tool, str(stale), 0.2, 0.04, ["plant.w[1]", "actuator.tau[1]"])


@needs("libcosim", "ecos", "ecos-cli")
def test_crosscheck_command(fmu_dir, tmp_path):
    """`rendezvous crosscheck` prints each tool's largest difference and writes crosscheck.json; it leaves nothing
    in the temporary folder: not Ecos' extraction of the archive (``ecos_ssp_<uuid>``, which Ecos itself leaves),
    neither in its ``$TMPDIR`` nor, from the ``ecos`` program run with an environment of its own, in the system's
    temporary folder."""
    import glob
    import json
    import time
    import zipfile

    exe = os.path.join(os.path.dirname(sys.executable), "rendezvous")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    system_tmp = "/tmp" if os.path.isdir("/tmp") else None
    before = set(glob.glob(os.path.join(system_tmp, "ecos_ssp_*"))) if system_tmp else set()
    t0 = time.time()
    out = tmp_path / "out"
    p = subprocess.run([exe, "crosscheck", "paper-attitude-thrusters", "--stop-time", "0.4", "--tool", "libcosim",
                        "--tool", "ecos", "--tool", "ecos-cli", "--fmu-dir", str(fmu_dir), "--out", str(out)],
                       capture_output=True, text=True, timeout=600, env=dict(os.environ, TMPDIR=str(tmp)))
    assert p.returncode == 0, p.stderr
    assert "libcosim 0.0.6 vs jacobi" in p.stdout and "ecos 0.7.2 vs jacobi" in p.stdout and "ecos-cli" in p.stdout

    doc = json.loads((out / "crosscheck.json").read_text())
    assert doc["tools"]["libcosim"]["vs_jacobi"]["max_abs"] < 1e-12
    assert doc["tools"]["ecos-cli"]["vs_jacobi"]["max_abs"] <= 5.1e-7
    assert sorted(os.listdir(tmp)) == []
    if system_tmp:  # a folder that another process made meanwhile holds another archive (or was made before)
        ssd = zipfile.ZipFile(out / "paper-attitude-thrusters.ssp").read("SystemStructure.ssd")
        ours = []
        for d in set(glob.glob(os.path.join(system_tmp, "ecos_ssp_*"))) - before:
            try:
                if os.stat(d).st_mtime >= t0 - 1 and open(os.path.join(d, "SystemStructure.ssd"), "rb").read() == ssd:
                    ours.append(d)
            except OSError:
                pass
        assert ours == [], f"Ecos left its extraction of the archive in {system_tmp}: {ours}"


@pytest.mark.parametrize("tool", [pytest.param(t, marks=needs(t)) for t in ("libcosim", "ecos")])
def test_system_parameters_reach_libcosim_and_ecos(cases, fmu_dir, tmp_path, tool):
    """``pack --set chaser_inertia=...`` (a system parameter): the other tools run the plant and the controller
    with the new inertia (the components' bindings hold it), as this master does."""
    nominal = cases["paper-attitude-hr12"]
    heavy = "[[800,0,0],[0,700,0],[0,0,600]]"
    ssp = pack("paper-attitude-hr12", tmp_path / "heavy.ssp", str(fmu_dir), sets=[f"chaser_inertia={heavy}"],
               log=lambda m: None)
    with load_system(ssp, fmu_dir=str(fmu_dir), log=lambda m: None) as system:
        for comp in ("plant", "controller"):
            assert [system.value(comp, f"I_C[{i},{i}]") for i in (1, 2, 3)] == [800.0, 700.0, 600.0]
    ours = run_system(ssp, out_dir=str(tmp_path / "ours"), stop_time=nominal.stop, algorithm="jacobi",
                      fmu_dir=str(fmu_dir), progress=False, plots=False, log=lambda m: None).columns
    tr = interop.run_tool(tool, ssp, nominal.stop, nominal.step, nominal.variables)
    ahead = nominal.feedthrough if tool in interop.SHOWS_FEEDTHROUGH_AHEAD else ()
    d = interop.compare(ours, tr.columns, [v for v in nominal.variables if v in tr.columns], nominal.step, ahead)
    assert _worst(d, FLOOR) == []
    # and the inertia changed the run: the same saturated torque turns the heavier chaser more slowly
    base = np.asarray(nominal.ours["jacobi"]["plant.w[1]"])
    assert np.max(np.abs(np.asarray(ours["plant.w[1]"]) - base)) > 0.1 * np.max(np.abs(base))
