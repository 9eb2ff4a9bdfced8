"""A campaign on a dask cluster started the way a user with several machines starts one.

``dask scheduler`` and two ``dask worker`` processes, separate processes on the loopback address, each worker
in a folder of its own with a temporary folder of its own (``TMPDIR``) and without ``OPENBLAS_NUM_THREADS`` in
its environment (the nanny sets it); then ``rendezvous montecarlo ... --scheduler tcp://127.0.0.1:PORT`` as a
command. The system reaches the workers as bytes (an upload plugin), not through a path. The processes are
stopped at the end, also when a test fails (their process groups are killed).

Also: a worker killed in the middle of the campaign (its run is done again elsewhere: the same table), a worker
without this project (a clear error before any run), and an address where no scheduler listens.
"""

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from orchestrator.campaign import EXECUTION_COLUMNS, RUNS_FILE

ROOT = Path(__file__).resolve().parents[3]
DASK = os.path.join(os.path.dirname(sys.executable), "dask")
RENDEZVOUS = os.path.join(os.path.dirname(sys.executable), "rendezvous")
SYSTEM = "paper-attitude-thrusters"
RUNS, SEED, STOP = 8, 5, "20"  # runs of 500 steps, about 0.4 s each
TIMEOUT = 180  # s: any command of these tests (none should come near it)

# a sitecustomize that makes this project impossible to import: a worker "without the package"
NO_PROJECT = """
import sys

class _NoProject:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("orchestrator", "models", "fmus"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None

sys.meta_path.insert(0, _NoProject())
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _table(out):
    with open(Path(out) / RUNS_FILE, newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, c in enumerate(rows[0]) if c not in EXECUTION_COLUMNS]
    return [[r[i] for i in keep] for r in rows]


def _worker_pids(address, n):
    """The pids of the ``n`` worker processes (the nannies' children), once ``n`` are connected."""
    from distributed import Client

    with Client(address, timeout="30s") as c:
        c.wait_for_workers(n, timeout=90)
        return {w: pid for w, pid in c.run(os.getpid).items()}


class Cluster:
    def __init__(self, root, address, procs, logs, dirs):
        self.root, self.address, self.procs, self.logs, self.dirs = root, address, procs, logs, dirs

    def log_tail(self) -> str:
        return "\n".join(f"--- {p.name}\n" + p.read_text()[-1500:] for p in self.logs if p.exists())


@contextmanager
def dask_cluster(root: Path, workers=2, worker_env=None, scheduler_env=None):
    """``dask scheduler`` and ``workers`` x ``dask worker`` on 127.0.0.1; every process killed on exit."""
    procs, logs, dirs = [], [], []

    def start(name, cmd, cwd, env):
        log = root / f"{name}.log"
        logs.append(log)
        with open(log, "wb") as fh:
            procs.append(subprocess.Popen(cmd, cwd=cwd, env=env, stdout=fh, stderr=subprocess.STDOUT,
                                          start_new_session=True))

    try:
        port = _free_port()
        address = f"tcp://127.0.0.1:{port}"
        sdir = root / "scheduler"
        sdir.mkdir(parents=True)
        start("scheduler", [DASK, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
              sdir, dict(os.environ, **(scheduler_env or {})))
        deadline = time.monotonic() + 60
        while True:  # the scheduler listens
            assert procs[0].poll() is None, (root / "scheduler.log").read_text()
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline, "the scheduler did not start listening in 60 s"
                time.sleep(0.1)
        for i in range(workers):
            wdir = root / f"worker{i}"
            (wdir / "tmp").mkdir(parents=True)
            dirs.append(wdir)
            env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                                       "MKL_NUM_THREADS")}
            env.update(TMPDIR=str(wdir / "tmp"), **(worker_env or {}))
            start(f"worker{i}", [DASK, "worker", address, "--nworkers", "1", "--nthreads", "1", "--no-dashboard",
                                 "--name", f"w{i}", "--local-directory", str(wdir)], wdir, env)
        yield Cluster(root, address, procs, logs, dirs)
    finally:  # SIGTERM to every process group, 10 s to end, then SIGKILL (the nannies' worker processes too)
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + 10
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()


