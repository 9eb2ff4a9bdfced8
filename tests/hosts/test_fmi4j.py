"""This project's FMUs in FMI4j, a JVM FMI 2.0 host independent of fmpy (tests/hosts/fmi4j/).

The Java program (rendezvous.hosts.Host) is built with Maven (FMI4j 0.38.0 from Maven Central, cached
in ~/.m2: offline first, then online) and run on the FMUs of the session's ``fmu_dir``:

* the plant alone, compared bit for bit with a plain fmpy ``FMU2Slave`` loop;
* the closed position loop and the attitude loop with thrusters (the shipped SSP scenarios), run by the
  Java program call for call as orchestrator/engine/execution.py does it, compared bit for bit with the master;
* FMI4j's fmi2SetBoolean trap (1-byte Java booleans passed as 4-byte fmi2Boolean), shown;
* the case that crashed the JVM (SIGSEGV in OpenBLAS's cblas_dgemv): the attitude loop at a 10 s step,
  where the plant integrates a diverging attitude, ended by a System.exit while a step is running.

Skipped, with the reason, when java, javac or mvn is missing or Maven cannot resolve FMI4j.
"""

import csv
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PROJECT = Path(__file__).resolve().parent / "fmi4j"
SCENARIOS = ROOT / "orchestrator" / "scenarios"
JVM_CRASH = "A fatal error has been detected by the Java Runtime Environment"


# ----------------------------------------------------------------------------------------------------
# The Java program
# ----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def host(tmp_path_factory):
    """``[java, -cp, CLASSPATH, rendezvous.hosts.Host]`` built into a temporary folder."""
    for tool in ("java", "javac", "mvn"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not found: FMI4j host tests need a JDK 17+ and Maven")
    out = tmp_path_factory.mktemp("fmi4j_build")
    base = ["mvn", "-B", "-q", f"-DhostBuildDir={out}", "package", "dependency:copy-dependencies"]
    tail = ""
    for extra in (["-o"], []):  # the local repository first (no network), then Maven Central
        try:
            r = subprocess.run(base + extra, cwd=PROJECT, capture_output=True, text=True, timeout=600)
        except subprocess.TimeoutExpired:
            pytest.skip("Maven did not finish in 600 s (no network?)")
        if r.returncode == 0:
            break
        tail = (r.stdout + r.stderr)[-3000:]
        if "COMPILATION ERROR" in tail or "[ERROR] /" in tail:
            pytest.fail(f"the FMI4j host does not compile:\n{tail}")
    else:
        pytest.skip(f"Maven could not build the FMI4j host (FMI4j 0.38.0 not resolvable?):\n{tail}")
    jar = out / "fmi4j-host-0.1.0.jar"
    assert jar.exists(), list(out.iterdir())
    return ["java", "-cp", f"{jar}{os.pathsep}{out / 'dependency'}{os.sep}*", "rendezvous.hosts.Host"]


def run_host(host, *args, timeout=300, env=None, cwd=None):
    e = dict(os.environ)
    e.update(env or {})
    return subprocess.run([*host, *map(str, args)], capture_output=True, text=True, timeout=timeout, env=e,
                          cwd=cwd)


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]], dtype=float)


def assert_bitwise(header, a, names, b):
    """Same columns, same values bit for bit (NaN included); else the max abs difference per column."""
    assert header == names
    assert a.shape == b.shape, (a.shape, b.shape)
    same = a.view(np.uint64) == b.view(np.uint64)
    if not same.all():
        bad = {n: float(np.nanmax(np.abs(a[:, i] - b[:, i]))) for i, n in enumerate(header) if not same[:, i].all()}
        pytest.fail(f"not bitwise equal: max abs difference per column {bad}")


def master_rows(ssd, fmu_dir, step, n):
    """This project's master (orchestrator.engine.Execution with a Recorder) on the FMUs of ``fmu_dir``."""
    from orchestrator.engine import Execution
    from orchestrator.results.recorder import Recorder
    from orchestrator.system import System, read_system, validate

    spec = read_system(ssd)
    for c in spec.components.values():
        c.source = str(Path(fmu_dir) / Path(c.source).name)
    checked = validate(spec)
    rec = Recorder(None)
    with System(spec, checked.model_descriptions, checked.values) as system:
        res = Execution(system, step, spec.start_time + n * step, "gauss-seidel", [rec]).run()
    assert res.status == "completed", res.error
    assert res.order == ["controller", "actuator", "plant"]
    return ["time"] + rec.names, np.array(rec.rows)


