"""The FMUs in native hosts, and the standalone FMUs on a machine with no Python at all.

(a) The C host (``native_host.c --system``, plain C, dlopen) runs the default FMUs bit for bit like
    the same loop through fmpy: the plant alone, and the closed position loop of
    ``paper-position.ssd`` (components, bindings, connections and the project's Gauss-Seidel order,
    stopped early).
(b) In a private mount namespace where every Python installation of this machine is hidden (empty
    tmpfs over the interpreters' prefixes, pyenv and the system's ``lib/python*``; ``/dev/null``
    over every ``libpython*.so*`` and ``python*`` executable), after proving Python is gone and the
    default plant FMU cannot start there, the standalone FMUs (``build_all(standalone=True)``)
    give in the C host exactly the numbers the default FMUs give through fmpy outside; also forced out of
    process (``RENDEZVOUS_FMU_ISOLATE=1``: the model processes run the FMUs' own runtimes).
(c) Ecos' C++ program ``ecos simulate`` on a packed SSP of the standalone FMUs inside the
    namespace writes the same CSV as on the default FMUs outside; on the default FMUs there, its stderr
    says why they cannot start (Ecos hides FMU log lines below its debug level).
(d) FMI 3.0: our FMI 3.0 C host (``native_host3.c``, plain C, dlopen) runs the default FMI 3.0 plant
    byte for byte like fmusim (``fmusim17``, ``%.17g``; see ``tests/hosts/test_fmusim3.py``), also with
    eventModeUsed. In the namespace, the default FMI 3.0 plant cannot start (both hosts say why), and a
    standalone FMI 3.0 plant (``build(..., standalone=True, fmi_version=3)``) gives, in fmusim and in our
    host, the same bytes as the default FMI 3.0 plant in fmusim outside.

Run with ``-s`` to see the report (what was hidden, the proof, the sizes, the comparisons).
"""

import os
import re
import shlex
import shutil
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from fmus.build import FMUS, build, build_all
from tests.fmus import hosts
from tests.hosts.test_fmusim import fmusim  # noqa: F401  (the cached fmusim17; a fixture)

SSD = Path(__file__).resolve().parents[2] / "orchestrator" / "scenarios" / "paper-position.ssd"
PLANT_STEPS, PLANT_STEP = 20, 60.0
LOOP_STEPS = 60  # of the scenario's 10 s step: 600 s of the 30000 s run
ECOS_STOP = 600.0
ECOS_VARIABLES = ["plant.r[1]", "plant.r[2]", "plant.r[3]", "plant.v[1]", "controller.F[1]", "controller.F[2]"]
CASES = ("plant", "loop")


def say(*lines):
    for ln in lines:
        print(ln)
    sys.stdout.flush()


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """The module's folder (under /tmp, never hidden): host, extracted FMUs, descriptions."""
    return tmp_path_factory.mktemp("nopy")


@pytest.fixture(scope="module")
def host(work):
    h = hosts.compile_host(work / "native_host")
    if h is None:
        pytest.skip("no C compiler for the test host")
    return h


def descriptions(fmu_dir, root, tag):
    """The two systems on the FMUs of fmu_dir, written as description files: {case: path}."""
    plant = hosts.plant_alone(fmu_dir, root / tag, steps=PLANT_STEPS, step=PLANT_STEP)
    loop = hosts.from_ssd(SSD, fmu_dir, root / tag, steps=LOOP_STEPS)
    return {"plant": plant.write(root / f"{tag}-plant.txt"), "loop": loop.write(root / f"{tag}-loop.txt")}


@pytest.fixture(scope="module")
def reference(fmu_dir, work):
    """The default FMUs through the fmpy loop: {case: (description, CSV text)}."""
    desc = descriptions(fmu_dir, work, "default")
    return {c: (desc[c], hosts.run_fmpy(desc[c])) for c in CASES}


