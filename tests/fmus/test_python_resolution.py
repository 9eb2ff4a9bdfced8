"""How the FMU binary finds a Python in a host that is not Python (fmus/native/fmi2_python.c).

A C program (``native_host.c``, no Python) loads the plant FMU with ``dlopen``.
The interpreter is found in this order: ``RENDEZVOUS_FMU_PYTHON``, the FMU's
own runtime (standalone builds), the interpreter recorded at build time in
``resources/python.txt``, the ``python3`` on ``PATH``; each candidate is run
on ``resources/probe_python.py`` first. The tests hide the recorded interpreter
(the situation of an FMU handed to another machine) and check every step of
the order, and every refusal's message, against a real run.
"""

import os
import re
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus.build import HINTS, PROBE, fmu_contents
from models.plant import PlantParams
from models.plant import RelativeMotionPlant as Plant

from . import hosts

ROOT = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)  # the test run's virtual environment: it has numpy and scipy


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    out = hosts.compile_host(tmp_path_factory.mktemp("host") / "native_host")
    if out is None:
        pytest.skip("no C compiler for the test host")
    return out


@pytest.fixture
def plant(fmu_dir, tmp_path):
    """The plant FMU extracted, with its recorded interpreter gone (as on another machine)."""
    d = tmp_path / "plant"
    zipfile.ZipFile(fmu_dir / "RelativeMotionPlant.fmu").extractall(d)
    hints = d / HINTS
    hints.write_text(re.sub(r"(?m)^python=.*$", "python=/gone/venv/bin/python", hints.read_text()))
    return d


def run(host, plant, env, steps=3):
    """Run the plant in the C host for ``steps`` 60 s steps; return (exit status, stdout, stderr)."""
    from fmpy import read_model_description

    base = {"PATH": "/usr/bin:/bin"}
    base.update(env)
    md = read_model_description(str(plant))
    vrs = [str(v.valueReference) for name in ("r[1]", "r[2]", "r[3]") for v in md.modelVariables if v.name == name]
    r = subprocess.run([str(host), str(plant / "binaries" / "linux64" / "RelativeMotionPlant.so"),
                        (plant / "resources").as_uri(), "60", str(steps)] + vrs,
                       capture_output=True, text=True, env=base, timeout=300)
    return r.returncode, r.stdout, r.stderr


def expected(steps=3):
    ref = Plant(PlantParams())
    for k in range(steps):
        ref.do_step(k * 60.0, 60.0)
    return list(ref.x_trans[0:3])


def last_row(stdout):
    return [float(x) for x in stdout.strip().splitlines()[-1].split()]


def a_python_without_numpy():
    """An interpreter of this machine that cannot import numpy, or None."""
    for p in ("/usr/bin/python3", sys.base_prefix + "/bin/python3"):
        if os.path.exists(p) and subprocess.run([p, "-c", "import numpy"], capture_output=True).returncode:
            return p
    return None


def wrapper(tmp_path, target):
    """A folder with a ``python3`` that runs ``target`` (a script: a symlink would leave the venv)."""
    d = tmp_path / "bin"
    d.mkdir()
    (d / "python3").write_text(f'#!/bin/sh\nexec {target} "$@"\n')
    (d / "python3").chmod(0o755)
    return d


def test_the_variable_may_name_a_virtual_environment_folder(host, plant):
    rc, out, err = run(host, plant, {"RENDEZVOUS_FMU_PYTHON": str(VENV)})
    assert rc == 0, out + err
    assert last_row(out) == expected()


def test_the_variable_may_name_an_executable(host, plant):
    rc, out, err = run(host, plant, {"RENDEZVOUS_FMU_PYTHON": str(VENV / "bin" / "python")})
    assert rc == 0, out + err
    assert last_row(out) == expected()


def test_the_recorded_interpreter_is_used_when_it_still_exists(host, fmu_dir, tmp_path):
    d = tmp_path / "plant"
    zipfile.ZipFile(fmu_dir / "RelativeMotionPlant.fmu").extractall(d)
    assert f"python={sys.executable}" in (d / HINTS).read_text()
    rc, out, err = run(host, d, {})  # PATH has no Python with numpy: only the recorded one works
    assert rc == 0, out + err
    assert last_row(out) == expected()


def test_python3_on_path_is_used_when_the_recorded_one_is_gone(host, plant, tmp_path):
    """The reported failure: the build's venv no longer on disk, another Python on the machine."""
    bindir = wrapper(tmp_path, VENV / "bin" / "python")
    rc, out, err = run(host, plant, {"PATH": f"{bindir}:/usr/bin:/bin"})
    assert rc == 0, out + err
    assert last_row(out) == expected()


