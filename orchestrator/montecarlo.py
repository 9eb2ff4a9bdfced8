"""``rendezvous montecarlo``: dispersion campaigns of a system, run on dask.distributed.

Each run is a full co-simulation of the system's FMUs under this project's
master, with values drawn from a dispersion (:mod:`orchestrator.dispersion`;
default: the paper's 10 % state and parameter uncertainty with 1e-4
disturbances, plant dispersed, controller nominal). Run ``i`` draws from its
own generator, ``SeedSequence(seed, spawn_key=(i,))``: the same seed gives the
same campaign whatever the number of workers and the order in which runs
finish.

Execution
---------
* ``--workers K`` (default: one per core): a dask ``LocalCluster`` of K worker
  processes, one thread each (pythonfmu FMUs share their process's
  interpreter; each run instantiates fresh FMUs). ``OPENBLAS_NUM_THREADS=1``
  (and OMP/MKL) in every worker: the matrices are tiny, BLAS threads only
  contend.
* ``--scheduler ADDRESS``: an existing dask cluster, same code. The system is
  packed once into a self-contained SSP archive (``DIR/system.ssp``: SSD and
  FMUs), broadcast to the workers and cached there, so the workers need this
  project installed but no shared file system and no FMU build.
* ``--serial``: every run in this process, no dask (debugging; the reference
  the tests compare the clusters with).

Outputs in ``DIR``
------------------
``runs.csv``
    One row per run: ``run``, ``seed``, ``status`` (the master's: completed,
    failed, ...), ``success``, ``error``, the dispersed values (one column
    per variable), every metric, ``riccati_fallback_steps``, ``end_time_s``,
    ``wall_time_s``, ``cpu_time_s``, ``worker`` (host:pid). Rows are appended (flushed and fsynced) as runs finish,
    so a crash or an interrupt loses only the runs in flight; when the
    campaign is complete the file is rewritten sorted by run. Floats are
    written with ``repr`` (exact).
``campaign.json``, ``system.ssp``
    What the campaign is (system hash, seed, dispersion, step, stop time, ...)
    and the exact system it runs. Re-running the same command resumes: the
    finished runs are skipped; a different campaign in the same DIR is refused.
``summary.json``, ``summary.md``, ``histograms.png``, ``scatter_<metric>.png``
    Success rate (with a 95 % Wilson interval), percentiles of each metric
    over the completed runs, the failures with their errors, timings.

A run that fails (an FMU error, a diverged state, no stabilising Riccati
solution, an invalid dispersed value) is a row with ``status = failed`` and its
error; the campaign goes on.
"""

from __future__ import annotations

import os

# One BLAS thread (as the CLI): set before numpy is imported, in this process and, inherited, in the workers.
BLAS_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
for _var, _val in BLAS_ENV.items():
    os.environ.setdefault(_var, _val)

import argparse  # noqa: E402
import csv  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

from .ssp import SystemSpecError  # noqa: E402

RUNS_FILE = "runs.csv"
CAMPAIGN_FILE = "campaign.json"
SYSTEM_FILE = "system.ssp"
SUMMARY_JSON = "summary.json"
SUMMARY_MD = "summary.md"
FORMAT = 1
META_COLUMNS = ("run", "seed", "status", "success", "error")
TAIL_COLUMNS = ("end_time_s", "wall_time_s", "cpu_time_s", "worker")
#: Columns that differ between two executions of the same campaign (everything else is identical):
#: the run's wall time and CPU time [s] and the worker (host:pid) that ran it.
EXECUTION_COLUMNS = ("wall_time_s", "cpu_time_s", "worker")
#: Metrics plotted against the dispersed values (those that apply to the system).
KEY_METRICS = ("time_to_1m_s", "force_effort_kNs", "max_force_N", "settling_time_s", "torque_effort_Nms",
               "max_torque_Nm")
PERCENTILES = (5, 25, 50, 75, 95)


class CampaignError(SystemSpecError):
    """Bad campaign input, or a DIR that holds a different campaign (the CLI's exit status 2)."""


def metric_names() -> list:
    from models.metrics import METRIC_DOCS

    from .dispersion import EXTRA_METRICS

    return list(METRIC_DOCS) + list(EXTRA_METRICS)


# ----------------------------------------------------------------------------
# One run (in a worker, or in this process)
# ----------------------------------------------------------------------------
_CACHE = {}  # sha256 -> path of the system archive in this process
_LOCK = threading.Lock()  # one run at a time per process (pythonfmu FMUs share the interpreter)
_HOST = platform.node()


def _cached_path(sha256, pid) -> str:
    """Where a worker process keeps its copy of the system (one per process: no other writes or removes it)."""
    return os.path.join(tempfile.gettempdir(), f"rdv-montecarlo-{sha256[:20]}-{pid}.ssp")


def _system_file(system, sha256) -> str:
    """A path to the system archive: ``system`` itself, or its bytes cached once per process."""
    if isinstance(system, str):
        return system
    p = _CACHE.get(sha256)
    if p and os.path.exists(p):
        return p
    p = _cached_path(sha256, os.getpid())
    with open(p + ".tmp", "wb") as fh:
        fh.write(system)
    os.replace(p + ".tmp", p)
    _CACHE[sha256] = p
    return p