def test_c_host_equals_the_fmpy_loop_on_the_default_fmus(host, reference):
    env = {"PATH": "/usr/bin:/bin"}  # no PYTHONPATH, no LD_PRELOAD: the binary finds the build's Python
    for case in CASES:
        path, ref = reference[case]
        r = hosts.run_c(host, path, env=env)
        assert r.returncode == 0, r.stderr[-3000:]
        cmp = hosts.compare(ref, r.stdout)
        say(f"[a] {case}: C host vs fmpy loop on the default FMUs: {cmp}")
        assert cmp["identical"], cmp
    # the loop is closed: the controller commands a force and the plant moves under it
    header, rows = hosts.table(reference["loop"][1])
    f1 = header.index("controller.F[1]")
    assert rows[0][f1] != 0.0 and rows[-1][f1] != rows[0][f1]


# -- no Python at all ------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def hidden(work):
    """Every Python installation of the machine: (tmpfs folders, /dev/null files); skips without namespaces."""
    why = hosts.namespace_problem()
    if why:
        pytest.skip(why)
    t = time.perf_counter()
    dirs, files, notes = hosts.find_python(keep=[work])
    say("", "== hidden in the namespace (found in %.1f s)" % (time.perf_counter() - t),
        "   searched: " + ", ".join(dict.fromkeys(notes["searched"])), "   walked: " + notes["walked"],
        "   empty tmpfs over:", *[f"     {d}" for d in dirs], "   /dev/null over:", *[f"     {f}" for f in files])
    for prefix in (sys.prefix, sys.base_prefix):  # this very interpreter, and its virtual environment
        assert hosts.under(os.path.realpath(prefix), dirs), prefix
    return dirs, files


