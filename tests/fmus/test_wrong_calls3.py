"""The FMU binary as a strict FMI 3.0 co-simulation instance: a C host (``wrong_calls3.c``, the FMI 3.0 twin of
``wrong_calls.c``) calls its FMI 3.0 functions wrongly, one case per process, and each case expects its statuses
and log lines; a crash, a hang (60 s) or an unexpected ``fmi3OK`` fails it.

As for FMI 2.0 (``test_wrong_calls.py``, whose helpers this module uses), the battery runs twice: against the binary
the FMI 3.0 FMU ships (``binaries/x86_64-linux``), and against the same sources compiled with
``-fsanitize=address,undefined`` (gcc; the host too; ``test_wrong_calls3_sanitized.py``), where any report of either
sanitizer fails the case; the embedded CPython runs with ``PYTHONMALLOC=malloc`` and ``detect_leaks=0``.

Cases that need a second FMU get it as the last argument: ``state_of_another_fmu`` the FMI 3.0 thruster
actuator, ``fatal_allows_free_only`` a copy of the FMI 3.0 plant whose step raises ``SystemExit``.
"""

import re
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.fmus import hosts
from tests.fmus.test_wrong_calls import NATIVE, SANITIZER_REPORTS, _cc, _headers, _sanitizers_work

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "wrong_calls3.c"
#: every case of the C host, in its order
CASES = re.findall(r'CASE\("(\w+)"\)', SOURCE.read_text())
OTHER = {"state_of_another_fmu": "other", "fatal_allows_free_only": "fatal"}
#: what a case must also print on stderr (lines that have no logger to go to)
STDERR = {
    "null_logger": ("fmi3DoStep is not allowed before initialization",
                    "fmi3InstantiateCoSimulation of q failed: the instantiationToken given, {wrong}, is not this FMU's "
                    "instantiationToken"),
    "null_instance": ("fmi3DoStep: the instance is NULL; the call is refused",
                      "fmi3SetDebugLogging: the instance is NULL; the call is refused"),
    "instances_that_are_not": ("fmi3DoStep: 0xdeadbeef is not a live instance of this FMU (freed, or never created "
                               "by its fmi3InstantiateCoSimulation); the call is refused",
                               "fmi3DeserializeFMUState: 0xdeadbeef is not a live instance", "fmi3Reset: 0x"),
    "free_during_a_call": ("fmi3DoStep: 0x", "is not a live instance of this FMU"),
    "fmi2_instance_refused_by_fmi3_functions": (
        "fmi3DoStep: 0x", "fmi3FreeInstance: 0x", "never created by its fmi3InstantiateCoSimulation",
        "fmi2DoStep: 0x", "fmi2FreeInstance: 0x", "never created by its fmi2Instantiate"),
    "instantiate_wrong_token": ("fmi3InstantiateCoSimulation of p failed: the instantiationToken given",),
    "instantiate_model_exchange": ("Model Exchange is not supported",),
}
PLANT, OTHER_FMU = "RelativeMotionPlant", "ThrusterActuator"


def test_the_battery_has_at_least_40_cases():
    assert len(CASES) >= 40 and len(set(CASES)) == len(CASES)


@pytest.fixture(scope="module")
def fmus(fmu3_dir, tmp_path_factory):
    """The extracted FMI 3.0 FMUs: the plant, the thruster actuator, and a plant whose step raises SystemExit."""
    d = tmp_path_factory.mktemp("wrong_calls3")
    out = {}
    for key, name in (("plant", PLANT), ("other", OTHER_FMU), ("fatal", PLANT)):
        zipfile.ZipFile(fmu3_dir / f"{name}.fmu").extractall(d / key)
        out[key] = d / key
    res = out["fatal"] / "resources"
    module = (res / "slavemodule.txt").read_text().strip()
    cls = (res / "slaveclass.txt").read_text().strip()
    script = res / f"{module}.py"
    script.write_text(script.read_text() + "\n\ndef _exit_step(self, t, h):\n    raise SystemExit(3)\n\n\n"
                      f"{cls}._fmi_do_step = _exit_step\n")
    from fmpy import read_model_description

    md = read_model_description(str(fmu3_dir / f"{PLANT}.fmu"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    assert vr["time"] == max(vr.values())  # the independent variable: the last value reference
    out["env"] = {"VR_PARAM": str(vr["mu"]), "VR_INT": str(vr["translation_model"]), "VR_INPUT": str(vr["F[1]"]),
                  "VR_OUTPUT": str(vr["r[1]"]), "VR_TIME": str(vr["time"])}
    return out


@pytest.fixture(scope="module")
def shipped(fmus, tmp_path_factory):
    """(host, binary): the host compiled plainly, the binary the FMI 3.0 plant FMU ships."""
    host = hosts.compile_host(tmp_path_factory.mktemp("host3") / "wrong_calls3", SOURCE,
                              ("-ldl", "-lpthread", "-lm"))
    if host is None:
        pytest.skip("no C compiler for the test host")
    return host, fmus["plant"] / "binaries" / "x86_64-linux" / f"{PLANT}.so"


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory):
    """(host, binary): the host and fmus/native/fmi2_python.c (with fmi3_python.c) compiled with
    -fsanitize=address,undefined."""
    cc = _cc()
    if cc is None:
        pytest.skip("no gcc or cc for the sanitizer build")
    d = tmp_path_factory.mktemp("asan3")
    if not _sanitizers_work(cc, d):
        pytest.skip(f"{cc} cannot link -fsanitize=address,undefined here (libasan/libubsan missing: "
                    "apt-get install gcc)")
    flags = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=undefined", "-g",
             "-O1", "-I", str(_headers()), "-I", str(HERE)]
    binary = d / f"{PLANT}.so"
    subprocess.run([cc, "-std=c99", "-shared", "-fPIC", "-Wall", *flags, "-I", str(NATIVE),
                    str(NATIVE / "fmi2_python.c"), "-o", str(binary), "-ldl"], check=True, capture_output=True)
    host = d / "wrong_calls3"
    subprocess.run([cc, "-std=c99", *flags, str(SOURCE), "-o", str(host), "-ldl", "-lpthread", "-lm"], check=True,
                   capture_output=True)
    return host, binary