def _clean(msg, *paths) -> str:
    """An error message on one line, without this run's temporary paths (the same on every worker)."""
    msg = str(msg)
    for p in paths:
        if p:
            msg = msg.replace(p, SYSTEM_FILE if p.endswith(".ssp") else "<tmp>")
    msg = re.sub(re.escape(tempfile.gettempdir()) + r"/[^\s'\":,)]*", "<tmp>", msg)
    return " | ".join(x.strip() for x in msg.splitlines() if x.strip())


def run_one(task: dict, system) -> dict:
    """Run one dispersed co-simulation; never raises for a failing run (the failure is the result).

    Parameters
    ----------
    task : dict
        ``run``, ``sets`` (``--set`` texts), ``stop_time``, ``step``, ``algorithm``, ``sha256``.
    system : str or bytes
        The packed system (``.ssp``): a path, or its bytes (sent once to each dask worker).

    Returns
    -------
    dict
        ``run``, ``status``, ``error``, ``metrics``, ``riccati_fallback_steps``, ``end_time_s``,
        ``wall_time_s``. ``status`` is ``interrupted`` when the run was interrupted (not a result).
    """
    from .run import run_system

    with _LOCK:
        t0, c0 = time.perf_counter(), time.process_time()
        path = _system_file(system, task["sha256"])
        d = tempfile.mkdtemp(prefix=f"rdv_mc_run_{os.getpid()}_")
        out = {"run": task["run"], "status": "failed", "error": None, "metrics": {},
               "riccati_fallback_steps": None, "end_time_s": None}
        try:
            r = run_system(path, out_dir=d, stop_time=task["stop_time"], step=task["step"],
                           algorithm=task["algorithm"], sets=task["sets"], fmu_dir=d, progress=False, plots=False,
                           log=lambda m: None)
            out.update(status=r.result.status, metrics=dict(r.metrics), end_time_s=r.result.end_time,
                       error=None if r.result.error is None else _clean(r.result.error, path, d))
            ok = r.columns.get("controller.riccati_ok")
            if ok is not None and len(ok):
                out["riccati_fallback_steps"] = int((ok == 0).sum())
        except SystemSpecError as exc:  # a dispersed value the system rejects before running (NaN, wrong type)
            out["error"] = _clean("invalid input: " + "; ".join(exc.problems), path, d)
        except KeyboardInterrupt:
            out.update(status="interrupted", error="interrupted")
        except Exception as exc:  # noqa: BLE001 - a failed run is a result, not the end of the campaign
            out["error"] = _clean(f"{type(exc).__name__}: {exc}", path, d)
        finally:
            shutil.rmtree(d, ignore_errors=True)
        out["wall_time_s"] = time.perf_counter() - t0
        out["cpu_time_s"] = time.process_time() - c0
        out["worker"] = f"{_HOST}:{os.getpid()}"
        return out


def _remove_leftovers(sha256, pid):
    """Remove the system copy and the run folders a (stopped) worker process left in the temporary folder."""
    import glob

    for p in [_cached_path(sha256, pid)] + glob.glob(os.path.join(tempfile.gettempdir(), f"rdv_mc_run_{pid}_*")):
        if os.path.isdir(p):
            shutil.rmtree(p, ignore_errors=True)
        elif os.path.exists(p):
            try:
                os.remove(p)
            except OSError:
                pass


def _forget(sha256) -> int:
    """Remove this process's cached copy of a system archive (end of a campaign on a cluster)."""
    p = _CACHE.pop(sha256, None)
    if p and os.path.exists(p):
        os.remove(p)
        return 1
    return 0


def _probe() -> dict:
    """What a worker runs with (checked before a campaign on an existing cluster)."""
    import numpy

    return {"python": platform.python_version(), "numpy": numpy.__version__, "host": platform.node(),
            "pid": os.getpid(), "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")}


# ----------------------------------------------------------------------------
# The table of runs
# ----------------------------------------------------------------------------
def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return " | ".join(v.splitlines())
    return str(v)


def parse_cell(column: str, text: str):
    """A table cell back as a value (``None`` for an empty cell)."""
    if text == "":
        return None
    if column in ("run", "seed", "riccati_fallback_steps"):
        return int(text)
    if column == "success":
        return text == "true"
    if column in ("status", "error", "worker"):
        return text
    try:
        return float(text)
    except ValueError:
        return text


def read_table(path) -> tuple:
    """``(header, rows)`` of a runs table, rows as ``{column: value}`` sorted by run."""
    with open(path, newline="") as fh:
        r = csv.reader(fh)
        header = next(r)
        rows = [{c: parse_cell(c, x) for c, x in zip(header, line)} for line in r if len(line) == len(header)]
    return header, sorted(rows, key=lambda row: row["run"])


