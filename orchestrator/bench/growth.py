"""Bench item 4: how the co-simulation's cost grows, with simulated duration and with the number of FMUs.

Four series, each fitted with a least-squares line (slope, intercept, and the
coefficient of determination R^2: 1 for a straight line):

``duration, paper-position``
    The ``paper-position`` system (3 FMUs) at three durations: wall time
    against simulated time. Slope: wall seconds per simulated second.
``duration, trivial pair``
    The trivial two-FMU loop (:mod:`orchestrator.bench.trivial`) at three numbers of steps:
    the master alone.
``FMUs, chasers``
    1, 2 and 4 chasers in one system, each its own ``paper-position`` loop
    (plant, SDRE controller and thrusters: 3, 6 and 12 FMUs), written with
    :func:`orchestrator.system.write_ssd`: wall time against the number of FMUs.
``FMUs, trivial pairs``
    1 to 16 independent trivial pairs (2 to 32 FMUs): the master's cost per
    macro step (set-up removed, as in :mod:`orchestrator.bench.master_overhead`) against
    the number of FMUs.

Each series also gives the cost per unit (per simulated second, or per FMU)
at its smallest and largest point: equal for linear growth.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

ITEM = "growth"
#: Sizes per mode: the longest paper-position duration [s] (the series: 1/4, 1/2, 1 of it), the trivial pair's
#: largest number of steps (likewise), the chasers' duration [s], the trivial pairs' two run lengths (steps),
#: repeats of the real systems' runs and of the trivial ones.
SIZES = {"quick": {"duration_s": 2000.0, "pair_steps": 1_000_000, "chasers_s": 500.0,
                   "pairs_steps": (3000, 12000), "repeat": 1,
                   "repeat_trivial": 3},
         "full": {"duration_s": 12000.0, "pair_steps": 4_000_000, "chasers_s": 2000.0,
                  "pairs_steps": (5000, 20000), "repeat": 2,
                  "repeat_trivial": 5}}


def linear_fit(x, y) -> dict:
    """Least-squares ``y = intercept + slope x``: ``{"slope", "intercept", "r2"}``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    slope, intercept = np.polyfit(x, y, 1)
    pred = intercept + slope * x
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum((y - pred) ** 2)) / ss if ss > 0 else 1.0
    return {"slope": float(slope), "intercept": float(intercept), "r2": r2}


def chasers_ssd(path, n_chasers: int, scenario="paper-position") -> str:
    """An SSD with ``n_chasers`` independent loops of ``scenario`` (components ``plant_i``, ``controller_i``, ...).

    Chaser ``i`` starts at ``(1 - 0.1 (i - 1))`` times the scenario's initial
    relative position; everything else is the scenario's.
    """
    from models import paper
    from orchestrator.scenarios import CONNECTIONS, SCENARIOS, fmu_settings
    from orchestrator.system import write_ssd

    s = SCENARIOS[scenario]
    fmus = fmu_settings(s)
    comps, conns, kinds = [], [], {}
    for i in range(1, n_chasers + 1):
        names = {"plant": f"plant_{i}", "controller": f"controller_{i}", "actuator": f"actuator_{i}"}
        r0 = [x * (1.0 - 0.1 * (i - 1)) for x in paper.TABLE1_R0]
        values = {c: dict(v) for c, (_, v) in fmus.items()}
        values["plant"] |= {f"r0[{j + 1}]": ("Real", x) for j, x in enumerate(r0)}
        comps += [(names[c], f"resources/{fmu}.fmu", values[c], 1) for c, (fmu, _) in fmus.items()]
        for a, b, c, d in CONNECTIONS:
            conns.append((names[a], b, names[c], d))
            kinds[(names[a], b)] = ("output", "Real")
            kinds[(names[c], d)] = ("input", "Real")
    write_ssd(path, f"{scenario}-{n_chasers}-chasers", comps, conns,
              f"{n_chasers} independent {scenario} loops (bench)", 0.0, s.stop_time, s.step, "gauss-seidel", kinds)
    return str(path)


def _run_system(ssd, stop_time, fmu_dir, out_csv):
    """Prepare outside the timing, then time the run with the Recorder writing its CSV; wall seconds."""
    from orchestrator.engine import Execution
    from orchestrator.results.recorder import Recorder
    from orchestrator.system import load_system

    with load_system(ssd, fmu_dir=fmu_dir) as system:
        wall0 = time.perf_counter()
        res = Execution(system, stop_time=stop_time, observers=[Recorder(out_csv)]).run()
        wall = time.perf_counter() - wall0
        if res.status != "completed":
            raise RuntimeError(f"{ssd}: {res.status}: {res.error}")
    return wall


def _series_rows(case, unit, xs, ys, y_name, extra=None):
    """One row per point of a series, with the series' fit; ``extra``: a dict for every row, or one per point."""
    fit = linear_fit(xs, ys)
    extras = extra if isinstance(extra, list) else [extra or {}] * len(xs)
    rows = []
    for x, y, more in zip(xs, ys, extras):
        row = {"item": ITEM, "case": case, "impl": "ours-gauss-seidel", unit: x, y_name: y,
               f"{y_name}_per_{unit}": y / x, "fit_slope": fit["slope"], "fit_intercept": fit["intercept"],
               "fit_r2": fit["r2"]}
        row.update(more)
        rows.append(row)
    return rows


