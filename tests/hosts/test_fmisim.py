"""This project's FMUs in fmi-sim, the Rust FMI importer of rust-fmi (crates.io ``fmi-sim`` 0.7.0).

fmi-sim is a Rust program; building it takes minutes (``cargo``, and Debian's ``libclang-14-dev`` for its
bindings), so the test does not build it: it uses ``$FMI_SIM``, an ``fmi-sim`` on ``PATH``, or the one in the
user's cache folder, and skips with the command that installs it there::

    apt-get install libclang-14-dev
    LIBCLANG_PATH=/usr/lib/llvm-14/lib cargo install fmi-sim --version 0.7.0 --locked \\
        --root ~/.cache/rendezvous-fmu/fmi-sim-0.7.0

Every run has nothing set in its environment (``env -i PATH=/usr/bin:/bin``). fmi-sim prints the shortest
text that reads back to the same double, so its CSV can be compared as text.

* The FMI 2.0 plant and SDRE controller give fmpy's numbers bit for bit.
* Their FMI 3.0 twins give the FMI 2.0 CSV byte for byte. (fmi-sim 0.7.0's model-description parser,
  fmi-schema 0.8.0, refuses a ``unit`` attribute on a Float64 variable: "unknown field "unit" in element
  "FmiFloat64"". The FMI 3.0 FMUs give each variable its unit through a type of that unit,
  ``declaredType``, which it reads.)
"""

import csv
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

ENV = {"PATH": "/usr/bin:/bin"}
CACHE = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rendezvous-fmu" / "fmi-sim-0.7.0"
#: FMU -> (output interval [s], stop time [s], start values)
CASES = {"RelativeMotionPlant": (10.0, 600.0, {}),
         "SDREController": (1.0, 10.0, {"r[1]": 100.0, "v[2]": -1.0, "q[1]": 0.1, "q[4]": 0.99498743710662,
                                        "w[1]": 0.01})}


@pytest.fixture(scope="module")
def fmisim():
    for exe in (os.environ.get("FMI_SIM"), shutil.which("fmi-sim"), str(CACHE / "bin" / "fmi-sim")):
        if exe and os.access(exe, os.X_OK):
            return exe
    pytest.skip(f"no fmi-sim: LIBCLANG_PATH=/usr/lib/llvm-14/lib cargo install fmi-sim --version 0.7.0 --locked "
                f"--root {CACHE} (Debian: apt-get install libclang-14-dev), or set FMI_SIM")


def run(exe, fmu, out, interval, stop, starts):
    cmd = [exe, "--model", str(fmu), "-o", str(out), "co-simulation", "--output-interval", repr(interval),
           "-f", repr(stop)]
    for k, v in starts.items():
        cmd += ["--init-values", f"{k}={v!r}"]
    r = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (" ".join(cmd), (r.stdout + r.stderr)[-3000:])
    return Path(out).read_text()


@pytest.mark.parametrize("name", list(CASES))
def test_fmisim_gives_fmpys_numbers_and_the_fmi3_fmu_the_fmi2_csv(fmisim, fmu_dir, fmu3_dir, tmp_path, name):
    interval, stop, starts = CASES[name]
    text2 = run(fmisim, fmu_dir / f"{name}.fmu", tmp_path / "fmi2.csv", interval, stop, starts)
    text3 = run(fmisim, fmu3_dir / f"{name}.fmu", tmp_path / "fmi3.csv", interval, stop, starts)
    rows = list(csv.reader(text2.splitlines()))
    ref = simulate_fmu(str(fmu_dir / f"{name}.fmu"), stop_time=stop, output_interval=interval, start_values=starts)
    assert rows[0] == list(ref.dtype.names) and len(rows) - 1 == len(ref) == int(stop / interval) + 1
    bad = []
    for j, n in enumerate(ref.dtype.names):
        col = [r[j] for r in rows[1:]]
        got = np.array([c == "true" for c in col]) if ref[n].dtype == bool else np.array([float(c) for c in col])
        if not np.array_equal(got, ref[n]):
            bad.append(n)
    active = [n for n in ref.dtype.names[1:] if ref[n].dtype != bool and np.any(ref[n] != 0)]
    print(f"\n{name}: fmi-sim FMI 2.0 vs fmpy: {len(ref)} rows x {len(ref.dtype.names)} columns, "
          f"columns not bitwise equal: {bad or 'none'}; FMI 3.0 CSV == FMI 2.0 CSV: {text3 == text2}")
    assert not bad and active  # the FMU gave something (an FMU of zeros would also agree)
    assert text3 == text2
