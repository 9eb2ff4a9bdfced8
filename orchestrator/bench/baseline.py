"""Bench item ``baseline``: ``rendezvous run`` of ``docking-6dof`` and ``paper-position``, this tree against 54d4b7d.

The commit before issue 18's work on the models and the FMU path
(:data:`BASE`) is checked out with ``git worktree`` into a temporary folder
(removed at the end, also on an error), as ``.ci/same-results`` does. Both
sides run with this interpreter, each as ``python -m orchestrator.cli run
NAME --no-plots --quiet --out ... --fmu-dir ...`` from its own folder with
``PYTHONPATH`` set to that folder (checked first: its own ``orchestrator``,
``models`` and ``fmus`` are the ones imported, not an editable install's),
with its FMUs built by its own ``rendezvous build`` into its own folder
and its bytecode written (``compileall``, as a user's Python writes it at
the first run; ``PYTHONDONTWRITEBYTECODE`` is unset) before any timing,
with ``OPENBLAS_NUM_THREADS=1``.

Each round runs every scenario on both sides, one after the other, the side
that goes first alternating from round to round; the wall time of each run
is that of the whole command (interpreter start, loading, the run, the
results), as a user sees it. Per scenario the rows give each side's best
and median wall time, and on this tree's row ``speedup_paired``, the median
over the rounds of the ratio of the two runs made side by side (the goal's
figure: at least :data:`GOAL` times faster), and ``speedup_best``, the ratio
of the best runs; ``speedup_cpu_paired`` is the same paired median of the
runs' CPU times (user + system: what each run took of a core, less exposed to
other work on a shared machine than its wall time). ``max_metric_rel_diff`` is the largest relative
difference between the two sides' headline metrics (``metrics.json``) in
the last round.
"""

from __future__ import annotations

import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ITEM = "baseline"
#: The commit compared against: the code before issue 18's work on the models and the FMU path.
BASE = "54d4b7d"
#: The goal: this tree's ``rendezvous run`` at least this many times faster (paired median).
GOAL = 3.0
#: The scenarios (their durations: the scenario's own, full; :data:`orchestrator.bench.endtoend.DURATIONS`, quick).
SCENARIOS = ("docking-6dof", "paper-position")
#: Rounds (full, quick).
REPEATS = (5, 2)

ROOT = Path(__file__).resolve().parents[2]


def side_env(root: Path) -> dict:
    """The environment of one side's commands: ``PYTHONPATH`` its folder first, one BLAS thread."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(root) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env[var] = "1"
    env.pop("PYTHONHOME", None)
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # as a user's Python: bytecode written (see bench_baseline)
    return env


def check_imports(python: str, root: Path) -> None:
    """Raise RuntimeError unless ``python`` with ``PYTHONPATH=root`` imports ``root``'s own packages."""
    code = ("import orchestrator, models, fmus; print(orchestrator.__file__); print(models.__file__); "
            "print(fmus.__file__)")
    r = subprocess.run([python, "-c", code], cwd=root, env=side_env(root), text=True, capture_output=True)
    if r.returncode != 0:
        raise RuntimeError(f"cannot import the project from {root}:\n{r.stderr.strip()}")
    for f in r.stdout.split():
        if not Path(f).resolve().is_relative_to(root.resolve()):
            raise RuntimeError(f"with PYTHONPATH={root} the import came from {f}, not from {root}")


def _git(*args, cwd=ROOT, check=True):
    return subprocess.run(["git", *args], cwd=cwd, text=True, capture_output=True, check=check)


def _command(python, root, fmu_dir, out, name, stop_time):
    cmd = [python, "-m", "orchestrator.cli", "run", name, "--no-plots", "--quiet", "--out", str(out),
           "--fmu-dir", str(fmu_dir)]
    if stop_time is not None:
        cmd += ["--stop-time", repr(float(stop_time))]
    return cmd


def timed_run(python, root, fmu_dir, out, name, stop_time) -> tuple[float, float]:
    """One ``rendezvous run`` of a side: ``(wall time, CPU time)`` [s], the CPU time the command's user and
    system time (what it would take on an idle core). Raises RuntimeError when it fails."""
    cmd = _command(python, root, fmu_dir, out, name, stop_time)
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=root, env=side_env(root), text=True, capture_output=True)
    wall = time.perf_counter() - t0
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} (in {root}) failed with exit {r.returncode}:\n"
                           + "\n".join(r.stderr.strip().splitlines()[-5:]))
    return wall, (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)


def metric_rel_diff(a: Path, b: Path):
    """The largest relative difference between the numbers of two ``metrics.json`` files' ``metrics``."""
    try:
        ma = json.loads(a.read_text())["metrics"]
        mb = json.loads(b.read_text())["metrics"]
    except (OSError, ValueError, KeyError):
        return None
    worst = 0.0
    for k in set(ma) & set(mb):  # a metric that only one side computes is not a difference
        x, y = ma[k], mb[k]
        if isinstance(x, bool) or isinstance(y, bool) or not isinstance(x, (int, float)) \
                or not isinstance(y, (int, float)):
            if x != y:
                return math.inf
            continue
        if x != y:
            worst = max(worst, abs(x - y) / max(abs(x), abs(y)))
    return worst


