"""Running a campaign: in this process or on dask (a LocalCluster or an existing scheduler), the lock on
the output folder, SIGTERM as an interrupt, and :func:`run_campaign`, which ties plan, table, execution and
summary together."""

from __future__ import annotations

import itertools
import json
import os
import sys
import threading
import time
from dataclasses import dataclass, field

from ..interrupts import Interrupts
from .common import BLAS_ENV, CAMPAIGN_FILE, DEFAULT_RUN_TIMEOUT, RUNS_FILE, CampaignError, metric_names
from .plan import plan_campaign
from .summary import summarize, write_outputs
from .table import RunTable
from .worker import _clean, _forget, _probe, _remove_dead_leftovers, _remove_leftovers, run_one


@dataclass
class Execution:
    mode: str  # "serial", "local-cluster", "scheduler"
    workers: int = 0
    address: str | None = None
    worker_info: dict = field(default_factory=dict)


IN_FLIGHT_PER_WORKER = 2  # dask: at most this many submitted runs per worker (at least MIN_IN_FLIGHT)
MIN_IN_FLIGHT = 4


def _run_serial(plan, jobs, on_row, execution):
    """``jobs``: an iterator of ``(row, task)``, pulled one at a time."""
    execution.workers = 1
    for row, task in jobs:
        res = run_one(task, plan.ssp_path)
        if res["status"] == "interrupted":
            raise KeyboardInterrupt
        on_row(plan.finish_row(row, res))


def _run_dask(plan, jobs, on_row, execution, workers, scheduler, log):
    """``jobs``: an iterator of ``(row, task)``, pulled in bounded batches: at most
    ``max(MIN_IN_FLIGHT, IN_FLIGHT_PER_WORKER * workers)`` runs are submitted and not yet finished, one more
    submitted as each finishes (so neither this client nor the scheduler holds every run of a long campaign)."""
    import logging
    import uuid

    from distributed import Client, LocalCluster, as_completed

    cluster = scratch = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except Exception as exc:
            raise RuntimeError(f"cannot connect to the dask scheduler at {scheduler}: {type(exc).__name__}: "
                               f"{exc}") from None
        execution.address = scheduler
    else:
        # the worker processes inherit an ignored SIGINT: Ctrl-C interrupts this client, which closes the
        # cluster, instead of printing a traceback from every worker
        import signal

        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            import dask

            # a run whose worker died (killed by its watchdog, a crash in native code) is a result, not retried;
            # the workers log nothing below CRITICAL: a heartbeat lost while the cluster closes (an interrupt) is
            # no news, and a failing run is reported in its row
            import tempfile

            # the workers' scratch space in a folder of this campaign's own, removed with the cluster
            scratch = tempfile.mkdtemp(prefix=f"rdv_dask_{os.getpid()}_")
            with dask.config.set({"distributed.scheduler.allowed-failures": 0, "temporary-directory": scratch}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL, env=dict(BLAS_ENV),
                                       local_directory=scratch)
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        client = Client(cluster)
        execution.address = cluster.scheduler_address
    try:
        try:
            info = client.run(_probe)
        except Exception as exc:
            raise RuntimeError(f"the dask workers cannot run orchestrator.campaign ({type(exc).__name__}: {exc}); "
                               "install this project (pip install -e .) in every worker's environment") from None
        execution.worker_info = info
        execution.workers = len(info)
        pys = sorted({i["python"] for i in info.values()})
        log(f"montecarlo: {len(info)} dask worker{'s' if len(info) != 1 else ''} at {execution.address} "
            f"(Python {', '.join(pys)})")
        if not info:
            log("montecarlo: warning: the cluster has no workers yet: the runs wait for some")
        threads = [w for w, i in info.items() if i["OPENBLAS_NUM_THREADS"] != "1"]
        if threads:
            log(f"montecarlo: warning: {len(threads)} worker(s) without OPENBLAS_NUM_THREADS=1: start them with it "
                "(BLAS threads only contend on these small matrices)")
        with open(plan.ssp_path, "rb") as fh:
            data = client.scatter(fh.read(), broadcast=bool(info), hash=False)
        token = uuid.uuid4().hex[:8]
        limit = max(MIN_IN_FLIGHT, IN_FLIGHT_PER_WORKER * execution.workers)
        futures = {}

        def submit(row, task):
            f = client.submit(run_one, task, data, key=f"rdv-montecarlo-{plan.sha256[:8]}-{token}-run-{task['run']}",
                              pure=False, priority=-task["run"])
            futures[f] = (row, task, time.monotonic())
            return f

        jobs = iter(jobs)
        pending = as_completed([submit(row, task) for row, task in itertools.islice(jobs, limit)])
        for f in pending:
            row, task, submitted = futures.pop(f)
            for nxt in itertools.islice(jobs, 1):  # keep the window full: one in for one out
                pending.add(submit(*nxt))
            if f.status == "finished":
                res = f.result()
            else:  # the worker died (its watchdog killed a run stuck in native code, a crash, out of memory)
                exc = f.exception()
                res = {"run": row["run"], "status": "failed", "metrics": {}, "end_time_s": None, "wall_time_s": None,
                       "error": _clean(f"dask: {type(exc).__name__}: {exc}")}
                limit = task.get("timeout")
                if type(exc).__name__ == "KilledWorker" and limit and time.monotonic() - submitted >= limit:
                    res.update(status="timed out", error=f"timed out: still running after {limit:g} s "
                                                         "(--run-timeout), stuck in native code: its worker "
                                                         "process was ended")
            f.release()
            if res["status"] == "interrupted":  # a worker got the terminal's SIGINT: not a result
                continue
            on_row(plan.finish_row(row, res))
        try:
            client.run(_forget, plan.sha256, on_error="ignore")  # the workers' cached copies of the system
        except Exception:  # noqa: BLE001 - best effort: a worker may be gone
            pass
    finally:
        try:
            client.close()
        finally:
            if cluster is not None:
                cluster.close()
                for i in execution.worker_info.values():  # after an interrupt: what local workers left
                    _remove_leftovers(plan.sha256, i["pid"])
            if scratch is not None:
                import shutil

                shutil.rmtree(scratch, ignore_errors=True)


