"""The FMUs out of process: a model process of their own where the host's Python cannot run them, or on demand.

(a) Other Python hosts: Python 3.12 and 3.13 virtual environments with fmpy only (fmpy brings numpy, not
    scipy), from this machine's pyenv builds (skipped with the reason where none exists). In each, the
    default plant FMU, the standalone plant FMU and the closed position loop of standalone FMUs
    (``paper-position.ssd``, stopped early) give through the fmpy loop (``hosts.run_fmpy``) the bytes the
    default FMUs give in process in the build environment; so does the default plant with
    ``RENDEZVOUS_FMU_PYTHON`` pointing at the build environment. With ``RENDEZVOUS_FMU_ISOLATE=0`` the
    instantiation fails, and the line names the host's interpreter, what it lacks and the fixes.
(b) ``RENDEZVOUS_FMU_PYTHON`` in a host whose Python can run the models is not ignored silently.
(c) Lifetime and faults, in the build environment with ``RENDEZVOUS_FMU_ISOLATE=1``: the model process
    killed (``kill -9``) during a run gives ``fmi2Fatal`` for the call and every later one, and the host exits
    cleanly; a model process that stops answering fails the call after ``RENDEZVOUS_FMU_TIMEOUT``; the host
    killed with ``kill -9``, or ending without ``fmi2FreeInstance``, leaves no process and nothing in
    ``/dev/shm``; the last ``fmi2FreeInstance`` ends the model process.
(d) The master: ``rendezvous run`` of every shipped scenario (stopped early) writes with
    ``RENDEZVOUS_FMU_ISOLATE=1`` the bytes of ``results.csv`` it writes in process.
(e) The model descriptions: ``needsExecutionTool`` is ``"false"`` for a standalone FMU and ``"true"`` for the
    default one (FMI 2.0 and 3.0), and the documentation says what each needs.
"""

from __future__ import annotations

import fcntl
import glob
import os
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import pytest

from fmus.build import FMUS, build, build_all
from tests.fmus import hosts

ROOT = Path(__file__).resolve().parents[2]
SSD = ROOT / "orchestrator" / "scenarios" / "paper-position.ssd"
PLANT_STEPS, PLANT_STEP = 20, 60.0
LOOP_STEPS = 40
CACHE = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "rendezvous-fmu" / "hosts"


def say(*lines):
    for ln in lines:
        print(ln)
    sys.stdout.flush()