def bench_baseline(quick: bool = False, fmu_dir=None, log=None, scenarios=None, repeat=None, rev=BASE,
                   python=None) -> list[dict]:
    """This tree's ``rendezvous run`` against ``rev``'s, alternating; two rows per scenario.

    Parameters
    ----------
    quick : bool
        The quick durations (:data:`orchestrator.bench.endtoend.DURATIONS`) and :data:`REPEATS` quick rounds.
    fmu_dir : str, optional
        Not used: each side builds its own FMUs into a temporary folder (accepted for the runner).
    scenarios : dict, optional
        ``{scenario: stop time [s] or None (the scenario's own)}`` instead.
    repeat : int, optional
        Rounds.
    rev : str
        The commit to compare against (default :data:`BASE`).
    python : str, optional
        The interpreter of both sides (default this one).

    Returns
    -------
    list of dict
        Row keys: ``item``, ``case`` (scenario), ``impl`` (``rev`` or ``this tree``), ``stop_time_s`` (None: the
        scenario's own), ``wall_s`` (best), ``wall_median_s``, ``speedup_paired``, ``speedup_best`` (this tree's
        row), ``cpu_s`` (best CPU time: user + system), ``speedup_cpu_paired`` (this tree's row: the paired median
        of the CPU times' ratios, less exposed to other work on the machine), ``max_metric_rel_diff``,
        ``repeats``, ``commit``.

    Raises
    ------
    RuntimeError
        ``rev`` is not in this repository (a shallow clone: fetch its history), a side imports another
        folder's code, or a run fails.
    """
    from . import endtoend

    log = log or (lambda m: None)
    python = python or sys.executable
    r = _git("rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}", check=False)
    if r.returncode != 0:
        raise RuntimeError(f"commit {rev} is not in the repository at {ROOT} (a shallow clone? "
                           f"git fetch --unshallow): the baseline needs it")
    commit = r.stdout.strip()
    cases = scenarios or {n: (endtoend.DURATIONS[n][1] if quick else None) for n in SCENARIOS}
    reps = repeat or REPEATS[1 if quick else 0]
    tmp = Path(tempfile.mkdtemp(prefix="rdv_bench_baseline_"))
    wt = tmp / "base"
    made = False
    try:
        r = _git("worktree", "add", "--detach", str(wt), commit, check=False)
        if r.returncode != 0:
            raise RuntimeError(f"git worktree add {wt} {commit} failed: {r.stderr.strip()}")
        made = True
        sides = {rev: wt, "this tree": ROOT}
        for side, root in sides.items():
            check_imports(python, root)
            log(f"bench: baseline: building {side}'s FMUs")
            b = subprocess.run([python, "-m", "orchestrator.cli", "build", "--out", str(tmp / "fmus" / side)],
                               cwd=root, env=side_env(root), text=True, capture_output=True)
            if b.returncode != 0:
                raise RuntimeError(f"rendezvous build failed in {root}:\n{b.stderr.strip()[-2000:]}")
            # each side's own bytecode, as a user's Python writes it at the first run (a shell with
            # PYTHONDONTWRITEBYTECODE set would otherwise compile every module at every timed run)
            subprocess.run([python, "-m", "compileall", "-q", "orchestrator", "models", "fmus"], cwd=root,
                           env=side_env(root), capture_output=True)
        walls = {(n, s): [] for n in cases for s in sides}
        cpus = {(n, s): [] for n in cases for s in sides}
        for i in range(reps):
            order = list(sides) if i % 2 == 0 else list(sides)[::-1]
            for name, T in cases.items():
                for side in order:
                    log(f"bench: baseline {name}, round {i + 1}/{reps}: {side}")
                    out = tmp / "out" / side / name
                    w, c = timed_run(python, sides[side], tmp / "fmus" / side, out, name, T)
                    walls[(name, side)].append(w)
                    cpus[(name, side)].append(c)
        diffs = {name: metric_rel_diff(tmp / "out" / rev / name / "metrics.json",
                                       tmp / "out" / "this tree" / name / "metrics.json") for name in cases}
        return rows_of(cases, walls, cpus, diffs, rev, reps, commit)
    finally:
        if made:
            _git("worktree", "remove", "--force", str(wt), check=False)
        shutil.rmtree(tmp, ignore_errors=True)
        _git("worktree", "prune", check=False)


def rows_of(cases: dict, walls: dict, cpus: dict, diffs: dict, rev: str, reps: int, commit: str) -> list[dict]:
    """The item's rows from its measurements: ``walls`` and ``cpus`` ``{(scenario, side): [one per round]}`` (side
    ``rev`` or ``"this tree"``, rounds in order, so that the i-th runs of the two sides were made side by side),
    ``diffs`` ``{scenario: max_metric_rel_diff}`` (see :func:`bench_baseline`)."""
    rows = []
    for name, T in cases.items():
        base, tree = walls[(name, rev)], walls[(name, "this tree")]
        cbase, ctree = cpus[(name, rev)], cpus[(name, "this tree")]
        for side, w, c in ((rev, base, cbase), ("this tree", tree, ctree)):
            mine = side == "this tree"
            rows.append({"item": ITEM, "case": name, "impl": side, "stop_time_s": T, "wall_s": min(w),
                         "wall_median_s": statistics.median(w),
                         "speedup_paired": statistics.median([a / b for a, b in zip(base, tree)]) if mine else None,
                         "speedup_best": min(base) / min(tree) if mine else None,
                         "cpu_s": min(c),
                         "speedup_cpu_paired": statistics.median([a / b for a, b in zip(cbase, ctree)]) if mine
                         else None,
                         "max_metric_rel_diff": diffs[name], "repeats": reps,
                         "commit": commit[:12] if not mine else None})
    return rows


def goals(rows) -> dict:
    """Per scenario: this tree's ``rendezvous run`` at least :data:`GOAL` times faster than the baseline's (paired)."""
    out = {}
    for r in rows:
        if r["item"] == ITEM and r["impl"] == "this tree" and r["speedup_paired"] is not None:
            v = r["speedup_paired"]
            out[f"{r['case']}: rendezvous run at least {GOAL:g}x faster than {BASE}"] = {
                "value": v, "goal": f">= {GOAL:g}", "met": v >= GOAL}
    return out
