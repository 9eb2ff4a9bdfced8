"""One run of a campaign, executed on a dask worker (or in this process with ``--serial``).

:func:`run_one` is what dask pickles by reference (``orchestrator.campaign.worker.run_one``); the system
archive is cached once per worker process, and the helpers here remove what a worker leaves behind.
"""

from __future__ import annotations

import os
import platform
import re
import shutil
import tempfile
import threading
import time

from ..system.spec import SystemSpecError
from .common import SYSTEM_FILE
from ..errors import RendezvousError
from ..files import write_replacing


_CACHE = {}  # sha256 -> path of the system archive in this process
_USERS = {}  # sha256 -> names of the campaign sessions (upload plugins) that use it
_LOCK = threading.Lock()  # one run at a time per process (pythonfmu FMUs share the interpreter)
_HOST = platform.node()


class SystemMissing(RendezvousError, RuntimeError):
    """A dask worker without the campaign's system (its upload plugin did not reach the worker)."""


def _cached_path(sha256, pid) -> str:
    """Where a worker process keeps its copy of the system (one per process: no other writes or removes it)."""
    return os.path.join(tempfile.gettempdir(), f"rdv-montecarlo-{sha256[:20]}-{pid}.ssp")


def _system_file(system, sha256, user=None) -> str:
    """A path to the system archive: ``system`` itself (a path), its bytes cached once per process, or (``None``)
    the copy an upload plugin (:mod:`.upload`) wrote into this process earlier. ``user``: the campaign session
    that keeps the copy (removed by :func:`_forget` when the last one ends)."""
    if isinstance(system, str):
        return system
    p = _CACHE.get(sha256)
    if not (p and os.path.exists(p)):
        if system is None:
            raise SystemMissing(f"the system (sha256 {sha256[:12]}) was not uploaded to this dask worker "
                                f"({_HOST}:{os.getpid()}): its upload plugin did not run here")
        p = _cached_path(sha256, os.getpid())
        write_replacing(p, system)
        _CACHE[sha256] = p
    if user is not None:
        _USERS.setdefault(sha256, set()).add(user)
    return p


def _clean(msg, *paths) -> str:
    """An error message on one line, without this run's temporary paths (the same on every worker)."""
    msg = str(msg)
    for p in paths:
        if p:
            msg = msg.replace(p, SYSTEM_FILE if p.endswith(".ssp") else "<tmp>")
    msg = re.sub(re.escape(tempfile.gettempdir()) + r"/[^\s'\":,)]*", "<tmp>", msg)
    return " | ".join(x.strip() for x in msg.splitlines() if x.strip())


class RunTimeout(KeyboardInterrupt):
    """Raised in a run's thread once the run has lasted ``--run-timeout`` seconds.

    A ``KeyboardInterrupt``, so that an FMU's Python code fails its current call quietly (as for the
    user's Ctrl-C) and the engine ends the run, freeing its FMUs.
    """


class Watchdog:
    """Ends a run that passes its time limit: :class:`RunTimeout` raised in the run's thread (again every
    second until the run ends, should an FMU swallow it), and, in a worker process (``kill=True``), the
    process killed once ``grace`` (10) more seconds have passed (a run stuck in native code; dask restarts the
    worker and the campaign records the run as timed out)."""

    def __init__(self, seconds, kill=False, grace=10.0):
        self.seconds, self.kill, self.grace = seconds, kill, grace
        self.fired = False
        self._done = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.get_ident()

    def __enter__(self):
        if self.seconds:
            threading.Thread(target=self._watch, name="rdv-run-watchdog", daemon=True).start()
        return self

    def _raise_in_run(self, exc):
        import ctypes

        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self._thread), ctypes.py_object(exc)
                                                   if exc is not None else ctypes.c_void_p(0))

    def _watch(self):
        if self._done.wait(self.seconds):
            return
        t_fire = time.monotonic()
        while True:
            with self._lock:
                if self._done.is_set():
                    return
                self.fired = True
                self._raise_in_run(RunTimeout)
            if self._done.wait(1.0):
                return
            if self.kill and time.monotonic() - t_fire > self.grace:
                os._exit(70)  # stuck in native code: only the process can end it (dask restarts the worker)

    def stop(self):
        """End the watch; a RunTimeout not delivered yet is withdrawn, so that it cannot hit what follows."""
        while True:
            try:
                self._done.set()
                with self._lock:
                    if self.fired:
                        self._raise_in_run(None)
                return
            except RunTimeout:  # delivered just now, in here: the watch is over all the same
                continue

    def __exit__(self, *exc):
        self.stop()
        return False


