"""The FMI 3.0 co-simulation FMUs (this project's binary): conformance, equality with the FMI 2.0 FMUs, in our master.

The FMI 3.0 FMUs come from the session's ``fmu3_dir``, the FMI 2.0 ones from
its ``fmu_dir``. Every comparison prints
the measured maximum difference (``pytest -s`` shows it).
"""

import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmus.build import FMUS, build
from orchestrator.engine import FMUCallError, FMUInstance
from orchestrator.system import base_type
from orchestrator.run import run_system

NAMES = list(FMUS)
#: Trajectory tolerance, relative to each column's magnitude (the runs are expected to be bit-identical).
RTOL = 1e-12


def pythonfmu3_resources() -> str:
    """pythonfmu3's resources folder (its runtime binaries), or "" when it is not installed."""
    import importlib.util

    spec = importlib.util.find_spec("pythonfmu3")
    return str(Path(spec.origin).parent / "resources") if spec else ""


def p3(d, name):
    return str(d / f"{name}.fmu")


def max_difference(a: dict, b: dict) -> tuple[float, str]:
    """``(max |a - b| / (1 + max |a|), column)`` over the columns of two recordings (same columns required)."""
    assert list(a) == list(b)
    worst, col = -1.0, None
    for k in a:
        x, y = np.asarray(a[k], dtype=float), np.asarray(b[k], dtype=float)
        assert x.shape == y.shape, k
        d = float(np.max(np.abs(x - y))) / (1.0 + float(np.max(np.abs(x))))
        if d > worst:
            worst, col = d, k
    return worst, col


def describe(d, col) -> str:
    return f"{d:.3g} ({col})" if d > 0 else "0 (bit-identical)"


# -- conformance ---------------------------------------------------------------------------------------
def test_the_docs_give_the_size_of_an_fmi3_fmu(fmu3_dir):
    from tests.docfigures import check_size, size_per_fmu

    sizes = [Path(p3(fmu3_dir, name)).stat().st_size for name in NAMES]
    check_size(sum(sizes) / len(sizes), size_per_fmu("FMI 3.0"), "docs/export.md, an FMI 3.0 FMU")


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate_reports_no_problems(fmu3_dir, name):
    assert validate_fmu(p3(fmu3_dir, name)) == []


@pytest.mark.parametrize("name", NAMES)
def test_description_declares_the_fmi2_variables_as_fmi3_types(fmu_dir, fmu3_dir, name):
    """Same names, value references, causalities, units and start values; Real -> Float64, Integer -> Int32;
    plus the independent variable ``time``; the same output dependencies."""
    md2 = read_model_description(str(fmu_dir / f"{name}.fmu"))
    md3 = read_model_description(p3(fmu3_dir, name))
    assert md3.fmiVersion == "3.0" and md3.coSimulation.modelIdentifier == name
    cs = md3.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate and cs.canHandleVariableCommunicationStepSize
    v3 = {v.name: v for v in md3.modelVariables}
    assert v3.pop("time").causality == "independent"
    assert [v.name for v in md2.modelVariables] == list(v3)
    for a in md2.modelVariables:
        b = v3[a.name]
        if b.declaredType is not None:  # the unit through a type of that unit (a unit attribute: none)
            assert b.unit is None and b.declaredType.name == b.declaredType.unit
            b.unit = b.declaredType.unit
        assert b.valueReference == a.valueReference, a.name
        assert b.type == {"Real": "Float64", "Integer": "Int32"}.get(a.type, a.type) and base_type(b.type) == a.type
        assert (b.causality, b.variability, b.initial, b.unit) == (a.causality, a.variability, a.initial, a.unit)
        if a.type == "Real" and a.start is not None:
            assert float(b.start) == float(a.start), a.name  # exact start values
        else:
            assert (b.start or "").lower() == (a.start or "").lower(), a.name
    deps2 = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md2.outputs}
    deps3 = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md3.outputs}
    assert deps3 == deps2 and {u.variable.name for u in md3.initialUnknowns} == set(deps2)
    units = {u.name for u in md3.unitDefinitions}
    assert {v.unit for v in md3.modelVariables if v.unit} <= units
    from orchestrator.system.xmlsafe import read_model_description as ours

    assert {v.name: v.unit for v in ours(p3(fmu3_dir, name)).modelVariables if v.name != "time"} == \
        {v.name: v.unit for v in md2.modelVariables}  # the master reads the declared type's unit


