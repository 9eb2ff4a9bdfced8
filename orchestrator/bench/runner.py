"""``rendezvous bench``: run every bench item in one process and write the JSON and Markdown reports.

Items, in order (each module's docstring says what it measures and how):

``sdre``
    :func:`orchestrator.bench.sdre.bench_sdre`, when ``orchestrator/bench/sdre.py`` exists.
``master-overhead``
    :func:`orchestrator.bench.master_overhead.bench_master_overhead`.
``end-to-end``
    :func:`orchestrator.bench.endtoend.bench_endtoend`.
``growth``
    :func:`orchestrator.bench.growth.bench_growth`.
``profile``
    :func:`orchestrator.bench.profile.bench_profile`: the per-step breakdown of ``docking-6dof`` and
    ``paper-position`` as ``rendezvous run --no-plots`` runs them.
``baseline``
    :func:`orchestrator.bench.baseline.bench_baseline`: ``rendezvous run`` of the same two scenarios, this
    tree against commit 54d4b7d (a ``git worktree`` of it), alternating.
``campaign``
    :func:`orchestrator.bench.campaign.bench_campaign`.
``isolation``
    :func:`orchestrator.bench.isolation.bench_isolation`: the FMUs in process against the FMUs in a model
    process of their own (a forwarded call, and ``docking-6dof``).

Every ratio in the report compares figures measured in this run, on this
machine; none is a pass/fail test. The goals are evaluated from the rows and
listed at the end.
"""

from __future__ import annotations

import datetime
import importlib
import importlib.metadata
import importlib.util
import os
import platform
import sys
import time
import traceback

from . import report

ITEMS = ("sdre", "master-overhead", "end-to-end", "growth", "profile", "baseline", "campaign", "isolation")


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "-"


def _versions() -> dict:
    out = {}
    for dist in ("fmpy", "pythonfmu", "numpy", "scipy", "libcosimpy", "ecospy"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    return out


def _sdre(quick, fmu_dir, log):
    if importlib.util.find_spec(f"{__package__}.sdre") is None:
        return None  # not written yet: the item is left out
    mod = importlib.import_module(f"{__package__}.sdre")
    return mod.bench_sdre(quick, fmu_dir, log=log)


def _master_overhead(quick, fmu_dir, log):
    from .master_overhead import bench_master_overhead

    return bench_master_overhead(quick, log=log)


def _endtoend(quick, fmu_dir, log):
    from .endtoend import bench_endtoend

    return bench_endtoend(quick, fmu_dir, log=log)


def _growth(quick, fmu_dir, log):
    from .growth import bench_growth

    return bench_growth(quick, fmu_dir, log=log)


def _profile(quick, fmu_dir, log):
    from .profile import bench_profile

    return bench_profile(quick, fmu_dir, log=log)


def _baseline(quick, fmu_dir, log):
    from .baseline import bench_baseline

    return bench_baseline(quick, fmu_dir, log=log)


def _campaign(quick, fmu_dir, log):
    from .campaign import bench_campaign

    return bench_campaign(quick, fmu_dir, log=log)


def _isolation(quick, fmu_dir, log):
    from .isolation import bench_isolation

    return bench_isolation(quick, fmu_dir, log=log)


RUNNERS = {"isolation": _isolation, "sdre": _sdre, "master-overhead": _master_overhead, "end-to-end": _endtoend, "growth": _growth,
           "profile": _profile, "baseline": _baseline,
           "campaign": _campaign}


def goals(items: dict) -> dict:
    """``{item: {goal: {"value", "goal", "met"}}}`` from the measured rows."""
    from . import baseline, campaign, endtoend, growth, isolation, master_overhead, profile, sdre

    out = {}
    for item, mod in (("sdre", sdre), ("master-overhead", master_overhead), ("end-to-end", endtoend),
                      ("growth", growth), ("profile", profile), ("baseline", baseline),
                      ("campaign", campaign), ("isolation", isolation)):
        if items.get(item):
            out[item] = mod.goals(items[item])
    return out


def run_bench(quick: bool = False, out_dir="bench/results", fmu_dir="build/fmus", items=None, log=None) -> dict:
    """Run the bench items and write ``bench.json`` and ``bench.md`` (``bench-quick.*`` with ``quick``).

    Parameters
    ----------
    quick : bool
        Shorter runs and fewer repeats (about a minute or two).
    out_dir : str
        Where the reports go.
    fmu_dir : str
        This project's FMUs (built there when missing or older than their sources).
    items : list of str, optional
        A subset of :data:`ITEMS` (default: all).
    log : callable, optional
        Progress messages.

    Returns
    -------
    dict
        The document written as JSON: ``quick``, ``started``, ``duration_s``, ``machine``, ``versions``,
        ``items`` (``{item: [row, ...]}``), ``errors`` (``{item: message}`` for items that failed) and
        ``goals``; plus ``files``: the two paths written.

    Raises
    ------
    ValueError
        An unknown item name.
    """
    unknown = [i for i in (items or ()) if i not in ITEMS]
    if unknown:
        raise ValueError(f"unknown bench item {', '.join(map(repr, unknown))}; known: {', '.join(ITEMS)}")
    log = log or (lambda m: None)
    started = datetime.datetime.now().astimezone()
    wall0 = time.perf_counter()
    doc = {"quick": bool(quick), "started": started.isoformat(timespec="seconds"),
           "machine": {"cpu": _cpu(), "cpus": os.cpu_count(), "python": sys.version.split()[0],
                       "platform": platform.platform(), "load_start": _load(),
                       "blas_threads": {v: os.environ.get(v) for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}},
           "versions": _versions(), "items": {}, "errors": {}}
    for item in ITEMS:
        if items and item not in items:
            continue
        log(f"bench: {item}")
        t0 = time.perf_counter()
        try:
            rows = RUNNERS[item](quick, fmu_dir, log)
        except Exception as exc:  # noqa: BLE001 - one item's failure is reported, the others still run
            from orchestrator import interrupts

            if interrupts.requested() is not None:  # a run of the item was interrupted: so is the bench
                raise KeyboardInterrupt from None
            doc["errors"][item] = f"{type(exc).__name__}: {exc}"
            doc["items"][item] = []
            log(f"bench: {item} failed:\n{traceback.format_exc()}")
            continue
        if rows is None:
            log(f"bench: {item}: not available (orchestrator/bench/sdre.py is missing), left out")
            continue
        doc["items"][item] = rows
        log(f"bench: {item} took {time.perf_counter() - t0:.1f} s")
    doc["duration_s"] = time.perf_counter() - wall0
    doc["machine"]["load_end"] = _load()
    doc["goals"] = goals(doc["items"])
    jp, mp = report.write(doc, out_dir, "bench-quick" if quick else "bench")
    doc["files"] = [jp, mp]
    return doc