# ----------------------------------------------------------------------------------------------------
# Same results as fmpy and as the master, bit for bit
# ----------------------------------------------------------------------------------------------------
def test_plant_alone_bitwise_as_fmpy(host, fmu_dir, tmp_path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    H, N = 10.0, 200
    fmu = Path(fmu_dir) / "RelativeMotionPlant.fmu"
    p = run_host(host, "plant", "--fmu", fmu, "--step", H, "--steps", N, "--out", tmp_path / "j.csv")
    assert p.returncode == 0, p.stdout + p.stderr
    header, java = read_csv(tmp_path / "j.csv")

    md = read_model_description(str(fmu))
    outs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    vrs = [v.valueReference for v in outs]
    d = extract(str(fmu), unzipdir=str(tmp_path / "x"))
    s = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="plant")
    s.instantiate()
    try:
        s.setupExperiment(startTime=0.0, stopTime=N * H)
        s.enterInitializationMode()
        s.exitInitializationMode()
        rows = []
        for k in range(N + 1):
            t = k * H
            rows.append([t] + list(s.getReal(vrs)))
            if k < N:
                s.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        s.terminate()
    finally:
        s.freeInstance()
    assert_bitwise(header, java, ["time"] + [f"plant.{v.name}" for v in outs], np.array(rows))


def test_position_loop_bitwise_as_master(host, fmu_dir, tmp_path):
    """paper-position.ssd (plant + SDREController + ThrusterActuator, 10 s step), 300 macro steps."""
    ssd = SCENARIOS / "paper-position.ssd"
    p = run_host(host, "system", "--ssd", ssd, "--fmu-dir", fmu_dir, "--steps", 300, "--out", tmp_path / "j.csv")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "order controller -> actuator -> plant" in p.stdout
    header, java = read_csv(tmp_path / "j.csv")
    names, rows = master_rows(ssd, fmu_dir, 10.0, 300)
    assert_bitwise(header, java, names, rows)
    assert np.any(java[:, header.index("controller.F[1]")] != 0.0)  # the position loop is closed


def test_system_parameters_reach_the_java_host_as_the_master(host, fmu_dir, tmp_path):
    """paper-position.ssd with the system parameter chaser_mass bound to 1100 kg: the FMI4j host gives it to
    the plant and the controller (SSP connections from the system's connector), bit for bit as the master."""
    ssd = tmp_path / "heavy.ssd"
    text = (SCENARIOS / "paper-position.ssd").read_text()
    import re

    heavy, n = re.subn(r'(<ssv:Parameter name="chaser_mass">\s*<ssv:Real value=")1000.0"', r'\g<1>1100.0"', text)
    assert n == 1  # the system's binding (the components have none of their own for it)
    ssd.write_text(heavy)
    p = run_host(host, "system", "--ssd", ssd, "--fmu-dir", fmu_dir, "--steps", 50, "--out", tmp_path / "j.csv")
    assert p.returncode == 0, p.stdout + p.stderr
    header, java = read_csv(tmp_path / "j.csv")
    names, rows = master_rows(ssd, fmu_dir, 10.0, 50)
    assert_bitwise(header, java, names, rows)
    _, nominal = master_rows(SCENARIOS / "paper-position.ssd", fmu_dir, 10.0, 50)
    col = names.index("controller.F[1]")
    assert not np.array_equal(rows[:, col], nominal[:, col])  # the controller's mass did change


def test_attitude_loop_bitwise_as_master(host, fmu_dir, tmp_path):
    """paper-attitude-thrusters.ssd (its 0.04 s step, Boolean parameter bindings), 100 macro steps."""
    ssd = SCENARIOS / "paper-attitude-thrusters.ssd"
    p = run_host(host, "system", "--ssd", ssd, "--fmu-dir", fmu_dir, "--steps", 100, "--out", tmp_path / "j.csv")
    assert p.returncode == 0, p.stdout + p.stderr
    header, java = read_csv(tmp_path / "j.csv")
    names, rows = master_rows(ssd, fmu_dir, 0.04, 100)
    assert_bitwise(header, java, names, rows)
    assert np.all(java[:, header.index("controller.F[1]")] == 0.0)  # control_position = false reached the FMU
    assert np.any(java[:, header.index("controller.tau[1]")] != 0.0)