def model_processes(parent=None) -> list[int]:
    """The pids of the model processes on this machine (of the process ``parent`` only, when given)."""
    out = []
    for stat in glob.glob("/proc/[0-9]*/stat"):
        pid = int(stat.split("/")[2])
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
            ppid = int(Path(stat).read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        if b"--model-process" in cmd and b"rendezvous-model-process" in cmd and (parent is None or ppid == parent):
            out.append(pid)
    return out


def gone(pids, within=10.0) -> bool:
    deadline = time.monotonic() + within
    while time.monotonic() < deadline:
        if not any(os.path.exists(f"/proc/{p}") and "Z" not in _state(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


def _state(pid) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


# -- (a) other Python hosts ----------------------------------------------------------------------------
def _pyenv_python(version) -> str | None:
    for exe in sorted(glob.glob(str(Path.home() / f".pyenv/versions/{version}.*/bin/python{version}")), reverse=True):
        return exe
    import shutil

    return shutil.which(f"python{version}")


def fmpy_only_venv(version) -> Path:
    """A virtual environment of Python ``version`` with fmpy only (this one's version), cached; skips without one."""
    import fmpy

    base = _pyenv_python(version)
    if base is None:
        pytest.skip(f"no Python {version} on this machine (pyenv's ~/.pyenv/versions/{version}.*, or python{version} "
                    "on PATH)")
    venv = CACHE / f"py{version}-fmpy{fmpy.__version__}"
    CACHE.mkdir(parents=True, exist_ok=True)
    with open(CACHE / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        py = venv / "bin" / "python"
        if not (venv / "ready").exists():
            subprocess.run([base, "-m", "venv", "--clear", str(venv)], check=True, capture_output=True)
            r = subprocess.run([str(py), "-m", "pip", "install", "-q", f"fmpy=={fmpy.__version__}"],
                               capture_output=True, text=True, timeout=900)
            if r.returncode != 0:
                pytest.skip(f"pip could not install fmpy into a Python {version} environment: {r.stderr[-500:]}")
            (venv / "ready").write_text("fmpy only\n")
    r = subprocess.run([str(py), "-c", "import importlib.util as u, sys; sys.exit(u.find_spec('scipy') is not None)"])
    assert r.returncode == 0, f"{venv} has scipy: not the host this test needs"
    return venv


def run_in(python, description, env=()) -> tuple[subprocess.CompletedProcess, str]:
    """``hosts.run_fmpy(description)`` in the interpreter ``python``: the process (its output: fmpy's log lines) and
    the CSV text."""
    csv = Path(str(description) + ".out.csv")
    code = f"import sys; sys.path.insert(0, {str(ROOT)!r}); from tests.fmus.hosts import run_fmpy; " \
           f"open({str(csv)!r}, 'w').write(run_fmpy({str(description)!r}))"
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "RENDEZVOUS_FMU", "VIRTUAL_ENV"))}
    csv.unlink(missing_ok=True)
    r = subprocess.run([str(python), "-c", code], capture_output=True, text=True, timeout=600,
                       env={**clean, **dict(env)})
    return r, csv.read_text() if csv.exists() else ""


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("isolation")


@pytest.fixture(scope="module")
def standalone_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("standalone")
    build_all(d, standalone=True)
    return d


@pytest.fixture(scope="module")
def reference(fmu_dir, work):
    """The default FMUs in process in this (the build) environment: {case: (description, CSV text)}."""
    plant = hosts.plant_alone(fmu_dir, work / "default", steps=PLANT_STEPS, step=PLANT_STEP)
    loop = hosts.from_ssd(SSD, fmu_dir, work / "default", steps=LOOP_STEPS)
    out = {}
    for case, d in (("plant", plant), ("loop", loop)):
        path = d.write(work / f"default-{case}.txt")
        out[case] = (path, hosts.run_fmpy(path))
    return out


@pytest.fixture(scope="module")
def standalone_descriptions(standalone_dir, work):
    plant = hosts.plant_alone(standalone_dir, work / "standalone", steps=PLANT_STEPS, step=PLANT_STEP)
    loop = hosts.from_ssd(SSD, standalone_dir, work / "standalone", steps=LOOP_STEPS)
    return {"plant": plant.write(work / "standalone-plant.txt"), "loop": loop.write(work / "standalone-loop.txt")}


@pytest.mark.slow
@pytest.mark.parametrize("version", ["3.12", "3.13"])
def test_python_hosts_without_scipy_run_the_fmus_out_of_process(version, reference, standalone_descriptions):
    venv = fmpy_only_venv(version)
    py = venv / "bin" / "python"
    runs = [("default plant", reference["plant"][0], reference["plant"][1], {}),
            ("default plant, RENDEZVOUS_FMU_PYTHON = the build environment", reference["plant"][0],
             reference["plant"][1], {"RENDEZVOUS_FMU_PYTHON": sys.executable}),
            ("standalone plant", standalone_descriptions["plant"], reference["plant"][1], {}),
            ("closed position loop of standalone FMUs", standalone_descriptions["loop"], reference["loop"][1], {})]
    for what, desc, ref, env in runs:
        t = time.perf_counter()
        r, csv = run_in(py, desc, env)
        assert r.returncode == 0, f"Python {version}, {what}:\n{r.stdout[-2000:]}\n{r.stderr[-4000:]}"
        assert "it runs in a process of its own instead" in r.stdout, r.stdout  # fmpy prints the log lines
        cmp = hosts.compare(ref, csv)
        say(f"[a] Python {version} with fmpy only, {what}: {cmp['rows']} rows, {time.perf_counter() - t:.1f} s, "
            + ("bitwise identical to in process in the build environment" if cmp["identical"] else f"DIFFERENT {cmp}"))
        assert cmp["identical"], cmp


LOG_SCRIPT = textwrap.dedent("""
    import sys
    from fmpy import read_model_description, extract
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \\
        fmi2CallbackFreeMemoryTYPE, calloc, free
    fmu = sys.argv[1]
    md = read_model_description(fmu)
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="p")
    def log(env, name, status, category, message):
        print("LOG", status, category.decode(), message.decode().replace("%%", "%"), flush=True)
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    try:
        s.instantiate(callbacks=cb)
    except Exception as e:
        print("INSTANTIATE FAILED", flush=True)
        sys.exit(0)
    print("INSTANTIATED", flush=True)
    s.freeInstance()
""")


def run_script(python, script, *args, env=(), timeout=300) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "RENDEZVOUS_FMU", "VIRTUAL_ENV"))}
    return subprocess.run([str(python), "-c", script, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env={**clean, **dict(env)})


@pytest.mark.slow
def test_a_python_host_without_scipy_says_why_and_what_to_do(fmu_dir):
    venv = fmpy_only_venv("3.13")
    py = venv / "bin" / "python"
    r = run_script(py, LOG_SCRIPT, fmu_dir / "RelativeMotionPlant.fmu", env={"RENDEZVOUS_FMU_ISOLATE": "0"})
    say("", "[a] Python 3.13 with fmpy only, RENDEZVOUS_FMU_ISOLATE=0:", *[f"    {ln}" for ln in r.stdout.splitlines()])
    assert "INSTANTIATE FAILED" in r.stdout, r.stdout + r.stderr
    for text in (str(py), "Python 3.13", "scipy", 'pip install "numpy>=1.26" "scipy>=1.11"',
                 "rendezvous build --standalone", "RENDEZVOUS_FMU_ISOLATE=1", "RENDEZVOUS_FMU_PYTHON",
                 "RENDEZVOUS_FMU_ISOLATE=0 forbids"):
        assert text in r.stdout, f"the log line lacks {text!r}:\n{r.stdout}"
    # by default it says the model runs in a process of its own, and it runs
    r = run_script(py, LOG_SCRIPT, fmu_dir / "RelativeMotionPlant.fmu")
    assert "INSTANTIATED" in r.stdout, r.stdout + r.stderr
    assert "it runs in a process of its own instead" in r.stdout and str(py) in r.stdout, r.stdout


def test_rendezvous_fmu_python_in_a_capable_python_host_is_never_ignored_silently(fmu_dir, tmp_path):
    r = run_script(sys.executable, LOG_SCRIPT, fmu_dir / "RelativeMotionPlant.fmu",
                   env={"RENDEZVOUS_FMU_PYTHON": sys.executable})
    assert "INSTANTIATED" in r.stdout, r.stdout + r.stderr
    assert f"RENDEZVOUS_FMU_PYTHON={sys.executable} is not used: the model runs in the host's own Python" in r.stdout
    assert "RENDEZVOUS_FMU_ISOLATE=1" in r.stdout
    # with isolation forced, it is the model process's interpreter; a wrong one is refused with a line
    r = run_script(sys.executable, LOG_SCRIPT, fmu_dir / "RelativeMotionPlant.fmu",
                   env={"RENDEZVOUS_FMU_PYTHON": str(tmp_path / "nothing"), "RENDEZVOUS_FMU_ISOLATE": "1"})
    assert "INSTANTIATED" in r.stdout, r.stdout + r.stderr
    assert "RENDEZVOUS_FMU_PYTHON was not used" in r.stdout and "no such file or folder" in r.stdout, r.stdout


# -- (c) lifetime and faults ---------------------------------------------------------------------------
HOST = textwrap.dedent("""
    import os, sys, time
    from fmpy import read_model_description, extract
    from fmpy.fmi2 import FMU2Slave
    fmu, mode = sys.argv[1], sys.argv[2]
    md = read_model_description(fmu)
    lines = []
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="p")
    s.instantiate(loggingOn=False)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    vr = [v.valueReference for v in md.modelVariables if v.name == "r[1]"]
    def children():
        out = []
        for d in os.listdir("/proc"):
            if d.isdigit():
                try:
                    stat = open(f"/proc/{d}/stat").read()
                    if int(stat.rsplit(")", 1)[1].split()[1]) == os.getpid() and \\
                            b"--model-process" in open(f"/proc/{d}/cmdline", "rb").read():
                        out.append(int(d))
                except OSError:
                    pass
        return out
    print("MODEL", *children(), flush=True)
    for k in range(5):
        s.doStep(k * 10.0, 10.0)
    if mode == "kill-model":
        os.kill(children()[0], 9)
        for what, call in (("doStep", lambda: s.doStep(50.0, 10.0)), ("getReal", lambda: s.getReal(vr)),
                           ("terminate", lambda: s.terminate())):
            try:
                call()
                print(what, "ok", flush=True)
            except Exception as e:
                print(what, "failed with status", getattr(e, "status", "?"), flush=True)
        s.freeInstance()
        print("the host exits cleanly", flush=True)
    elif mode == "stop-model":
        os.kill(children()[0], 19)  # SIGSTOP: it never answers
        t = time.monotonic()
        try:
            s.doStep(50.0, 10.0)
            print("doStep ok", flush=True)
        except Exception as e:
            print("doStep failed with status", getattr(e, "status", "?"), "after %.1f s" % (time.monotonic() - t), flush=True)
        s.freeInstance()
        print("the host exits cleanly", flush=True)
    elif mode == "wait":
        print("WAITING", flush=True)
        time.sleep(600)
    elif mode == "no-free":
        print("EXITING", flush=True)
        os._exit(0)
    elif mode == "free":
        s.terminate()
        s.freeInstance()
        print("FREED", *children(), flush=True)
        time.sleep(0.5)
        print("AFTER", *children(), flush=True)
""")


def start_host(fmu, mode, env=()):
    clean = {k: v for k, v in os.environ.items() if not k.startswith("RENDEZVOUS_FMU")}
    return subprocess.Popen([sys.executable, "-c", HOST, str(fmu), mode], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**clean, "RENDEZVOUS_FMU_ISOLATE": "1", "FMPY_LOGGING": "1", **dict(env)})


