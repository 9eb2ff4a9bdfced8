"""Running a campaign: in this process or on dask (a LocalCluster or an existing scheduler), the lock on
the output folder, SIGTERM as an interrupt, and :func:`run_campaign`, which ties plan, table, execution and
summary together."""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import platform
import sys
import threading
import time
from dataclasses import dataclass, field

from ..interrupts import Interrupts, deferred, remove_tree
from .. import BLAS_ENV
from .common import CAMPAIGN_FILE, DEFAULT_RUN_TIMEOUT, RUNS_FILE, CampaignError, metric_names
from .plan import plan_campaign
from .summary import summarize, write_outputs
from .table import RunTable
from .worker import _clean, _probe, _remove_dead_leftovers, _remove_leftovers, run_one
from ..errors import RendezvousError
from ..files import output_folder, write_replacing


@dataclass
class Execution:
    mode: str  # "serial", "local-cluster", "scheduler"
    workers: int = 0
    address: str | None = None
    worker_info: dict = field(default_factory=dict)
    #: ``time.perf_counter()`` at ``start`` (the call), ``planned`` (system packed and checked) and ``ready``
    #: (the executor can take runs: cluster started or connected, workers probed, the system sent to them)
    times: dict = field(default_factory=dict)


#: ``--scheduler``: at most this many runs submitted and unfinished per worker thread (at least MIN_IN_FLIGHT), so
#: that each worker has its next run at hand, over the network, when one ends. A LocalCluster: one per worker,
#: so that a worker process that dies was running the one run it held (that run is the result, not a run queued
#: behind it); the wait for the next run is a loopback round trip (about 5 ms, measured).
IN_FLIGHT_PER_WORKER = 2
MIN_IN_FLIGHT = 4


def _run_serial(plan, jobs, on_row, execution):
    """``jobs``: an iterator of ``(row, task)``, pulled one at a time."""
    execution.workers = 1
    execution.times["ready"] = time.perf_counter()
    for row, task in jobs:
        res = run_one(task, plan.ssp_path)
        if res["status"] == "interrupted":
            raise KeyboardInterrupt
        on_row(plan.finish_row(row, res))


#: seconds: the scheduler of ``--scheduler`` must accept the connection and answer within this
CONNECT_TIMEOUT = 20.0


class ClusterError(RendezvousError, RuntimeError):
    """The dask cluster cannot run the campaign: its scheduler is unreachable, a worker lacks this project (or has
    another version of it), the connection was lost. The runs already in the table stay; the CLI says it in one
    line, with exit status 1."""


def _scheduler_address(scheduler) -> str:
    """``--scheduler`` as a dask address (``host:port`` and ``tcp://host`` get ``tcp://`` and port 8786), checked:
    a TCP address must accept a connection (fast failure, naming the problem, instead of dask's retries)."""
    import socket

    from distributed.comm import parse_address
    from distributed.comm.addressing import parse_host_port, unparse_host_port
    from distributed.comm.registry import backends

    text = str(scheduler).strip()
    bad = f"--scheduler {scheduler!r}: not a dask scheduler address (e.g. tcp://head-node:8786)"
    try:
        proto, loc = parse_address(text, strict=False)
    except ValueError as exc:
        raise CampaignError([f"{bad}: {exc}"]) from None
    if proto not in backends:
        raise CampaignError([f"{bad}: unknown protocol {proto!r} (known: {', '.join(sorted(backends))})"])
    if proto not in ("tcp", "tls"):
        return text
    try:
        host, port = parse_host_port(loc, default_port=8786)
    except ValueError:
        raise CampaignError([f"{bad}: the port must be a number"]) from None
    if not host or not (0 < int(port) < 65536):
        raise CampaignError([f"{bad}: " + ("no host" if not host else f"port {port} out of range")])
    address = f"{proto}://{unparse_host_port(host, port)}"
    where = f"cannot connect to the dask scheduler at {address}"
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT).close()
    except socket.gaierror as exc:
        raise ClusterError(f"{where}: unknown host {host!r} ({exc.strerror})") from None
    except ConnectionRefusedError:
        raise ClusterError(f"{where}: connection refused: no scheduler listens on port {port} of {host} "
                           f"(start one there with 'dask scheduler --port {port}')") from None
    except (TimeoutError, socket.timeout):
        raise ClusterError(f"{where}: no answer within {CONNECT_TIMEOUT:g} s (the wrong host, or a firewall)") \
            from None
    except OSError as exc:
        raise ClusterError(f"{where}: {exc.strerror or exc}") from None
    return address


