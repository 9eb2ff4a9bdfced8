"""The FMI 3.0 FMUs in fmusim (Reference-FMUs v0.0.39, C; its FMI 3.0 co-simulation interface), against the
FMI 2.0 FMUs in the same program.

Every run is in a clean environment (``env -i PATH=/usr/bin:/bin``: no PYTHONPATH, no LD_PRELOAD; the
binary finds the build's Python by itself). fmusim is built and cached as in ``test_fmusim.py``;
``fmusim17`` prints ``%.17g`` (round-trips a double), the stock ``fmusim`` ``%.16g``.

* The FMI 3.0 plant's CSV is byte for byte the FMI 2.0 plant's (fmusim17), also with
  ``--event-mode-used``, ``--early-return-allowed`` and both. The stock program's ``%.16g`` CSVs of the
  two are equal too, but do not round-trip: the test counts the cells whose ``%.16g`` text reads back
  to another double than the FMU gave.
* The FMI 3.0 SDREController fed the plant's trajectory (``--input-file``: the FMI 2.0 plant's fmusim17 CSV,
  exact doubles, with rows every 60 s; the controller runs at 20 s, so fmusim also interpolates between
  rows) gives byte for byte the FMI 2.0 controller's CSV; its commands are nonzero. With
  ``--event-mode-used`` fmusim feeds other inputs (at a row's time, interpolated from the row before: an
  ulp off here and there), so the CSV differs; it is byte for byte the FMI 2.0 controller's CSV under
  exactly those inputs (computed here as fmusim computes them).
* An FMI 3.0 FMU whose modelDescription.xml carries another instantiationToken than its binary's is
  refused: fmusim exits non-zero, and the message names both tokens (fmusim's log on stdout, the
  binary's own line on stderr).
* The FMI 3.0 plant run to half time with its FMU state saved (``--final-fmu-state-file``), then resumed
  in another process from that file (``--initial-fmu-state-file``), gives the uninterrupted run's rows.

Run with ``-s`` to see each comparison's result.
"""

import re
import subprocess
import sys
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.hosts.test_fmusim import fmusim  # noqa: F401  (the cached fmusim17; a fixture)

ENV = {"PATH": "/usr/bin:/bin"}
PLANT_STOP, PLANT_INTERVAL = 1200.0, 60.0
CONTROLLER_INTERVAL = 20.0
#: The SDREController's inputs that the plant gives (the others, h_w, keep their start values).
FED = ("r", "v", "q", "w", "r_T", "omega_T", "omegadot_T")
PLANT_OPTIONS = {"default": [], "--event-mode-used": ["--event-mode-used"],
                 "--early-return-allowed": ["--early-return-allowed"],
                 "--event-mode-used --early-return-allowed": ["--event-mode-used", "--early-return-allowed"]}


def say(*lines):
    for ln in lines:
        print(ln)
    sys.stdout.flush()


def run(exe, fmu, out, stop, interval, *options, cwd):
    """fmusim (``exe``) on ``fmu`` in co-simulation, the CSV to ``out``: ``(CSV text, seconds)``."""
    t = time.perf_counter()
    r = subprocess.run([str(exe), "--interface-type", "cs", *options, "--stop-time", repr(stop),
                        "--output-interval", repr(interval), "--output-file", str(out), str(fmu)],
                       capture_output=True, text=True, env=ENV, timeout=300, cwd=cwd)
    took = time.perf_counter() - t
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    return Path(out).read_text(), took


def differing_lines(a, b) -> int:
    la, lb = a.splitlines(), b.splitlines()
    return sum(x != y for x, y in zip(la, lb)) + abs(len(la) - len(lb))


def result(a, b) -> str:
    n = differing_lines(a, b)
    return f"bytes equal ({len(a)} bytes, {len(a.splitlines())} lines)" if a == b else \
        f"DIFFERENT: {n} of {max(len(a.splitlines()), len(b.splitlines()))} lines differ"


def cells(text):
    lines = text.splitlines()
    return [c.strip('"') for c in lines[0].split(",")], [ln.split(",") for ln in lines[1:] if ln]