def namespace_env():
    """The host's environment in the namespace: this process's PATH (every Python on it hidden), no PYTHON*."""
    return {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": os.environ.get("HOME", "/root")}


@pytest.fixture(scope="module")
def standalone(tmp_path_factory, fmu_dir, work):
    """The five standalone FMUs, built once, and their description files (extracted under work)."""
    d = tmp_path_factory.mktemp("standalone")
    t = time.perf_counter()
    build_all(d, standalone=True)
    built = time.perf_counter() - t
    sizes = {n: (d / f"{n}.fmu").stat().st_size for n in FMUS}
    say("", f"== standalone FMUs (built in {built:.1f} s)",
        *[f"   {n}.fmu: {s} bytes ({s / 2**20:.1f} MiB)" for n, s in sizes.items()])
    for n in FMUS:  # the same model code as the default FMUs (no source changed between the builds)
        with zipfile.ZipFile(d / f"{n}.fmu") as a, zipfile.ZipFile(fmu_dir / f"{n}.fmu") as b:
            assert a.read("resources/slavemodule.txt") == b.read("resources/slavemodule.txt"), n
            assert "resources/python/runtime.txt" in a.namelist() and "resources/python.txt" not in a.namelist()
    return d, descriptions(d, work, "standalone"), sizes


@pytest.mark.slow
def test_standalone_fmus_run_in_a_c_host_on_a_machine_without_python(host, reference, hidden, standalone,
                                                                         fmu_dir, work):
    dirs, files = hidden
    sa_dir, sa_desc, sizes = standalone
    env = namespace_env()
    from tests.docfigures import check_size, size_per_fmu

    check_size(sum(sizes.values()) / len(sizes), size_per_fmu("standalone"), "docs/export.md, a standalone FMU")

    # 1. Python is gone
    r = hosts.in_namespace(dirs, files, hosts.proof_script(dirs, files, os.path.realpath(sys.prefix)), env=env)
    assert r.returncode == 0, r.stderr
    proof = hosts.parse_proof(r.stdout)
    say("", "== proof inside the namespace", *[f"   {ln}" for ln in r.stdout.splitlines()])
    assert proof["end"]
    for line in proof["run"]:
        assert int(re.search(r"rc=(\d+)", line).group(1)) != 0, line
    assert proof["which"] == "none"
    assert proof["venv_entries"] == 0
    assert proof["dir_entries"] and all(n == 0 for n in proof["dir_entries"].values()), proof["dir_entries"]
    assert all(k == "character special file" for k in proof["file"].values()), proof["file"]
    assert all(k == "character special file" for k in proof["ldconfig"].values()), proof["ldconfig"]
    assert proof["left"] == [], proof["left"]

    # 2. the default plant FMU cannot start there, and says why
    desc = hosts.parse(reference["plant"][0])
    plant = desc.components[0]
    vr = str(desc.outputs[0][2])
    cmd = " ".join(shlex.quote(str(x)) for x in (host, plant.binary, plant.resources, PLANT_STEP, 1, vr))
    r = hosts.in_namespace(dirs, files, "exec " + cmd, env=env)
    say("", "== the default plant FMU in the namespace", f"   exit status {r.returncode}; stdout: {r.stdout.strip()}",
        *[f"   {ln}" for ln in r.stderr.strip().splitlines()])
    assert r.returncode == 1 and "instantiate failed" in r.stdout
    for text in ("no usable Python for this FMU", "RENDEZVOUS_FMU_PYTHON: not set",
                 "the interpreter recorded at build time", "does not exist", "the Python on PATH",
                 "no python3 in the PATH folders", "rendezvous build --standalone"):
        assert text in r.stderr, text

    # 3. the standalone FMUs run there, with the numbers of the default FMUs through fmpy outside
    say("", "== standalone FMUs in the C host inside the namespace vs the default FMUs in the fmpy loop outside")
    for case in CASES:
        t = time.perf_counter()
        cmd = " ".join(shlex.quote(str(x)) for x in (host, "--system", sa_desc[case]))
        r = hosts.in_namespace(dirs, files, "exec " + cmd, env=env)
        took = time.perf_counter() - t
        assert r.returncode == 0, r.stderr[-3000:]
        cmp = hosts.compare(reference[case][1], r.stdout)
        say(f"   {case}: {cmp['rows']} rows x {cmp['columns']} columns, {took:.1f} s: "
            + ("bitwise identical" if cmp["identical"] else f"DIFFERENT: {cmp}"))
        assert cmp["identical"], cmp

    # 4. the same, every standalone FMU forced out of process (RENDEZVOUS_FMU_ISOLATE=1): the C host's calls go to
    #    model processes, which run the FMUs' own runtimes
    say("", "== the same, every standalone FMU out of process (RENDEZVOUS_FMU_ISOLATE=1)")
    for case in CASES:
        t = time.perf_counter()
        cmd = " ".join(shlex.quote(str(x)) for x in (host, "--system", sa_desc[case]))
        r = hosts.in_namespace(dirs, files, "exec " + cmd, env={**env, "RENDEZVOUS_FMU_ISOLATE": "1"})
        took = time.perf_counter() - t
        assert r.returncode == 0, r.stderr[-3000:]
        cmp = hosts.compare(reference[case][1], r.stdout)
        say(f"   {case}: {cmp['rows']} rows x {cmp['columns']} columns, {took:.1f} s: "
            + ("bitwise identical" if cmp["identical"] else f"DIFFERENT: {cmp}"))
        assert cmp["identical"], cmp


def pack(fmu_dir, out_dir) -> Path:
    """``rendezvous pack`` of paper-position on the FMUs of fmu_dir (given by absolute path in a copy of the
    SSD, so that the command takes them as they are and never rebuilds them)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    text = SSD.read_text()
    text = re.sub(r'source="resources/([A-Za-z]+\.fmu)"', lambda m: f'source="{Path(fmu_dir) / m.group(1)}"', text)
    ssd = out_dir / "paper-position.ssd"
    ssd.write_text(text)
    exe = Path(sys.executable).with_name("rendezvous")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-c", "from orchestrator.cli import main; main()"]
    ssp = out_dir / "paper-position.ssp"
    r = subprocess.run(cmd + ["pack", str(ssd), "--out", str(ssp)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    with zipfile.ZipFile(ssp) as z:  # the archive carries exactly these FMUs
        for name in z.namelist():
            if name.endswith(".fmu"):
                assert z.read(name) == (Path(fmu_dir) / Path(name).name).read_bytes(), name
    return ssp


@pytest.mark.slow
def test_ecos_runs_the_standalone_ssp_without_python_like_the_default_one_with(hidden, standalone, fmu_dir, work):
    from orchestrator import interop
    from orchestrator.system.ssd import PARAMETER_SET_NAME

    try:
        exe = interop.ecos_executable()
    except interop.ToolUnavailableError as exc:
        pytest.skip(str(exc))
    dirs, files = hidden
    assert not any(hosts.under(os.path.realpath(exe), [d]) for d in dirs) and os.path.realpath(exe) not in files
    sa_dir = standalone[0]
    default_ssp = pack(fmu_dir, work / "ssp-default")
    sa_ssp = pack(sa_dir, work / "ssp-standalone")
    step = 10.0

    out_dir = work / "ecos-outside"
    out_dir.mkdir()
    t = time.perf_counter()
    outside = interop.run_ecos_cli(str(default_ssp), ECOS_STOP, step, ECOS_VARIABLES, workdir=str(out_dir))
    t_out = time.perf_counter() - t

    in_dir = work / "ecos-inside"
    in_dir.mkdir()
    # the command of interop.run_ecos_cli, with the same empty environment
    n = int(round(ECOS_STOP / step))
    cmd = [exe, "simulate", "--path", str(sa_ssp), "--stepSize", repr(step), "--stopTime", repr(float(n * step)),
           "--parameterSet", PARAMETER_SET_NAME, "--noParallel", "--logLevel", "warn"]
    t = time.perf_counter()
    r = hosts.in_namespace(dirs, files, "exec " + " ".join(shlex.quote(c) for c in cmd), env={"PATH": "/usr/bin:/bin"},
                           cwd=str(in_dir))
    t_in = time.perf_counter() - t
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    a = [p for p in out_dir.iterdir() if p.suffix == ".csv"]
    b = [p for p in in_dir.iterdir() if p.suffix == ".csv"]
    assert len(a) == 1 and len(b) == 1, (a, b)
    ta, tb = a[0].read_text(), b[0].read_text()
    rows_a = [ln.split(", ") for ln in ta.splitlines() if ln.strip()]
    rows_b = [ln.split(", ") for ln in tb.splitlines() if ln.strip()]
    header = rows_a[0]
    assert header[:2] == ["iterations", "time"]  # no wall-clock column: the bytes can be compared
    same_values = rows_a[0] == rows_b[0] and [[float(x) for x in r] for r in rows_a[1:]] == \
        [[float(x) for x in r] for r in rows_b[1:]]
    say("", "== Ecos (ecos simulate, C++) on paper-position to %g s at %g s" % (ECOS_STOP, step),
        f"   default SSP outside the namespace: {t_out:.1f} s; standalone SSP inside: {t_in:.1f} s",
        f"   CSV: {len(rows_a) - 1} rows x {len(header)} columns; bytes identical: {ta == tb}; "
        f"values identical: {same_values}")
    assert len(outside.columns["time"]) == n + 1
    assert same_values
    assert ta == tb


@pytest.mark.slow
def test_ecos_shows_why_a_default_fmu_cannot_start_on_a_machine_without_python(hidden, fmu_dir, work):
    """Ecos' program shows FMU log lines only at --logLevel debug, and carries on after a failed instantiation
    (it exits 0 with a CSV of zeros): the binary also writes why fmi2Instantiate failed on stderr, once per
    process, so that the user of any host sees it."""
    from orchestrator import interop
    from orchestrator.system.ssd import PARAMETER_SET_NAME

    try:
        exe = interop.ecos_executable()
    except interop.ToolUnavailableError as exc:
        pytest.skip(str(exc))
    dirs, files = hidden
    default_ssp = pack(fmu_dir, work / "ssp-default-nopy")
    run_dir = work / "ecos-nopy"
    run_dir.mkdir()
    cmd = [exe, "simulate", "--path", str(default_ssp), "--stepSize", "10.0", "--stopTime", "100.0",
           "--parameterSet", PARAMETER_SET_NAME, "--noParallel", "--logLevel", "warn"]
    r = hosts.in_namespace(dirs, files, "exec " + " ".join(shlex.quote(c) for c in cmd), env={"PATH": "/usr/bin:/bin"},
                           cwd=str(run_dir))
    say("", "== Ecos on the default SSP in the namespace (no Python)", f"   exit status {r.returncode}",
        *[f"   {ln}" for ln in r.stderr.strip().splitlines()[:12]])
    assert "rendezvous-fmu: fmi2Instantiate of" in r.stderr, (r.stdout + r.stderr)[-3000:]
    for text in ("no usable Python for this FMU", "rendezvous build --standalone"):
        assert text in r.stderr, text
    # once per process for each FMU's binary (each is a library of its own), however often it is called
    assert 1 <= r.stderr.count("rendezvous-fmu: fmi2Instantiate of") <= 3


@pytest.mark.slow
def test_a_stale_standalone_fmu_is_rebuilt_standalone(standalone, fmu_dir, tmp_path):
    """`run`/`pack` rebuild an FMU older than its sources as the kind it was, not as a default FMU."""
    import shutil

    from fmus.build import ensure_built, is_standalone, platforms_of

    d, _, _ = standalone
    shutil.copy(d / "ThrusterActuator.fmu", tmp_path / "ThrusterActuator.fmu")
    shutil.copy(fmu_dir / "LQRController.fmu", tmp_path / "LQRController.fmu")
    for n in ("ThrusterActuator", "LQRController"):
        os.utime(tmp_path / f"{n}.fmu", (0, 0))  # 1970: older than every source
    logged = []
    ensure_built(["ThrusterActuator", "LQRController"], tmp_path, log=logged.append)
    assert logged == [f"building ThrusterActuator (older than its sources), LQRController (older than its sources) "
                      f"into {tmp_path} as standalone, the default ones with the linux64 binary only "
                      "('rendezvous build' builds every platform's)"]
    assert is_standalone(tmp_path / "ThrusterActuator.fmu") and not is_standalone(tmp_path / "LQRController.fmu")
    # an export's kind keeps every platform; the default FMU, built for a run here, this machine's binary only
    assert platforms_of(tmp_path / "ThrusterActuator.fmu") == ("linux64", "win64")
    assert platforms_of(tmp_path / "LQRController.fmu") == ("linux64",)
    assert (tmp_path / "ThrusterActuator.fmu").read_bytes() == (d / "ThrusterActuator.fmu").read_bytes()


# -- FMI 3.0: fmusim and our FMI 3.0 C host, with and without Python ------------------------------------
CLEAN = {"PATH": "/usr/bin:/bin"}  # no PYTHONPATH, no LD_PRELOAD


@pytest.fixture(scope="module")
def host3(work):
    h = hosts.compile_host(work / "native_host3", src=Path(__file__).with_name("native_host3.c"))
    if h is None:
        pytest.skip("no C compiler for the test host")
    return h


def fmusim_cmd(exe, fmu, out, *options):
    return [str(exe), "--interface-type", "cs", *options, "--stop-time", repr(PLANT_STEPS * PLANT_STEP),
            "--output-interval", repr(PLANT_STEP), "--output-file", str(out), str(fmu)]


def plant3_vrs(fmu):
    """The FMI 3.0 plant's outputs (value references, names) in model-description order (fmusim's columns)."""
    import fmpy

    md = fmpy.read_model_description(str(fmu))
    outs = [v for v in md.modelVariables if v.causality == "output"]
    assert {v.type for v in outs} == {"Float64"}
    return [str(v.valueReference) for v in outs], [v.name for v in outs]


@pytest.fixture(scope="module")
def plant3_reference(fmusim, fmu3_dir, work):  # noqa: F811
    """The default FMI 3.0 plant in fmusim17, Python available: the CSV text."""
    out = work / "plant3-fmusim.csv"
    r = subprocess.run(fmusim_cmd(fmusim, fmu3_dir / "RelativeMotionPlant.fmu", out), capture_output=True, text=True,
                       env=CLEAN, timeout=300, cwd=work)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    text = out.read_text()
    _, names = plant3_vrs(fmu3_dir / "RelativeMotionPlant.fmu")
    assert text.splitlines()[0] == ",".join(f'"{n}"' for n in ["time"] + names)
    assert len(text.splitlines()) == PLANT_STEPS + 2
    return text


def rows_of(fmusim_csv):
    """fmusim's CSV without its header: what native_host3 prints."""
    return "\n".join(fmusim_csv.splitlines()[1:]) + "\n"


