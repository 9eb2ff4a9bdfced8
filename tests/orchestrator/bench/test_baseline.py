"""The bench's baseline item (tiny runs, no timing assertions): both sides run their own code, the worktree is
removed, the rows and the goal are made from the runs."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.bench import baseline


def _worktrees():
    r = subprocess.run(["git", "worktree", "list", "--porcelain"], cwd=baseline.ROOT, text=True,
                       capture_output=True, check=True)
    return {line.split(maxsplit=1)[1] for line in r.stdout.splitlines() if line.startswith("worktree ")}


def test_metric_rel_diff(tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"metrics": {"x": 1.0, "y": None, "n": 3, "only_a": 5.0}}))
    b.write_text(json.dumps({"metrics": {"x": 1.0 + 1e-12, "y": None, "n": 3}}))
    assert math.isclose(baseline.metric_rel_diff(a, b), 1e-12, rel_tol=1e-3)
    b.write_text(json.dumps({"metrics": {"x": 1.0, "y": 2.0, "n": 3}}))
    assert baseline.metric_rel_diff(a, b) == math.inf  # not reached on one side, a value on the other
    assert baseline.metric_rel_diff(a, tmp_path / "missing.json") is None


def test_check_imports_refuses_another_folders_code(tmp_path):
    baseline.check_imports(sys.executable, baseline.ROOT)
    with pytest.raises(RuntimeError):
        baseline.check_imports(sys.executable, tmp_path)  # nothing there: the import fails or comes from elsewhere


def test_unknown_commit_is_a_clear_error():
    with pytest.raises(RuntimeError, match="not in the repository"):
        baseline.bench_baseline(rev="0" * 40)


def test_goal_from_the_paired_ratio():
    rows = [{"item": "baseline", "case": "c", "impl": "this tree", "speedup_paired": 3.5},
            {"item": "baseline", "case": "c", "impl": baseline.BASE, "speedup_paired": None}]
    g = baseline.goals(rows)
    assert list(g.values()) == [{"value": 3.5, "goal": ">= 3", "met": True}]


def test_rows_pair_the_rounds():
    """speedup_paired is the median of the per-round ratios (runs made side by side), speedup_best the ratio of the
    best runs; the two need not agree."""
    cases = {"paper-position": 20.0}
    walls = {("paper-position", "REV"): [4.0, 9.0, 6.0], ("paper-position", "this tree"): [2.0, 3.0, 1.0]}
    cpus = {("paper-position", "REV"): [3.0, 3.0, 3.0], ("paper-position", "this tree"): [1.0, 1.5, 3.0]}
    rows = baseline.rows_of(cases, walls, cpus, {"paper-position": 0.0}, "REV", 3, "0123456789abcdef")
    by = {r["impl"]: r for r in rows}
    assert by["this tree"]["speedup_paired"] == 3.0  # median of 2, 3, 6
    assert by["this tree"]["speedup_best"] == 4.0  # 4 / 1
    assert by["this tree"]["speedup_cpu_paired"] == 2.0  # median of 3, 2, 1
    assert by["REV"]["wall_s"] == 4.0 and by["REV"]["wall_median_s"] == 6.0 and by["this tree"]["cpu_s"] == 1.0
    assert by["REV"]["speedup_paired"] is None and by["REV"]["commit"] == "0123456789ab"
    assert by["this tree"]["commit"] is None and by["this tree"]["max_metric_rel_diff"] == 0.0
    assert baseline.goals(rows)[f"paper-position: rendezvous run at least 3x faster than {baseline.BASE}"] == {
        "value": 3.0, "goal": ">= 3", "met": True}


def test_a_timed_run_is_the_whole_command(fmu_dir, tmp_path):
    """One side's run: the CLI's results written, a wall and a CPU time; a failing run is a clear error."""
    wall, cpu = baseline.timed_run(sys.executable, baseline.ROOT, fmu_dir, tmp_path / "out", "paper-position", 20.0)
    assert wall > 0 and cpu > 0 and cpu < 10 * wall
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["metrics"]
    with pytest.raises(RuntimeError, match="no-such-scenario"):
        baseline.timed_run(sys.executable, baseline.ROOT, fmu_dir, tmp_path / "bad", "no-such-scenario", 20.0)


def test_the_worktree_is_removed_when_a_side_fails(monkeypatch, tmp_path):
    """A side that cannot import its code ends the item with a clear error, and its git worktree and temporary
    folder are gone (the success path removes them in the same ``finally``)."""
    made = []  # this call's temporary folder (another test's bench may have a worktree of its own meanwhile)
    real = baseline.tempfile.mkdtemp
    monkeypatch.setattr(baseline.tempfile, "mkdtemp", lambda *a, **kw: made.append(real(*a, **kw)) or made[-1])
    broken = tmp_path / "python"
    broken.write_text("#!/bin/sh\nexit 1\n")
    broken.chmod(0o755)
    with pytest.raises(RuntimeError, match="cannot import the project"):
        baseline.bench_baseline(scenarios={"paper-position": 20.0}, repeat=1, rev="HEAD", python=str(broken))
    mine = [m for m in made if "rdv_bench_baseline_" in m]
    assert len(mine) == 1, made
    assert not [w for w in _worktrees() if w.startswith(mine[0])], _worktrees()
    assert not Path(mine[0]).exists()