def test_no_usable_python_lists_every_candidate_and_the_fix(host, plant):
    rc, out, err = run(host, plant, {"PATH": "/nonexistent"})
    assert rc == 1 and "instantiate failed" in out
    assert "no usable Python for this FMU; tried, in order:" in err
    assert "1. RENDEZVOUS_FMU_PYTHON: not set" in err
    assert "2. the interpreter recorded at build time /gone/venv/bin/python: does not exist" in err
    assert "3. the Python on PATH: no python3 in the PATH folders" in err
    assert "Fix: set RENDEZVOUS_FMU_PYTHON" in err and "rendezvous build --standalone" in err


@pytest.mark.parametrize("case", ["missing", "empty folder", "not python", "fails", "old python", "no numpy"])
def test_a_bad_variable_names_the_path_and_what_is_missing(host, plant, tmp_path, case):
    """Bad input: the variable points at nothing usable. A clear message, no crash of the host."""
    old = "/root/.pyenv/versions/3.10.13/bin/python3"
    values = {"missing": (str(tmp_path / "nope"), "no such file or folder"),
              "empty folder": (str(tmp_path), "the folder has no Python executable"),
              "not python": ("/bin/true", "it did not answer the probe"),
              "fails": ("/bin/false", "it failed to run the probe (exit status 1"),
              "old python": (old, "Python 3.10.13 is older than the 3.11 the models need"),
              "no numpy": (a_python_without_numpy(), "cannot import numpy (ModuleNotFoundError")}
    value, reason = values[case]
    if value is None or (case == "old python" and not os.path.exists(old)):
        pytest.skip(f"no such interpreter on this machine for the case {case!r}")
    rc, out, err = run(host, plant, {"RENDEZVOUS_FMU_PYTHON": value, "PATH": "/nonexistent"})
    assert rc == 1, out + err  # instantiate returned NULL; the host itself did not crash
    first = err.split("\n  1. ")[1].splitlines()[0]
    assert first.startswith(f"RENDEZVOUS_FMU_PYTHON={value}") and reason in first, err


def test_a_bad_variable_is_a_warning_when_a_later_candidate_works(host, plant, tmp_path):
    bindir = wrapper(tmp_path, VENV / "bin" / "python")
    rc, out, err = run(host, plant, {"RENDEZVOUS_FMU_PYTHON": "/bin/false", "PATH": f"{bindir}:/usr/bin:/bin"})
    assert rc == 0, out + err
    assert "[1] " in err and "RENDEZVOUS_FMU_PYTHON was not used:" in err and "/bin/false" in err
    assert last_row(out) == expected()


def test_the_probe_asks_for_the_versions_pyproject_declares():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    text = PROBE.read_text()
    least = {m.group(1): tuple(int(x) for x in m.group(2).split(".")) for d in deps["dependencies"]
             if (m := re.match(r"(numpy|scipy)>=([\d.]+)", d))}
    assert f"MIN_NUMPY = {least['numpy']}" in text and f"MIN_SCIPY = {least['scipy']}" in text
    assert f"MIN_PYTHON = {tuple(int(x) for x in deps['requires-python'][2:].split('.'))}" in text


def test_the_probe_refuses_an_interpreter_without_shared_libpython(tmp_path):
    """The probe itself: a Python built without --enable-shared cannot be loaded by a C host."""
    script = ("import sysconfig, runpy; sysconfig.get_config_var = lambda k, f=sysconfig.get_config_var: "
              "0 if k == 'Py_ENABLE_SHARED' else f(k); import sys; sys.argv = ['p']; "
              f"runpy.run_path({str(PROBE)!r}, run_name='__main__')")
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert r.stdout.startswith("refused=") and "has no shared libpython" in r.stdout


def test_the_guid_and_the_archive_do_not_depend_on_where_the_build_ran(monkeypatch):
    """Two checkouts with two virtual environments: same GUID, same files but the one hints file."""
    a = fmu_contents("RelativeMotionPlant")
    monkeypatch.setattr(sys, "executable", "/elsewhere/clone/.venv/bin/python")
    b = fmu_contents("RelativeMotionPlant")
    assert a["modelDescription.xml"] == b["modelDescription.xml"]
    assert {k for k in a if a[k] != b[k]} == {HINTS}
    for root in {str(ROOT), sys.prefix, sys.base_prefix, os.path.expanduser("~")}:
        for arc, data in a.items():
            if arc != HINTS:
                assert root.encode() not in data, f"{arc} carries the build-machine path {root}"


def test_success_logs_nothing(host, plant):
    """A Python found at the first try is not worth a log line: the host's log stays quiet."""
    rc, out, err = run(host, plant, {"RENDEZVOUS_FMU_PYTHON": str(VENV)}, steps=1)
    assert rc == 0 and err == "", err
    assert np.isfinite(last_row(out)).all()