class _Lock:
    """An exclusive lock on DIR (another campaign writing the same table would corrupt it)."""

    def __init__(self, out_dir):
        self.path = os.path.join(out_dir, ".lock")
        self.fh = None

    def __enter__(self):
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return self
        while True:
            self.fh = open(self.path, "w")
            try:
                fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                self.fh.close()
                self.fh = None
                raise CampaignError([f"{os.path.dirname(self.path)}: another campaign is running in this "
                                     "folder"]) from None
            try:  # the file we locked is still the lock (not one the previous holder removed meanwhile)
                if os.fstat(self.fh.fileno()).st_ino == os.stat(self.path).st_ino:
                    return self
            except FileNotFoundError:
                pass
            self.fh.close()

    def __exit__(self, *a):
        if self.fh:
            try:  # removed while still held: no .lock is left behind
                os.remove(self.path)
            except OSError:
                pass
            self.fh.close()
            self.fh = None


@dataclass
class CampaignResult:
    summary: dict
    rows: list
    files: list
    complete: bool
    interrupted: bool
    out_dir: str


def run_campaign(system, runs, seed, dispersion=None, out_dir=None, workers=None, scheduler=None, serial=False,
                 stop_time=None, step=None, algorithm=None, sets=(), replaces=(), fmu_dir="build/fmus",
                 progress=True, plots=True, retry_failed=False, log=None, run_timeout=DEFAULT_RUN_TIMEOUT,
                 _stop_after=None) -> CampaignResult:
    """Run (or resume) a campaign; see the module docstring.

    ``workers``: LocalCluster worker processes (default: one per core); ``scheduler``: the address of
    an existing dask scheduler; ``serial``: in this process, no dask. ``retry_failed`` runs again the
    runs recorded as failed. ``run_timeout`` [s]: a run still going after that wall time is stopped and
    recorded as ``timed out`` (None: no limit). ``_stop_after`` (tests): raise KeyboardInterrupt after that
    many new rows.
    """
    from ..progress import ProgressBar

    log = log or (lambda m: print(m, file=sys.stderr))
    modes = [bool(serial), scheduler is not None, workers is not None]
    if sum(modes) > 1:
        raise CampaignError(["give at most one of --serial, --workers and --scheduler"])
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise CampaignError([f"--workers {workers!r}: must be an integer >= 1"])
    if run_timeout is not None and not (isinstance(run_timeout, (int, float)) and 0 < run_timeout < float("inf")):
        raise CampaignError([f"--run-timeout {run_timeout!r}: must be a finite number of seconds > 0"])
    _remove_dead_leftovers()
    wall0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    out_dir = out_dir or os.path.join("results", "montecarlo", os.path.splitext(os.path.basename(str(system)))[0])
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise CampaignError([f"--out {out_dir}: exists and is not a folder"])
    os.makedirs(out_dir, exist_ok=True)
    with _Lock(out_dir):
        plan = plan_campaign(system, runs, seed, dispersion, out_dir, stop_time, step, algorithm, sets, replaces,
                             fmu_dir, log)
        table = RunTable(os.path.join(out_dir, RUNS_FILE), plan.columns, log)
        done = table.load()
        beyond = [r for r in done if r >= runs]
        if beyond:
            raise CampaignError([f"{out_dir} already holds runs up to index {max(beyond)}: give --runs "
                                 f"{max(beyond) + 1} or more (or use another --out)"])
        if retry_failed:
            again = [r for r, t in done.items() if t["status"] != "completed"]
            for r in again:
                del done[r]
            if again:
                log(f"montecarlo: running again {len(again)} failed run(s)")
                table.rewrite_sorted()
        _write_campaign(plan)
        n_resumed = len(done)  # every done run is < runs (checked above)
        n_todo = runs - n_resumed
        execution = Execution("serial" if serial else ("scheduler" if scheduler else "local-cluster"))
        if not serial and not scheduler:
            workers = min(workers or _cores(), max(1, n_todo))
        how = {"serial": "in this process", "scheduler": f"on the dask cluster at {scheduler}",
               "local-cluster": f"on a dask LocalCluster of {workers} worker process{'es' if workers != 1 else ''}"}
        if n_todo:
            log(f"montecarlo: {plan.name}: {runs} runs, seed {seed}, dispersion {plan.dispersion.source}; "
                + (f"{n_resumed} already done, " if n_resumed else "") + f"{n_todo} to run {how[execution.mode]}")
        else:
            execution.mode, execution.workers = "none", 0
            log(f"montecarlo: {plan.name}: all {runs} runs (seed {seed}) are already in {table.path}: nothing to "
                "run; the summary is written again")
        bar = ProgressBar(f"{plan.name} montecarlo") if progress else None
        interrupted = False
        n_new = [0]
        table.open()

        def on_row(row):
            table.append(row)
            n_new[0] += 1
            if bar:
                bar(len(table.rows), runs)
            if _stop_after is not None and n_new[0] >= _stop_after:
                raise KeyboardInterrupt

        try:
            with Interrupts():
                skip = set(done)  # the done runs' indices (an int each), not their rows

                def pull():  # lazy: each run is planned when the executor pulls it
                    for row, task in plan.tasks(skip):
                        if task is None:  # no draw possible within the bounds: a failed run, recorded
                            on_row(dict(row, **{m: None for m in metric_names()}))
                        else:
                            yield row, dict(task, timeout=run_timeout)

                jobs = pull()
                first = next(jobs, None)  # none at all (every run done or its draw failed): no executor
                if first is not None:
                    jobs = itertools.chain([first], jobs)
                    if serial:
                        _run_serial(plan, jobs, on_row, execution)
                    else:
                        _run_dask(plan, jobs, on_row, execution, workers, scheduler, log)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            table.close()
        complete = len(table.rows) >= runs
        if complete:
            table.rewrite_sorted()
        wall = time.perf_counter() - wall0
        rows = table.values()
        session = {"started": started, "mode": execution.mode, "workers": execution.workers,
                   "address": execution.address, "runs": n_new[0], "wall_time_s": wall,
                   "ended": "interrupted" if interrupted else ("complete" if complete else "incomplete")}
        sessions = _write_campaign(plan, session if n_new[0] or not complete else None)["sessions"]
        summary = summarize(plan, rows, execution, wall, n_new[0], n_resumed, complete)
        summary["sessions"] = sessions
        files = write_outputs(plan, rows, summary, plots)
        if interrupted:
            log(f"montecarlo: interrupted: {len(table.rows)} of {runs} runs are in {table.path}; run the same "
                "command again to resume")
        elif not complete:
            log(f"montecarlo: {runs - len(table.rows)} run(s) did not finish; run the same command again to resume")
        return CampaignResult(summary, rows, [table.path] + files, complete, interrupted, out_dir)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _write_campaign(plan, session=None) -> dict:
    """Write ``campaign.json`` (identity, runs, nominal values, and one entry per session); return it."""
    doc = {"identity": plan.identity, "runs": plan.runs, "system": plan.system,
           "dispersion_source": plan.dispersion.source, "nominal": plan.nominal,
           "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "sessions": []}
    p = os.path.join(plan.out_dir, CAMPAIGN_FILE)
    if os.path.exists(p):
        with open(p) as fh:
            old = json.load(fh)
        doc["created"] = old.get("created", doc["created"])
        doc["sessions"] = old.get("sessions", [])
    if session:
        doc["sessions"].append(session)
    with open(p + ".tmp", "w") as fh:
        json.dump(doc, fh, indent=2, allow_nan=True)
    os.replace(p + ".tmp", p)
    return doc