class RunTable:
    """``runs.csv``: append-only while the campaign runs (one flushed, fsynced line per run)."""

    def __init__(self, path, columns, log):
        self.path, self.columns, self.log = path, list(columns), log
        self.rows = {}  # run -> {column: text}
        self._fh = None

    def load(self) -> dict:
        """Read the finished runs, repairing a line cut by a crash; return ``{run: row texts}``."""
        if not os.path.exists(self.path):
            return self.rows
        with open(self.path, "rb") as fh:
            data = fh.read()
        if data and not data.endswith(b"\n"):  # a crash in the middle of a line: that run is redone
            cut = data.rfind(b"\n") + 1
            self.log(f"montecarlo: {self.path}: dropping an incomplete last line ({len(data) - cut} bytes)")
            with open(self.path, "r+b") as fh:
                fh.truncate(cut)
            data = data[:cut]
        lines = list(csv.reader(data.decode("utf-8").splitlines()))
        if not lines:
            return self.rows
        if lines[0] != self.columns:
            raise CampaignError([f"{self.path}: its columns are not this campaign's; use another --out"])
        for k, line in enumerate(lines[1:], start=2):
            if len(line) != len(self.columns):
                self.log(f"montecarlo: {self.path}:{k}: {len(line)} fields instead of {len(self.columns)}: ignored")
                continue
            try:
                run = int(line[0])
            except ValueError:
                self.log(f"montecarlo: {self.path}:{k}: run {line[0]!r} is not an integer: ignored")
                continue
            self.rows.setdefault(run, dict(zip(self.columns, line)))
        return self.rows

    def open(self):
        new = not os.path.exists(self.path) or os.path.getsize(self.path) == 0
        self._fh = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh, lineterminator="\n")
        if new:
            self._write(self.columns)

    def _write(self, cells):
        self._w.writerow(cells)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, row: dict):
        texts = {c: _cell(row.get(c)) for c in self.columns}
        self._write([texts[c] for c in self.columns])
        self.rows[row["run"]] = texts

    def close(self):
        if self._fh:
            self._fh.close()
            self._fh = None

    def rewrite_sorted(self):
        """Rewrite the file sorted by run (atomically)."""
        tmp = self.path + ".tmp"
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(self.columns)
            for run in sorted(self.rows):
                w.writerow([self.rows[run][c] for c in self.columns])
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path)

    def values(self) -> list:
        """The rows as values, sorted by run."""
        return [{c: parse_cell(c, t[c]) for c in self.columns} for _, t in sorted(self.rows.items())]


# ----------------------------------------------------------------------------
# Planning: the system, its nominal values, the campaign's identity
# ----------------------------------------------------------------------------
@dataclass
class Plan:
    system: str
    name: str
    out_dir: str
    ssp_path: str
    sha256: str
    dispersion: object
    loops: dict
    nominal: dict
    user_sets: list
    columns: list
    stop_time: float
    step: float
    algorithm: str
    seed: int
    runs: int
    criteria: list = field(default_factory=list)
    identity: dict = field(default_factory=dict)

    def task(self, run: int) -> tuple:
        """``(row, task)``: the run's dispersed values (the start of its row) and what a worker needs."""
        from .dispersion import DispersionError, run_rng

        row = {"run": run, "seed": self.seed}
        try:
            values = self.dispersion.sample(run_rng(self.seed, run), self.nominal, self.loops)
        except DispersionError as exc:
            return dict(row, status="failed", success=False, error="; ".join(exc.problems)), None
        row.update(values)
        sets = [s for s in self.user_sets if s.split("=", 1)[0].strip() not in values]
        sets += [f"{n}={_cell(v)}" for n, v in values.items()]
        return row, {"run": run, "sets": sets, "stop_time": self.stop_time, "step": self.step,
                     "algorithm": self.algorithm, "sha256": self.sha256}

    def finish_row(self, row: dict, result: dict) -> dict:
        m = {k: result["metrics"].get(k) for k in metric_names()}
        m["riccati_fallback_steps"] = result.get("riccati_fallback_steps")
        success = result["status"] == "completed" and all(c.passes(m) for c in self.criteria)
        return dict(row, status=result["status"], success=success, error=result["error"], **m,
                    end_time_s=result["end_time_s"], wall_time_s=result["wall_time_s"],
                    cpu_time_s=result.get("cpu_time_s"), worker=result.get("worker"))


def _nominals(disp, loops, spec, mds, overrides, problems):
    """Nominal value of every dispersed name (binding, ``--set`` or start value), checking each name."""
    import difflib

    from .fmu import base_type

    connected = {(c.end_element, c.end_connector): f"{c.start_element}.{c.start_connector}"
                 for c in spec.connections}
    needs = disp.needs_nominal(loops)
    nominal = {}
    for v in disp.active(loops):
        for name in v.names:
            comp, var = name.split(".", 1)
            where = f"{v.where}: {name!r}"
            if comp not in spec.components:
                problems.append(f"{where}: no component {comp!r} (components: {', '.join(spec.components)})")
                continue
            vs = {x.name: x for x in mds[comp].modelVariables}
            if var not in vs:
                close = difflib.get_close_matches(var, list(vs), n=3)
                problems.append(f"{where}: {comp} ({mds[comp].modelName}) has no variable {var!r}"
                                + (f" (did you mean {', '.join(close)}?)" if close else ""))
                continue
            mv = vs[var]
            if mv.causality not in ("parameter", "input"):
                problems.append(f"{where}: is an {mv.causality}: only parameters and inputs can be dispersed")
                continue
            if (comp, var) in connected:
                problems.append(f"{where}: is connected (its value comes from {connected[(comp, var)]}): it cannot "
                                "be dispersed")
                continue
            if v.distribution != "fixed" and base_type(mv.type) != "Real":
                problems.append(f"{where}: is {mv.type}: a {v.distribution} distribution needs a Real variable "
                                "(use 'fixed')")
                continue
            text = overrides.get(comp, {}).get(var)
            if text is None and var in spec.components[comp].parameters:
                text = spec.components[comp].parameters[var].value
            if text is None:
                text = mv.start
            try:
                nominal[name] = float(text)
            except (TypeError, ValueError):
                nominal[name] = None
                if name in needs:
                    problems.append(f"{where}: nominal value {text!r} is not a number, but the {v.distribution} "
                                    "distribution is relative to it")
    return nominal