def same_bytes(want, got) -> str:
    """"bytes equal", or how many lines differ."""
    a, b = want.splitlines(), got.splitlines()
    if want == got:
        return f"bytes equal ({len(a)} lines)"
    n = sum(x != y for x, y in zip(a, b)) + abs(len(a) - len(b))
    return f"DIFFERENT: {n} of {max(len(a), len(b))} lines differ"


def test_fmi3_c_host_equals_fmusim_on_the_default_fmi3_plant(host3, plant3_reference, fmu3_dir, work):
    fmu = fmu3_dir / "RelativeMotionPlant.fmu"
    d = hosts.extract(fmu, work / "default3-plant")
    vrs, _ = plant3_vrs(fmu)
    want = rows_of(plant3_reference)
    say("", f"== our FMI 3.0 C host vs fmusim17 on the default FMI 3.0 plant ({PLANT_STEPS} steps of {PLANT_STEP:g} s)")
    for opts in ([], ["--event-mode"]):
        t = time.perf_counter()
        r = subprocess.run([str(host3), *opts, str(d), repr(PLANT_STEP), str(PLANT_STEPS), *vrs], capture_output=True,
                           text=True, env=CLEAN, timeout=300)
        took = time.perf_counter() - t
        assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
        say(f"   native_host3 {' '.join(opts) or '(eventModeUsed false)'} ({took:.1f} s): {same_bytes(want, r.stdout)}")
        assert r.stdout == want
    # the independent variable time (the last value reference) reads back as each communication point
    import fmpy

    tvr = next(v.valueReference for v in fmpy.read_model_description(str(fmu)).modelVariables if v.name == "time")
    r = subprocess.run([str(host3), str(d), repr(PLANT_STEP), "3", str(tvr)], capture_output=True, text=True,
                       env=CLEAN, timeout=300)
    assert r.returncode == 0 and r.stdout == "".join(f"{k * 60},{k * 60}\n" for k in range(4)), r.stdout + r.stderr