def test_build_is_deterministic_and_shares_the_binary_and_bundle_of_the_fmi2_build(fmu_dir, fmu3_dir, tmp_path):
    """Same sources, same bytes; one binary for both standards (FMI 3.0 platform folders), one bundle of Python
    code (so FMI 2.0 and FMI 3.0 FMUs of a build share one copy in a process), no pythonfmu3 inside."""
    path = build("SDREController", tmp_path, fmi_version=3)
    assert path.read_bytes() == (fmu3_dir / "SDREController.fmu").read_bytes()
    with zipfile.ZipFile(path) as z3, zipfile.ZipFile(fmu_dir / "SDREController.fmu") as z2:
        m3, m2 = (z.read("resources/slavemodule.txt").decode() for z in (z3, z2))
        pkg3 = {n.split("/")[1] for n in z3.namelist() if n.startswith("resources/rdv")}
        pkg2 = {n.split("/")[1] for n in z2.namelist() if n.startswith("resources/rdv")}
        assert m3 != m2 and len(pkg3) == 1 and pkg3 == pkg2
        assert f"from {pkg3.pop()}.fmus.slave import ComponentSlave3" in z3.read(f"resources/{m3}.py").decode()
        assert z3.read("binaries/x86_64-linux/SDREController.so") == z2.read("binaries/linux64/SDREController.so")
        assert z3.read("binaries/x86_64-windows/SDREController.dll") == z2.read("binaries/win64/SDREController.dll")
        assert not [n for n in z3.namelist() if "pythonfmu3" in n or n.startswith("binaries/linux64")]
        theirs = Path(pythonfmu3_resources()) / "binaries"
        for ours, name in (("x86_64-linux/SDREController.so", "x86_64-linux/libpythonfmu-export.so"),
                           ("x86_64-windows/SDREController.dll", "x86_64-windows/pythonfmu-export.dll")):
            if (theirs / name).exists():  # pythonfmu3's binary (the interop extra installs it): not in our FMUs
                assert z3.read(f"binaries/{ours}") != (theirs / name).read_bytes()
        assert z3.read("resources/guid.txt").decode() == read_model_description(str(path)).instantiationToken


# -- one FMU alone ---------------------------------------------------------------------------------------
def test_plant_alone_under_fmpy_equals_the_fmi2_plant(fmu_dir, fmu3_dir):
    """fmpy.simulate_fmu (its own FMI 3.0 master) on the plant with zero inputs, against the FMI 2.0 plant."""
    kw = dict(stop_time=600.0, output_interval=10.0, output=["r[1]", "r[2]", "v[1]", "q[4]", "w[3]", "theta_T",
                                                              "rC_eci[1]", "range"])
    a = simulate_fmu(str(fmu_dir / "RelativeMotionPlant.fmu"), **kw)
    b = simulate_fmu(p3(fmu3_dir, "RelativeMotionPlant"), **kw)
    assert len(a) == len(b) == 61
    cols = {k: a[k] for k in a.dtype.names}, {k: b[k] for k in b.dtype.names}
    d, col = max_difference(*cols)
    print(f"\nplant alone (fmpy), FMI 3.0 vs FMI 2.0: max relative difference {describe(d, col)}")
    assert d <= RTOL
    assert abs(a["r[1]"][-1] - a["r[1]"][0]) > 1.0  # the plant moved (a frozen plant would also agree)