def test_fmi4j_boolean_trap_without_padding(host, fmu_dir, tmp_path):
    """FMI4j 0.38.0 hands fmi2SetBoolean 1-byte jbooleans as 4-byte fmi2Booleans: without the host's
    padding, [control_position, control_attitude] = [false, true] is read as [0x..0100 (true), garbage]."""
    ssd = SCENARIOS / "paper-attitude-thrusters.ssd"
    p = run_host(host, "system", "--ssd", ssd, "--fmu-dir", fmu_dir, "--steps", 3, "--out", tmp_path / "j.csv",
                 "--no-pad-booleans")
    assert p.returncode == 0, p.stdout + p.stderr
    header, java = read_csv(tmp_path / "j.csv")
    assert np.any(java[:, header.index("controller.F[1]")] != 0.0)  # position control is on: the trap


# ----------------------------------------------------------------------------------------------------
# The JVM crash: exit() while an FMI call runs on another thread
# ----------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def slow_exit(tmp_path_factory):
    """A library whose destructor waits 0.3 s. Preloaded, it is finalised after every other library
    (OpenBLAS's included), which widens the window in which a thread that is still running Python
    meets the destroyed libraries: the crash, when possible, then happens on every try."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None
    d = tmp_path_factory.mktemp("slow_exit")
    (d / "slow_exit.c").write_text('#include <unistd.h>\n'
                                   '__attribute__((destructor)) static void slow_exit(void) { usleep(300000); }\n')
    r = subprocess.run([cc, "-shared", "-fPIC", "-O2", "-o", str(d / "slow_exit.so"), str(d / "slow_exit.c")],
                       capture_output=True, text=True)
    return str(d / "slow_exit.so") if r.returncode == 0 else None


def test_jvm_exit_during_a_diverging_step_does_not_crash(host, fmu_dir, tmp_path, slow_exit):
    """The reported crash: the attitude loop at a 10 s step diverges and the plant's steps take ever
    longer; the JVM is ended (here by System.exit from a watchdog thread after 10 s; Ctrl-C, SIGTERM and
    the end of main do the same) while the plant is inside fmi2DoStep. The JVM runs its shutdown hooks
    (FMI4j's terminates, frees and unloads every FMU), then exit() runs the libraries' destructors while
    the simulation thread still runs Python: OpenBLAS's destructor sets its kernel table to NULL and the
    thread's next cblas_dgemv dereferenced it (SIGSEGV). The JVM must end normally instead: with the
    watchdog's message (exit status 4), or earlier with a clear FMU error (3) once the plant's work per
    step is bounded.
    """
    ssd = SCENARIOS / "paper-attitude-thrusters.ssd"
    env = {"LD_PRELOAD": slow_exit} if slow_exit else {}
    # JVM options go before the class path: -XX:ErrorFile right after "java"
    cmd = [host[0], f"-XX:ErrorFile={tmp_path}/hs_err_%p.log", *host[1:], "system", "--ssd", str(ssd),
           "--fmu-dir", str(fmu_dir), "--step", "10", "--stop", "150", "--out", str(tmp_path / "j.csv"),
           "--timeout", "10"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240, cwd=tmp_path, env=dict(os.environ, **env))
    out = p.stdout + p.stderr
    assert JVM_CRASH not in out, out[-4000:]
    assert not list(tmp_path.glob("hs_err_*.log")), out[-4000:]
    assert p.returncode in (3, 4), out[-4000:]
    if p.returncode == 4:
        assert "timeout: the simulation is still running after 10.0 s" in p.stderr
    else:
        assert "FMU error: plant: fmi2DoStep returned" in p.stderr
    header, java = read_csv(tmp_path / "j.csv")
    assert len(java) >= 2  # it ran, and kept the rows recorded before it ended


def test_jvm_exit_in_the_middle_of_a_run_does_not_crash(host, fmu_dir, tmp_path, slow_exit):
    """The same exit at an arbitrary point of a healthy run (paper-position, 3000 macro steps, ended after
    3 s): the simulation thread is almost always inside an FMI call then."""
    ssd = SCENARIOS / "paper-position.ssd"
    env = {"LD_PRELOAD": slow_exit} if slow_exit else {}
    cmd = [host[0], f"-XX:ErrorFile={tmp_path}/hs_err_%p.log", *host[1:], "system", "--ssd", str(ssd),
           "--fmu-dir", str(fmu_dir), "--steps", "3000", "--out", str(tmp_path / "j.csv"), "--timeout", "3"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240, cwd=tmp_path, env=dict(os.environ, **env))
    out = p.stdout + p.stderr
    assert JVM_CRASH not in out, out[-4000:]
    assert not list(tmp_path.glob("hs_err_*.log")), out[-4000:]
    if p.returncode == 0:  # a machine fast enough to finish 3000 steps in 3 s
        assert "completed: 3000 macro steps" in p.stdout
    else:
        assert p.returncode == 4, out[-4000:]
        assert "timeout: the simulation is still running after 3.0 s" in p.stderr
