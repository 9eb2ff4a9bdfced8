"""Randomized FMI call sequences on the FMU binary (``fmi_fuzz.py``, a hypothesis state machine driving the
ThrusterActuator's binary through ctypes), in a child process: every status must be the one the FMI 2.0
state machine and the argument rules give, and the host must never crash or hang. 2,000 sequences of up to
25 calls, derandomized (the same sequences at every run). The FMI 3.0 API of the same binary gets 500
sequences of its own (``FmiMachine3``, on the FMI 3.0 ThrusterActuator FMU)."""

import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

SCRIPT = Path(__file__).with_name("fmi_fuzz.py")
SEQUENCES = 2000
SEQUENCES3 = 500


def _run(fmu, tmp_path, sequences, *extra):
    """Run fmi_fuzz.py on the extracted ``fmu`` in a child process; check it and return its ``sequences=N calls=M``."""
    d = tmp_path / "ThrusterActuator"
    zipfile.ZipFile(fmu).extractall(d)
    trail = tmp_path / "trail.txt"
    root = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": str(root), "OPENBLAS_NUM_THREADS": "1"}
    try:
        r = subprocess.run([sys.executable, str(SCRIPT), str(d), str(sequences), str(trail), *extra],
                           capture_output=True, text=True, env=env, timeout=900)
    except subprocess.TimeoutExpired:
        raise AssertionError("the randomized sequences hung; the last calls:\n" + trail.read_text()[-3000:])
    last = trail.read_text().splitlines()[-30:] if trail.exists() else []
    assert r.returncode == 0, (f"exit {r.returncode} (negative: the host crashed)\n{r.stdout[-6000:]}\n"
                               f"{r.stderr[-6000:]}\nthe last calls:\n" + "\n".join(last))
    m = re.search(r"sequences=(\d+) calls=(\d+)", r.stdout)
    assert m, r.stdout
    print(m.group(0))
    assert int(m.group(1)) >= sequences
    return trail.read_text()


def test_random_call_sequences_follow_the_state_machine(fmu_dir, tmp_path):
    trail = _run(fmu_dir / "ThrusterActuator.fmu", tmp_path, SEQUENCES)
    # the sequences reach every state of the FMI 2.0 machine (stepFailed: never, a failed step is fmi2Error)
    for state in ("instantiated", "init", "stepComplete", "terminated", "error"):
        assert f" in {state}\n" in trail, state
    print({state: trail.count(f" in {state}\n") for state in ("instantiated", "init", "stepComplete", "terminated",
                                                               "error")})


def test_random_fmi3_call_sequences_follow_the_state_machine(fmu3_dir, tmp_path):
    trail = _run(fmu3_dir / "ThrusterActuator.fmu", tmp_path, SEQUENCES3, "3")
    # the sequences reach every state of the FMI 3.0 machine, event mode included
    for state in ("instantiated", "init", "stepComplete", "event", "terminated", "error"):
        assert f" in {state}\n" in trail, state