@pytest.fixture(scope="module")
def plant2(fmusim, fmu_dir, tmp_path_factory):  # noqa: F811
    """The FMI 2.0 plant in fmusim17 and in the stock fmusim: {"17": text, "16": text}."""
    d = tmp_path_factory.mktemp("fmusim3-plant2")
    fmu = fmu_dir / "RelativeMotionPlant.fmu"
    exes = {"17": fmusim, "16": fmusim.with_name("fmusim")}
    with ThreadPoolExecutor(2) as pool:
        jobs = {k: pool.submit(run, exe, fmu, d / f"plant2-{k}.csv", PLANT_STOP, PLANT_INTERVAL, cwd=d)
                for k, exe in exes.items()}
        return {k: j.result()[0] for k, j in jobs.items()}


def test_fmi3_plant_in_fmusim_is_byte_for_byte_the_fmi2_plant(fmusim, fmu3_dir, plant2, tmp_path):  # noqa: F811
    fmu = fmu3_dir / "RelativeMotionPlant.fmu"
    ref = plant2["17"]
    header, rows = cells(ref)
    assert header[0] == "time" and len(rows) == int(PLANT_STOP / PLANT_INTERVAL) + 1
    assert "time" not in header[1:]  # fmusim records outputs only: the FMI 3.0 independent variable is no column
    with ThreadPoolExecutor(2) as pool:
        jobs = {name: pool.submit(run, fmusim, fmu, tmp_path / f"plant3-{i}.csv", PLANT_STOP, PLANT_INTERVAL, *opts,
                                  cwd=tmp_path)
                for i, (name, opts) in enumerate(PLANT_OPTIONS.items())}
        stock = pool.submit(run, fmusim.with_name("fmusim"), fmu, tmp_path / "plant3-16.csv", PLANT_STOP,
                            PLANT_INTERVAL, cwd=tmp_path)
        got = {name: j.result() for name, j in jobs.items()}
        stock_text, stock_took = stock.result()
    say("", f"== fmusim: the FMI 3.0 plant vs the FMI 2.0 plant, 0..{PLANT_STOP:g} s every {PLANT_INTERVAL:g} s "
            f"({len(rows)} rows x {len(header)} columns)")
    for name, (text, took) in got.items():
        say(f"   fmusim17 {name} ({took:.1f} s): {result(ref, text)}")
    say(f"   stock fmusim (%.16g) ({stock_took:.1f} s): {result(plant2['16'], stock_text)}")

    # what %.16g loses: cells whose text reads back to another double than the %.17g one (the FMU's value)
    _, rows16 = cells(plant2["16"])
    lost = [(i, j) for i, (a, b) in enumerate(zip(rows16, rows)) for j, (x, y) in enumerate(zip(a, b))
            if float(x) != float(y)]
    lost_lines = len({i for i, _ in lost})
    n_cells = len(rows) * len(header)
    example = ""
    if lost:
        i, j = lost[0]
        example = f"; e.g. t = {rows[i][0]} {header[j]}: %.16g {rows16[i][j]} vs %.17g {rows[i][j]}"
    say(f"   stock fmusim %.16g vs fmusim17 %.17g (FMI 2.0 plant): {len(lost)} of {n_cells} cells, on "
        f"{lost_lines} of {len(rows)} rows, do not round-trip{example}")

    for name, (text, _) in got.items():
        assert text == ref, (name, result(ref, text))
    assert stock_text == plant2["16"], result(plant2["16"], stock_text)
    assert len(plant2["16"].splitlines()) == len(ref.splitlines())
    assert lost  # %.16g is not enough: the comparison needs fmusim17
    # and the trajectory moves (no column of zeros compared with zeros)
    r1 = header.index("r[1]")
    assert len({row[r1] for row in rows}) == len(rows)


def controller_input(plant_csv, path) -> list:
    """fmusim's input file for the SDREController from the plant's CSV: the columns of FED, as they are."""
    header, rows = cells(plant_csv)
    keep = [j for j, name in enumerate(header) if j and re.sub(r"\[\d+\]$", "", name) in FED]
    names = [header[j] for j in keep]
    lines = [",".join(["time"] + names)] + [",".join([r[0]] + [r[j] for j in keep]) for r in rows]
    Path(path).write_text("\n".join(lines) + "\n")
    return names


