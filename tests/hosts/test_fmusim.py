"""This project's FMUs in fmusim, the Modelica Association's reference importer (Reference-FMUs v0.0.39, C).

fmusim is built from ``../shared/tools/fmusim`` (its ``build.sh``: Debian's libxml2, zlib, minizip and
SUNDIALS, installed with apt-get when missing) once per machine into the user's cache folder
(``$XDG_CACHE_HOME`` or ``~/.cache``, ``rendezvous-fmu/fmusim-0.0.39/``); the test skips with the reason
where it cannot be built. ``fmusim17`` is the same program printing ``%.17g`` (round-trips a double; the
stock one prints ``%.16g``).

* The plant alone, with nothing set in the environment (``env -i PATH=/usr/bin:/bin``: the binary finds
  the build's Python by itself), gives exactly fmpy's numbers at every output point.
* fmusim with a model description that is not the binary's (a stale GUID) fails cleanly: the FMU says why.
"""

import csv
import fcntl
import io
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TOOL = ROOT.parent / "shared" / "tools" / "fmusim"


@pytest.fixture(scope="module")
def fmusim():
    build = TOOL / "build.sh"
    if not build.is_file():
        pytest.skip(f"no fmusim sources at {TOOL}")
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rendezvous-fmu" / "fmusim-0.0.39"
    exe = cache / "fmusim17"
    cache.parent.mkdir(parents=True, exist_ok=True)
    with open(cache.parent / ".fmusim-0.0.39.lock", "w") as lock:  # one build at a time (parallel test processes)
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not os.access(exe, os.X_OK):
            r = subprocess.run(["bash", str(build), str(cache)], capture_output=True, text=True, timeout=1200)
            if r.returncode != 0 or not os.access(exe, os.X_OK):
                pytest.skip(f"fmusim could not be built ({build}): {(r.stdout + r.stderr).strip()[-500:]}")
    return exe


def read_csv(text):
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], [[float(x) for x in r] for r in rows[1:] if r]


def test_plant_in_fmusim_equals_fmpy(fmusim, fmu_dir, tmp_path):
    import fmpy

    fmu = fmu_dir / "RelativeMotionPlant.fmu"
    out = tmp_path / "fmusim.csv"
    r = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "600", "--output-interval", "60",
                        "--output-file", str(out), str(fmu)], capture_output=True, text=True,
                       env={"PATH": "/usr/bin:/bin"}, timeout=300, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    header, rows = read_csv(out.read_text())
    ref = fmpy.simulate_fmu(str(fmu), stop_time=600.0, output_interval=60.0, output=header[1:])
    assert len(rows) == len(ref) == 11
    for row, want in zip(rows, ref):
        assert row == [float(x) for x in want], (row, want)


def test_fmusim_with_a_stale_model_description_is_refused_with_the_reason(fmusim, fmu_dir, tmp_path):
    stale = tmp_path / "Stale.fmu"
    with zipfile.ZipFile(fmu_dir / "ThrusterActuator.fmu") as src, zipfile.ZipFile(stale, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                guid = text.split(' guid="', 1)[1].split('"', 1)[0]
                data = text.replace(guid, "{11111111-2222-5333-8444-555555555555}").encode()
            dst.writestr(info, data)
    r = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "1", "--output-file",
                        str(tmp_path / "out.csv"), str(stale)], capture_output=True, text=True,
                       env={"PATH": "/usr/bin:/bin"}, timeout=300, cwd=tmp_path)
    text = r.stdout + r.stderr
    assert r.returncode != 0, text
    assert "the GUID given, {11111111-2222-5333-8444-555555555555}, is not this FMU's GUID, " + guid in text, text


def test_fmusim_runs_the_plant_out_of_process_with_the_same_bytes(fmusim, fmu_dir, tmp_path):
    """RENDEZVOUS_FMU_ISOLATE=1: fmusim's calls go to a model process; its CSV is byte for byte the in-process one.
    The same FMU without its model process's program fails, naming it: the isolated path is the one taken."""
    import zipfile

    fmu = fmu_dir / "RelativeMotionPlant.fmu"
    texts = {}
    for mode, env in (("in", {}), ("out", {"RENDEZVOUS_FMU_ISOLATE": "1"})):
        out = tmp_path / f"{mode}.csv"
        r = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "600", "--output-interval", "60",
                            "--output-file", str(out), str(fmu)], capture_output=True, text=True,
                           env={"PATH": "/usr/bin:/bin", **env}, timeout=300, cwd=tmp_path)
        assert r.returncode == 0, r.stdout + r.stderr
        texts[mode] = out.read_bytes()
    assert texts["in"] == texts["out"]
    crippled = tmp_path / "RelativeMotionPlant.fmu"
    with zipfile.ZipFile(fmu) as a, zipfile.ZipFile(crippled, "w") as b:
        for info in a.infolist():
            if not info.filename.endswith("/rendezvous-model-process"):
                b.writestr(info, a.read(info))
    r = subprocess.run([str(fmusim), "--interface-type", "cs", "--stop-time", "60", "--output-file",
                        str(tmp_path / "x.csv"), str(crippled)], capture_output=True, text=True,
                       env={"PATH": "/usr/bin:/bin", "RENDEZVOUS_FMU_ISOLATE": "1"}, timeout=300, cwd=tmp_path)
    assert r.returncode != 0 and "rendezvous-model-process is missing" in r.stdout + r.stderr, r.stdout + r.stderr