def plan_campaign(system, runs, seed, dispersion=None, out_dir=None, stop_time=None, step=None, algorithm=None,
                  sets=(), replaces=(), fmu_dir="build/fmus", log=None) -> Plan:
    """Pack the system into ``DIR/system.ssp``, check the dispersion against it, and fix the campaign's identity.

    Raises
    ------
    CampaignError, DispersionError, SystemSpecError
        Bad input (every problem together), or DIR holding a different campaign.
    """
    from . import dispersion as dsp
    from .master import Simulation
    from .run import controls, pack, prepare

    log = log or (lambda m: print(m, file=sys.stderr))
    problems = []
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        problems.append(f"--runs {runs!r}: must be an integer >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        problems.append(f"--seed {seed!r}: must be an integer >= 0")
    if problems:
        raise CampaignError(problems)
    disp = dispersion if isinstance(dispersion, dsp.Dispersion) else (
        dsp.default() if dispersion is None else dsp.load(dispersion))
    out_dir = out_dir or os.path.join("results", "montecarlo", os.path.splitext(os.path.basename(str(system)))[0])
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise CampaignError([f"--out {out_dir}: exists and is not a folder"])
    os.makedirs(out_dir, exist_ok=True)
    ssp_path = os.path.join(out_dir, SYSTEM_FILE)
    tmp = os.path.join(out_dir, f".system.{os.getpid()}.tmp.ssp")
    try:
        pack(system, tmp, fmu_dir, (), replaces, log)
        with open(tmp, "rb") as fh:
            sha = hashlib.sha256(fh.read()).hexdigest()
        spec, mds, overrides = prepare(tmp, sets, (), fmu_dir, log)
        try:
            loops = controls(spec, mds, overrides)
            loops = {k: loops.get(k) for k in dsp.LOOPS}
            nominal = _nominals(disp, loops, spec, mds, overrides, problems)
            H = step if step is not None else spec.step
            T = stop_time if stop_time is not None else spec.stop_time
            algo = algorithm or spec.algorithm or "gauss-seidel"
            if H is None:
                problems.append(f"{system}: no communication step: give --step")
            if T is None:
                problems.append(f"{system}: no stop time: give --stop-time")
            if H is not None and T is not None:
                try:
                    Simulation(spec, mds, H, T, algo, overrides)  # checks step, stop time, rates, algorithm
                except SystemSpecError as exc:
                    problems += exc.problems
            name = spec.name
        finally:
            spec.cleanup()
        if problems:
            raise CampaignError(problems)
        columns = list(META_COLUMNS) + disp.columns(loops) + metric_names() + list(TAIL_COLUMNS)
        identity = {"format": FORMAT, "system_name": name, "system_sha256": sha, "seed": seed,
                    "dispersion": disp.data, "stop_time_s": float(T), "step_s": float(H), "algorithm": algo,
                    "sets": list(sets), "replaces": list(replaces), "columns": columns}
        cfile = os.path.join(out_dir, CAMPAIGN_FILE)
        if os.path.exists(cfile):
            with open(cfile) as fh:
                old = json.load(fh)
            diff = [k for k in identity if _canon(old.get("identity", {}).get(k)) != _canon(identity[k])]
            if diff:
                what = {"system_sha256": "the system or its FMUs changed (sha256 of the packed system)"}
                raise CampaignError([f"{out_dir} holds a different campaign: "
                                     + "; ".join(what.get(k, f"{k}: {_short(old.get('identity', {}).get(k))} -> "
                                                             f"{_short(identity[k])}") for k in diff)
                                     + ". Use another --out, or delete the folder to start again."])
        os.replace(tmp, ssp_path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    zero = sorted(n for n in disp.needs_nominal(loops) if nominal.get(n) == 0.0)
    if zero:
        log(f"montecarlo: note: relative dispersion of a zero nominal leaves {', '.join(zero)} at 0")
    plan = Plan(str(system), name, out_dir, ssp_path, sha, disp, loops, nominal, list(sets), columns, float(T),
                float(H), algo, seed, runs, disp.criteria(loops), identity)
    return plan


def _canon(x) -> str:
    return json.dumps(x, sort_keys=True, allow_nan=True)


def _short(x) -> str:
    s = _canon(x)
    return s if len(s) <= 80 else s[:77] + "..."


# ----------------------------------------------------------------------------
# Execution
# ----------------------------------------------------------------------------
@dataclass
class Execution:
    mode: str  # "serial", "local-cluster", "scheduler"
    workers: int = 0
    address: str | None = None
    worker_info: dict = field(default_factory=dict)


def _run_serial(plan, jobs, on_row, execution):
    execution.workers = 1
    for row, task in jobs:
        res = run_one(task, plan.ssp_path)
        if res["status"] == "interrupted":
            raise KeyboardInterrupt
        on_row(plan.finish_row(row, res))


def _run_dask(plan, jobs, on_row, execution, workers, scheduler, log):
    import logging
    import uuid

    from distributed import Client, LocalCluster, as_completed

    cluster = None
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
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                                   silence_logs=logging.ERROR, env=dict(BLAS_ENV))
        finally:
            if main:
                signal.signal(signal.SIGINT, old)
        client = Client(cluster)
        execution.address = cluster.scheduler_address
    try:
        try:
            info = client.run(_probe)
        except Exception as exc:
            raise RuntimeError(f"the dask workers cannot run orchestrator.montecarlo ({type(exc).__name__}: {exc}); "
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
        futures = {}
        for row, task in jobs:
            f = client.submit(run_one, task, data, key=f"rdv-montecarlo-{plan.sha256[:8]}-{token}-run-{task['run']}",
                              pure=False, priority=-task["run"])
            futures[f] = row
        for f in as_completed(list(futures)):
            row = futures.pop(f)
            if f.status == "finished":
                res = f.result()
            else:  # the worker died (a crash in an FMU's native code, killed, out of memory) or a bug
                exc = f.exception()
                res = {"run": row["run"], "status": "failed", "metrics": {}, "end_time_s": None, "wall_time_s": None,
                       "error": _clean(f"dask: {type(exc).__name__}: {exc}")}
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
        self.fh = open(self.path, "w")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.close()
            raise CampaignError([f"{os.path.dirname(self.path)}: another campaign is running in this folder"]) from None
        return self

    def __exit__(self, *a):
        if self.fh:
            self.fh.close()


class _TermAsInterrupt:
    """SIGTERM ends the campaign as Ctrl-C does (rows on disk, partial summary)."""

    def __enter__(self):
        import signal

        self.old = None
        if threading.current_thread() is threading.main_thread():
            def handler(signum, frame):
                raise KeyboardInterrupt

            self.old = signal.signal(signal.SIGTERM, handler)
        return self

    def __exit__(self, *a):
        import signal

        if self.old is not None:
            signal.signal(signal.SIGTERM, self.old)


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
                 progress=True, plots=True, retry_failed=False, log=None, _stop_after=None) -> CampaignResult:
    """Run (or resume) a campaign; see the module docstring.

    ``workers``: LocalCluster worker processes (default: one per core); ``scheduler``: the address of
    an existing dask scheduler; ``serial``: in this process, no dask. ``retry_failed`` runs again the
    runs recorded as failed. ``_stop_after`` (tests): raise KeyboardInterrupt after that many new rows.
    """
    from .progress import ProgressBar

    log = log or (lambda m: print(m, file=sys.stderr))
    modes = [bool(serial), scheduler is not None, workers is not None]
    if sum(modes) > 1:
        raise CampaignError(["give at most one of --serial, --workers and --scheduler"])
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise CampaignError([f"--workers {workers!r}: must be an integer >= 1"])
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
        todo = [i for i in range(runs) if i not in done]
        n_resumed = runs - len(todo)
        execution = Execution("serial" if serial else ("scheduler" if scheduler else "local-cluster"))
        if not serial and not scheduler:
            workers = min(workers or _cores(), max(1, len(todo)))
        how = {"serial": "in this process", "scheduler": f"on the dask cluster at {scheduler}",
               "local-cluster": f"on a dask LocalCluster of {workers} worker process{'es' if workers != 1 else ''}"}
        log(f"montecarlo: {plan.name}: {runs} runs, seed {seed}, dispersion {plan.dispersion.source}; "
            + (f"{n_resumed} already done, " if n_resumed else "") + f"{len(todo)} to run {how[execution.mode]}")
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
            with _TermAsInterrupt():
                jobs = []
                for i in todo:
                    row, task = plan.task(i)
                    if task is None:  # no draw possible within the bounds: a failed run, recorded
                        on_row(dict(row, **{m: None for m in metric_names()}))
                    else:
                        jobs.append((row, task))
                if jobs:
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


# ----------------------------------------------------------------------------
# Summary, Markdown, plots
# ----------------------------------------------------------------------------
def wilson(k: int, n: int, z: float = 1.959963984540054):
    """95 % Wilson score interval of a success rate k / n (scipy's; ``z`` sets the confidence level,
    2 Phi(z) - 1: 0.95 by default). ``None`` when there are no runs."""
    if n == 0:
        return None
    from scipy.stats import binomtest, norm

    level = 0.95 if z == 1.959963984540054 else float(2.0 * norm.cdf(z) - 1.0)
    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return [float(ci.low), float(ci.high)]


def _stats(vals) -> dict:
    import numpy as np

    a = np.asarray(vals, float)
    out = {"n": int(a.size), "mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
           "min": float(a.min())}
    for p in PERCENTILES:
        out[f"p{p}"] = float(np.percentile(a, p))
    out["max"] = float(a.max())
    return out


def _kind(error: str) -> str:
    """An error with its numbers blanked (failures grouped by kind)."""
    e = error or ""
    m = re.search(r"\[error\] ([^|]*)", e)
    if m:
        e = m.group(1)
    return re.sub(r"[-+]?\d+(\.\d*)?([eE][-+]?\d+)?", "#", e).strip()[:160]


def summarize(plan, rows, execution, wall, n_new, n_resumed, complete) -> dict:
    finished = len(rows)
    completed = [r for r in rows if r["status"] == "completed"]
    failed = [r for r in rows if r["status"] != "completed"]
    k = sum(1 for r in rows if r["success"])
    metrics = {}
    for m in metric_names():
        vals = [r[m] for r in completed if isinstance(r.get(m), (int, float))]
        if vals:
            metrics[m] = _stats(vals)
    dispersed = {}
    for n in plan.dispersion.columns(plan.loops):
        vals = [r[n] for r in rows if isinstance(r.get(n), float) and math.isfinite(r[n])]
        if vals:
            s = _stats(vals)
            dispersed[n] = {"nominal": plan.nominal.get(n), "min": s["min"], "mean": s["mean"], "max": s["max"]}
    kinds = {}
    for r in failed:
        kinds[_kind(r["error"])] = kinds.get(_kind(r["error"]), 0) + 1
    walls = [r["wall_time_s"] for r in rows if isinstance(r.get("wall_time_s"), float)]
    cpus = [r["cpu_time_s"] for r in rows if isinstance(r.get("cpu_time_s"), float)]
    return {
        "system": plan.name, "system_file": SYSTEM_FILE, "system_sha256": plan.sha256, "seed": plan.seed,
        "runs": plan.runs, "finished": finished, "complete": complete, "completed": len(completed),
        "failed": len(failed), "successes": k, "success_rate": k / finished if finished else None,
        "success_rate_ci95": wilson(k, finished), "criteria": [c.text() for c in plan.criteria],
        "stop_time_s": plan.stop_time, "step_s": plan.step, "algorithm": plan.algorithm, "sets": plan.user_sets,
        "dispersion": {"source": plan.dispersion.source, "description": plan.dispersion.description,
                       "variables": [{"names": list(v.names), "distribution": v.distribution, **v.params,
                                      **({"loop": v.loop} if v.loop else {})}
                                     for v in plan.dispersion.active(plan.loops)]},
        "metrics": metrics, "dispersed": dispersed,
        "failure_kinds": dict(sorted(kinds.items(), key=lambda x: -x[1])),
        "failures": [{"run": r["run"], "status": r["status"], "error": r["error"]} for r in failed[:20]],
        "execution": {"mode": execution.mode, "workers": execution.workers, "address": execution.address,
                      "runs_this_session": n_new, "runs_resumed": n_resumed, "wall_time_s": wall,
                      "run_wall_time_s": _stats(walls) if walls else None,
                      "run_cpu_time_s": _stats(cpus) if cpus else None,
                      "runs_per_minute": 60.0 * n_new / wall if n_new and wall > 0 else None},
    }


def _g(x, nd=5):
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{nd}g}"
    return str(x)