def event_mode_inputs(input_csv, times, path):
    """The input file that gives, at each of ``times`` exactly, the values fmusim feeds an FMI 3.0 FMU
    instantiated with ``--event-mode-used`` from ``input_csv`` (continuous inputs only, no input events).

    There, fmusim sets the inputs before each step with ``afterEvent`` false (FMIStaticInput.c,
    FMIApplyInput): at a point that is a row's time it interpolates from the row before,
    ``x0 + (t - t0) * (x1 - x0) / (t1 - t0)``, which can miss the row's value by an ulp; without event
    mode (and in FMI 2.0) it takes the row itself. The same arithmetic here, in doubles."""
    lines = Path(input_csv).read_text().splitlines()
    rows = [[float(x) for x in ln.split(",")] for ln in lines[1:] if ln]
    t_rows = [r[0] for r in rows]
    out = [lines[0]]
    for t in times:
        row = 0
        while row < len(rows) - 1 and not t_rows[row + 1] >= t:
            row += 1
        if row >= len(rows) - 1:
            values = rows[row][1:]
        else:
            t0, t1 = t_rows[row], t_rows[row + 1]
            values = [x0 + (t - t0) * (x1 - x0) / (t1 - t0) for x0, x1 in zip(rows[row][1:], rows[row + 1][1:])]
        out.append(",".join("%.17g" % x for x in [t] + values))
    Path(path).write_text("\n".join(out) + "\n")


def test_fmi3_controller_fed_the_plant_trajectory_is_byte_for_byte_the_fmi2_controller(fmusim, fmu_dir,  # noqa: F811
                                                                                         fmu3_dir, plant2, tmp_path):
    from fmpy import read_model_description

    inputs = tmp_path / "plant-trajectory.csv"
    names = controller_input(plant2["17"], inputs)
    md = read_model_description(str(fmu3_dir / "SDREController.fmu"))
    declared = {v.name for v in md.modelVariables if v.causality == "input"}
    assert set(names) <= declared and len(names) == 16, (names, declared)
    n = int(PLANT_STOP / CONTROLLER_INTERVAL)
    as_fed = tmp_path / "event-mode-inputs.csv"
    event_mode_inputs(inputs, [k * CONTROLLER_INTERVAL for k in range(n + 1)], as_fed)
    with ThreadPoolExecutor(2) as pool:
        jobs = {}
        for tag, d, file, opts in (("FMI 2.0", fmu_dir, inputs, []), ("FMI 3.0", fmu3_dir, inputs, []),
                                   ("FMI 3.0 event mode", fmu3_dir, inputs, ["--event-mode-used"]),
                                   ("FMI 2.0 as fed", fmu_dir, as_fed, [])):
            out = tmp_path / f"controller-{len(jobs)}.csv"
            jobs[tag] = pool.submit(run, fmusim, d / "SDREController.fmu", out, PLANT_STOP, CONTROLLER_INTERVAL,
                                    "--input-file", str(file), *opts, cwd=tmp_path)
        got = {tag: j.result() for tag, j in jobs.items()}
    ref = got["FMI 2.0"][0]
    header, rows = cells(ref)
    fed_rows = Path(as_fed).read_text().splitlines()[1:]
    exact_rows = {ln.split(",")[0]: ln for ln in Path(inputs).read_text().splitlines()[1:]}
    off = sum(1 for ln in fed_rows if ln.split(",")[0] in exact_rows and
              [float(x) for x in ln.split(",")] != [float(x) for x in exact_rows[ln.split(",")[0]].split(",")])
    say("", f"== fmusim: SDREController fed the plant's trajectory ({len(names)} inputs, rows every "
            f"{PLANT_INTERVAL:g} s), 0..{PLANT_STOP:g} s every {CONTROLLER_INTERVAL:g} s "
            f"({len(rows)} rows x {len(header)} columns)",
        f"   FMI 2.0 ({got['FMI 2.0'][1]:.1f} s) vs FMI 3.0 ({got['FMI 3.0'][1]:.1f} s): "
        f"{result(ref, got['FMI 3.0'][0])}",
        f"   FMI 2.0 vs FMI 3.0 --event-mode-used ({got['FMI 3.0 event mode'][1]:.1f} s): "
        f"{result(ref, got['FMI 3.0 event mode'][0])} (fmusim feeds other inputs in event mode: at {off} of "
        f"{len(exact_rows)} input rows' times, values interpolated from the row before, not the row's)",
        f"   FMI 2.0 fed those inputs ({got['FMI 2.0 as fed'][1]:.1f} s) vs FMI 3.0 --event-mode-used: "
        f"{result(got['FMI 2.0 as fed'][0], got['FMI 3.0 event mode'][0])}")
    assert got["FMI 3.0"][0] == ref, result(ref, got["FMI 3.0"][0])
    assert got["FMI 3.0 event mode"][0] == got["FMI 2.0 as fed"][0], \
        result(got["FMI 2.0 as fed"][0], got["FMI 3.0 event mode"][0])
    # the commands are not trivial: every force and torque is nonzero at every point, and they change
    assert len(rows) == n + 1
    for col in ("F[1]", "F[2]", "F[3]", "tau[1]", "tau[2]", "tau[3]"):
        j = header.index(col)
        values = [float(r[j]) for r in rows]
        assert all(v != 0.0 for v in values) and len(set(values)) > len(rows) // 2, (col, values)
    ok = header.index("riccati_ok")
    assert {r[ok] for r in rows} == {"1"}
    say(f"   F[1] from {rows[0][header.index('F[1]')]} N to {rows[-1][header.index('F[1]')]} N; "
        f"tau[1] from {rows[0][header.index('tau[1]')]} to {rows[-1][header.index('tau[1]')]} N.m; "
        f"riccati_ok 1 throughout")


