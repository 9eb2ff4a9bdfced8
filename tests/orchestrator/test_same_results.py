"""``.ci/same-results`` end to end on a real difference, and its comparison on files made to differ.

The end-to-end case does not compare HEAD with itself (in CI the two are the same tree): it clones this
repository's HEAD into a temporary folder, commits there a change that moves one scenario's results by a
relative 1e-6 (a controller weight in ``paper-attitude-hr12.ssd``), and runs the clone's copy of the working
tree's script against the clone's ``HEAD~1`` (this HEAD): the scenario must be reported DIFFERENT, with exit
status 1. (The verdicts on identical and nearly identical files: the comparison tests below.)
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / ".ci" / "same-results"


def _git_history_reason():
    """Why the script cannot run here (None when it can): it needs git and a checkout with a HEAD commit."""
    if shutil.which("git") is None:
        return "git is not installed"
    r = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0 or Path(r.stdout.strip()).resolve() != ROOT.resolve():
        return f"{ROOT} is not a git checkout"
    r = subprocess.run(["git", "rev-parse", "--verify", "--quiet", "HEAD^{commit}"], cwd=ROOT,
                       capture_output=True, text=True)
    if r.returncode != 0:
        return f"{ROOT} is a git checkout without history (no HEAD commit)"
    return None


def _git(*args, cwd):
    return subprocess.run(["git", "-c", "user.name=test", "-c", "user.email=test@example.com", *args], cwd=cwd,
                          check=True, capture_output=True, text=True).stdout.strip()


@pytest.mark.slow
def test_same_results_reports_a_change_of_the_results(tmp_path):
    reason = _git_history_reason()
    if reason:
        pytest.skip(reason)
    head = _git("rev-parse", "HEAD", cwd=ROOT)
    clone = tmp_path / "clone"
    _git("clone", "--quiet", "--shared", "--no-checkout", str(ROOT), str(clone), cwd=tmp_path)
    _git("checkout", "--quiet", "--detach", head, cwd=clone)
    shutil.copy2(SCRIPT, clone / ".ci" / "same-results")  # the script under test: the working tree's
    ssd = clone / "orchestrator" / "scenarios" / "paper-attitude-hr12.ssd"
    text = ssd.read_text()
    weight = '<ssv:Parameter name="Q_w">\n                    <ssv:Real value="100.0"/>'
    assert text.count(weight) == 1, "the hr12 scenario's Q_w binding moved: update this test"
    ssd.write_text(text.replace(weight, weight.replace("100.0", "100.0001")))
    _git("commit", "--quiet", "-am", "a change of the results", cwd=clone)
    env = dict(os.environ, PYTHON=sys.executable)  # both sides' runs with the interpreter running the tests
    r = subprocess.run([sys.executable, str(clone / ".ci" / "same-results"), "HEAD~1", "--stop-time", "2",
                        "--scenario", "paper-attitude-hr12"],
                       cwd=clone, env=env, capture_output=True, text=True, timeout=600)
    report = f"exit {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}"
    assert r.returncode == 1, report
    lines = {l.split()[0]: l for l in r.stdout.splitlines() if l.startswith("paper-attitude-")}
    assert "results.csv: DIFFERENT: max rel diff" in lines["paper-attitude-hr12"], report
    assert "DIFFERENCES FOUND" in r.stdout, report
    assert _git("worktree", "list", "--porcelain", cwd=clone).count("worktree ") == 1  # its worktree removed


def _load_script():
    import importlib.machinery
    import importlib.util

    loader = importlib.machinery.SourceFileLoader("same_results", str(SCRIPT))
    spec = importlib.util.spec_from_loader("same_results", loader)
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    return module


def test_compare_csv_finds_what_differs(tmp_path):
    sr = _load_script()
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    a.write_text("time,x,y\n0.0,1.0,2.0\n0.5,1.5,-0.0\n")

    def against(text):
        b.write_text(text)
        return sr.compare_csv(a, b)

    assert against(a.read_text()) == (True, "identical")
    assert against("time,x,y\n0.0,1.0,2.0\n0.5,1.5,0.0\n") == (True, "same values (spelling differs)")
    ok, text = against("time,x,y\n0.0,1.0,2.0\n0.5,1.5000000000001,-0.0\n")  # 7e-14 relative: within 1e-12
    assert ok and "max rel diff 6.66e-14 at x t=0.5 (1 values differ)" in text, text
    ok, text = against("time,x,y\n0.0,1.0,2.0000001\n0.5,1.5,-0.0\n")
    assert not ok and text.startswith("DIFFERENT: max rel diff 5e-08 at y t=0.0"), text
    assert against("time,x,z\n0.0,1.0,2.0\n0.5,1.5,-0.0\n")[0] is False
    assert against("time,x,y\n0.0,1.0,2.0\n")[1] == "DIFFERENT row count (2 in REV, 1 in tree)"
    assert against("time,x,y\n0.0,1.0,2.0\n0.5,1.5,nan\n")[1].startswith("DIFFERENT: max rel diff inf at y")
    assert against("time,x,y\n0.0,1.0,2.0\n0.5,1.5,abc\n")[1].startswith("DIFFERENT text in y")
    assert sr.compare_csv(a, tmp_path / "none.csv") == (False, "missing in tree")


def test_compare_metrics_finds_what_differs(tmp_path):
    import json

    sr = _load_script()
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    base = {"metrics": {"t": 20.0, "reached": None, "n": 3}, "wall_time_s": 1.0, "file": "/x/rev/s.ssd",
            "status": "completed"}

    def against(**changes):
        a.write_text(json.dumps(base))
        b.write_text(json.dumps({**base, **changes}))
        return sr.compare_metrics(a, b, [], [])

    assert against(wall_time_s=9.0, file="/elsewhere") == (True, "identical", [])  # run-specific fields
    ok, text, _ = against(metrics={"t": 20.0 * (1 + 1e-15), "reached": None, "n": 3})
    assert ok and "max rel diff" in text
    ok, text, _ = against(metrics={"t": 20.000001, "reached": None, "n": 3})
    assert not ok and text.startswith("DIFFERENT: metrics.t"), text
    ok, text, _ = against(metrics={"t": 20.0, "reached": 5.0, "n": 3})  # reached on one side only
    assert not ok and "metrics.reached" in text, text
    ok, text, _ = against(metrics={"t": 20.0, "reached": None})  # a metric gone
    assert not ok and "metrics.n" in text, text
    ok, text, _ = against(status="failed")
    assert not ok and "status" in text, text
    ok, _, notes = against(extra=1)  # a field only one side writes: noted, not a difference
    assert ok and notes == ["field 'extra' only in tree"]


def test_same_results_bad_usage_is_exit_2():
    r = subprocess.run([sys.executable, str(SCRIPT), "--stop-time", "-1"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "--stop-time" in r.stderr
