"""The built FMUs through fmpy: conformance, defaults, FMU state, instances, isolation, bad input."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from fmus.build import FMUS, build_all
from models.plant import PlantParams
from models.plant import RelativeMotionPlant as Plant
from orchestrator.engine import FMUCallError, FMUInstance

NAMES = list(FMUS)


def path(fmu_dir, name):
    return str(fmu_dir / f"{name}.fmu")


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate_reports_no_problems(fmu_dir, name):
    assert validate_fmu(path(fmu_dir, name)) == []


def test_the_docs_give_the_size_of_a_default_fmu(fmu_dir):
    from tests.docfigures import check_size, size_per_fmu

    sizes = [(fmu_dir / f"{name}.fmu").stat().st_size for name in NAMES]
    check_size(sum(sizes) / len(sizes), size_per_fmu("default"), "docs/export.md, a default FMU")


def test_build_is_deterministic(fmu_dir, tmp_path):
    build_all(tmp_path)
    for name in NAMES:
        assert (tmp_path / f"{name}.fmu").read_bytes() == (fmu_dir / f"{name}.fmu").read_bytes(), name


@pytest.mark.parametrize("name", NAMES)
def test_runs_alone_on_its_defaults(fmu_dir, name):
    res = simulate_fmu(path(fmu_dir, name))
    assert len(res) > 5
    for col in res.dtype.names:
        if res[col].dtype.kind == "f":
            assert np.all(np.isfinite(res[col])), col


def plant_outputs(f):
    return [n for n in f.outputs()]


def test_plant_fmu_equals_models_computation(fmu_dir):
    with FMUInstance(path(fmu_dir, "RelativeMotionPlant"), "plant") as f:
        f.initialize(0.0)
        F = [25.0, -10.0, 5.0]
        f.set({"F[1]": F[0], "F[2]": F[1], "F[3]": F[2]})
        p = Plant(PlantParams())
        for k in range(30):
            f.do_step(k * 100.0, 100.0)
            p.do_step(k * 100.0, 100.0, F=np.array(F))
        got = f.get(["r[1]", "r[2]", "r[3]", "q[4]", "rC_eci[3]"])
        o = p.outputs(3000.0)
        assert [got["r[1]"], got["r[2]"], got["r[3]"]] == list(o["r"])
        assert got["q[4]"] == o["q"][3] and got["rC_eci[3]"] == o["rC_eci"][2]


STEPS = {"RelativeMotionPlant": (60.0, {"F[1]": 40.0, "tau[2]": 0.02}),
         "SDREController": (1.0, {"r[1]": 1000.0, "v[2]": -1.0, "q[1]": 0.1, "q[4]": 0.99498743710662}),
         "LQRController": (1.0, {"r[1]": 1000.0, "v[2]": -1.0, "q[1]": 0.1, "q[4]": 0.99498743710662}),
         "ReactionWheelActuator": (0.5, {"tau_cmd[1]": 3.0, "tau_cmd[2]": -6.0}),
         "ThrusterActuator": (0.5, {"tau_cmd[1]": 3.0})}


def run_steps(f, k0, n, h, inputs):
    out = []
    names = f.outputs()
    for k in range(k0, k0 + n):
        f.set({kk: v * (1 + 0.01 * k) for kk, v in inputs.items()})
        out.append(list(f.get(names).values()))
        f.do_step(k * h, h)
    out.append(list(f.get(names).values()))
    return out


@pytest.mark.parametrize("name", NAMES)
def test_fmu_state_restores_exactly(fmu_dir, name):
    h, inputs = STEPS[name]
    with FMUInstance(path(fmu_dir, name), "a") as f:
        f.initialize(0.0)
        run_steps(f, 0, 5, h, inputs)
        s = f.fmu.getFMUstate()
        first = run_steps(f, 5, 5, h, inputs)
        f.fmu.setFMUstate(s)
        again = run_steps(f, 5, 5, h, inputs)
        assert first == again  # bitwise
        blob = f.fmu.serializeFMUstate(s)
        f.fmu.freeFMUstate(s)
        with FMUInstance(path(fmu_dir, name), "b") as g:
            g.initialize(0.0)
            s2 = g.fmu.deSerializeFMUstate(blob)
            g.fmu.setFMUstate(s2)
            g.fmu.freeFMUstate(s2)
            assert run_steps(g, 5, 5, h, inputs) == first


def test_two_instances_are_independent(fmu_dir):
    p = path(fmu_dir, "RelativeMotionPlant")
    with FMUInstance(p, "one") as a, FMUInstance(p, "two") as b:
        a.initialize(0.0)
        b.initialize(0.0, parameters={"r0[1]": 100.0, "r0[2]": 0.0, "r0[3]": 0.0, "v0[2]": 0.0})
        a.set({"F[1]": 100.0})
        for k in range(5):
            a.do_step(k * 10.0, 10.0)
            b.do_step(k * 10.0, 10.0)
        ra, rb = a.get(["r[1]"])["r[1]"], b.get(["r[1]"])["r[1]"]
        assert abs(rb - 100.0) < 1.0 and ra > 9e5
        ref = Plant(PlantParams(r0=(100.0, 0.0, 0.0), v0=(0.0, 0.0, 0.0)))
        for k in range(5):
            ref.do_step(k * 10.0, 10.0)
        assert rb == ref.x_trans[0]


def rss_mb():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def test_500_instantiate_free_cycles_without_growth(fmu_dir):
    from fmpy import extract
    p = path(fmu_dir, "SDREController")
    d = extract(p)
    mem = []
    for i in range(500):
        f = FMUInstance(p, f"c{i}", unzipdir=d)
        f.initialize(0.0)
        f.set({"r[1]": 10.0})
        f.get(["F[1]"])
        f.do_step(0.0, 1.0)
        f.free()
        if i in (100, 499):
            mem.append(rss_mb())
    print(f"RSS after 100 cycles {mem[0]:.1f} MB, after 500 {mem[1]:.1f} MB")
    assert mem[1] - mem[0] < 20.0


def test_invalid_parameter_is_rejected_at_initialisation_naming_it(fmu_dir):
    # a value outside its declared min/max: refused when it is set, naming the limit
    for name, params, words in [("RelativeMotionPlant", {"chaser_mass": -5.0}, "chaser_mass = -5.0: must be >= 0.0"),
                                ("RelativeMotionPlant", {"q0[4]": 2.0}, "q0[4] = 2.0: must be in [-1.0, 1.0]"),
                                ("SDREController", {"Q_q": -1.0}, "Q_q = -1.0: must be >= 0.0"),
                                ("SDREController", {"riccati_method": 3}, "riccati_method = 3: must be 0, 1 or 2")]:
        with FMUInstance(path(fmu_dir, name), "bad") as f:
            with pytest.raises(FMUCallError) as ei:
                f.initialize(0.0, parameters=params)
            msg = str(ei.value)
            assert "returned error" in msg and "fmi2Set" in msg and words in msg, msg
    # inside the limits, invalid together (or strictly > 0): refused when the component is built
    cases = [("RelativeMotionPlant", {"chaser_mass": 0.0}, "chaser_mass = 0.0"),
             ("RelativeMotionPlant", {"apogee_altitude": 100e3}, "apogee_altitude"),
             ("RelativeMotionPlant", {"q0[4]": 0.5}, "q0"),
             ("RelativeMotionPlant", {"I_C[1,2]": 50.0}, "I_C"),
             ("RelativeMotionPlant", {"I_C[2,2]": -520.0}, "I_C"),
             ("SDREController", {"R_F": 0.0}, "R_F = 0.0"),
             ("SDREController", {"mass": 0.0}, "mass"),
             ("ReactionWheelActuator", {"preset": "HR99"}, "preset = 'HR99'"),
             ("ReactionWheelActuator", {"preset": "HR12", "h_max": 30.0}, "h_max")]
    for name, params, words in cases:
        with FMUInstance(path(fmu_dir, name), "bad") as f:
            with pytest.raises(FMUCallError) as ei:
                f.initialize(0.0, parameters=params)
            msg = str(ei.value)
            assert "fmi2ExitInitializationMode returned error" in msg and words in msg, msg


def test_nan_input_fails_the_step_with_a_message(fmu_dir):
    with FMUInstance(path(fmu_dir, "RelativeMotionPlant"), "p") as f:
        f.initialize(0.0)
        f.do_step(0.0, 10.0)
        before = f.get(["r[1]"])
        f.set({"F[2]": float("nan")})
        with pytest.raises(FMUCallError) as ei:
            f.do_step(10.0, 10.0)
        msg = str(ei.value)
        assert "fmi2DoStep returned error" in msg and "F[2] = nan is not finite" in msg and "t = 10.0" in msg
        assert f.get(["r[1]"]) == before  # no NaN propagated into the state
    with FMUInstance(path(fmu_dir, "SDREController"), "c") as f:
        f.initialize(0.0)
        f.set({"omega_T": float("inf")})
        with pytest.raises(FMUCallError, match="omega_T = inf"):
            f.do_step(0.0, 1.0)


def test_inputs_are_checked_after_every_change(fmu_dir):
    """A finite value clears a bad input; a non-finite one set after good steps is caught again. After the
    failed step the instance is in FMI's error state: only a state stored before brings it back (FMI 2.0.4,
    section 2.1.3), and the run goes on from there."""
    with FMUInstance(path(fmu_dir, "RelativeMotionPlant"), "p") as f:
        f.initialize(0.0)
        f.set({"F[1]": float("nan")})
        f.set({"F[1]": 1.0})  # cleared before any step
        f.do_step(0.0, 10.0)
        saved = f.fmu.getFMUstate()
        f.set({"F[1]": float("nan")})
        with pytest.raises(FMUCallError, match=r"F\[1\] = nan"):
            f.do_step(10.0, 10.0)
        with pytest.raises(FMUCallError, match="fmi2SetReal is not allowed after an fmi2Error"):
            f.set({"F[1]": 1.0})
        f.fmu.setFMUstate(saved)  # step complete at t = 10 again, F[1] = 1
        f.fmu.freeFMUstate(saved)
        f.worst = "ok"
        f.do_step(10.0, 10.0)
        f.set({"F[1]": 2.0, "F[3]": -float("inf")})
        with pytest.raises(FMUCallError, match=r"F\[3\] = -inf"):
            f.do_step(20.0, 10.0)


def test_wrong_communication_point_is_rejected(fmu_dir):
    for t, h, message in ((2.0, 0.5, "communication point 2.0 is not the FMU's time 0.5"),
                          (0.5, -0.5, "communicationStepSize -0.5: both must be finite and the step > 0")):
        with FMUInstance(path(fmu_dir, "ThrusterActuator"), "t") as f:
            f.initialize(0.0)
            f.do_step(0.0, 0.5)
            with pytest.raises(FMUCallError, match=message):
                f.do_step(t, h)
            with pytest.raises(FMUCallError, match="fmi2DoStep is not allowed after an fmi2Error"):
                f.do_step(0.5, 0.5)


@pytest.mark.slow
def test_runs_in_a_fresh_environment_with_only_fmpy_numpy_scipy(fmu_dir, tmp_path):
    """An FMU from this repo in a new virtual environment that has only fmpy, numpy and scipy."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = str(venv / "bin" / "python")
    r = subprocess.run([py, "-m", "pip", "install", "-q", "--disable-pip-version-check", "fmpy", "numpy",
                        "scipy"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    script = textwrap.dedent(f"""
        import sys, json
        from fmpy import simulate_fmu
        import importlib.util
        for pkg in ("models", "fmus", "orchestrator", "pythonfmu"):
            assert importlib.util.find_spec(pkg) is None, pkg + " is importable: not a clean host"
        res = simulate_fmu({path(fmu_dir, 'RelativeMotionPlant')!r}, stop_time=600.0, output_interval=60.0,
                           start_values={{"F[1]": 25.0}})
        print(json.dumps([float(res["r[1]"][-1]), float(res["time"][-1])]))
    """)
    r = subprocess.run([py, "-c", script], capture_output=True, text=True, cwd=str(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    r1, t = __import__("json").loads(r.stdout.strip().splitlines()[-1])
    ref = Plant(PlantParams())
    for k in range(10):
        ref.do_step(k * 60.0, 60.0, F=np.array([25.0, 0.0, 0.0]))
    assert t == 600.0
    assert r1 == pytest.approx(ref.x_trans[0], rel=1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_two_instances_of_each_fmu_do_not_share_state(fmu_dir, name):
    """Two instances stepped in turn, driven with different inputs, each give what it gives alone (bitwise)."""
    h, inputs = STEPS[name]
    other = {kk: -2 * v for kk, v in inputs.items()}
    alone = {}
    for key, given in (("a", inputs), ("b", other)):
        with FMUInstance(path(fmu_dir, name), f"alone_{key}") as f:
            f.initialize(0.0)
            alone[key] = run_steps(f, 0, 6, h, given)
    assert alone["a"] != alone["b"], "the two inputs give the same outputs: the test could not see shared state"
    with FMUInstance(path(fmu_dir, name), "one") as a, FMUInstance(path(fmu_dir, name), "two") as b:
        a.initialize(0.0)
        b.initialize(0.0)
        res_a, res_b = [], []
        for k in range(6):  # interleaved, b driven with other inputs
            res_a += run_steps(a, k, 1, h, inputs)[:1]
            res_b += run_steps(b, k, 1, h, other)[:1]
        res_a.append(list(a.get(a.outputs()).values()))
        res_b.append(list(b.get(b.outputs()).values()))
    assert res_a == alone["a"]
    assert res_b == alone["b"]


def test_runs_in_a_native_host_without_python_environment(fmu_dir, tmp_path):
    """A C program (no Python) loads the plant FMU: the binary finds libpython and numpy by itself."""
    import shutil
    import zipfile

    import fmpy

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler for the test host")
    host = tmp_path / "native_host"
    headers = os.path.join(os.path.dirname(fmpy.__file__), "c-code")
    src = os.path.join(os.path.dirname(__file__), "native_host.c")
    subprocess.run([cc, "-I", headers, src, "-o", str(host), "-ldl"], check=True)
    d = tmp_path / "plant"
    zipfile.ZipFile(path(fmu_dir, "RelativeMotionPlant")).extractall(d)
    with FMUInstance(path(fmu_dir, "RelativeMotionPlant"), "vr") as f:
        vrs = f.vr(["r[1]", "r[2]", "r[3]"])
    env = {"PATH": "/usr/bin:/bin"}  # no PYTHONPATH, no LD_PRELOAD, no virtual environment
    r = subprocess.run([str(host), str(d / "binaries" / "linux64" / "RelativeMotionPlant.so"),
                        (d / "resources").as_uri(), "60", "10"] + [str(v) for v in vrs],
                       capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    last = [float(x) for x in r.stdout.split("\n")[-2].split()]
    ref = Plant(PlantParams())
    for k in range(10):
        ref.do_step(k * 60.0, 60.0)
    assert last == list(ref.x_trans[0:3])


def test_controller_fmu_equals_models_computation(fmu_dir):
    from models import paper
    from models.constants import MU_EARTH
    from models.sdre import SDREAttitudeController, SDREPositionController

    st = PlantParams().orbit.state(0.0)
    x = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    q = np.array([0.1, -0.05, 0.02, np.sqrt(1 - 0.01 - 0.0025 - 0.0004)])
    w = np.array([0.01, -0.02, 0.005])
    h = np.array([1.0, 2.0, -0.5])
    with FMUInstance(path(fmu_dir, "SDREController"), "c") as f:
        f.initialize(0.0, parameters={"wheels": True, "tau_max": 0.2})
        vals = {f"r[{i + 1}]": x[i] for i in range(3)}
        vals.update({f"v[{i + 1}]": x[3 + i] for i in range(3)})
        vals.update({f"q[{i + 1}]": q[i] for i in range(4)})
        vals.update({f"w[{i + 1}]": w[i] for i in range(3)})
        vals.update({f"h_w[{i + 1}]": h[i] for i in range(3)})
        vals.update({"r_T": st.r, "omega_T": st.omega, "omegadot_T": st.omegadot})
        f.set(vals)
        got = f.get([f"F[{i}]" for i in (1, 2, 3)] + [f"tau[{i}]" for i in (1, 2, 3)] + ["riccati_ok"])
    F = SDREPositionController(1000.0, paper.Q_position(), paper.R_position()).command(
        x, st.r, st.omega, st.omegadot, MU_EARTH).u
    tau = SDREAttitudeController(520 * np.eye(3), paper.Q_attitude(), paper.R_attitude(), 0.2, True).command(
        q, w, h).u
    assert [got[f"F[{i}]"] for i in (1, 2, 3)] == list(F)
    assert [got[f"tau[{i}]"] for i in (1, 2, 3)] == list(tau)
    assert got["riccati_ok"] is True or got["riccati_ok"] == 1


def test_a_failing_getter_is_an_fmi_error_not_a_host_exception(fmu_dir):
    """With Q = 0 no stabilising Riccati solution exists and there is no earlier gain: reading F fails
    cleanly (fmi2Error with the reason logged), and no Python exception leaks into the host."""
    with FMUInstance(path(fmu_dir, "SDREController"), "c") as f:
        f.initialize(0.0, parameters={"Q_r": 0.0, "Q_v": 0.0, "control_attitude": False})
        with pytest.raises(FMUCallError) as ei:
            f.get(["F[1]"])
        msg = str(ei.value)
        assert "fmi2GetReal returned error" in msg and "RiccatiError" in msg, msg
        assert f.get(["r[1]"]) == {"r[1]": 0.0}  # the instance still answers


def test_controller_without_navigation_data_gives_no_command(fmu_dir):
    with FMUInstance(path(fmu_dir, "SDREController"), "c") as f:
        f.initialize(0.0)
        f.set({"r_T": 0.0, "q[4]": 0.0})
        got = f.get(["F[1]", "tau[1]", "riccati_ok"])
        assert got["F[1]"] == 0.0 and got["tau[1]"] == 0.0 and not got["riccati_ok"]


def test_model_exchange_functions_are_exported_stubs_that_fail_with_a_log_line(fmu_dir, tmp_path):
    """Loaders that bind every FMI 2.0 function (fmuloader) need them; each returns fmi2Error and says why."""
    import ctypes

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

    d = extract(path(fmu_dir, "RelativeMotionPlant"), unzipdir=str(tmp_path / "plant"))
    md = read_model_description(d)
    messages = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append((status,
                                                                                                   msg.decode())))
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier="RelativeMotionPlant", instanceName="me")
    fmu.instantiate(callbacks=callbacks)
    component = ctypes.c_void_p(fmu.component)
    try:
        stubs = {"fmi2EnterEventMode": (), "fmi2EnterContinuousTimeMode": (),
                 "fmi2SetTime": (ctypes.c_double(0.0),), "fmi2GetDerivatives": (None, ctypes.c_size_t(0)),
                 "fmi2GetContinuousStates": (None, ctypes.c_size_t(0)),
                 "fmi2GetEventIndicators": (None, ctypes.c_size_t(0)),
                 "fmi2SetContinuousStates": (None, ctypes.c_size_t(0)),
                 "fmi2GetNominalsOfContinuousStates": (None, ctypes.c_size_t(0)),
                 "fmi2NewDiscreteStates": (None,), "fmi2CompletedIntegratorStep": (0, None, None)}
        for name, args in stubs.items():
            f = getattr(fmu.dll, name)
            f.restype = ctypes.c_int
            assert f(component, *args) == 3, name  # fmi2Error
    finally:
        fmu.freeInstance()
    for name in stubs:
        assert (3, f"{name} (Model Exchange) is not supported by this FMU") in messages, messages