def test_fmi3_stale_instantiation_token_is_refused_naming_both_tokens(fmusim, fmu3_dir, tmp_path):  # noqa: F811
    stale_token = "{11111111-2222-5333-8444-555555555555}"
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(fmu3_dir / "ThrusterActuator.fmu") as z:
        z.extractall(unzipped)
        names = z.namelist()
    md = unzipped / "modelDescription.xml"
    text = md.read_text()
    token = re.search(r' instantiationToken="([^"]+)"', text).group(1)
    assert (unzipped / "resources" / "guid.txt").read_text().strip() == token
    md.write_text(text.replace(f'instantiationToken="{token}"', f'instantiationToken="{stale_token}"'))
    stale = tmp_path / "Stale.fmu"
    with zipfile.ZipFile(stale, "w", zipfile.ZIP_DEFLATED) as z:  # fmusim takes archives only
        for name in names:
            z.write(unzipped / name, name)
    log = tmp_path / "fmusim.log"
    runs = {}
    for tag, extra in (("log on stdout", []), ("--log-file", ["--log-file", str(log)])):
        runs[tag] = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "1", *extra,
                                    "--output-file", str(tmp_path / "out.csv"), str(stale)],
                                   capture_output=True, text=True, env=ENV, timeout=300, cwd=tmp_path)
    message = f"the instantiationToken given, {stale_token}, is not this FMU's instantiationToken, {token}"
    say("", "== fmusim on an FMI 3.0 FMU with a stale instantiationToken")
    for tag, r in runs.items():
        say(f"   {tag}: exit status {r.returncode}; stdout: {r.stdout.strip()!r}", f"     stderr: {r.stderr.strip()!r}")
    say(f"   log file: {log.read_text().strip()!r}")
    for tag, r in runs.items():
        assert r.returncode != 0, tag
        # the binary's own line on stderr (once per process), whatever the host does with the log
        line = f"rendezvous-fmu: fmi3InstantiateCoSimulation of instance1 failed: {message}"
        assert line in r.stderr, (tag, r.stderr)
    assert message in runs["log on stdout"].stdout  # fmusim's logMessage callback
    assert message in log.read_text() and message not in runs["--log-file"].stdout
    assert "extract the FMU again" in runs["log on stdout"].stdout


def test_fmi3_plant_resumed_from_its_serialized_state_in_fmusim_continues_byte_for_byte(fmusim, fmu3_dir,  # noqa: F811
                                                                                        plant2, tmp_path):
    """fmusim's ``--final-fmu-state-file`` (fmi3GetFMUState + fmi3SerializeFMUState) at half time, then a second
    process from ``--initial-fmu-state-file`` (fmi3DeserializeFMUState + fmi3SetFMUState, no initialization):
    the second half's rows are the uninterrupted run's."""
    fmu = fmu3_dir / "RelativeMotionPlant.fmu"
    half = PLANT_STOP / 2
    state = tmp_path / "plant3.state"
    first, t1 = run(fmusim, fmu, tmp_path / "first.csv", half, PLANT_INTERVAL, "--final-fmu-state-file", str(state),
                    cwd=tmp_path)
    second, t2 = run(fmusim, fmu, tmp_path / "second.csv", PLANT_STOP, PLANT_INTERVAL, "--start-time", repr(half),
                     "--initial-fmu-state-file", str(state), cwd=tmp_path)
    ref = plant2["17"].splitlines()
    k = int(half / PLANT_INTERVAL)
    want = "\n".join([ref[0]] + ref[1 + k:]) + "\n"
    say("", f"== fmusim: the FMI 3.0 plant to {half:g} s, its state serialized ({state.stat().st_size} bytes), then "
            f"resumed in another process to {PLANT_STOP:g} s ({t1:.1f} s + {t2:.1f} s)",
        f"   first half vs the uninterrupted FMI 2.0 run: {result(chr(10).join(ref[:k + 2]) + chr(10), first)}",
        f"   resumed half vs the uninterrupted FMI 2.0 run: {result(want, second)}")
    assert first == "\n".join(ref[:k + 2]) + "\n"
    assert second == want