def _check_workers(info, log, what="dask worker(s)"):
    """Refuse workers (or the scheduler) that cannot run the campaign: without this project, or with another
    version of its code. Warn about those that would give other last bits (numpy, scipy, Python, another
    machine type than the FMU binaries') or that run BLAS threads. ``info``: ``{name: _probe() or exception}``."""
    from .worker import _probe

    mine = _probe(fresh=True)
    n = f"{{}} of {len(info)} {what}" if len(info) > 1 or what.endswith("(s)") else what
    install = (f"install this client's rendezvous-fmu {mine['version']} (pip install of the same wheel, or of a "
               f"checkout of the same commit: see docs/montecarlo.md) in the Python {mine['python']} of every worker "
               "and of the scheduler")
    label = (lambda w: f"worker {w}") if what == "dask worker(s)" else (lambda w: w)
    missing = {w: i for w, i in info.items() if isinstance(i, BaseException)}
    if missing:
        w, exc = next(iter(missing.items()))
        raise ClusterError(f"{n.format(len(missing))} cannot import this project's orchestrator.campaign "
                           f"({label(w)}: {type(exc).__name__}: {_clean(exc)}); {install}")
    other = {w: i for w, i in info.items() if i.get("code") != mine["code"]}
    if other:
        w, i = next(iter(other.items()))
        raise ClusterError(f"{n.format(len(other))} run other code than this client ({label(w)}: rendezvous-fmu "
                           f"{i.get('version')} code {str(i.get('code'))[:12]}, here {mine['version']} code "
                           f"{mine['code'][:12]}): {install}, so that every run is computed the same way")
    if what != "dask worker(s)":
        return
    for key in ("python", "numpy", "scipy", "machine"):
        odd = sorted({str(i.get(key)) for i in info.values() if i.get(key) != mine[key]})
        if odd:
            log(f"montecarlo: warning: worker(s) with {key} {', '.join(odd)} (here {mine[key]}): their runs may "
                "differ from this machine's in the last bits" + (", and the FMU binaries are built for "
                                                                  f"{mine['machine']}" if key == "machine" else ""))
    threads = [w for w, i in info.items() if i["OPENBLAS_NUM_THREADS"] != "1"]
    if threads:
        log(f"montecarlo: warning: {len(threads)} worker(s) without OPENBLAS_NUM_THREADS=1: start them with it "
            "(BLAS threads only contend on these small matrices)")


def _result(f, row, task, submitted, execution) -> dict:
    """A finished dask future as a run's result; a worker that died in the run (as many times as the scheduler
    allows) is a result too. Raises :class:`ClusterError` when the cluster, not the run, failed."""
    if f.status == "finished":
        return f.result()
    if f.status == "cancelled":  # the client lost its scheduler
        raise ClusterError(f"lost the dask scheduler at {execution.address} (run {row['run']} cancelled): "
                           "the finished runs are in the table; run the same command again to resume")
    exc = f.exception()
    if type(exc).__name__ != "KilledWorker":  # not the run's doing: a worker that cannot run it
        raise ClusterError(f"dask could not run run {row['run']}: {type(exc).__name__}: {_clean(exc)}")
    # its watchdog killed a run stuck in native code, a crash, out of memory
    res = {"run": row["run"], "status": "failed", "metrics": {}, "end_time_s": None, "wall_time_s": None,
           "error": _clean(f"dask: {type(exc).__name__}: {exc}")}
    limit = task.get("timeout")
    if limit and time.monotonic() - submitted >= limit:
        res.update(status="timed out", error=f"timed out: still running after {limit:g} s (--run-timeout), stuck "
                                             "in native code: its worker process was ended")
    return res