def bench_growth(quick: bool = False, fmu_dir="build/fmus", work_dir=None, log=None) -> list[dict]:
    """The four growth series (see the module docstring); one row per point.

    Returns
    -------
    list of dict
        Row keys: ``item``, ``case`` (the series), ``impl``, the abscissa (``simulated_s``, ``steps`` or
        ``fmus``), the measured value (``wall_s`` or ``us_per_step``), that value per unit of the abscissa,
        and the series' ``fit_slope``, ``fit_intercept`` and ``fit_r2``.
    """
    from fmus.build import ensure_built
    from orchestrator.system import load_system
    from orchestrator.scenarios import ssd_path

    from fmus.build import FMUS

    from .master_overhead import ours_pair
    from .trivial import STEP, build_trivial, pair_ssd, pairs_ssd

    log = log or (lambda m: None)
    ensure_built(FMUS, fmu_dir, log=log)
    own = work_dir is None
    work = Path(work_dir or tempfile.mkdtemp(prefix="rdv_bench_growth_"))
    rows = []
    size = SIZES["quick" if quick else "full"]
    try:
        out_csv = str(work / "results.csv")
        repeat, repeat_trivial = size["repeat"], size["repeat_trivial"]
        # duration, paper-position (3 FMUs)
        D = size["duration_s"]
        durations = [D / 4, D / 2, D]
        walls = {T: [] for T in durations}
        for r in range(repeat):
            for T in durations:
                log(f"bench: growth, paper-position to {T:g} s ({r + 1}/{repeat})")
                walls[T].append(_run_system(str(ssd_path("paper-position")), T, fmu_dir, out_csv))
        rows += _series_rows("duration, paper-position (3 FMUs)", "simulated_s", durations,
                             [min(walls[T]) for T in durations], "wall_s", {"repeats": repeat})
        # duration, trivial pair
        fmus = build_trivial(work / "fmus")
        pair = load_system(pair_ssd(work / "pair.ssd", fmus), work_dir=str(work))
        N = size["pair_steps"]
        steps = [N // 4, N // 2, N]
        walls = {n: [] for n in steps}
        ours_pair(pair, 500)
        for r in range(repeat_trivial):
            for n in steps:
                walls[n].append(ours_pair(pair, n)[0])
        rows += _series_rows("duration, trivial pair (2 FMUs)", "simulated_s", [n * STEP for n in steps],
                             [min(walls[n]) for n in steps], "wall_s", [{"steps": n} for n in steps])
        # FMUs, chasers
        T = size["chasers_s"]
        counts = [1, 2, 4]
        walls = {c: [] for c in counts}
        ssds = {c: chasers_ssd(work / f"chasers-{c}.ssd", c) for c in counts}
        for r in range(repeat):
            for c in counts:
                log(f"bench: growth, {c} chaser(s), {T:g} s ({r + 1}/{repeat})")
                walls[c].append(_run_system(ssds[c], T, fmu_dir, out_csv))
        rows += _series_rows(f"FMUs, paper-position chasers ({T:g} s)", "fmus", [3 * c for c in counts],
                             [min(walls[c]) for c in counts], "wall_s", {"repeats": repeat})
        # FMUs, trivial pairs: cost per macro step, set-up removed; the counts interleaved round by round
        pairs = [1, 2, 4, 8, 16]
        systems = {p: load_system(pairs_ssd(work / f"pairs-{p}.ssd", fmus, p), work_dir=str(work)) for p in pairs}
        n1, n2 = size["pairs_steps"]
        runs = {}
        for p in pairs:
            runs[p] = _pairs_runner(systems[p])
            runs[p](200)
        t = {p: {n1: [], n2: []} for p in pairs}
        for _ in range(repeat_trivial):
            for p in pairs:
                for n in (n1, n2):
                    t[p][n].append(runs[p](n))
        per_step = [(min(t[p][n2]) - min(t[p][n1])) / (n2 - n1) * 1e6 for p in pairs]
        log("bench: growth, trivial pairs: " + ", ".join(f"{p}: {c:.3f} us" for p, c in zip(pairs, per_step)))
        rows += _series_rows("FMUs, trivial pairs (cost per macro step)", "fmus",
                             [2 * p for p in pairs], per_step, "us_per_step", {"steps": f"{n1}/{n2}"})
        return rows
    finally:
        if own:
            shutil.rmtree(work, ignore_errors=True)


def _pairs_runner(system):
    from orchestrator.engine import Execution

    from .trivial import STEP

    def run(n):
        wall0 = time.perf_counter()
        res = Execution(system, STEP, n * STEP, "gauss-seidel").run()
        if res.status != "completed":
            raise RuntimeError(f"trivial pairs: {res.status}: {res.error}")
        return time.perf_counter() - wall0

    return run


#: R^2 of a series' straight-line fit from which its growth is called linear (three to five noisy points).
LINEAR_R2 = 0.98


def goals(rows) -> dict:
    """Linear growth: every series' straight-line fit has R^2 >= :data:`LINEAR_R2`."""
    out = {}
    for case in dict.fromkeys(r["case"] for r in rows if r["item"] == ITEM):
        r2 = next(r["fit_r2"] for r in rows if r["item"] == ITEM and r["case"] == case)
        out[f"{case}: linear (R^2 of the straight-line fit)"] = {"value": r2, "goal": f">= {LINEAR_R2}",
                                                                 "met": r2 >= LINEAR_R2}
    return out
