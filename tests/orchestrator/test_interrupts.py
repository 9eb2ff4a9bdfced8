"""Real SIGINT and SIGTERM sent to a real ``rendezvous run``: during the FMUs' initialisation, mid-run, and
while the results are written. Each ends the command cleanly: exit 130 or 143, one line that says where the
run stopped and where the results are, no traceback, the results so far kept, the temporary folder empty."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}


def start(args, tmp, out):
    env = dict(os.environ, TMPDIR=str(tmp), MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", *args, "--out", str(out)], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(proc, cond, timeout=120.0):
    t0 = time.monotonic()
    while not cond():
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the run ended (status {proc.returncode}) before the moment to interrupt it:\n{err}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            pytest.fail("the moment to interrupt never came")
        time.sleep(0.005)


def interrupted(proc, sig):
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == STATUS[sig], (proc.returncode, err)
    assert "Traceback" not in err and "Traceback" not in out, err
    return err


def rows(out):
    return (out / "results.csv").read_text().splitlines()[1:]


@pytest.fixture
def dirs(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    return tmp, tmp_path / "out"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_while_the_fmus_start_frees_them_and_leaves_nothing(fmu_dir, dirs, sig):
    tmp, out = dirs
    proc = start(["docking-6dof", "--fmu-dir", str(fmu_dir), "--quiet"], tmp, out)
    wait_for(proc, lambda: any(p.name.startswith("rdv_system_") for p in tmp.iterdir()))  # FMUs being extracted
    err = interrupted(proc, sig)
    m = re.search(r"rendezvous: interrupted at t = ([0-9.e+-]+) s; (results so far in (\S+)|nothing recorded yet)",
                  err)
    assert m, err
    assert float(m.group(1)) <= 0.04  # before or at the first step
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_mid_run_keeps_the_results_so_far(fmu_dir, dirs, sig):
    tmp, out = dirs
    proc = start(["docking-6dof", "--fmu-dir", str(fmu_dir), "--quiet"], tmp, out)
    csv = out / "results.csv"
    wait_for(proc, lambda: csv.exists() and csv.stat().st_size > 20000)  # some blocks of rows flushed
    err = interrupted(proc, sig)
    m = re.search(r"rendezvous: interrupted at t = ([0-9.e+-]+) s; results so far in (\S+)", err)
    assert m and Path(m.group(2)) == out, err
    t_end = float(m.group(1))
    assert 0.0 < t_end < 600.0
    table = rows(out)
    last = float(table[-1].split(",")[0])
    import json

    # every row up to the interrupt is in the file, and what the run reports is its last row: a communication
    # point is reached and recorded whole (an interrupt in between once gave 77.12 s against a last row at 77.08)
    doc = json.loads((out / "metrics.json").read_text())
    record = json.loads((out / "run.json").read_text())
    assert doc["status"] == "interrupted" and doc["end_time_s"] == t_end == last, (doc["end_time_s"], t_end, last)
    assert doc["macro_steps"] == record["macro_steps"] == len(table) - 1
    assert record["end_time_s"] == last
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_while_the_results_are_written_keeps_the_run(fmu_dir, dirs, sig):
    tmp, out = dirs
    proc = start(["paper-attitude-thrusters", "--fmu-dir", str(fmu_dir), "--quiet"], tmp, out)
    wait_for(proc, lambda: any(out.glob("*.png")))  # the run is over; the plots are being drawn
    err = interrupted(proc, sig)
    assert re.search(r"rendezvous: interrupted( at t = 150\.0 s, while writing the results; results so far in "
                     + re.escape(str(out)) + r")?\n", err), err
    assert float(rows(out)[-1].split(",")[0]) == 150.0  # the whole run is kept
    import json

    doc, record = (json.loads((out / n).read_text()) for n in ("metrics.json", "run.json"))  # still written, last
    assert doc["end_time_s"] == record["end_time_s"] == 150.0 and doc["macro_steps"] == record["macro_steps"]
    assert set(record["files"]) == {p.name for p in out.iterdir()}
    assert list(tmp.iterdir()) == []


def start_command(args, tmp):
    env = dict(os.environ, TMPDIR=str(tmp), MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def ours(tmp):
    return [p for p in tmp.iterdir() if p.name.startswith(("rdv_", "rdv-"))]


@pytest.mark.parametrize("mode", [["--serial"], ["--workers", "2"]])
def test_an_interrupted_campaign_keeps_its_rows_and_leaves_nothing(fmu_dir, dirs, mode):
    tmp, out = dirs
    proc = start_command(["montecarlo", "paper-attitude-thrusters", "--runs", "40", "--seed", "1", "--stop-time", "30",
                          "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet", *mode], tmp)
    table = out / "runs.csv"
    wait_for(proc, lambda: table.exists() and len(table.read_text().splitlines()) >= 3)  # two runs done
    err = interrupted(proc, signal.SIGTERM)
    m = re.search(r"montecarlo: interrupted: (\d+) of 40 runs are in (\S+); run the same command again", err)
    assert m and Path(m.group(2)) == table, err
    assert len(table.read_text().splitlines()) == int(m.group(1)) + 1  # the header and every finished run
    assert list(tmp.iterdir()) == []


@pytest.mark.parametrize("command", [["report", "--quick", "--workers", "1"],
                                     ["bench", "--quick", "--item", "end-to-end"]])
def test_an_interrupted_report_or_bench_leaves_nothing(fmu_dir, dirs, command):
    tmp, out = dirs
    proc = start_command([*command, "--out", str(out), "--fmu-dir", str(fmu_dir)], tmp)
    wait_for(proc, lambda: any(p.name.startswith("rdv_system_") for p in ours(tmp)))  # a co-simulation runs
    time.sleep(0.5)
    err = interrupted(proc, signal.SIGINT)
    assert err.rstrip().endswith("rendezvous: interrupted"), err
    assert list(tmp.iterdir()) == []


def test_an_interrupt_caught_in_exec_code_still_ends_with_the_commands_status(tmp_path):
    """CPython 3.11 marks a KeyboardInterrupt inside exec()'d code as unhandled even when it is caught, and
    then ends the process by SIGINT (exit -2) instead of its status: the SIGTERM'd run that ended so (while
    matplotlib made a dataclass) is replayed deterministically here; forget_handled_interrupt restores 143."""
    mod = tmp_path / "interrupted_in_exec.py"
    mod.write_text(
        "import os, signal, sys\n"
        "from orchestrator import interrupts\n"
        "with interrupts.Interrupts():\n"
        "    try:\n"
        "        exec('import os, signal\\nos.kill(os.getpid(), signal.SIGTERM)\\nfor i in range(10**8): pass')\n"
        "    except KeyboardInterrupt:\n"
        "        pass\n"
        "    if sys.argv[1] == 'forget':\n"
        "        interrupts.forget_handled_interrupt()\n"
        "sys.exit(interrupts.exit_status())\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(tmp_path)]))
    fixed = subprocess.run([sys.executable, "-m", "interrupted_in_exec", "forget"], env=env, capture_output=True,
                           text=True, timeout=60)
    assert fixed.returncode == 143, fixed.stderr
    if sys.version_info[:2] == (3, 11):  # the CPython behaviour worked around (not the case on every version)
        raw = subprocess.run([sys.executable, "-m", "interrupted_in_exec", "keep"], env=env, capture_output=True,
                             text=True, timeout=60)
        assert raw.returncode == -signal.SIGINT, raw.stderr
