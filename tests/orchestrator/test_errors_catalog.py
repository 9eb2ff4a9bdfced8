"""The bad-input catalogue (:mod:`tools.errors_md`): every case through the real CLI, and docs/errors.md.

Each case must end with its non-zero exit status, a message that names the problem (the file,
component, variable or value), no Python traceback, no hang, and no result files left that look like
a finished run; docs/errors.md must be what :func:`tools.errors_md.generate` makes of the messages.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tools.errors_md import (CASES, DOC, OPTS, ROOT, Case, bytes_written, generate, materialise, message,
                             run_cases)




@pytest.fixture(scope="module")
def outcomes(fmu_dir, tmp_path_factory):
    """Every case run once: ``{name: (completed process, its folder)}``."""
    folders = {name: tmp_path_factory.mktemp(re.sub(r"\W+", "_", name)) for name in CASES}
    done = run_cases(CASES, folders, fmu_dir)  # each case a process of its own, in a folder of its own
    return {name: (done[name], folders[name]) for name in CASES}


@pytest.mark.parametrize("name", list(CASES))
def test_bad_input_is_reported_clearly(name, outcomes):
    case = CASES[name]
    p, tmp = outcomes[name]
    text = p.stdout + p.stderr
    assert p.returncode == case.exit, (p.returncode, text)
    assert "Traceback" not in text
    for w in case.words:
        assert w in p.stderr, (w, p.stderr)
    if "unrecognized arguments" not in case.words:  # argparse's own refusal quotes every argument it was given
        for refusal in ARGPARSE_REFUSALS:
            assert refusal not in p.stderr, (refusal, p.stderr)
    out = tmp / "out"
    left = sorted(x.name for x in out.iterdir()) if out.is_dir() else []
    assert not {"results.csv", "metrics.json", "runs.csv", "summary.json"} & set(left), left
    assert [x.name for x in (tmp / "systmp").iterdir()] == []  # nothing of ours left in the temporary folder
    inputs = {n.split("/")[0] for n in case.files} | {"out", "systmp"}
    assert {x.name for x in tmp.iterdir()} <= inputs  # nothing written beside the inputs
    assert len(p.stderr) <= case.max_message + 100  # the last line: the bytes written
    if case.max_written is not None:  # nothing unpacked: the process wrote less than the limit
        written = bytes_written(p)
        assert 0 <= written <= case.max_written, written


#: argparse's messages for a command line it cannot parse at all: a case that expects another message must not get
#: one of these (its words would be found in the quoted arguments whatever the CLI checks)
ARGPARSE_REFUSALS = ("unrecognized arguments", "invalid choice", "the following arguments are required",
                     "expected one argument")

#: cases run again as ``python -m orchestrator.cli`` in a process started from nothing, as a user's shell runs it
REAL_PROCESS = ("unknown subcommand option", "unknown variable", "negative mass", "--out is a file")


def test_a_case_through_the_real_script(fmu_dir, outcomes, tmp_path):
    """A few cases in a fresh interpreter (``python -m orchestrator.cli``, the ``rendezvous`` script's ``main``):
    the same exit status and message as the catalogue's forked process, and nothing left in TMPDIR."""
    procs = {}
    for name in REAL_PROCESS:
        case, tmp = CASES[name], tmp_path / re.sub(r"\W+", "_", name)
        tmp.mkdir()
        args = materialise(case, tmp)
        if "--out" not in args and args[0] == "run":
            args += ["--out", str(tmp / "out")]
        args += (OPTS if case.opts else ["--quiet", "--no-plots"]) + ["--fmu-dir", str(fmu_dir)]
        (tmp / "systmp").mkdir()
        env = dict(os.environ, MPLBACKEND="Agg", TMPDIR=str(tmp / "systmp"), **case.env)
        procs[name] = (subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *args], cwd=ROOT, env=env,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), tmp)
    for name, (proc, tmp) in procs.items():
        stdout, stderr = proc.communicate(timeout=300)
        real = subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
        forked, ftmp = outcomes[name]
        assert real.returncode == forked.returncode == CASES[name].exit, (name, real.returncode, forked.returncode)
        assert message(real, tmp, fmu_dir) == message(forked, ftmp, fmu_dir), name
        assert "Traceback" not in stdout + stderr
        assert list((tmp / "systmp").iterdir()) == [], name


def probe_main(argv):
    """A stand-in for the CLI's ``main`` (see the test below): ``argv[0]`` says what it does."""
    import signal

    what = argv[0]
    if what == "crash":
        os.kill(os.getpid(), signal.SIGKILL)
    if what == "raise":
        raise ValueError("a bug")
    if what == "write":
        (Path(argv[1]) / "big.bin").write_bytes(bytes(3 << 20))
    if what == "tmp":
        import tempfile

        Path(tempfile.mkdtemp()).joinpath("x").write_text(os.environ.get("PROBE", ""))
    if what == "exit":
        sys.exit(7)
    return 3


def test_the_catalogue_runner_reports_what_the_process_did(tmp_path):
    """The forked runner's figures are the process's own: a crash is a negative status, an exception a traceback
    and exit 1, ``sys.exit`` its status; the bytes written are the case's (from the fork, not the runner's imports),
    and each case has the temporary folder and environment it was given."""
    cases = {w: Case("probe", w, [w, "{tmp}"], [], files={}, env={"PROBE": w} if w == "tmp" else {})
             for w in ("crash", "raise", "write", "nothing", "tmp", "exit")}
    folders = {w: tmp_path / w for w in cases}
    for d in folders.values():
        d.mkdir()
    got = run_cases(cases, folders, tmp_path / "no-fmus", entry=f"{__name__}:probe_main")
    assert got["crash"].returncode == -9
    assert got["raise"].returncode == 1 and "ValueError: a bug" in got["raise"].stderr
    assert got["exit"].returncode == 7 and got["nothing"].returncode == 3
    assert bytes_written(got["write"]) >= 3 << 20
    assert 0 <= bytes_written(got["nothing"]) < 1 << 16
    [made] = (folders["tmp"] / "systmp").iterdir()
    assert (made / "x").read_text() == "tmp"


def test_nothing_escapes_an_archive():
    """The archive cases' members named outside the extraction folder were never written anywhere."""
    assert not Path("/tmp/rdv-absolute.txt").exists()


def test_the_catalogue_has_at_least_60_cases_across_areas():
    areas = {c.area for c in CASES.values()}
    assert len(CASES) >= 60
    assert {"CLI", "SSP", "FMU parameter", "dispersion file", "archive", "XML", "FMU", "output"} <= areas



def test_docs_errors_md_is_up_to_date(fmu_dir, outcomes):
    assert DOC.exists(), "run: .venv/bin/python -m tools.generate"
    assert DOC.read_text() == generate(fmu_dir, outcomes), \
        "docs/errors.md is stale: run .venv/bin/python -m tools.generate"