def _libpython() -> str:
    """The shared libpython of the Python that runs the tests, or "" when it has none."""
    import sysconfig

    lib = Path(sysconfig.get_config_var("LIBDIR") or "", sysconfig.get_config_var("LDLIBRARY") or "")
    return str(lib) if lib.suffix == ".so" and lib.is_file() else ""


@pytest.mark.parametrize("version", [2, 3])
def test_a_preloaded_libpython_is_started_with_its_home_and_paths(fmusim, fmu_dir, fmu3_dir, plant2, tmp_path,  # noqa: F811
                                                                version):
    """``LD_PRELOAD`` of a libpython (a user's old recipe for pythonfmu's binary), without PYTHONPATH: the library
    is in the process but nobody started it; the binary finds an interpreter as in any other host (its probe gives
    the home and the search path) and the run is the one without the preload, byte for byte. (pythonfmu3's binary
    crashed the host here; ours, before, started it bare: "No module named 'math'".)"""
    lib = _libpython()
    if not lib:
        pytest.skip("the tests' Python has no shared libpython")
    fmu = (fmu_dir if version == 2 else fmu3_dir) / "RelativeMotionPlant.fmu"
    out = tmp_path / "preload.csv"
    r = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", repr(PLANT_STOP), "--output-interval",
                        repr(PLANT_INTERVAL), "--output-file", str(out), str(fmu)], capture_output=True, text=True,
                       env=dict(ENV, LD_PRELOAD=lib), timeout=300, cwd=tmp_path)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    say("", f"== fmusim17, LD_PRELOAD={lib}, FMI {version}.0 plant: {result(plant2['17'], out.read_text())}")
    assert out.read_text() == plant2["17"]


def _other_libpython() -> str:
    """A shared libpython of another CPython than the tests' (a pyenv build of another minor version), or ""."""
    import glob
    import sys

    for lib in sorted(glob.glob(str(Path.home() / ".pyenv/versions/3.*/lib/libpython3.*.so.1.0"))):
        if f"libpython{sys.version_info.major}.{sys.version_info.minor}." not in lib:
            return lib
    return ""


@pytest.mark.parametrize("isolate", ["", "0"])
def test_a_preloaded_other_libpython_sends_the_model_to_a_process_of_its_own(fmusim, fmu_dir, plant2, tmp_path,  # noqa: F811
                                                                             isolate):
    """``LD_PRELOAD`` of *another* CPython's libpython (3.12 in a host whose FMU finds 3.11): two runtimes cannot
    share a process, so the first instantiation runs the model out of process, and the run is the one without the
    preload, byte for byte; with ``RENDEZVOUS_FMU_ISOLATE=0`` the instantiation fails and says why."""
    lib = _other_libpython()
    if not lib:
        pytest.skip("no shared libpython of another CPython version on this machine (pyenv)")
    out = tmp_path / "preload-other.csv"
    env = dict(ENV, LD_PRELOAD=lib, **({"RENDEZVOUS_FMU_ISOLATE": isolate} if isolate else {}))
    r = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", repr(PLANT_STOP), "--output-interval",
                        repr(PLANT_INTERVAL), "--output-file", str(out),
                        str(fmu_dir / "RelativeMotionPlant.fmu")], capture_output=True, text=True, env=env,
                       timeout=300, cwd=tmp_path)
    text = r.stdout + r.stderr
    assert f"this process already has {lib} loaded" in text or f"already has {Path(lib).resolve()} loaded" in text, text[-3000:]
    assert "two Python runtimes cannot share one process" in text
    if isolate == "0":
        assert r.returncode != 0 and "RENDEZVOUS_FMU_ISOLATE=0 forbids a model process" in text, text[-3000:]
        return
    assert r.returncode == 0, text[-3000:]
    assert "the model runs in a process of its own instead" in text
    say("", f"== fmusim17, LD_PRELOAD={lib} (another CPython), FMI 2.0 plant, out of process: "
            f"{result(plant2['17'], out.read_text())}")
    assert out.read_text() == plant2["17"]