@pytest.fixture(scope="module")
def standalone3(tmp_path_factory, fmu3_dir):
    """The standalone FMI 3.0 plant, built once."""
    d = tmp_path_factory.mktemp("standalone3")
    t = time.perf_counter()
    fmu = build("RelativeMotionPlant", d, standalone=True, fmi_version=3)
    built = time.perf_counter() - t
    size = fmu.stat().st_size
    say("", f"== standalone FMI 3.0 plant (built in {built:.1f} s): {size} bytes ({size / 2**20:.1f} MiB)")
    with zipfile.ZipFile(fmu) as a, zipfile.ZipFile(fmu3_dir / "RelativeMotionPlant.fmu") as b:
        assert a.read("resources/slavemodule.txt") == b.read("resources/slavemodule.txt")
        assert "resources/python/runtime.txt" in a.namelist() and "resources/python.txt" not in a.namelist()
        assert b' fmiVersion="3.0"' in a.read("modelDescription.xml")
    return fmu


@pytest.mark.slow
def test_standalone_fmi3_plant_runs_without_python_in_fmusim_and_in_our_c_host(  # noqa: F811 (fmusim)
        hidden, standalone3, fmusim, host3, plant3_reference, fmu3_dir, work):
    dirs, files = hidden
    from tests.docfigures import check_size, size_per_fmu

    check_size(standalone3.stat().st_size, size_per_fmu("FMI 3.0 standalone"),
               "docs/export.md, an FMI 3.0 standalone FMU (the plant)")
    for exe in (fmusim, host3):  # the hosts themselves are visible there
        assert not hosts.under(os.path.realpath(exe), dirs) and os.path.realpath(exe) not in files, exe

    # 1. no Python there, and the default FMI 3.0 plant cannot start: both hosts say why
    r = hosts.in_namespace(dirs, files, "command -v python3 || echo none; "
                           f"ls -A {shlex.quote(os.path.realpath(sys.prefix))} | wc -l", env=CLEAN)
    assert r.returncode == 0 and r.stdout.split() == ["none", "0"], r.stdout + r.stderr
    default = fmu3_dir / "RelativeMotionPlant.fmu"
    cmd = fmusim_cmd(fmusim, default, work / "nopy-default3.csv")
    r = hosts.in_namespace(dirs, files, "exec " + " ".join(shlex.quote(c) for c in cmd), env=CLEAN, cwd=str(work))
    say("", "== the default FMI 3.0 plant in fmusim in the namespace (no Python)",
        f"   exit status {r.returncode}; stdout (fmusim's log):",
        *[f"     {ln}" for ln in r.stdout.strip().splitlines()],
        "   stderr:", *[f"     {ln}" for ln in r.stderr.strip().splitlines()])
    assert r.returncode != 0
    assert "no usable Python for this FMU" in r.stdout and "rendezvous build --standalone" in r.stdout
    assert "rendezvous-fmu: fmi3InstantiateCoSimulation of instance1 failed: no usable Python" in r.stderr
    vrs, _ = plant3_vrs(default)
    d = hosts.extract(default, work / "default3-plant")
    cmd = [str(host3), str(d), repr(PLANT_STEP), "1", vrs[0]]
    r = hosts.in_namespace(dirs, files, "exec " + " ".join(shlex.quote(c) for c in cmd), env=CLEAN)
    assert r.returncode == 1 and "instantiate failed" in r.stdout, r.stdout + r.stderr
    assert "no usable Python for this FMU" in r.stderr

    # 2. the standalone FMI 3.0 plant there: the bytes of the default one in fmusim outside
    say("", "== the standalone FMI 3.0 plant inside the namespace vs the default FMI 3.0 plant in fmusim17 outside")
    out = work / "nopy-standalone3.csv"
    cmd = fmusim_cmd(fmusim, standalone3, out)
    t = time.perf_counter()
    r = hosts.in_namespace(dirs, files, "exec " + " ".join(shlex.quote(c) for c in cmd), env=CLEAN, cwd=str(work))
    took = time.perf_counter() - t
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    text = out.read_text()
    say(f"   fmusim17 ({took:.1f} s): {same_bytes(plant3_reference, text)}")
    sa = hosts.extract(standalone3, work / "standalone3-plant")
    cmd = [str(host3), str(sa), repr(PLANT_STEP), str(PLANT_STEPS), *vrs]
    t = time.perf_counter()
    r2 = hosts.in_namespace(dirs, files, "exec " + " ".join(shlex.quote(c) for c in cmd), env=CLEAN)
    took = time.perf_counter() - t
    assert r2.returncode == 0, (r2.stdout + r2.stderr)[-3000:]
    want = rows_of(plant3_reference)
    say(f"   native_host3 ({took:.1f} s), vs fmusim17's rows: {same_bytes(want, r2.stdout)}")
    assert text == plant3_reference
    assert r2.stdout == want