def montecarlo(out, fmu_dir, *extra, wait=True):
    cmd = [RENDEZVOUS, "montecarlo", SYSTEM, "--runs", str(RUNS), "--seed", str(SEED), "--stop-time", STOP,
           "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet", "--no-plots", *extra]
    if not wait:
        return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT)


@pytest.fixture(scope="module")
def serial(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("mc") / "serial"
    r = montecarlo(out, fmu_dir, "--serial")
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    with dask_cluster(tmp_path_factory.mktemp("cluster")) as c:
        yield c


def test_a_campaign_on_a_scheduler_and_two_workers_equals_the_serial_one(serial, cluster, fmu_dir, tmp_path):
    pids = _worker_pids(cluster.address, 2)
    t0 = time.perf_counter()
    r = montecarlo(tmp_path / "cluster", fmu_dir, "--scheduler", cluster.address)
    print(f"\ncampaign on the cluster: {RUNS} runs in {time.perf_counter() - t0:.1f} s")
    assert r.returncode == 0, r.stderr + cluster.log_tail()
    assert "Traceback" not in r.stderr and "warning" not in r.stderr, r.stderr  # BLAS threads: the nanny's 1
    assert f"2 dask workers at {cluster.address}" in r.stderr
    assert _table(tmp_path / "cluster") == _table(serial)
    s = json.loads((tmp_path / "cluster" / "summary.json").read_text())
    assert s["execution"]["mode"] == "scheduler" and s["execution"]["workers"] == 2
    assert s["execution"]["address"] == cluster.address
    with open(tmp_path / "cluster" / RUNS_FILE, newline="") as fh:
        used = {row["worker"].rsplit(":", 1)[1] for row in csv.DictReader(fh)}
    assert used == {str(p) for p in pids.values()}  # both worker processes ran runs
    for d in cluster.dirs:  # each worker had its own copy of the system, removed at the end of the campaign
        assert not list((d / "tmp").glob("rdv-montecarlo-*.ssp")), list((d / "tmp").iterdir())
        assert not list((d / "tmp").glob("rdv_mc_run_*"))


def _wait_for_a_row(proc, out):
    """Until the campaign in ``proc`` has a run on disk in ``out`` (the header and one row)."""
    deadline = time.monotonic() + TIMEOUT
    while not ((out / RUNS_FILE).exists() and (out / RUNS_FILE).read_bytes().count(b"\n") >= 2):
        assert proc.poll() is None, proc.stderr.read()
        assert time.monotonic() < deadline
        time.sleep(0.02)


def test_a_worker_killed_in_a_run_is_replaced_and_the_table_is_the_same(serial, cluster, fmu_dir, tmp_path):
    """SIGKILL one worker process once rows are on disk; its nanny starts a new one, which gets the system from
    the scheduler (the upload plugin); the run it was in is done again (the scheduler's allowed failures)."""
    pids = _worker_pids(cluster.address, 2)
    out = tmp_path / "killed"
    proc = montecarlo(out, fmu_dir, "--scheduler", cluster.address, wait=False)
    try:
        _wait_for_a_row(proc, out)
        victim = sorted(pids.values())[0]
        os.kill(victim, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=TIMEOUT)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, stderr + cluster.log_tail()
    assert "Traceback" not in stderr, stderr
    assert _table(out) == _table(serial)
    with open(out / RUNS_FILE, newline="") as fh:
        used = {int(row["worker"].rsplit(":", 1)[1]) for row in csv.DictReader(fh)}
    assert used - set(pids.values()), "no run was done by the new worker process"
    _worker_pids(cluster.address, 2)  # the nanny replaced the killed process


def test_a_lost_scheduler_ends_the_campaign_with_a_clear_error_and_it_resumes_elsewhere(serial, fmu_dir,
                                                                                         tmp_path):
    out = tmp_path / "lost"
    with dask_cluster(tmp_path / "c1") as c:
        _worker_pids(c.address, 2)
        proc = montecarlo(out, fmu_dir, "--scheduler", c.address, wait=False)
        try:
            _wait_for_a_row(proc, out)
            os.killpg(c.procs[0].pid, signal.SIGKILL)  # the scheduler
            t0 = time.monotonic()
            stdout, stderr = proc.communicate(timeout=TIMEOUT)
            print(f"\nthe campaign ended {time.monotonic() - t0:.1f} s after its scheduler was killed")
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    assert proc.returncode == 1, stderr
    assert "Traceback" not in stderr, stderr
    assert (f"rendezvous: error: lost the dask scheduler at {c.address}" in stderr
            and "run the same command again to resume" in stderr), stderr
    done = len(_table(out)) - 1
    assert 1 <= done < RUNS
    s = json.loads((out / "summary.json").read_text())  # the summary of what finished is written
    assert s["complete"] is False and s["finished"] == done
    with dask_cluster(tmp_path / "c2") as c:  # the same command on another cluster: the rest of the runs
        _worker_pids(c.address, 2)
        r = montecarlo(out, fmu_dir, "--scheduler", c.address)
    assert r.returncode == 0, r.stderr
    assert _table(out) == _table(serial)
    assert json.loads((out / "summary.json").read_text())["execution"]["runs_resumed"] == done


def test_workers_with_other_code_are_refused_and_other_versions_warned_about():
    from orchestrator.campaign.execute import ClusterError, _check_workers
    from orchestrator.campaign.worker import _probe

    mine = _probe()
    logs = []
    _check_workers({"tcp://a:1": dict(mine), "tcp://b:1": dict(mine, numpy="0.0", OPENBLAS_NUM_THREADS="4")},
                   logs.append)
    assert len(logs) == 2 and "numpy 0.0" in logs[0] and "OPENBLAS_NUM_THREADS=1" in logs[1], logs
    with pytest.raises(ClusterError, match=r"1 of 2 dask worker\(s\) run other code than this client \(worker "
                                           r"tcp://b:1: rendezvous-fmu 0.0.9 code 000000000000, here"):
        _check_workers({"tcp://a:1": mine, "tcp://b:1": dict(mine, version="0.0.9", code="0" * 64)}, logs.append)
    with pytest.raises(ClusterError, match="2 of 2 dask worker.* cannot import .*No module named 'models'"):
        _check_workers({"a": ModuleNotFoundError("No module named 'models'"), "b": ImportError("x")}, logs.append)


@pytest.mark.parametrize("where", ["worker", "scheduler"])
def test_a_worker_or_scheduler_without_the_project_is_refused_before_any_run(fmu_dir, tmp_path, where):
    """The workers import orchestrator.campaign to run, and the scheduler to unpickle the tasks."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(NO_PROJECT)
    env = {"PYTHONPATH": str(site)}
    with dask_cluster(tmp_path / "c", workers=1, **{f"{where}_env": env}) as c:
        _worker_pids(c.address, 1)
        r = montecarlo(tmp_path / "out", fmu_dir, "--scheduler", c.address)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    who = "1 of 1 dask worker(s)" if where == "worker" else "the dask scheduler"
    assert f"rendezvous: error: {who} cannot import this project's orchestrator.campaign" in r.stderr, \
        r.stderr
    assert "No module named 'orchestrator'" in r.stderr and "install this client's rendezvous-fmu" in r.stderr, r.stderr
    assert _table(tmp_path / "out")[1:] == []  # no run


@pytest.mark.parametrize("address, status, message", [
    ("tcp://127.0.0.1:{port}", 1, "cannot connect to the dask scheduler at tcp://127.0.0.1:{port}: connection "
                                  "refused: no scheduler listens on port {port} of 127.0.0.1"),
    ("127.0.0.1:{port}", 1, "connection refused"),
    ("tcp://127.0.0.1:port", 2, "not a dask scheduler address (e.g. tcp://head-node:8786): the port must be a number"),
    ("http://127.0.0.1:{port}", 2, "unknown protocol 'http'"),
])
def test_a_bad_scheduler_address_is_a_clear_error(fmu_dir, tmp_path, address, status, message):
    port = _free_port()  # nothing listens there
    t0 = time.monotonic()
    r = montecarlo(tmp_path / "out", fmu_dir, "--scheduler", address.format(port=port))
    assert r.returncode == status, r.stderr
    assert message.format(port=port) in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) <= 3, r.stderr
    print(f"\n{address}: exit {r.returncode} after {time.monotonic() - t0:.1f} s")