def shm():
    return sorted(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else []


def test_the_model_process_killed_during_a_run_gives_fmi2fatal_and_the_host_lives_on(fmu_dir):
    p = start_host(fmu_dir / "RelativeMotionPlant.fmu", "kill-model")
    out, err = p.communicate(timeout=120)
    say("", "[c] kill -9 of the model process during a run:", *[f"    {ln}" for ln in out.splitlines()],
        *[f"    {ln}" for ln in err.splitlines() if "model process" in ln][:4])
    assert p.returncode == 0, out + err
    for what in ("doStep", "getReal", "terminate"):
        assert f"{what} failed with status 4" in out, out  # fmi2Fatal
    assert "the host exits cleanly" in out
    assert "was killed by signal 9 (SIGKILL)" in out + err, out + err


def test_a_model_process_that_never_answers_fails_the_call_after_the_time_limit(fmu_dir):
    p = start_host(fmu_dir / "RelativeMotionPlant.fmu", "stop-model", env={"RENDEZVOUS_FMU_TIMEOUT": "2"})
    out, err = p.communicate(timeout=120)
    say("", "[c] a model process that never answers (SIGSTOP), RENDEZVOUS_FMU_TIMEOUT=2:",
        *[f"    {ln}" for ln in out.splitlines()])
    assert p.returncode == 0, out + err
    assert "doStep failed with status 4" in out and "the host exits cleanly" in out, out + err
    took = float(out.split("after ")[1].split(" s")[0])
    assert 1.9 < took < 30, took
    assert "gave no answer within 2 s (RENDEZVOUS_FMU_TIMEOUT) and was killed" in out + err


@pytest.mark.parametrize("how", ["kill -9 of the host", "exit without fmi2FreeInstance"])
def test_nothing_is_left_behind_whatever_ends_the_host(fmu_dir, how):
    before = shm()
    p = start_host(fmu_dir / "RelativeMotionPlant.fmu", "wait" if how.startswith("kill") else "no-free")
    first = p.stdout.readline().split()
    assert first and first[0] == "MODEL", first + [p.stderr.read()]
    pids = [int(x) for x in first[1:]]
    assert pids and all(os.path.exists(f"/proc/{q}") for q in pids), first
    p.stdout.readline()  # WAITING / EXITING
    if how.startswith("kill"):
        p.send_signal(signal.SIGKILL)
    p.wait(timeout=60)
    assert gone(pids), f"{how}: model processes {pids} are still there: {[_state(q) for q in pids]}"
    assert shm() == before, f"{how}: /dev/shm changed: {sorted(set(shm()) - set(before))}"
    say(f"[c] {how}: the model process {pids} ended with it; /dev/shm unchanged ({len(before)} entries)")


def test_the_last_free_instance_ends_the_model_process(fmu_dir):
    p = start_host(fmu_dir / "RelativeMotionPlant.fmu", "free")
    out, err = p.communicate(timeout=120)
    assert p.returncode == 0, out + err
    lines = {ln.split()[0]: ln.split()[1:] for ln in out.splitlines() if ln.split()}
    assert lines["MODEL"] and lines["FREED"] == [] and lines["AFTER"] == [], out
    assert gone([int(x) for x in lines["MODEL"]], within=1.0)


SHARED = textwrap.dedent("""
    import os, sys, time
    from fmpy import read_model_description, extract
    from fmpy.fmi2 import FMU2Slave
    mode, fmus = sys.argv[1], sys.argv[2:]
    def children():
        out = []
        for d in os.listdir("/proc"):
            if d.isdigit():
                try:
                    stat = open(f"/proc/{d}/stat").read()
                    if int(stat.rsplit(")", 1)[1].split()[1]) == os.getpid() and \\
                            b"--model-process" in open(f"/proc/{d}/cmdline", "rb").read():
                        out.append(int(d))
                except OSError:
                    pass
        return sorted(out)
    slaves = []
    for fmu in fmus:  # each FMU extracted on its own: its own copy of the binary
        md = read_model_description(fmu)
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(fmu), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=md.coSimulation.modelIdentifier)
        s.instantiate(loggingOn=False)
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves.append(s)
    print("MODEL", *children(), flush=True)
    for s in slaves:
        s.doStep(0.0, 1.0)
    if mode == "kill":
        os.kill(children()[0], 9)
        for s in slaves:
            try:
                s.doStep(1.0, 1.0)
                print("doStep ok", flush=True)
            except Exception as e:
                print("doStep failed with status", getattr(e, "status", "?"), flush=True)
    else:
        slaves[0].terminate()
        slaves[0].freeInstance()
        print("FIRST-FREED", *children(), flush=True)
        slaves[1].doStep(1.0, 1.0)
        print("STEPPED", flush=True)
    for s in slaves[1 if mode != "kill" else 0:]:
        s.freeInstance()
    time.sleep(0.5)
    print("AFTER", *children(), flush=True)
""")


@pytest.mark.parametrize("isolate, processes", [("1", 1), ("fmu", 2)])
def test_the_fmus_of_one_build_share_one_model_process_unless_told_otherwise(fmu_dir, isolate, processes):
    """RENDEZVOUS_FMU_ISOLATE=1: the plant's and the controller's copies of the binary run their instances in one
    model process (the one the first started), which outlives the first FMU's last instance and ends with the
    last one of all; =fmu: a process per FMU."""
    clean = {k: v for k, v in os.environ.items() if not k.startswith("RENDEZVOUS_FMU")}
    fmus = [str(fmu_dir / "RelativeMotionPlant.fmu"), str(fmu_dir / "SDREController.fmu")]
    r = subprocess.run([sys.executable, "-c", SHARED, "free", *fmus], capture_output=True, text=True, timeout=180,
                       env={**clean, "RENDEZVOUS_FMU_ISOLATE": isolate})
    assert r.returncode == 0, r.stdout + r.stderr
    lines = {ln.split()[0]: ln.split()[1:] for ln in r.stdout.splitlines() if ln.split()}
    say(f"[c] RENDEZVOUS_FMU_ISOLATE={isolate}, plant and controller: model processes {lines['MODEL']}; after the "
        f"plant's free: {lines['FIRST-FREED']}; after the last free: {lines['AFTER']}")
    assert len(lines["MODEL"]) == processes, r.stdout
    assert len(lines["FIRST-FREED"]) == 1, r.stdout  # shared: it lives on for the controller; else the controller's
    assert "STEPPED" in lines and lines["AFTER"] == [], r.stdout
    assert gone([int(x) for x in lines["MODEL"]], within=1.0)


def test_a_shared_model_process_killed_fails_every_fmu_in_it_and_the_host_lives_on(fmu_dir):
    clean = {k: v for k, v in os.environ.items() if not k.startswith("RENDEZVOUS_FMU")}
    fmus = [str(fmu_dir / "RelativeMotionPlant.fmu"), str(fmu_dir / "SDREController.fmu")]
    r = subprocess.run([sys.executable, "-c", SHARED, "kill", *fmus], capture_output=True, text=True, timeout=180,
                       env={**clean, "RENDEZVOUS_FMU_ISOLATE": "1", "FMPY_LOGGING": "1"})
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count("doStep failed with status 4") == 2, r.stdout  # fmi2Fatal, for both FMUs
    assert "AFTER\n" in r.stdout or r.stdout.rstrip().endswith("AFTER"), r.stdout
    assert "was killed by signal 9 (SIGKILL)" in r.stdout + r.stderr


# -- (d) the master ------------------------------------------------------------------------------------
#: every shipped scenario, stopped early: {scenario: stop time [s]}
MASTER_RUNS = {"paper-position": 600.0, "paper-attitude-thrusters": 5.0, "paper-attitude-hr0610": 5.0,
               "paper-attitude-hr12": 5.0, "docking-6dof": 4.0}


@pytest.mark.slow
def test_rendezvous_run_out_of_process_writes_the_same_results(fmu_dir, tmp_path):
    from orchestrator.scenarios import SCENARIOS

    assert set(MASTER_RUNS) == set(SCENARIOS), "a shipped scenario is missing here"
    exe = Path(sys.executable).with_name("rendezvous")
    clean = {k: v for k, v in os.environ.items() if not k.startswith("RENDEZVOUS_FMU")}
    for name, stop in MASTER_RUNS.items():
        texts = {}
        for mode, env in (("in process", {}), ("out of process", {"RENDEZVOUS_FMU_ISOLATE": "1"})):
            out = tmp_path / name / mode.replace(" ", "-")
            t = time.perf_counter()
            r = subprocess.run([str(exe), "run", name, "--fmu-dir", str(fmu_dir), "--out", str(out), "--no-plots",
                                "--quiet", "--stop-time", str(stop)], capture_output=True, text=True, timeout=900,
                               env={**clean, **env})
            assert r.returncode == 0, f"{name} {mode}:\n{r.stdout}\n{r.stderr}"
            texts[mode] = ((out / "results.csv").read_bytes(), time.perf_counter() - t)
        same = texts["in process"][0] == texts["out of process"][0]
        say(f"[d] rendezvous run {name} --stop-time {stop:g}: {texts['in process'][1]:.1f} s in process, "
            f"{texts['out of process'][1]:.1f} s out of process; results.csv "
            + ("byte for byte the same" if same else "DIFFERENT"))
        assert same, name


# -- (e) the model descriptions ------------------------------------------------------------------------
def _md(fmu) -> str:
    with zipfile.ZipFile(fmu) as z:
        return z.read("modelDescription.xml").decode()


def _doc(fmu) -> str:
    with zipfile.ZipFile(fmu) as z:
        return z.read("documentation/index.html").decode()


def test_needs_execution_tool_is_false_only_for_a_standalone_fmu(fmu_dir, fmu3_dir, standalone_dir, tmp_path):
    sa3 = build("RelativeMotionPlant", tmp_path, standalone=True, fmi_version=3)
    for fmu, standalone in ((fmu_dir / "RelativeMotionPlant.fmu", False), (fmu3_dir / "RelativeMotionPlant.fmu", False),
                            (standalone_dir / "RelativeMotionPlant.fmu", True), (sa3, True)):
        text = _md(fmu)
        flag = 'needsExecutionTool="false"' if standalone else 'needsExecutionTool="true"'
        assert text.count("needsExecutionTool=") == 1 and flag in text, (fmu, standalone)
        doc = _doc(fmu)
        assert "What it needs" in doc and "RENDEZVOUS_FMU_ISOLATE" in doc
        if standalone:
            assert "carries its own CPython 3.11" in doc and "with glibc 2.28 or newer" in doc
        else:
            assert "A CPython 3.11 or newer with numpy &gt;= 1.26 and scipy &gt;= 1.11" in doc
    # the flag is part of the GUID: a standalone FMU's differs from the default one's
    with zipfile.ZipFile(fmu_dir / "RelativeMotionPlant.fmu") as a, \
            zipfile.ZipFile(standalone_dir / "RelativeMotionPlant.fmu") as b:
        assert a.read("resources/guid.txt") != b.read("resources/guid.txt")
    for name in FMUS:
        assert 'needsExecutionTool="false"' in _md(standalone_dir / f"{name}.fmu")
