"""Bench item 5: Monte Carlo throughput, runs per hour on 1 and 2 workers.

For ``paper-attitude-thrusters`` and ``paper-position``, campaigns exactly as
``rendezvous montecarlo SCENARIO --runs N --workers K`` runs them (the same
call, :func:`orchestrator.campaign.run_campaign`: the default dispersion, the
default seed, a dask ``LocalCluster`` of K worker processes), K = 1 and 2,
interleaved (1, 2, then 2, 1, ...) so that a noisy moment of the machine hits
both. Each row gives, for one scenario and one K, the median over the repeats:

``runs_per_hour``
    Steady state: the runs that finished after the first K, over the time
    from the K-th to the last result. What a long campaign gets (the goal's
    figure).
``runs_per_hour_e2e``
    N runs over the whole ``run_campaign`` call, start-up and summary included.
``vs_1_worker``, ``vs_1_worker_e2e``
    The same two figures over the 1-worker campaign's of the same repeat
    (campaigns made one after the other), median over the repeats.
``planning_s``, ``cluster_s``, ``first_result_s``
    The set-up costs, measured apart from the steady state: packing and checking
    the system; starting the cluster, probing its workers and sending them the
    system; then the wait for the first result, beyond that run's own loop.
``run_wall_s``, ``run_cpu_s``, ``run_fixed_s``, ``first_run_fixed_s``
    Per run (medians): wall and CPU time in the worker, and its fixed cost
    (the wall time outside the stepping loop: unpacking the system, loading and
    instantiating the FMUs, the metrics, removing its folder), for every run
    and for the first run of each worker process (imports, the FMUs' first load).
``busy``
    The workers' time in runs over K times the time from ready to the last
    result: 1 when no worker ever waits for work.
``client_cpu_s``, ``overhead_cpu_s``
    Per run: the CPU time of this process (the client, and for a LocalCluster
    its scheduler and nannies), and all the campaign's CPU time (client and
    workers, start-up included) beyond the runs' own.
``runs_per_hour_cpu``, ``vs_1_worker_cpu``
    What the throughput would be if every worker had a core to itself:
    K x busy x 3600 / the CPU time per run, and its ratio. An estimate for a
    quiet machine, from CPU times (not the goal's figure): it is below K only
    by what the campaign itself costs (CPU time per run growing with K, workers
    waiting for work).
``others_cores``
    How many cores other processes of the machine kept busy meanwhile
    (``/proc/stat`` less this campaign's own CPU time, client and workers):
    on a shared machine the ratio cannot exceed what is left.
``same_table``
    The runs table equals, cell for cell (execution columns aside), that of the
    first 1-worker campaign: the same code path.
"""

from __future__ import annotations

import csv
import os
import resource
import shutil
import statistics
import tempfile
import time

ITEM = "campaign"
GOAL_RATIO = 1.8
SCENARIOS = ("paper-attitude-thrusters", "paper-position")
WORKERS = (1, 2)
#: runs per campaign, repeats (each K once per repeat), and the stop time of each run (None: the scenario's)
SIZES = {"full": {"runs": 12, "repeat": 2, "stop_time": {}},
         "quick": {"runs": 6, "repeat": 1,
                   "stop_time": {"paper-attitude-thrusters": 15.0, "paper-position": 3000.0}}}