def _run_dask(plan, jobs, on_row, execution, workers, scheduler, log):
    """``jobs``: an iterator of ``(row, task)``, pulled in bounded batches: on a LocalCluster one run per worker,
    on an existing cluster at most ``max(MIN_IN_FLIGHT, IN_FLIGHT_PER_WORKER * threads)`` (``threads``: the
    cluster's worker threads at that moment, so workers that join later get runs) submitted and not yet finished,
    more submitted as runs finish (so neither this client nor the scheduler holds every run of a long campaign).

    The system reaches the workers through a worker plugin (:mod:`.upload`) that the scheduler keeps for the
    session and hands to every worker, present and future; each task carries only the system's hash."""
    import logging
    import uuid

    from distributed import Client, LocalCluster, wait
    from distributed.utils import silence_logging_cmgr

    from .upload import SystemUpload

    cluster = scratch = None
    # dask's tracebacks on a lost connection: the campaign says it in one line. dask's own silencing, as a
    # LocalCluster(silence_logs=...) does for its life: distributed's log handlers at CRITICAL, restored at the end
    quiet = contextlib.ExitStack()
    if scheduler:
        address = _scheduler_address(scheduler)
        quiet.enter_context(silence_logging_cmgr(logging.CRITICAL))
        try:
            client = Client(address, timeout=f"{CONNECT_TIMEOUT:g}s")
        except Exception as exc:  # noqa: BLE001 - something answers there, but not a dask scheduler
            quiet.close()
            raise ClusterError(f"cannot connect to the dask scheduler at {address}: {type(exc).__name__}: "
                               f"{exc}") from None
        execution.address = address
    else:
        # the worker processes inherit an ignored SIGINT: Ctrl-C interrupts this client, which closes the
        # cluster, instead of printing a traceback from every worker
        import signal

        main = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            import dask

            # a run whose worker died (killed by its watchdog, a crash in native code) is a result, not retried
            # (each worker holds only the run it runs: see IN_FLIGHT_PER_WORKER); the workers log nothing below
            # CRITICAL: a heartbeat lost while the cluster closes (an interrupt) is no news, and a failing run is
            # reported in its row
            import tempfile

            # the workers' scratch space in a folder of this campaign's own, removed with the cluster
            with deferred():  # made and owned at once: an interrupt cannot fall between
                scratch = tempfile.mkdtemp(prefix=f"rdv_dask_{os.getpid()}_")
            with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                                  "temporary-directory": scratch}):
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, silence_logs=logging.CRITICAL, env=dict(BLAS_ENV),
                                       local_directory=scratch)
        except BaseException:  # an interrupt while the cluster starts: its scratch folder goes too
            if scratch is not None:
                remove_tree(scratch)
            raise
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        client = Client(cluster)
        execution.address = cluster.scheduler_address
    plugin = None
    try:
        if scheduler:  # the scheduler unpickles the tasks: it needs this project too (a LocalCluster's is here)
            try:
                sched = client.run_on_scheduler(_probe)
            except Exception as exc:  # noqa: BLE001 - it cannot import orchestrator.campaign, or refuses pickles
                sched = exc
            _check_workers({f"scheduler {execution.address}": sched}, log, "the dask scheduler")
        try:
            info = client.run(_probe, on_error="return")
        except Exception as exc:  # noqa: BLE001 - a worker lost while answering, ...
            raise ClusterError(f"the dask workers at {execution.address} did not answer the probe "
                               f"({type(exc).__name__}: {_clean(exc)})") from None
        _check_workers(info, log)
        execution.worker_info = info
        execution.workers = len(info)
        pys = sorted({i["python"] for i in info.values()})
        log(f"montecarlo: {len(info)} dask worker{'s' if len(info) != 1 else ''} at {execution.address} "
            f"(Python {', '.join(pys)})")
        if not info:
            log("montecarlo: warning: the cluster has no workers yet: the runs wait for some")
        token = uuid.uuid4().hex[:8]
        with open(plan.ssp_path, "rb") as fh:
            plugin = SystemUpload(f"rdv-montecarlo-{plan.sha256[:12]}-{token}", plan.sha256, fh.read())
        answers = client.register_plugin(plugin, name=plugin.name) or {}
        failed = {w: a for w, a in answers.items() if isinstance(a, dict) and a.get("status") != "OK"}
        if failed:
            w, a = next(iter(failed.items()))
            raise ClusterError(f"could not send the system to {len(failed)} dask worker(s) (worker {w}: "
                               f"{a.get('exception_text') or a.get('text') or a})")
        execution.times["ready"] = time.perf_counter()
        futures = {}

        def window():
            threads = None
            if client.status == "running":  # not while it reconnects: the futures say what became of it
                try:  # the cluster's worker threads now: workers that join later get runs too
                    threads = client.scheduler_info(n_workers=0).get("total_threads")
                except Exception:  # noqa: BLE001 - the scheduler just went away
                    pass
            threads = execution.workers if threads is None else threads
            if cluster is not None:  # a LocalCluster: one run per live worker process
                return max(1, threads)
            return max(MIN_IN_FLIGHT, IN_FLIGHT_PER_WORKER * threads)

        def submit(row, task):
            f = client.submit(run_one, task, None, key=f"rdv-montecarlo-{plan.sha256[:8]}-{token}-run-{task['run']}",
                              pure=False, priority=-task["run"])
            futures[f] = (row, task, time.monotonic())

        from distributed.client import FuturesCancelledError
        from distributed.comm import CommClosedError

        jobs = iter(jobs)
        more = True
        try:
            while True:
                if more:  # keep the window full
                    n = max(0, window() - len(futures))
                    for job in itertools.islice(jobs, n):
                        submit(*job)
                        n -= 1
                    more = n == 0
                if not futures:
                    break
                try:  # the window is looked at again at least every second (a worker back after a restart)
                    done = wait(list(futures), timeout=1.0, return_when="FIRST_COMPLETED").done
                except TimeoutError:
                    continue
                for f in sorted(done, key=lambda f: futures[f][1]["run"]):
                    row, task, submitted = futures.pop(f)
                    res = _result(f, row, task, submitted, execution)
                    f.release()
                    if res["status"] == "interrupted":  # a worker got the terminal's SIGINT: not a result
                        continue
                    on_row(plan.finish_row(row, res))
        except (CommClosedError, FuturesCancelledError) as exc:  # the scheduler went away (while this client talked
            # to it, or cancelling the runs in flight)
            raise ClusterError(f"lost the dask scheduler at {execution.address} ({_clean(exc)}): the finished runs "
                               "are in the table; run the same command again to resume") from None
    finally:
        try:
            if plugin is not None and client.status == "running":
                try:  # the workers remove their copies of the system (teardown)
                    client.unregister_worker_plugin(plugin.name)
                except Exception:  # noqa: BLE001 - best effort: a worker or the scheduler may be gone
                    pass
            client.close()
        finally:
            if cluster is not None:
                cluster.close()
                for i in execution.worker_info.values():  # after an interrupt: what local workers left
                    _remove_leftovers(plan.sha256, i["pid"])
            if scratch is not None:
                remove_tree(scratch)
            quiet.close()


