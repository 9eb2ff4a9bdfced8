"""A host that ends the process while another of its threads is inside the FMU (the JVM crash).

FMI4j's JVM, on System.exit, SIGINT or SIGTERM, calls exit() without stopping a thread that is in
``fmi2DoStep``. exit() runs the libraries' destructors, and OpenBLAS's set its kernel table to NULL
under the thread's next BLAS call: a SIGSEGV in ``cblas_dgemv``, three crashes in three tries in
FMI4j. The binary now holds the interpreter at exit (fmus/native/fmi2_python.c,
``hold_python_at_exit``). ``exit_race_host.c`` reproduces the race without a JVM: a work thread
steps the plant (attitude and translation integrated, numpy's BLAS at every substep) and the main
thread calls exit() at several moments. Before the fix, 18 of 30 such runs crashed on this machine;
the test needs every run to end with status 0. (tests/hosts/test_fmi4j.py runs the JVM case.)
"""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from . import hosts


@pytest.fixture(scope="module")
def race_host(tmp_path_factory):
    # -std=c99 hides nanosleep and pthreads unless POSIX is asked for
    out = hosts.compile_host(tmp_path_factory.mktemp("race") / "exit_race_host",
                             Path(__file__).with_name("exit_race_host.c"), ("-D_POSIX_C_SOURCE=200809L", "-ldl",
                                                                             "-lpthread"))
    if out is None:
        pytest.skip("no C compiler for the test host")
    return out


def test_exit_while_another_thread_steps_the_plant_does_not_crash(race_host, fmu_dir, tmp_path):
    from fmpy import read_model_description

    d = tmp_path / "plant"
    zipfile.ZipFile(fmu_dir / "RelativeMotionPlant.fmu").extractall(d)
    vr = {v.name: v.valueReference for v in read_model_description(str(d)).modelVariables}
    inputs = [f"{vr[k]}={x}" for k, x in {"tau[1]": 0.01, "tau[2]": -0.02, "F[1]": 10.0}.items()]
    env = {"PATH": "/usr/bin:/bin", "RENDEZVOUS_FMU_PYTHON": sys.prefix}
    results = []
    for delay_ms in (250, 330, 410, 490, 570, 650, 730, 810):
        r = subprocess.run([str(race_host), str(d / "binaries" / "linux64" / "RelativeMotionPlant.so"),
                            (d / "resources").as_uri(), str(delay_ms), str(vr["q[1]"])] + inputs,
                           capture_output=True, text=True, env=env, timeout=120)
        results.append((delay_ms, r.returncode, r.stdout.strip()))
    print("\n".join(f"exit() after {ms} ms: status {rc} ({out})" for ms, rc, out in results))
    assert all(out.startswith("exit after ") and int(out.split()[2]) > 0 for _, _, out in results), results
    assert [rc for _, rc, _ in results] == [0] * len(results), results
