"""The outputs of the examples in README.md and docs/ stay out of git: every ``--out PATH`` and
``--cross-check PATH`` of a ``.venv/bin/rendezvous`` line, and the folder of the Ecos example, are ignored."""

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: written by the examples besides their --out
OTHERS = ["ecos-run/ecos", "ecos-run/hr12.csv", "results/docking-6dof/results.csv", "build/fmus/X.fmu",
          "bench/results/bench.json"]


def example_outputs() -> list[str]:
    found = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for line in doc.read_text().splitlines():
            if not line.startswith(".venv/bin/rendezvous "):
                continue
            for path in re.findall(r"--(?:out|cross-check) (\S+)", line.split("#", 1)[0]):
                if path.startswith("/") or path.isupper() or path.startswith("docs/"):  # elsewhere, a placeholder,
                    continue  # or the committed paper reproduction (rendezvous report --out docs/results)
                found.append(path.rstrip("/") + ("/x" if path.endswith("/") else ""))
    return found


def test_the_examples_write_what_git_ignores():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    paths = example_outputs()
    assert {"docking.ssp", "out/x", "xc/x", "mc/x", "figures/x", "mc/att"} <= set(paths), paths
    p = subprocess.run(["git", "check-ignore", "--no-index", "--verbose", "--non-matching", *paths, *OTHERS],
                       cwd=ROOT, capture_output=True, text=True)
    tracked = [ln.split("\t", 1)[1] for ln in p.stdout.splitlines() if ln.startswith("::")]
    assert tracked == [], f"git would track these example outputs: {tracked}"