GLIBC_BASELINE = (2, 28)


def _readelf_glibc(path: Path) -> set:
    """The ``GLIBC_x.y`` versions ``path`` needs, read by binutils' ``readelf -V`` (not by our own ELF reader)."""
    out = subprocess.run(["readelf", "-V", "-W", str(path)], capture_output=True, text=True, check=True).stdout
    # only the version-needs section (.gnu.version_r): a library's own definitions are not needs
    needs = out.split(".gnu.version_r", 1)[1] if ".gnu.version_r" in out else ""
    return set(re.findall(r"Name: GLIBC_(2\.[0-9.]+)", needs))


def test_every_elf_file_of_a_standalone_fmu_needs_at_most_glibc_2_28_and_x86_64_v2(standalone, tmp_path):
    """Issue 26, section 4: the binary, the model process, libpython, every extension module and every bundled
    library of every standalone FMU needs at most GLIBC_2.28 (RHEL 8's); the ELF files we compile ourselves
    (the FMU binary, the model process, the portable CPython's libpython and lib-dynload) use no instruction
    above x86-64-v2 (numpy's and scipy's libraries dispatch by CPU at run time; their baseline is runtime.txt's
    ``cpu``)."""
    if not (shutil.which("readelf") and shutil.which("objdump")):
        pytest.skip("binutils' readelf and objdump are needed (Debian: apt-get install binutils)")
    from fmus import cpython
    key = lambda v: tuple(int(x) for x in v.split("."))  # noqa: E731
    worst, checked, over, above = {}, 0, [], []
    for n in FMUS:
        with zipfile.ZipFile(standalone[0] / f"{n}.fmu") as z:
            fields = dict(ln.split("=", 1) for ln in z.read("resources/python/runtime.txt").decode().splitlines())
            assert fields["interpreter"] == "portable", fields
            for info in z.infolist():
                data = z.read(info)
                if data[:4] != b"\x7fELF":
                    continue
                f = tmp_path / n / info.filename
                f.parent.mkdir(parents=True, exist_ok=True)
                f.write_bytes(data)
                checked += 1
                versions = _readelf_glibc(f)
                top = max(versions, key=key, default="0")
                if versions and key(top) > GLIBC_BASELINE:
                    over.append(f"{n}.fmu:{info.filename} needs GLIBC_{top}")
                worst[info.filename] = top
                ours = (info.filename.startswith("binaries/") or "/lib-dynload/" in info.filename
                        or info.filename.endswith("/libpython3.11.so.1.0"))
                if ours and n == next(iter(FMUS)):  # the same bytes in every FMU: disassemble once
                    hits = cpython.above_v2(f)
                    if hits:
                        above.append(f"{info.filename}: {len(hits)} instructions above x86-64-v2, e.g. {hits[:3]}")
    overall = max(worst.values(), key=key)
    say("", f"== ELF files of the standalone FMUs: {checked} checked; the highest GLIBC_ needed: {overall} "
            f"({', '.join(sorted(a for a, v in worst.items() if v == overall))[:300]})")
    assert checked > 5 * 40 and not over, over
    assert not above, above
    assert "resources/python/lib/libpython3.11.so.1.0" in worst