def run_case(host, binary, fmus, case, extra_env=()):
    """``(case, exit status or "timeout", stdout, stderr)`` of one case in its own process."""
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1", **fmus["env"], **dict(extra_env)}
    args = [str(host), str(binary), str(fmus["plant"]), case]
    if case in OTHER:
        args.append(str(fmus[OTHER[case]]))
    try:
        r = subprocess.run(args, capture_output=True, text=True, env=env, timeout=60)
    except subprocess.TimeoutExpired as e:
        return case, "timeout", str(e.stdout or ""), str(e.stderr or "")
    return case, r.returncode, r.stdout, r.stderr


def run_all(host, binary, fmus, extra_env=()):
    """Every case, two processes at a time (the machine's two cores): {case: result of run_case}."""
    with ThreadPoolExecutor(2) as pool:
        return {r[0]: r for r in pool.map(lambda c: run_case(host, binary, fmus, c, extra_env), CASES)}


def check(result, sanitizers=False):
    case, code, out, err = result
    report = f"{case}: exit {code}\n--- stdout\n{out[-12000:]}\n--- stderr\n{err[-6000:]}"
    assert code != "timeout", f"{case}: no answer within 60 s (a hang)\n{report}"
    assert code == 0, report  # a signal is negative: a crash
    assert "MISMATCH" not in out, report
    for text in STDERR.get(case, ()):
        assert text in err, f"{case}: stderr lacks {text!r}\n{report}"
    if case == "fatal_allows_free_only":
        assert "the host lives on" in out, report
    if sanitizers:
        for marker in SANITIZER_REPORTS:
            assert marker not in err, f"{case}: a sanitizer report\n{report}"


@pytest.fixture(scope="module")
def shipped_results(shipped, fmus):
    return run_all(*shipped, fmus)


@pytest.mark.parametrize("case", CASES)
def test_wrong_call3(shipped_results, case):
    check(shipped_results[case])


@pytest.fixture(scope="module")
def isolated_results(shipped, fmus):
    """The battery with the FMU forced out of process (RENDEZVOUS_FMU_ISOLATE=1): the same statuses and lines."""
    return run_all(*shipped, fmus, {"RENDEZVOUS_FMU_ISOLATE": "1", "CYCLES": "15", "WARM": "3"})


#: cases whose threads race on purpose (a call refused while another thread's step is in progress): out of
#: process the timing differs (each step is a round trip to the model process), so only a crash or a hang fails
#: them here; in process they are checked in full (test_wrong_call)
RACES = ("threads", "two_threads", "free_during_a_call")


@pytest.mark.parametrize("case", CASES)
def test_wrong_call3_out_of_process(isolated_results, shipped_results, case):
    if case in RACES:
        _, code, out, err = isolated_results[case]
        assert code != "timeout" and isinstance(code, int) and code >= 0, \
            f"{case}: exit {code}\n{out[-3000:]}\n{err[-3000:]}"
        return
    check(isolated_results[case])
    # the same but for addresses, and the memory figure of instantiate_free_cycles (fewer cycles here: see CYCLES)
    out, ref = (re.sub(r"rss grew by .*", "rss grew", re.sub(r"0x[0-9a-f]+", "0x?", r[case][2]))
                for r in (isolated_results, shipped_results))
    if case == "instantiate_free_cycles":  # the same lines, fewer times
        out, ref = ("\n".join(dict.fromkeys(text.splitlines())) for text in (out, ref))
    assert out == ref, f"{case}: out of process, the host saw other statuses or lines\n" \
        f"--- in process\n{ref}\n--- out of process\n{out}"