def run_one(task: dict, system) -> dict:
    """Run one dispersed co-simulation; never raises for a failing run (the failure is the result).

    Parameters
    ----------
    task : dict
        ``run``, ``sets`` (``--set`` texts), ``stop_time``, ``step``, ``algorithm``, ``sha256``.
    system : str, bytes or None
        The packed system (``.ssp``): a path, its bytes, or ``None``: the copy that the campaign's upload plugin
        (:mod:`.upload`) wrote into this worker process.

    Returns
    -------
    dict
        ``run``, ``status``, ``error``, ``metrics``, ``riccati_fallback_steps``, ``end_time_s``,
        ``wall_time_s``, ``cpu_time_s``, ``worker`` and ``loop_wall_s`` (the stepping loop alone: the rest of
        ``wall_time_s`` is the run's fixed cost, loading and instantiating the FMUs, the metrics, the clean-up;
        None when the run did not get that far). ``status`` is ``interrupted`` when the run was interrupted (not a result).
    """
    from ..results.signals import riccati_fallback_steps
    from ..run import RunSettings, run

    limit = task.get("timeout")
    with _LOCK:
        t0, c0 = time.perf_counter(), time.process_time()
        out = {"run": task["run"], "status": "failed", "error": None, "metrics": {},
               "riccati_fallback_steps": None, "end_time_s": None, "loop_wall_s": None}
        dog = Watchdog(limit, kill=_in_worker())
        path = d = None
        try:
            path = _system_file(system, task["sha256"])
            try:
                with dog:  # in memory: no results folder (the packed system holds every FMU: nothing is built)
                    r = run(RunSettings(path, stop_time=task["stop_time"], step=task["step"],
                                        algorithm=task["algorithm"], sets=tuple(task["sets"]), progress=False,
                                        plots=False, files=False, log=lambda m: None))
            except RunTimeout:
                r = None
            if dog.fired:  # whatever the run reported after the watchdog fired, it did not finish in time
                end = r.result.end_time if r is not None else None
                out.update(status="timed out", end_time_s=end,
                           error=f"timed out: still running after {limit:g} s (--run-timeout)"
                                 + (f", at t = {end!r} s" if end is not None else ""))
            else:
                out.update(status=r.result.status, metrics=dict(r.metrics), end_time_s=r.result.end_time,
                           error=None if r.result.error is None else _clean(r.result.error, path, d))
                out["riccati_fallback_steps"] = riccati_fallback_steps(r.columns)
                out["loop_wall_s"] = r.result.wall_time_s
        except SystemSpecError as exc:  # a dispersed value the system rejects before running (NaN, wrong type)
            out["error"] = _clean("invalid input: " + "; ".join(exc.problems), path, d)
        except KeyboardInterrupt:
            out.update(status="interrupted", error="interrupted")
        except Exception as exc:  # noqa: BLE001 - a failed run is a result, not the end of the campaign
            out["error"] = _clean(f"{type(exc).__name__}: {exc}", path, d)
        finally:
            dog.stop()
        out["wall_time_s"] = time.perf_counter() - t0
        out["cpu_time_s"] = time.process_time() - c0
        out["worker"] = f"{_HOST}:{os.getpid()}"
        return out


def _in_worker() -> bool:
    """Whether this process is a dask worker (then a run stuck in native code may end it)."""
    try:
        from distributed import get_worker

        get_worker()
        return True
    except Exception:  # noqa: BLE001 - not in a worker (ValueError), or distributed missing
        return False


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


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process: alive
        return True
    return True


def _remove_dead_leftovers():
    """Remove what processes of ours that no longer exist (killed workers, crashed runs) left in the temporary
    folder: run folders, systems' extracted FMUs and unpacked archives, dask scratch folders and system
    copies (their names carry the process id). Called when a campaign starts."""
    import glob

    tmp = tempfile.gettempdir()
    for p in glob.glob(os.path.join(tmp, "rdv_*_*")) + glob.glob(os.path.join(tmp, "rdv-montecarlo-*-*.ssp")):
        # a run's folder, a system's extracted FMUs or unpacked archive, a dask scratch folder, a system copy
        m = re.match(r"(?:rdv_(?:mc_run|system|ssp|dask)_(\d+)_|rdv-montecarlo-[0-9a-f]+-(\d+)\.ssp$)",
                     os.path.basename(p))
        if not m:
            continue
        pid = int(m.group(1) or m.group(2))
        if pid == os.getpid() or _alive(pid):
            continue
        if os.path.isdir(p):
            shutil.rmtree(p, ignore_errors=True)
        else:
            try:
                os.remove(p)
            except OSError:
                pass


def _forget(sha256, user=None) -> int:
    """Remove this process's cached copy of a system archive (the end of a campaign session on a cluster);
    with ``user``, only once no other session that uses it is left."""
    users = _USERS.get(sha256, set())
    users.discard(user)
    if users:
        return 0
    _USERS.pop(sha256, None)
    p = _CACHE.pop(sha256, None)
    if p and os.path.exists(p):
        os.remove(p)
        return 1
    return 0


_CODE = []


def _code_fingerprint(fresh=False) -> str:
    """SHA-256 of this installation's Python sources (``orchestrator``, ``models``, ``fmus``): the master and
    the metrics that a worker runs, compared with the client's before a campaign on a cluster. Computed once
    per process (a worker's: about when it imported them), or again with ``fresh`` (the client's, at each
    campaign: its sources may have changed since an earlier campaign in the same process)."""
    if fresh:
        _CODE.clear()
    if not _CODE:
        import hashlib

        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # .../orchestrator
        top = os.path.dirname(root)
        h = hashlib.sha256()
        for pkg in ("orchestrator", "models", "fmus"):
            for d, dirs, files in sorted(os.walk(os.path.join(top, pkg))):
                dirs[:] = sorted(x for x in dirs if x != "__pycache__")
                for f in sorted(files):
                    if f.endswith(".py"):
                        p = os.path.join(d, f)
                        h.update(os.path.relpath(p, top).replace(os.sep, "/").encode() + b"\0")
                        with open(p, "rb") as fh:
                            h.update(hashlib.sha256(fh.read()).digest())
        _CODE.append(h.hexdigest())
    return _CODE[0]


def _probe(fresh=False) -> dict:
    """What a worker runs with (checked before a campaign on a cluster, against the client's own: ``fresh``)."""
    import importlib.metadata

    import numpy
    import scipy

    try:
        version = importlib.metadata.version("rendezvous-fmu")
    except importlib.metadata.PackageNotFoundError:
        version = None
    return {"python": platform.python_version(), "numpy": numpy.__version__, "scipy": scipy.__version__,
            "version": version, "code": _code_fingerprint(fresh), "machine": f"{platform.system()}-{platform.machine()}",
            "host": platform.node(), "pid": os.getpid(),
            "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")}