def test_start_time_other_than_zero(fmu_dir, fmu3_dir):
    """fmi3EnterInitializationMode's start time is the FMU's: the same run as FMI 2.0 from t = 100 s."""
    out = ["r[1]", "v[2]", "q[1]", "theta_T", "rC_eci[1]"]
    runs = []
    for path in (str(fmu_dir / "RelativeMotionPlant.fmu"), p3(fmu3_dir, "RelativeMotionPlant")):
        with FMUInstance(path, "plant") as f:
            f.initialize(100.0, 200.0)
            f.set({"F[1]": 10.0, "tau[2]": 0.01})
            rows = []
            for k in range(4):
                f.do_step(100.0 + 10.0 * k, 10.0)
                rows.append(list(f.get(out).values()))
            with pytest.raises(FMUCallError, match="communication point 300.0 is not the FMU's time 140.0"):
                f.do_step(300.0, 10.0)
            runs.append(rows)
    assert runs[1] == runs[0]


def test_fmu_state_restores_exactly(fmu3_dir):
    inputs = {"r[1]": 1000.0, "v[2]": -1.0, "q[1]": 0.1, "q[4]": 0.99498743710662}

    def steps(f, k0, n):
        out = []
        for k in range(k0, k0 + n):
            f.set({kk: v * (1 + 0.01 * k) for kk, v in inputs.items()})
            out.append(list(f.get(f.outputs()).values()))
            f.do_step(float(k), 1.0)
        return out

    with FMUInstance(p3(fmu3_dir, "SDREController"), "a") as f:
        f.initialize(0.0)
        steps(f, 0, 3)
        s = f.fmu.getFMUState()
        first = steps(f, 3, 3)
        f.fmu.setFMUState(s)
        assert steps(f, 3, 3) == first  # bitwise
        blob = f.fmu.serializeFMUState(s)
        f.fmu.freeFMUState(s)
        with FMUInstance(p3(fmu3_dir, "SDREController"), "b") as g:
            g.initialize(0.0)
            s2 = g.fmu.deserializeFMUState(blob)
            g.fmu.setFMUState(s2)
            g.fmu.freeFMUState(s2)
            assert steps(g, 3, 3) == first


def test_nan_input_fails_the_step_with_a_message_and_keeps_the_state(fmu3_dir):
    with FMUInstance(p3(fmu3_dir, "RelativeMotionPlant"), "p") as f:
        f.initialize(0.0)
        f.do_step(0.0, 10.0)
        before = f.get(["r[1]"])
        f.set({"F[2]": float("nan")})
        with pytest.raises(FMUCallError) as ei:
            f.do_step(10.0, 10.0)
        msg = str(ei.value)
        assert "fmi3DoStep returned error" in msg and "F[2] = nan is not finite" in msg, msg
        assert f.get(["r[1]"]) == before


def test_invalid_parameter_is_an_error_naming_it(fmu3_dir):
    """As in FMI 2.0: fmi3Error (not fmi3Fatal), and the log line names the variable and its value: when it is
    set, for a value outside its declared min; on leaving initialisation mode, for one the model refuses."""
    for value, call, words in ((-5.0, "fmi3SetFloat64", "chaser_mass = -5.0: must be >= 0.0"),
                               (0.0, "fmi3ExitInitializationMode", "chaser_mass = 0.0: must be > 0")):
        f = FMUInstance(p3(fmu3_dir, "RelativeMotionPlant"), "bad")
        try:
            with pytest.raises(FMUCallError) as ei:
                f.initialize(0.0, parameters={"chaser_mass": value})
            msg = str(ei.value)
            assert f"{call} returned error" in msg and words in msg, msg
        finally:
            f.free()


# -- whole systems in our master ---------------------------------------------------------------------------
def run(tmp_path, tag, scenario, fmu_dir, **kw):
    out = run_system(scenario, out_dir=str(tmp_path / tag), fmu_dir=str(fmu_dir), progress=False, plots=False,
                     **kw)
    assert out.result.status == "completed", out.result.error
    return out


