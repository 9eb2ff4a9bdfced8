"""The FMU binary as a strict FMI 2.0 component: a C host (``wrong_calls.c``) calls it wrongly, one case
per process, and each case expects its statuses and log lines; a crash, a hang (60 s) or an unexpected
``fmi2OK`` fails it.

The battery runs twice: against the binary the FMU ships (zig, as built), and against the same sources
compiled with ``-fsanitize=address,undefined`` (gcc; the host too, so that the sanitizers' runtime is in the
process; that battery is ``test_wrong_calls_sanitized.py``), where any report of either sanitizer fails the
case. The embedded CPython runs with ``PYTHONMALLOC=malloc`` (its own allocator hides heap errors from
AddressSanitizer) and ``detect_leaks=0`` (an interpreter that is never finalised keeps its memory by design).

Cases that need a second FMU get it as the last argument: ``state_of_another_fmu`` the thruster
actuator, ``fatal_allows_free_only`` a copy of the plant whose step raises ``SystemExit``.
"""

import os
import re
import shutil
import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.fmus import hosts

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "wrong_calls.c"
NATIVE = HERE.parents[1] / "fmus" / "native"
#: every case of the C host, in its order
CASES = re.findall(r'CASE\("(\w+)"\)', SOURCE.read_text())
OTHER = {"state_of_another_fmu": "other", "fatal_allows_free_only": "fatal"}
#: what a case must also print on stderr (its lines have no logger to go to)
STDERR = {
    "instantiate_null_functions": "fmi2Instantiate of an instance failed: functions (the callback functions) is NULL",
    "null_logger": "fmi2DoStep is not allowed before initialization",
    "null_instance": "fmi2DoStep: the instance is NULL; the call is refused",
    "made_up_instance": "0xdeadbeef is not a live instance of this FMU",
    "calls_after_free": "is not a live instance of this FMU",
    "instantiate_wrong_guid": "is not this FMU's GUID",
}
SANITIZER_REPORTS = ("ERROR: AddressSanitizer", "runtime error:", "ERROR: LeakSanitizer", "UndefinedBehaviorSanitizer")
#: The environment of a battery under the sanitizers (both FMI versions' batteries). instantiate_free_cycles: no
#: memory bound (ASan's quarantine keeps freed memory), so its cycles check for memory errors only, and 60 find
#: what 300 would (each cycle runs the same code).
SANITIZER_ENV = {"PYTHONMALLOC": "malloc",
                 "ASAN_OPTIONS": "detect_leaks=0:halt_on_error=1:abort_on_error=0:handle_segv=1",
                 "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1", "RSS_UNBOUNDED": "1", "CYCLES": "60"}


def sanitized_battery(cases, check, run_all):
    """``(fixture, test)`` of a battery under the sanitizers, for a module of its own (``pytest --dist loadfile``
    runs it beside the battery as shipped): ``sanitized_results`` runs every case once under
    :data:`SANITIZER_ENV`, the test checks each, any report of either sanitizer failing it."""
    @pytest.fixture(scope="module")
    def sanitized_results(sanitized, fmus):
        return run_all(*sanitized, fmus, SANITIZER_ENV)

    @pytest.mark.parametrize("case", cases)
    def test_under_sanitizers(sanitized_results, case):
        check(sanitized_results[case], sanitizers=True)

    return sanitized_results, test_under_sanitizers


def test_the_battery_has_at_least_40_cases():
    assert len(CASES) >= 40 and len(set(CASES)) == len(CASES)


def _cc():
    return shutil.which("gcc") or shutil.which("cc")


def _headers():
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


@pytest.fixture(scope="module")
def fmus(fmu_dir, tmp_path_factory):
    """The extracted FMUs: the plant, the thruster actuator, and a plant whose step raises SystemExit."""
    d = tmp_path_factory.mktemp("wrong_calls")
    out = {}
    for key, name in (("plant", "RelativeMotionPlant"), ("other", "ThrusterActuator"), ("fatal", "RelativeMotionPlant")):
        zipfile.ZipFile(fmu_dir / f"{name}.fmu").extractall(d / key)
        out[key] = d / key
    res = out["fatal"] / "resources"
    module = (res / "slavemodule.txt").read_text().strip()
    script = res / f"{module}.py"
    script.write_text(script.read_text() + "\n\ndef _exit_step(self, t, h):\n    raise SystemExit(3)\n\n\n"
                      "RelativeMotionPlant._fmi_do_step = _exit_step\n")
    from fmpy import read_model_description

    md = read_model_description(str(fmu_dir / "RelativeMotionPlant.fmu"))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    out["env"] = {"VR_PARAM": str(vr["mu"]), "VR_INT": str(vr["translation_model"]), "VR_INPUT": str(vr["F[1]"]),
                  "VR_OUTPUT": str(vr["r[1]"])}
    return out