def _cpu_busy_s() -> float | None:
    """Seconds of CPU time the whole machine has spent busy since boot (``/proc/stat``), or None."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = f[3] + (f[4] if len(f) > 4 else 0)  # idle + iowait
    busy = sum(f[:8]) - idle  # user nice system idle iowait irq softirq steal
    return busy / os.sysconf("SC_CLK_TCK")


def _own_cpu_s() -> float:
    """CPU time of this process and of its children that ended (the cluster's workers, once it is closed)."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def _table(out_dir):
    from orchestrator.campaign import EXECUTION_COLUMNS, RUNS_FILE

    with open(os.path.join(out_dir, RUNS_FILE), newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, c in enumerate(rows[0]) if c not in EXECUTION_COLUMNS]
    return [[r[i] for i in keep] for r in rows]


def _median(xs):
    """The median of the values that are not None (None when there are none)."""
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def campaign(name, runs, workers, out_dir, stop_time=None, fmu_dir="build/fmus", seed=None) -> dict:
    """One campaign as ``rendezvous montecarlo NAME --runs RUNS --workers WORKERS --no-plots --quiet``;
    its throughput and set-up figures (see the module docstring, and :func:`figures`)."""
    from orchestrator.campaign import run_campaign
    from orchestrator.campaign.common import DEFAULT_SEED
    from orchestrator.campaign.plan import Plan

    arrivals = []  # (perf_counter, result) as results reach the client

    finish_row = Plan.finish_row

    def arrived(plan, row, result):  # every result reaches the client through Plan.finish_row, as it arrives
        arrivals.append((time.perf_counter(), result))
        return finish_row(plan, row, result)

    busy0, own0, self0 = _cpu_busy_s(), _own_cpu_s(), time.process_time()
    t0 = time.perf_counter()
    Plan.finish_row = arrived  # the bench's own probe, for this call only
    try:
        res = run_campaign(name, runs, DEFAULT_SEED if seed is None else seed, None, out_dir, workers=workers,
                           stop_time=stop_time, fmu_dir=fmu_dir, progress=False, plots=False, log=lambda m: None)
    finally:
        Plan.finish_row = finish_row
    total = time.perf_counter() - t0
    busy1, own1, self1 = _cpu_busy_s(), _own_cpu_s(), time.process_time()
    if not res.complete:
        raise RuntimeError(f"{name}: campaign of {runs} runs on {workers} worker(s) incomplete")
    bad = [r for r in res.rows if r["status"] != "completed"]
    if bad:
        raise RuntimeError(f"{name}: run {bad[0]['run']} {bad[0]['status']}: {bad[0]['error']}")
    machine = busy1 - busy0 if busy0 is not None and busy1 is not None else None
    return figures(arrivals, res.summary, runs, t0, total, machine, own1 - own0, self1 - self0)


def figures(arrivals, summary, runs, t0, total, machine_busy_s, own_cpu_s, client_cpu_s) -> dict:
    """The figures of one campaign (module docstring) from what was measured around it.

    Parameters
    ----------
    arrivals : list of (float, dict)
        ``(perf_counter, result)`` of every run as its result reached the client, in that order; a result has
        ``worker``, ``wall_time_s``, ``cpu_time_s`` and ``loop_wall_s`` (None: not measured).
    summary : dict
        The campaign's summary (``execution``: ``workers``, ``startup_s``: ``planning_s``, ``executor_s``;
        ``stop_time_s``).
    runs : int
        Runs of the campaign.
    t0, total : float
        ``perf_counter`` when ``run_campaign`` was called, and its duration [s].
    machine_busy_s : float or None
        CPU time the whole machine spent busy meanwhile (None: unknown).
    own_cpu_s, client_cpu_s : float
        CPU time of this process and its ended children (the cluster), and of this process alone, meanwhile.
    """
    ex = summary["execution"]
    k = ex["workers"]
    start = ex["startup_s"]
    ready = t0 + start["planning_s"] + start["executor_s"]  # ~ the executor's own stamp (t0 is the call)
    times = sorted(t for t, _ in arrivals)
    results = [r for _, r in arrivals]
    steady = (len(times) - k) / (times[-1] - times[k - 1]) * 3600.0 if len(times) > k and times[-1] > times[k - 1] \
        else None
    first = {}
    for r in results:  # results arrive in the order they finished: a worker's first one is its first run
        first.setdefault(r["worker"], r)
    fixed = [r["wall_time_s"] - r["loop_wall_s"] for r in results if r.get("loop_wall_s") is not None]
    first_fixed = [r["wall_time_s"] - r["loop_wall_s"] for r in first.values() if r.get("loop_wall_s") is not None]
    first_arrival = arrivals[0]
    others = None
    if machine_busy_s is not None and total > 0:
        others = max(0.0, (machine_busy_s - own_cpu_s) / total)
    busy = sum(r["wall_time_s"] for r in results) / (k * (times[-1] - ready))
    run_cpu = _median(r["cpu_time_s"] for r in results)
    return {"runs": runs, "workers": k, "total_s": total, "runs_per_hour": steady,
            "runs_per_hour_e2e": runs / total * 3600.0, "planning_s": start["planning_s"],
            "cluster_s": start["executor_s"],
            "first_result_s": first_arrival[0] - ready - (first_arrival[1].get("loop_wall_s") or 0.0),
            "run_wall_s": _median(r["wall_time_s"] for r in results),
            "run_cpu_s": run_cpu,
            "run_fixed_s": _median(fixed), "first_run_fixed_s": _median(first_fixed),
            "busy": busy, "client_cpu_s": client_cpu_s / runs,
            "overhead_cpu_s": (own_cpu_s - sum(r["cpu_time_s"] for r in results)) / runs,
            "runs_per_hour_cpu": k * busy * 3600.0 / run_cpu if run_cpu else None,
            "others_cores": others, "stop_time_s": summary["stop_time_s"]}


def bench_campaign(quick: bool = False, fmu_dir="build/fmus", log=None, scenarios=None, sizes=None) -> list[dict]:
    """Runs per hour on 1 and 2 workers for each scenario (:data:`SCENARIOS`); one row per scenario and K.

    Parameters
    ----------
    quick : bool
        Shorter runs (``SIZES["quick"]``: a tenth of the simulated time or less), one repeat.
    fmu_dir : str
        This project's FMUs (built there first when missing or stale, outside the timings).
    scenarios : sequence of str, optional
        Instead of :data:`SCENARIOS`.
    sizes : dict, optional
        ``{"runs", "repeat", "stop_time": {scenario: seconds}}`` instead of :data:`SIZES`.

    Returns
    -------
    list of dict
        Row keys: ``item``, ``case`` (scenario), ``impl`` (``1 worker``, ``2 workers``), ``workers``,
        ``runs``, ``repeats``, ``stop_time_s``, ``runs_per_hour``, ``vs_1_worker``, ``runs_per_hour_e2e``,
        ``vs_1_worker_e2e``, ``planning_s``, ``cluster_s``, ``first_result_s``, ``run_wall_s``, ``run_cpu_s``,
        ``run_fixed_s``, ``first_run_fixed_s``, ``busy``, ``client_cpu_s``, ``overhead_cpu_s``,
        ``runs_per_hour_cpu``, ``vs_1_worker_cpu``, ``others_cores``, ``same_table``: medians over the repeats
        (module docstring).
    """
    from fmus.build import ensure_built

    from fmus.build import FMUS

    log = log or (lambda m: None)
    ensure_built(FMUS, fmu_dir, log=log)  # never inside a timing
    size = sizes or SIZES["quick" if quick else "full"]
    work = tempfile.mkdtemp(prefix="rdv_bench_mc_")
    rows = []
    try:
        for name in scenarios or SCENARIOS:
            stop = size["stop_time"].get(name)
            got = {k: [] for k in WORKERS}
            reference = None
            same = {k: True for k in WORKERS}
            for i in range(size["repeat"]):
                for k in (WORKERS if i % 2 == 0 else WORKERS[::-1]):
                    log(f"bench: campaign {name}, {size['runs']} runs on {k} worker(s), repeat {i + 1}/"
                        f"{size['repeat']}")
                    out = os.path.join(work, f"{name}-w{k}-r{i}")
                    got[k].append(campaign(name, size["runs"], k, out, stop, fmu_dir))
                    table = _table(out)
                    if reference is None:
                        reference = table
                    same[k] &= table == reference
                    shutil.rmtree(out, ignore_errors=True)
            for k in WORKERS:
                ms = got[k]

                def med(key, ms=ms):
                    return _median(m[key] for m in ms)

                def ratio(key, ms=ms):
                    return _median(a[key] / b[key] for a, b in zip(ms, got[WORKERS[0]])
                                   if a[key] is not None and b[key])

                rows.append({"item": ITEM, "case": name, "impl": f"{k} worker{'s' if k > 1 else ''}", "workers": k,
                             "runs": size["runs"], "repeats": size["repeat"], "stop_time_s": ms[0]["stop_time_s"],
                             "runs_per_hour": med("runs_per_hour"), "vs_1_worker": ratio("runs_per_hour"),
                             "runs_per_hour_e2e": med("runs_per_hour_e2e"), "vs_1_worker_e2e": ratio("runs_per_hour_e2e"),
                             "planning_s": med("planning_s"), "cluster_s": med("cluster_s"),
                             "first_result_s": med("first_result_s"), "run_wall_s": med("run_wall_s"),
                             "run_cpu_s": med("run_cpu_s"), "run_fixed_s": med("run_fixed_s"),
                             "first_run_fixed_s": med("first_run_fixed_s"), "busy": med("busy"),
                             "client_cpu_s": med("client_cpu_s"), "overhead_cpu_s": med("overhead_cpu_s"),
                             "runs_per_hour_cpu": med("runs_per_hour_cpu"), "vs_1_worker_cpu": ratio("runs_per_hour_cpu"),
                             "others_cores": med("others_cores"), "same_table": same[k]})
        return rows
    finally:
        shutil.rmtree(work, ignore_errors=True)


def goals(rows) -> dict:
    """Per scenario: 2 workers reach at least 1.8x the steady-state runs per hour of 1 worker."""
    out = {}
    for r in rows:
        if r["item"] == ITEM and r["workers"] == 2:
            v = r["vs_1_worker"]
            out[f"{r['case']}: 2 workers at least {GOAL_RATIO}x the runs per hour of 1"] = {
                "value": v, "goal": f">= {GOAL_RATIO}", "met": v is not None and v >= GOAL_RATIO}
    return out