@pytest.mark.slow
def test_standalone_fmus_run_on_debian_11s_glibc_2_31_with_bitwise_results(reference, standalone, work):
    """Issue 26, section 4, run rather than read: Debian 11's glibc 2.31 (and its libstdc++ and libgcc_s), through
    its own dynamic loader, runs the C host (compiled with zig against glibc 2.17) on the standalone FMUs, with
    every number bitwise that of the default FMUs through fmpy on this machine. The negative control: the build
    environment's own interpreter does not start there (it needs this machine's newer glibc)."""
    from fmus import standalone as sa
    from fmus.build import zig_cc

    root, why = hosts.debian11_root(work)
    if root is None:
        pytest.skip(f"Debian 11's glibc is not available here: {why}")
    run11 = hosts.debian11_runner(root)
    host = hosts.compile_host(work / "native_host-glibc2.17", cc=zig_cc("x86_64-linux-gnu.2.17"))
    env = {"PATH": "/usr/bin:/bin", "HOME": str(work), "LC_ALL": "C"}

    # the loader set-up really gives glibc 2.31: the portable CPython says so when run through it
    portable = sa.base("portable")
    r = subprocess.run(run11 + [str(portable.executable), "-S", "-E", "-c",
                                "import os; print(os.confstr('CS_GNU_LIBC_VERSION'))"],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "glibc 2.31", (r.stdout, r.stderr)
    # the negative control: the build environment's interpreter cannot start on it
    build_env = sa.base("build-env")
    r = subprocess.run(run11 + [str(build_env.executable), "-S", "-E", "-c", "pass"], capture_output=True,
                       text=True, env={**env, "LD_LIBRARY_PATH": str(build_env.libpython.parent)}, timeout=60)
    say("", "== Debian 11's glibc 2.31", f"   the build environment's interpreter there: exit status {r.returncode}: "
        + (r.stderr.strip().splitlines() or [""])[-1][:200])
    assert r.returncode != 0 and "GLIBC_2.3" in r.stderr, r.stderr

    for case in CASES:
        t = time.perf_counter()
        r = hosts.run_c(host, standalone[1][case], prefix=run11, env=env)
        took = time.perf_counter() - t
        assert r.returncode == 0, r.stderr[-3000:]
        cmp = hosts.compare(reference[case][1], r.stdout)
        say(f"   standalone {case} in the C host on glibc 2.31: {cmp['rows']} rows x {cmp['columns']} columns, "
            f"{took:.1f} s: " + ("bitwise identical" if cmp["identical"] else f"DIFFERENT: {cmp}"))
        assert cmp["identical"], cmp
