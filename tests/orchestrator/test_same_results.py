"""``.ci/same-results`` end to end: HEAD's committed tree against the working tree, one short scenario.

In CI the two are the same tree, so this checks that the script works (the worktree, both sides' runs
from their own sources, the comparison and the exit status), not that a change kept the results; for
that, run ``.ci/same-results [REV]`` by hand (docs: the script's own help).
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


@pytest.mark.slow
def test_same_results_head_against_working_tree():
    reason = _git_history_reason()
    if reason:
        pytest.skip(reason)
    env = dict(os.environ, PYTHON=sys.executable)  # both sides' runs with the interpreter running the tests
    r = subprocess.run([sys.executable, str(SCRIPT), "HEAD", "--stop-time", "20", "--scenario", "paper-attitude-hr12"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"exit {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}"
    line = next(l for l in r.stdout.splitlines() if l.startswith("paper-attitude-hr12"))
    assert "results.csv:" in line and "metrics:" in line, r.stdout


def test_same_results_bad_usage_is_exit_2():
    r = subprocess.run([sys.executable, str(SCRIPT), "--stop-time", "-1"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert "--stop-time" in r.stderr
