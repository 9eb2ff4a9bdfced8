"""Bench item 3: end to end, our co-simulation against the monolithic run at the same step.

For each scenario, in the same process, alternately:

``co-simulation``
    The shipped SSP scenario on this project's FMUs under this master (its
    algorithm, Gauss-Seidel), the :class:`~orchestrator.results.recorder.Recorder`
    writing ``results.csv`` as the run goes, then the run metrics: what
    ``rendezvous run SCENARIO --no-plots`` does after loading and validating
    the system (that part, and building the FMUs, are outside the timing).
``monolithic``
    :func:`models.closedloop.simulate` (plant, SDRE controller and actuator of
    ``models/`` in one loop, no FMI) and its ``results.csv``: what
    ``rendezvous monolithic SCENARIO --no-plots`` does.

Both at the scenario's communication step, with the same integrators and
tolerances, the SDRE re-solved at every step. Each row gives the wall time
(the fastest of the repeats), the ratio to the monolithic run (of the fastest
runs, and the median of the ratios of runs made one after the other), the real-time
factor (simulated seconds per wall second), and the largest difference in the
relative position between the two runs (they compute the same physics: it is
the co-simulation's coupling error, zero to round-off without wheels).
"""

from __future__ import annotations

import os
import shutil
import statistics
import tempfile
import time

import numpy as np

ITEM = "end-to-end"
GOAL_RATIO = 1.2

#: scenario -> simulated duration [s] (full, quick)
DURATIONS = {"paper-position": (30000.0, 6000.0), "docking-6dof": (600.0, 40.0)}
#: runs of each, alternating co-simulation and monolithic, which one goes first alternating too (full, quick)
REPEATS = (5, 3)


def cosim(name, stop_time, fmu_dir, out_dir, algorithm=None):
    """Run scenario ``name`` to ``stop_time`` in this master (its algorithm, or ``algorithm``);
    ``(wall_s, loop_wall_s, r (N, 3))``."""
    from orchestrator.engine import Execution
    from orchestrator.results.recorder import Recorder
    from orchestrator.results import compute_metrics, signals
    from orchestrator.system import load_system

    with load_system(name, fmu_dir=fmu_dir) as system:
        os.makedirs(out_dir, exist_ok=True)
        wall0 = time.perf_counter()
        rec = Recorder(os.path.join(out_dir, "results.csv"))
        res = Execution(system, stop_time=stop_time, observers=[rec], algorithm=algorithm).run()
        if res.status != "completed":
            raise RuntimeError(f"co-simulation of {name}: {res.status}: {res.error}")
        cols = rec.columns()
        compute_metrics(cols)
        wall = time.perf_counter() - wall0
    return wall, res.wall_time_s, signals(cols)["r"]


def monolithic(name, stop_time, out_dir):
    """Run scenario ``name`` to ``stop_time`` monolithically; ``(wall_s, loop_wall_s, r (N, 3))``."""
    from models.closedloop import scenarios, simulate

    sc = scenarios()[name].with_(stop_time=stop_time)
    os.makedirs(out_dir, exist_ok=True)
    wall0 = time.perf_counter()
    res = simulate(sc)
    res.to_csv(os.path.join(out_dir, "results.csv"))
    wall = time.perf_counter() - wall0
    return wall, res.wall_time_s, res.series["r"]


def bench_endtoend(quick: bool = False, fmu_dir="build/fmus", work_dir=None, log=None, scenarios=None,
                   repeat=None) -> list[dict]:
    """Co-simulation against monolithic, per scenario; two rows per scenario.

    Parameters
    ----------
    quick : bool
        Shorter runs (:data:`DURATIONS`), one repeat.
    fmu_dir : str
        This project's FMUs (built there first when missing or stale).
    scenarios : dict, optional
        ``{scenario: simulated duration [s]}`` instead of :data:`DURATIONS`.
    repeat : int, optional
        Runs of each (default: :data:`REPEATS`).

    Returns
    -------
    list of dict
        Row keys: ``item``, ``case`` (scenario), ``impl`` (``co-simulation`` or ``monolithic``),
        ``simulated_s``, ``step_s``, ``steps``, ``wall_s`` (best of the repeats), ``loop_wall_s`` (the
        stepping loop alone: :attr:`RunResult.wall_time_s` or ``SimulationResult.wall_time_s``),
        ``vs_monolithic`` (best wall / best monolithic wall), ``vs_monolithic_paired`` (the median over the
        repeats of the ratio of the two runs made one after the other: the goal's figure),
        ``real_time_factor``, ``max_diff_r_m``, ``repeats``.
    """
    from models.closedloop import scenarios as mono_scenarios
    from fmus.build import ensure_built

    from fmus.build import FMUS

    log = log or (lambda m: None)
    ensure_built(FMUS, fmu_dir, log=log)  # never inside a timing
    cases = scenarios or {n: d[1] if quick else d[0] for n, d in DURATIONS.items()}
    own = work_dir is None
    work_dir = work_dir or tempfile.mkdtemp(prefix="rdv_bench_e2e_")
    rows = []
    try:
        for name, T in cases.items():
            step = mono_scenarios()[name].step
            reps = repeat or REPEATS[1 if quick else 0]
            runs = {"co-simulation": [], "monolithic": []}
            r_last = {}
            for i in range(reps):  # alternate, so that a noisy moment hits both; neither always goes first
                for impl in (("co-simulation", "monolithic") if i % 2 == 0 else ("monolithic", "co-simulation")):
                    log(f"bench: end to end {name} ({T:g} s), run {i + 1}/{reps}: {impl}")
                    if impl == "co-simulation":
                        w, lw, r = cosim(name, T, fmu_dir, os.path.join(work_dir, name, "cosim"))
                    else:
                        w, lw, r = monolithic(name, T, os.path.join(work_dir, name, "mono"))
                    runs[impl].append((w, lw))
                    r_last[impl] = r
            diff = float(np.max(np.abs(np.asarray(r_last["co-simulation"]) - np.asarray(r_last["monolithic"]))))
            mono_wall = min(w for w, _ in runs["monolithic"])
            for impl, vals in runs.items():
                wall = min(w for w, _ in vals)
                pairs = [a[0] / b[0] for a, b in zip(vals, runs["monolithic"])]
                rows.append({"item": ITEM, "case": name, "impl": impl, "simulated_s": T, "step_s": step,
                             "steps": int(round(T / step)), "wall_s": wall, "loop_wall_s": min(lw for _, lw in vals),
                             "vs_monolithic": wall / mono_wall, "vs_monolithic_paired": statistics.median(pairs),
                             "real_time_factor": T / wall, "max_diff_r_m": diff, "repeats": reps})
        return rows
    finally:
        if own:
            shutil.rmtree(work_dir, ignore_errors=True)


def goals(rows) -> dict:
    """The item's goal per scenario: co-simulation within 1.2x of monolithic (the paired ratio)."""
    out = {}
    for r in rows:
        if r["item"] == ITEM and r["impl"] == "co-simulation":
            v = r["vs_monolithic_paired"]
            out[f"{r['case']}: co-simulation within {GOAL_RATIO}x of monolithic"] = {
                "value": v, "goal": f"<= {GOAL_RATIO}", "met": v <= GOAL_RATIO}
    return out