def reproduce_command(plan, row) -> str:
    sets = [s for s in plan.user_sets]
    sets += [f"{n}={_cell(row[n])}" for n in plan.dispersion.columns(plan.loops) if n in row]
    return (f"rendezvous run {os.path.join(plan.out_dir, SYSTEM_FILE)} --stop-time {plan.stop_time:g} "
            f"--step {plan.step:g} --algorithm {plan.algorithm} " + " ".join(f"--set '{s}'" for s in sets))


def markdown(plan, summary, rows, figures) -> str:
    S = summary
    ex = S["execution"]
    rate = "-" if S["success_rate"] is None else f"{100 * S['success_rate']:.1f} %"
    ci = S["success_rate_ci95"]
    L = [f"# Monte Carlo campaign: {S['system']}", "",
         f"{S['finished']} of {S['runs']} runs" + ("" if S["complete"] else " (incomplete: re-run to resume)")
         + f", seed {S['seed']}, dispersion {S['dispersion']['source']}"
         + (f" ({S['dispersion']['description']})" if S["dispersion"]["description"] else "") + ".",
         f"Each run: {S['stop_time_s']:g} s at a {S['step_s']:g} s communication step, {S['algorithm']}"
         + (f", with {', '.join(S['sets'])}" if S["sets"] else "") + ".", "",
         "| | |", "| --- | --- |",
         f"| completed | {S['completed']} |", f"| failed | {S['failed']} |",
         f"| successes | {S['successes']} ({rate}" + (f"; 95 % interval {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %" if ci
                                                     else "") + ") |",
         f"| success criteria | {'; '.join(S['criteria']) or 'completed'} |",
         f"| execution | {ex['mode']}, {ex['workers']} worker(s), {ex['runs_this_session']} runs in this session "
         f"({ex['runs_resumed']} resumed) in {ex['wall_time_s']:.1f} s wall time |"]
    if ex["run_wall_time_s"]:
        w = ex["run_wall_time_s"]
        L.append(f"| wall time per run | median {w['p50']:.2f} s (min {w['min']:.2f}, max {w['max']:.2f}) |")
    if ex.get("run_cpu_time_s"):
        c = ex["run_cpu_time_s"]
        L.append(f"| CPU time per run | median {c['p50']:.2f} s (min {c['min']:.2f}, max {c['max']:.2f}) |")
    if len(S.get("sessions", [])) > 1:
        L += ["", "Sessions (a campaign resumes where it stopped):", "",
              "| started | execution | workers | runs | wall time [s] | ended |",
              "| --- | --- | --- | --- | --- | --- |"]
        L += [f"| {x['started']} | {x['mode']} | {x['workers']} | {x['runs']} | {x['wall_time_s']:.1f} | "
              f"{x['ended']} |" for x in S["sessions"]]
    L += ["", "## Metrics (completed runs)", "",
          "| metric | n | mean | std | min | p5 | p50 | p95 | max |",
          "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for m, s in S["metrics"].items():
        L.append(f"| {m} | {s['n']} | {_g(s['mean'])} | {_g(s['std'], 3)} | {_g(s['min'])} | {_g(s['p5'])} | "
                 f"{_g(s['p50'])} | {_g(s['p95'])} | {_g(s['max'])} |")
    L += ["", "## Dispersed values", "", "| variable | nominal | min | mean | max |", "| --- | --- | --- | --- | --- |"]
    for n, s in S["dispersed"].items():
        L.append(f"| {n} | {_g(s['nominal'], 7)} | {_g(s['min'], 7)} | {_g(s['mean'], 7)} | {_g(s['max'], 7)} |")
    if S["failed"]:
        L += ["", "## Failures", "", "| count | error (numbers as #) |", "| --- | --- |"]
        for kind, c in S["failure_kinds"].items():
            L.append(f"| {c} | {kind.replace('|', '/')} |")
        L += ["", "To reproduce a failed run alone:", ""]
        by_run = {r["run"]: r for r in rows}
        for f in S["failures"][:3]:
            L += [f"* run {f['run']}: `{reproduce_command(plan, by_run[f['run']])}`"]
    if figures:
        L += ["", "## Figures", ""] + [f"![{os.path.splitext(f)[0]}]({f})" for f in figures]
    return "\n".join(L) + "\n"


def plot_campaign(plan, rows, out_dir) -> list:
    """``histograms.png`` (each metric that varies) and ``scatter_<metric>.png`` (key metrics vs dispersed values)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    files = []
    done = [r for r in rows if r["status"] == "completed"]
    ok = [r for r in done if r["success"]]
    miss = [r for r in done if not r["success"]]
    failed = [r for r in rows if r["status"] != "completed"]

    def vals(rs, k):
        return np.array([r[k] for r in rs if isinstance(r.get(k), (int, float)) and r[k] is not None], float)

    varying = [m for m in metric_names() if len(set(vals(done, m))) > 1]
    if varying:
        nc = min(3, len(varying))
        nr = math.ceil(len(varying) / nc)
        fig, axes = plt.subplots(nr, nc, figsize=(4.2 * nc, 3.2 * nr), squeeze=False)
        for ax, m in zip(axes.flat, varying):
            a, b = vals(ok, m), vals(miss, m)
            bins = np.histogram_bin_edges(np.concatenate([a, b]), bins=min(30, max(5, len(done) // 3)))
            ax.hist([a, b], bins=bins, stacked=True, label=["success", "completed, criteria not met"],
                    color=["tab:blue", "tab:orange"])
            ax.set_title(m, fontsize=9)
            ax.ticklabel_format(axis="x", style="sci", scilimits=(-3, 4), useOffset=False)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
        for ax in list(axes.flat)[len(varying):]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"{plan.name}: {len(rows)} runs, {len(ok)} successes, {len(failed)} failed")
        fig.tight_layout()
        p = os.path.join(out_dir, "histograms.png")
        fig.savefig(p, dpi=100)
        plt.close(fig)
        files.append(p)
    names = [n for n in plan.dispersion.columns(plan.loops) if len(set(vals(rows, n))) > 1]
    for m in [k for k in KEY_METRICS if k in varying][:4]:
        if not names:
            break
        nc = min(4, len(names))
        nr = math.ceil(len(names) / nc)
        fig, axes = plt.subplots(nr, nc, figsize=(3.6 * nc, 2.9 * nr), squeeze=False)
        for ax, n in zip(axes.flat, names):
            for rs, st, lab in ((ok, dict(color="tab:blue", marker="o", s=12), "success"),
                                (miss, dict(color="tab:orange", marker="o", s=12), "criteria not met")):
                pts = [(r[n], r[m]) for r in rs if isinstance(r.get(n), float) and isinstance(r.get(m), float)]
                if pts:
                    x, y = zip(*pts)
                    ax.scatter(x, y, label=lab, **st)
            xf = [r[n] for r in failed if isinstance(r.get(n), float) and math.isfinite(r[n])]
            if xf:  # failed runs have no metrics: marked along the bottom edge at their dispersed value
                ax.plot(xf, [0.02] * len(xf), "x", color="tab:red", transform=ax.get_xaxis_transform(),
                        label="failed")
            ax.set_xlabel(n, fontsize=8)
            ax.set_ylabel(m, fontsize=8)
            ax.ticklabel_format(style="sci", scilimits=(-3, 4), useOffset=False)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
        for ax in list(axes.flat)[len(names):]:
            ax.axis("off")
        axes.flat[0].legend(fontsize=7)
        fig.suptitle(f"{plan.name}: {m} against the dispersed values")
        fig.tight_layout()
        p = os.path.join(out_dir, f"scatter_{m}.png")
        fig.savefig(p, dpi=100)
        plt.close(fig)
        files.append(p)
    return files


def write_outputs(plan, rows, summary, plots=True) -> list:
    out = plan.out_dir
    figs = plot_campaign(plan, rows, out) if plots and rows else []
    summary["figures"] = [os.path.basename(f) for f in figs]
    files = []
    for name, text in ((SUMMARY_JSON, json.dumps(summary, indent=2, allow_nan=True)),
                       (SUMMARY_MD, markdown(plan, summary, rows, summary["figures"]))):
        p = os.path.join(out, name)
        with open(p + ".tmp", "w") as fh:
            fh.write(text)
        os.replace(p + ".tmp", p)
        files.append(p)
    return files + figs


# ----------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------
def _positive(name):
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {s!r}") from None
        if not (0 < v < float("inf")):
            raise argparse.ArgumentTypeError(f"{name} must be a finite number > 0, got {s!r}")
        return v

    return conv


def _int(name, low):
    def conv(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be an integer, got {s!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{name} must be >= {low}, got {s!r}")
        return v

    return conv


def add_arguments(p: argparse.ArgumentParser):
    p.add_argument("system", help="scenario name (see 'rendezvous scenarios') or path to an .ssd or .ssp")
    p.add_argument("--runs", type=_int("--runs", 1), required=True, help="number of runs")
    p.add_argument("--seed", type=_int("--seed", 0), required=True,
                   help="campaign seed: run i draws from SeedSequence(seed, spawn_key=(i,))")
    p.add_argument("--dispersion", default=None, metavar="FILE",
                   help="dispersion file (.toml or .json; default: the paper's 10 %% / 1e-4 case)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=_int("--workers", 1), default=None, metavar="K",
                   help="worker processes of a local dask cluster (default: one per core)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing dask cluster (e.g. tcp://host:8786)")
    g.add_argument("--serial", action="store_true", help="run in this process, without dask")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default results/montecarlo/SYSTEM)")
    p.add_argument("--stop-time", type=_positive("--stop-time"), default=None, help="stop time of each run [s]")
    p.add_argument("--step", type=_positive("--step"), default=None, help="communication step [s]")
    p.add_argument("--algorithm", choices=["gauss-seidel", "jacobi"], default=None, help="master algorithm")
    p.add_argument("--set", action="append", default=[], metavar="COMPONENT.VARIABLE=VALUE",
                   help="a value for every run (the nominal of a relative dispersion; repeatable)")
    p.add_argument("--replace", action="append", default=[], metavar="COMPONENT=FMU",
                   help="replace a component's FMU (repeatable)")
    p.add_argument("--fmu-dir", default="build/fmus", help="where this project's FMUs are built")
    p.add_argument("--retry-failed", action="store_true", help="when resuming, run the failed runs again")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def add_parser(subparsers):
    """Add the ``montecarlo`` subcommand to the ``rendezvous`` parser's subparsers."""
    p = subparsers.add_parser(
        "montecarlo", help="dispersion campaign: many dispersed co-simulations on dask (results table, summary)",
        description="Run a Monte Carlo dispersion campaign of a system on dask.distributed; re-running the same "
                    "command resumes it.")
    return add_arguments(p)


def main_montecarlo(args) -> int:
    """The ``rendezvous montecarlo`` handler: 0 when the campaign is complete (failed runs are results),
    130 when interrupted, 1 when runs are missing; bad input raises (exit status 2 in the CLI)."""
    res = run_campaign(args.system, args.runs, args.seed, args.dispersion, args.out, args.workers, args.scheduler,
                       args.serial, args.stop_time, args.step, args.algorithm, args.set, args.replace, args.fmu_dir,
                       progress=not args.quiet, plots=not args.no_plots, retry_failed=args.retry_failed)
    S = res.summary
    rate = "-" if S["success_rate"] is None else f"{100 * S['success_rate']:.1f} %"
    ci = S["success_rate_ci95"]
    print(f"{S['system']}: {S['finished']} of {S['runs']} runs (seed {S['seed']}): {S['completed']} completed, "
          f"{S['failed']} failed; success {S['successes']}/{S['finished']} = {rate}"
          + (f" (95 % interval {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %)" if ci else ""))
    for m in KEY_METRICS:
        s = S["metrics"].get(m)
        if s:
            print(f"  {m:24s} p5 {_g(s['p5'])}  p50 {_g(s['p50'])}  p95 {_g(s['p95'])}  (n = {s['n']})")
    for kind, c in list(S["failure_kinds"].items())[:5]:
        print(f"  failed x{c}: {kind}")
    ex = S["execution"]
    print(f"{ex['runs_this_session']} runs in {ex['wall_time_s']:.1f} s wall time ({ex['mode']}, "
          f"{ex['workers']} worker(s)); results in {res.out_dir}/ ({RUNS_FILE}, {SUMMARY_MD}, {SUMMARY_JSON}"
          + (f", {len(S['figures'])} plots" if S.get("figures") else "") + ")")
    if res.interrupted:
        return 130
    return 0 if res.complete else 1


def _cli_main(argv=None) -> int:
    p = add_arguments(argparse.ArgumentParser(prog="python -m orchestrator.montecarlo",
                                              description="Monte Carlo dispersion campaign on dask.distributed"))
    p.add_argument("--debug", action="store_true", help="show Python tracebacks on errors")
    args = p.parse_args(argv)
    try:
        return main_montecarlo(args)
    except KeyboardInterrupt:
        print("montecarlo: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - as the rendezvous CLI: one line per problem
        if args.debug:
            raise
        if isinstance(exc, SystemSpecError):
            print(f"montecarlo: error: {len(exc.problems)} problem{'s' if len(exc.problems) > 1 else ''}:",
                  file=sys.stderr)
            for x in exc.problems:
                print(f"  {x}", file=sys.stderr)
            return 2
        print(f"montecarlo: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    # run the module's own copy (not this __main__ one), so that dask pickles run_one by reference
    from orchestrator.montecarlo import _cli_main as _main

    sys.exit(_main())
