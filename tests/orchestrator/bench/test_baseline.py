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


def test_against_head_both_sides_run_and_the_worktree_is_removed(monkeypatch):
    made = []  # this call's temporary folder (another test's bench may have a worktree of its own meanwhile)
    real = baseline.tempfile.mkdtemp
    monkeypatch.setattr(baseline.tempfile, "mkdtemp", lambda *a, **kw: made.append(real(*a, **kw)) or made[-1])
    rows = baseline.bench_baseline(scenarios={"paper-position": 20.0}, repeat=1, rev="HEAD")
    mine = [m for m in made if "rdv_bench_baseline_" in m]
    assert len(mine) == 1, made
    assert not [w for w in _worktrees() if w.startswith(mine[0])], _worktrees()
    assert not Path(mine[0]).exists()
    by = {r["impl"]: r for r in rows}
    assert set(by) == {"HEAD", "this tree"}
    tree = by["this tree"]
    assert tree["wall_s"] > 0 and tree["cpu_s"] > 0 and tree["speedup_paired"] > 0
    assert tree["max_metric_rel_diff"] is not None and tree["max_metric_rel_diff"] < 1e-9  # HEAD: the same physics