class _Lock:
    """An exclusive lock on DIR (another campaign writing the same table would corrupt it): ``filelock``'s
    ``FileLock`` on ``DIR/.lock`` (``flock`` on POSIX, ``LockFileEx`` on Windows), tried once."""

    def __init__(self, out_dir):
        from filelock import FileLock

        self.path = os.path.join(out_dir, ".lock")
        self.lock = FileLock(self.path, timeout=0)

    def __enter__(self):
        from filelock import Timeout

        try:
            self.lock.acquire()
        except Timeout:
            raise CampaignError([f"{os.path.dirname(self.path)}: another campaign is running in this "
                                 "folder"]) from None
        return self

    def __exit__(self, *a):
        try:  # removed while still held, so that no .lock is left behind (a campaign that opened this file
            # meanwhile and locks it after the release sees an unlinked file and does not take it: filelock)
            os.remove(self.path)
        except OSError:  # Windows: an open file cannot be removed, and filelock removes it on release
            pass
        self.lock.release()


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
                 allow_mismatch=False, command=None) -> CampaignResult:
    """Run (or resume) a campaign; see the module docstring.

    ``workers``: LocalCluster worker processes (default: one per core); ``scheduler``: the address of
    an existing dask scheduler; ``serial``: in this process, no dask. ``retry_failed`` runs again the
    runs recorded as failed. ``run_timeout`` [s]: a run still going after that wall time is stopped and
    recorded as ``timed out`` (None: no limit). ``command``: the
    command line, recorded in the session's entry of ``campaign.json`` with the versions and the platform
    (what produced the rows; ``components`` there names each FMU's sha256 and GUID).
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
    output_folder(out_dir)
    with _Lock(out_dir):
        plan = plan_campaign(system, runs, seed, dispersion, out_dir, stop_time, step, algorithm, sets, replaces,
                             fmu_dir, log, allow_mismatch=allow_mismatch)
        t_planned = time.perf_counter()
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
        execution = Execution("serial" if serial else ("scheduler" if scheduler else "local-cluster"),
                              times={"start": wall0, "planned": t_planned})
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
        lost = None
        n_new = [0]
        table.open()

        def on_row(row):
            table.append(row)
            n_new[0] += 1
            if bar:
                bar(len(table.rows), runs)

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
        except ClusterError as exc:  # the table and the summary are written first, then it is the error
            lost = exc
        finally:
            table.close()
        complete = len(table.rows) >= runs
        if complete:
            table.rewrite_sorted()
        wall = time.perf_counter() - wall0
        rows = table.values()
        from ..results.record import versions

        session = {"started": started, "mode": execution.mode, "workers": execution.workers,
                   "address": execution.address, "runs": n_new[0], "wall_time_s": wall,
                   "ended": "interrupted" if interrupted else ("complete" if complete else "incomplete"),
                   "command": list(command) if command else None,
                   "versions": versions(), "platform": platform.platform()}
        sessions = _write_campaign(plan, session if n_new[0] or not complete else None)["sessions"]
        summary = summarize(plan, rows, execution, wall, n_new[0], n_resumed, complete)
        summary["sessions"] = sessions
        # interrupted: the table and the summary, not the plots (the user wants the prompt back; the next run,
        # which resumes anyway, draws them)
        files = write_outputs(plan, rows, summary, plots and not interrupted)
        if lost is not None:
            raise lost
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
           "components": plan.components, "dispersion_source": plan.dispersion.source, "nominal": plan.nominal,
           "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "sessions": []}
    p = os.path.join(plan.out_dir, CAMPAIGN_FILE)
    if os.path.exists(p):
        with open(p) as fh:
            old = json.load(fh)
        doc["created"] = old.get("created", doc["created"])
        doc["sessions"] = old.get("sessions", [])
    if session:
        doc["sessions"].append(session)
    write_replacing(p, json.dumps(doc, indent=2, allow_nan=True))
    return doc