CASES = {
    "hr12": ("paper-attitude-hr12", 3.0, None,
             {"plant": "RelativeMotionPlant", "controller": "SDREController", "actuator": "ReactionWheelActuator"}),
    "position": ("paper-position", 300.0, None,
                 {"plant": "RelativeMotionPlant", "controller": "SDREController", "actuator": "ReactionWheelActuator"}),
    "lqr-thrusters": ("paper-attitude-thrusters", 2.0, {"controller": "LQRController", "actuator": "ThrusterActuator"},
                      {"plant": "RelativeMotionPlant", "controller": "LQRController", "actuator": "ThrusterActuator"}),
    "mixed-jacobi": ("paper-attitude-hr12", 2.0, None, {"plant": "RelativeMotionPlant"}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_scenario_with_fmi3_components_equals_the_fmi2_run(case, fmu_dir, fmu3_dir, tmp_path):
    """The components replaced by their FMI 3.0 builds (all of them, or one next to FMI 2.0 ones)."""
    scenario, stop, fmi2_swaps, fmi3 = CASES[case]
    algorithm = "jacobi" if case.endswith("jacobi") else None
    swaps2 = [f"{c}={n}" for c, n in (fmi2_swaps or {}).items()]
    ref = run(tmp_path, "fmi2", scenario, fmu_dir, stop_time=stop, algorithm=algorithm, replaces=swaps2)
    swaps3 = [f"{c}={p3(fmu3_dir, n)}" for c, n in fmi3.items()]
    got = run(tmp_path, "fmi3", scenario, fmu_dir, stop_time=stop, algorithm=algorithm, replaces=swaps3)
    assert got.result.order == ref.result.order  # the FMI 3.0 dependencies give the same Gauss-Seidel order
    assert len(ref.columns["time"]) > 10
    d, col = max_difference(ref.columns, got.columns)
    print(f"\n{case} ({scenario}, {stop:g} s, FMI 3.0: {', '.join(fmi3)}): max relative difference vs FMI 2.0 "
          f"{describe(d, col)}")
    assert d <= RTOL
    moving = "plant.w[1]" if "attitude" in scenario else "plant.r[1]"
    assert np.ptp(ref.columns[moving]) > 0  # the loop acts (a frozen system would also agree)


TERMINATING = '''
    """A test FMU: the thruster actuator's ports, tau = tau_cmd, and terminateSimulation once t >= 1 s."""
    from pythonfmu3 import Boolean, Float64, Fmi3Causality, Fmi3Slave, Fmi3Status, Fmi3StepResult, Fmi3Variability


    class TerminatingActuator(Fmi3Slave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.t = 0.0
            self.cmd = [0.0] * 3
            for i in range(3):
                self.register_variable(Float64(f"tau_cmd[{i + 1}]", causality=Fmi3Causality.input, start=0.0,
                                               variability=Fmi3Variability.continuous,
                                               getter=lambda i=i: self.cmd[i],
                                               setter=lambda x, i=i: self.cmd.__setitem__(i, x)), nested=False)
            for i in range(3):
                self.register_variable(Float64(f"tau[{i + 1}]", causality=Fmi3Causality.output,
                                               variability=Fmi3Variability.continuous,
                                               getter=lambda i=i: self.cmd[i]), nested=False)
            for i in range(3):
                self.register_variable(Float64(f"h_w[{i + 1}]", causality=Fmi3Causality.output,
                                               variability=Fmi3Variability.continuous, getter=lambda: 0.0),
                                       nested=False)
            self.register_variable(Boolean("saturated", causality=Fmi3Causality.output,
                                           variability=Fmi3Variability.discrete, getter=lambda: False), nested=False)
            self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                           variability=Fmi3Variability.continuous, getter=lambda: self.t),
                                   nested=False)

        def do_step(self, current_time, step_size):
            self.t = current_time + step_size
            return Fmi3StepResult(status=Fmi3Status.ok, terminateSimulation=self.t >= 1.0 - 1e-9)
'''


def test_fmi3_terminate_simulation_stops_the_run(tmp_path, fmu_dir):
    """An FMI 3.0 FMU that sets terminateSimulation ends the run (status stopped) after its values are recorded."""
    from pythonfmu3 import FmuBuilder

    script = tmp_path / "rdv_test_terminating.py"
    script.write_text(textwrap.dedent(TERMINATING))
    fmu = FmuBuilder.build_FMU(script, dest=tmp_path)
    sys.modules.pop("rdv_test_terminating", None)
    out = run_system("paper-attitude-thrusters", out_dir=str(tmp_path / "run"), fmu_dir=str(fmu_dir),
                     progress=False, plots=False, stop_time=5.0, step=0.25, algorithm="jacobi",
                     replaces=[f"actuator={fmu}"])
    assert out.result.status == "stopped", out.result.error
    assert "'actuator' asked to end the simulation" in out.result.error
    assert list(out.columns["time"]) == [0.0, 0.25, 0.5, 0.75, 1.0]


def test_packed_archive_with_fmi3_components_uses_ssp_types(fmu_dir, fmu3_dir, tmp_path):
    """`rendezvous pack` of a system with FMI 3.0 FMUs writes SSP types (Real, not Float64) and runs the same."""
    from orchestrator.system import pack

    swaps = [f"{c}={p3(fmu3_dir, n)}" for c, n in CASES["hr12"][3].items()]
    ssp = pack("paper-attitude-hr12", tmp_path / "hr12-fmi3.ssp", str(fmu_dir), replaces=swaps, log=lambda m: None)
    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    assert "Float64" not in ssd and "<ssc:Real/>" in ssd
    a = run(tmp_path, "packed", ssp, fmu_dir, stop_time=1.0)
    b = run(tmp_path, "direct", "paper-attitude-hr12", fmu_dir, stop_time=1.0, replaces=swaps)
    d, col = max_difference(a.columns, b.columns)
    assert d == 0.0, describe(d, col)


def test_build_command_builds_fmi3(tmp_path):
    import os
    import subprocess

    exe = os.path.join(os.path.dirname(sys.executable), "rendezvous")
    p = subprocess.run([exe, "build", "--fmi-version", "3", "ThrusterActuator", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    fmu = tmp_path / "ThrusterActuator.fmu"
    assert read_model_description(str(fmu)).fmiVersion == "3.0"
    assert validate_fmu(str(fmu)) == []


#: every shipped scenario, to a stop time of about 50 to 150 communication steps
SCENARIO_STOPS = {"paper-position": 1500.0, "paper-attitude-thrusters": 4.0, "paper-attitude-hr0610": 4.0,
                  "paper-attitude-hr12": 4.0, "docking-6dof": 30.0}


def test_fmi_version_3_runs_every_shipped_scenario_to_the_fmi2_results_csv(fmu_dir, tmp_path):
    """``fmi_version=3`` (``rendezvous run --fmi-version 3``): this project's FMUs built as FMI 3.0 into an empty
    folder, and every shipped scenario's results.csv, byte for byte the FMI 2.0 run's."""
    from fmus.build import ensure_built
    from orchestrator.scenarios import SCENARIOS
    from orchestrator.system import project_fmus, read_spec

    assert set(SCENARIO_STOPS) == set(SCENARIOS)
    d3 = tmp_path / "fmus3"
    built = []
    for name, stop in SCENARIO_STOPS.items():
        a = run(tmp_path, f"{name}-2", name, fmu_dir, stop_time=stop)
        ensure_built(project_fmus(read_spec(name)), d3, 3, log=built.append)  # as the CLI does before loading
        b = run(tmp_path, f"{name}-3", name, d3, stop_time=stop, fmi_version=3)
        ca, cb = (Path(o.out_dir, "results.csv").read_bytes() for o in (a, b))
        print(f"\n{name} to {stop:g} s: {len(a.columns['time'])} rows; results.csv FMI 3.0 == FMI 2.0: {ca == cb}")
        assert ca == cb and len(a.columns["time"]) > 40
    names = {p.name for p in d3.iterdir()}
    assert {"RelativeMotionPlant.fmu", "SDREController.fmu", "ReactionWheelActuator.fmu"} <= names
    assert names <= {f"{n}.fmu" for n in FMUS}
    assert all(read_model_description(str(p)).fmiVersion == "3.0" for p in d3.iterdir())
    assert any(" as FMI 3.0 " in m for m in built), built


def test_a_stale_fmi3_fmu_is_rebuilt_as_fmi3_and_an_explicit_version_wins(fmu3_dir, tmp_path):
    import os
    import shutil

    from fmus.build import ensure_built, fmi_version_of, platforms_of

    shutil.copy(fmu3_dir / "ThrusterActuator.fmu", tmp_path)
    p = tmp_path / "ThrusterActuator.fmu"
    os.utime(p, (0, 0))  # older than every source
    logs = []
    ensure_built(["ThrusterActuator"], tmp_path, log=logs.append)  # no version asked: as the kind it was
    assert fmi_version_of(p) == 3 and p.stat().st_mtime > 0, logs
    assert logs == [f"building ThrusterActuator (older than its sources) into {tmp_path} as FMI 3.0 with the "
                    "linux64 binary only ('rendezvous build' builds every platform's)"]
    assert platforms_of(p) == ("linux64",)  # for a run here: this machine's binary only
    ensure_built(["ThrusterActuator"], tmp_path, log=logs.append)  # up to date: left alone
    assert len(logs) == 1
    ensure_built(["ThrusterActuator"], tmp_path, 2, log=logs.append)  # asked for FMI 2.0: rebuilt so
    assert fmi_version_of(p) == 2 and logs[-1].startswith("building ThrusterActuator (FMI 3.0, not the FMI 2.0 asked)")
    ensure_built(["ThrusterActuator"], tmp_path, 2, export=True, log=logs.append)  # an export: every platform
    assert platforms_of(p) == ("linux64", "win64") and logs[-1] == \
        f"building ThrusterActuator (no win64 binary) into {tmp_path}", logs


def test_cli_run_fmi_version_3(fmu_dir, tmp_path):
    """`rendezvous run --fmi-version 3` builds the FMI 3.0 FMUs and writes the FMI 2.0 run's results.csv."""
    import os
    import subprocess

    exe = os.path.join(os.path.dirname(sys.executable), "rendezvous")
    outs = {}
    (tmp_path / "f3").mkdir()  # an --fmu-dir of one's own exists (only the default one is made when missing)
    for v, d in (("2", fmu_dir), ("3", tmp_path / "f3")):
        p = subprocess.run([exe, "run", "paper-attitude-hr12", "--fmi-version", v, "--fmu-dir", str(d),
                            "--stop-time", "2", "--out", str(tmp_path / v), "--no-plots", "--quiet"],
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        outs[v] = (tmp_path / v / "results.csv").read_bytes()
    assert " as FMI 3.0 " in p.stderr and outs["3"] == outs["2"]
    p = subprocess.run([exe, "validate", "paper-attitude-hr12", "--fmu-dir", str(tmp_path / "f3")],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0 and "building" not in p.stderr, p.stderr  # FMI 3.0 FMUs there are used as they are


@pytest.mark.parametrize("case", ["hr12", "mixed-jacobi"])
def test_the_compiled_loop_runs_fmi3_fmus_as_the_general_loop(case, fmu_dir, fmu3_dir, tmp_path):
    """FMI 3.0 FMUs (alone or beside FMI 2.0 ones) run in the master's compiled loop of raw FMI calls, and it
    records bit for bit what the general loop (one fmpy call per event) records."""
    from orchestrator.engine import Execution
    from orchestrator.results.recorder import Recorder
    from orchestrator.system import load_system

    scenario, _, _, fmi3 = CASES[case]
    algorithm = "jacobi" if case.endswith("jacobi") else None
    swaps = [f"{c}={p3(fmu3_dir, n)}" for c, n in fmi3.items()]
    rows, loops = [], []
    for compiled in (True, False):
        with load_system(scenario, replaces=swaps, fmu_dir=str(fmu_dir)) as system:
            rec = Recorder(str(tmp_path / f"{compiled}.csv"))
            sim = Execution(system, stop_time=1.0, algorithm=algorithm, observers=[rec])
            if not compiled:
                sim._raw_possible = lambda: False
            assert sim.run().status == "completed"
            rows.append(rec.rows)
            loops.append(sim.loop)
    assert loops == ["compiled", "general"]
    assert len(rows[0]) == 26 and rows[0] == rows[1]
