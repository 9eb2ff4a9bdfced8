"""The recorder's CSV writer process: the same file as the run's own formatting, its failures named, and every
row it received written when the run's process dies."""

import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from orchestrator.results.recorder import Recorder
from orchestrator.results.csvwriter import CsvWriterError, InlineWriter, ProcessWriter
from orchestrator.run import run_system

from ..engine.test_execution import _run, _system


def test_the_writer_process_writes_what_the_run_writes_byte_for_byte(tmp_path):
    rng = np.random.default_rng(7)
    block = rng.standard_normal((300, 5)) * 10.0 ** rng.integers(-300, 300, (300, 5))
    block[0] = [0.0, -0.0, math.inf, -math.inf, math.nan]
    block[1] = [1.0, 1e16, 5e-324, np.nextafter(1.0, 2.0), 0.1]
    paths = tmp_path / "inline.csv", tmp_path / "process.csv"
    for p in paths:
        p.write_text("a,b,c,d,e\r\n")
    inline, proc = InlineWriter(str(paths[0])), ProcessWriter(str(paths[1]), 5)
    for w in (inline, proc):
        w.write(block[:120])
        w.write(block[120:121])
        w.write(block[121:])
        w.close()
    assert paths[0].read_bytes() == paths[1].read_bytes()
    import csv
    import io

    expected = io.StringIO()
    expected.write("a,b,c,d,e\r\n")
    csv.writer(expected).writerows(block.tolist())  # what the csv module writes, byte for byte
    assert paths[0].read_bytes() == expected.getvalue().encode()
    lines = paths[1].read_text().splitlines()
    assert lines[1] == "0.0,-0.0,inf,-inf,nan" and len(lines) == 301
    back = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    assert np.array_equal(back, block, equal_nan=True)  # every value as it was, bit for bit


@pytest.fixture(scope="module")
def trivial(tmp_path_factory):
    from orchestrator.bench.trivial import build_trivial

    d = tmp_path_factory.mktemp("trivial_csv")
    return build_trivial(d), d


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_a_run_records_the_same_file_with_and_without_the_writer_process(trivial, tmp_path, algorithm):
    fmus, _ = trivial
    system = _system(tmp_path / "rates.ssd", fmus, 1, 2)
    files, rows = [], []
    for name, process_rows in (("process", 0), ("inline", None)):
        rec = Recorder(str(tmp_path / f"{name}.csv"), flush_every=7, process_rows=process_rows)
        assert _run(system, algorithm, True, [rec], stop=0.06)[0] == "completed"
        assert rec.error is None
        files.append((tmp_path / f"{name}.csv").read_bytes())
        rows.append(rec.rows)
    assert files[0] == files[1] and rows[0] == rows[1]
    assert len(files[0].splitlines()) == 62  # the header and 61 rows


def test_a_writer_that_cannot_write_is_named_with_the_file_and_the_reason(tmp_path):
    path = tmp_path / "gone" / "results.csv"
    w = ProcessWriter(str(path), 3)
    with pytest.raises(CsvWriterError, match=r"gone/results\.csv: the CSV writer process ended with status 1: "
                                             r"FileNotFoundError"):
        for _ in range(200):  # the pipe takes the first blocks; a later write or the close finds the writer gone
            w.write(np.zeros((100, 3)))
            time.sleep(0.005)
        w.close()


def test_a_run_whose_rows_cannot_be_written_fails_and_says_why(fmu_dir, tmp_path, monkeypatch):
    from orchestrator.results import csvwriter

    real = csvwriter.ProcessWriter

    class Broken(real):  # the writer process is started on a file it cannot create
        def __init__(self, path, width):
            super().__init__(os.path.join(str(tmp_path), "no", "such", "folder.csv"), width)

    monkeypatch.setattr("orchestrator.results.sinks.ProcessWriter", Broken)
    out = run_system("paper-position", out_dir=str(tmp_path / "run"), fmu_dir=str(fmu_dir),  # 3001 rows
                     progress=False, plots=False)
    assert out.result.status == "failed"
    assert "the CSV writer process ended with status 1" in out.result.error and "folder.csv" in out.result.error
    assert len(out.columns["time"]) > 1  # what was recorded is still there


@pytest.mark.skipif(os.name != "posix", reason="SIGKILL")
def test_the_rows_sent_are_written_when_the_run_is_killed(fmu_dir, tmp_path):
    """The run's process killed (SIGKILL: no clean-up of its own) in the middle: the writer process ends at the
    pipe's end, and the file holds whole rows only, each the one the run recorded."""
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "orchestrator.cli", "run", "docking-6dof", "--no-plots", "--quiet", "--out",
           str(out), "--fmu-dir", str(fmu_dir)]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    csv = out / "results.csv"
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            if csv.exists() and csv.stat().st_size > 400 * 45 * 18:
                break
            time.sleep(0.05)
        else:
            pytest.fail("no rows written in 120 s")
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    size = -1
    while csv.stat().st_size != size:  # the writer finishes what it received, then ends
        size = csv.stat().st_size
        time.sleep(0.3)
    text = csv.read_bytes()
    assert text.endswith(b"\r\n")
    lines = text.decode().splitlines()
    width = len(lines[0].split(","))
    assert width == 45 and len(lines) > 400
    assert all(len(ln.split(",")) == width for ln in lines[1:])
    times = [float(ln.split(",")[0]) for ln in lines[1:]]
    assert times == [k * 0.04 for k in range(len(times))]