@pytest.fixture(scope="module")
def shipped(fmus, tmp_path_factory):
    """(host, binary): the host compiled plainly, the binary the plant FMU ships."""
    host = hosts.compile_host(tmp_path_factory.mktemp("host") / "wrong_calls", SOURCE, ("-ldl", "-lpthread", "-lm"))
    if host is None:
        pytest.skip("no C compiler for the test host")
    return host, fmus["plant"] / "binaries" / "linux64" / "RelativeMotionPlant.so"


def _sanitizers_work(cc, d):
    """Whether cc links a program with -fsanitize=address,undefined (libasan and libubsan installed)."""
    src = d / "probe.c"
    src.write_text("int main(void) { return 0; }\n")
    r = subprocess.run([cc, "-fsanitize=address,undefined", str(src), "-o", str(d / "probe")], capture_output=True)
    return r.returncode == 0 and subprocess.run([str(d / "probe")], capture_output=True).returncode == 0


@pytest.fixture(scope="module")
def sanitized(tmp_path_factory):
    """(host, binary): the host and fmus/native/fmi2_python.c compiled with -fsanitize=address,undefined."""
    cc = _cc()
    if cc is None:
        pytest.skip("no gcc or cc for the sanitizer build")
    d = tmp_path_factory.mktemp("asan")
    if not _sanitizers_work(cc, d):
        pytest.skip(f"{cc} cannot link -fsanitize=address,undefined here (libasan/libubsan missing: "
                    "apt-get install gcc)")
    flags = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-fno-sanitize-recover=undefined", "-g",
             "-O1", "-I", str(_headers()), "-I", str(HERE)]
    binary = d / "RelativeMotionPlant.so"
    subprocess.run([cc, "-std=c99", "-shared", "-fPIC", "-Wall", *flags, "-I", str(NATIVE),
                    str(NATIVE / "fmi2_python.c"), "-o", str(binary), "-ldl"], check=True, capture_output=True)
    host = d / "wrong_calls"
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
    report = f"{case}: exit {code}\n--- stdout\n{out}\n--- stderr\n{err[-6000:]}"
    assert code != "timeout", f"{case}: no answer within 60 s (a hang)\n{report}"
    assert code == 0, report  # a signal is negative: a crash
    assert "MISMATCH" not in out, report
    if case in STDERR:
        assert STDERR[case] in err, report
    if case == "fatal_allows_free_only":
        assert "the host lives on" in out, report
    if sanitizers:
        for marker in SANITIZER_REPORTS:
            assert marker not in err, f"{case}: a sanitizer report\n{report}"


@pytest.fixture(scope="module")
def shipped_results(shipped, fmus):
    return run_all(*shipped, fmus)


@pytest.mark.parametrize("case", CASES)
def test_wrong_call(shipped_results, case):
    check(shipped_results[case])


@pytest.fixture(scope="module")
def isolated_results(shipped, fmus):
    """The battery with every FMU forced out of process (RENDEZVOUS_FMU_ISOLATE=1): the same FMI layer runs in the
    host, the model in a model process, so every case must give the same statuses and log lines."""
    return run_all(*shipped, fmus, {"RENDEZVOUS_FMU_ISOLATE": "1", "CYCLES": "15", "WARM": "3"})


#: cases whose threads race on purpose (a call refused while another thread's step is in progress): out of
#: process the timing differs (each step is a round trip to the model process), so only a crash or a hang fails
#: them here; in process they are checked in full (test_wrong_call)
RACES = ("threads", "two_threads", "free_during_a_call")


@pytest.mark.parametrize("case", CASES)
def test_wrong_call_out_of_process(isolated_results, shipped_results, case):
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
