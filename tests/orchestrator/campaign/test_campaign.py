"""Monte Carlo campaigns: dispersion files, reproducible draws, dask vs serial, resume after a kill, failures recorded.

The campaigns are short (paper-attitude-thrusters, 4 s, 10 runs) and include failure injection: the
chaser mass is drawn from [-300, 1100] kg, so some runs are rejected by the plant FMU (negative mass).
"""

import argparse
import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchestrator.campaign import dispersion as dsp
from orchestrator.campaign import (RUNS_FILE, EXECUTION_COLUMNS, CampaignError, add_parser, main_montecarlo,
                                   plan_campaign, read_table, run_campaign)

ROOT = Path(__file__).resolve().parents[3]
SYSTEM = "paper-attitude-thrusters"
STOP = "4"
RUNS = 10
SEED = 7

# the paper's attitude dispersion, a mass range that reaches negative values, and a criterion that some runs miss
DISPERSION = """
description = "test: paper attitude dispersion, failure injection through the mass"
[[variable]]
name = "plant.chaser_mass"
distribution = "uniform"
low = -300.0
high = 1100.0
[[variable]]
names = ["plant.I_C[1,1]", "plant.I_C[2,2]", "plant.I_C[3,3]"]
distribution = "uniform"
relative = 0.1
[[variable]]
names = ["plant.w0[1]", "plant.w0[2]", "plant.w0[3]"]
distribution = "normal"
relative = 0.05
min = -0.01
max = 0.01
[[variable]]
names = ["plant.tau_dist[1]", "plant.tau_dist[2]", "plant.tau_dist[3]"]
distribution = "direction"
magnitude = 1e-4
[[success]]
metric = "max_torque_Nm"
max = 2.6
"""


def _parse(argv):
    p = argparse.ArgumentParser()
    add_parser(p.add_subparsers(dest="command"))
    return p.parse_args(["montecarlo"] + argv)


def _argv(out, fmu_dir, disp, *extra):
    return [SYSTEM, "--runs", str(RUNS), "--seed", str(SEED), "--stop-time", STOP, "--dispersion", str(disp),
            "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet", "--no-plots", *extra]


def _table(out):
    """The runs table as text cells, without the timing columns."""
    with open(Path(out) / RUNS_FILE, newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, c in enumerate(rows[0]) if c not in EXECUTION_COLUMNS]
    return [[r[i] for i in keep] for r in rows]


@pytest.fixture(scope="module")
def disp_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("disp") / "test-dispersion.toml"
    p.write_text(DISPERSION)
    return p


@pytest.fixture(scope="module")
def serial(fmu_dir, disp_file, tmp_path_factory):
    """The reference: the campaign run serially in this process."""
    out = tmp_path_factory.mktemp("mc") / "serial"
    t = time.perf_counter()
    assert main_montecarlo(_parse(_argv(out, fmu_dir, disp_file, "--serial"))) == 0
    print(f"\nserial campaign: {RUNS} runs in {time.perf_counter() - t:.1f} s")
    return out


# ----------------------------------------------------------------------------
# Dispersion files
# ----------------------------------------------------------------------------
def test_shipped_file_is_the_default(fmu_dir, tmp_path):
    """The paper's dispersion is defined once, in the shipped file: DEFAULT is its content, default() names it,
    and a campaign without --dispersion plans with it. Its numbers are the paper's (models.paper)."""
    import tomllib

    from models import paper

    path = ROOT / "orchestrator" / "scenarios" / "dispersion-paper.toml"
    with open(path, "rb") as fh:
        assert dsp.DEFAULT == tomllib.load(fh)
    assert dsp.default().source == dsp.DEFAULT_SOURCE == "orchestrator/scenarios/dispersion-paper.toml"
    assert dsp.default().data == dsp.load(path).data
    plan = plan_campaign(SYSTEM, 1, SEED, None, tmp_path / "plan", fmu_dir=str(fmu_dir), log=lambda m: None)
    assert plan.dispersion.source == dsp.DEFAULT_SOURCE and plan.dispersion.data == dsp.load(path).data
    # the content: the paper's section 7 (10 % uniform uncertainty, 1e-4 disturbances), plant only
    for v in dsp.default().variables:
        assert all(n.startswith("plant.") for n in v.names)
        if v.distribution == "uniform":
            assert v.params == {"relative": paper.UNCERTAINTY}, v
        else:
            assert v.distribution == "direction", v
            assert v.params["magnitude"] == (paper.DISTURBANCE_FORCE if v.loop == "position"
                                             else paper.DISTURBANCE_TORQUE), v
    assert dsp.default().columns({"position": True, "attitude": False}) == [
        "plant.chaser_mass", "plant.r0[1]", "plant.r0[2]", "plant.r0[3]", "plant.v0[1]", "plant.v0[2]",
        "plant.v0[3]", "plant.F_dist[1]", "plant.F_dist[2]", "plant.F_dist[3]"]
    assert dsp.default().columns({"position": False, "attitude": True}) == [
        "plant.chaser_mass", "plant.I_C[1,1]", "plant.I_C[2,2]", "plant.I_C[3,3]", "plant.w0[1]", "plant.w0[2]",
        "plant.w0[3]", "plant.tau_dist[1]", "plant.tau_dist[2]", "plant.tau_dist[3]"]
    assert plan.dispersion.columns(plan.loops) == dsp.default().columns({"position": False, "attitude": True})
    assert [c.metric for c in dsp.default().criteria({"position": False, "attitude": True})] == ["settling_time_s"]
    assert [(c.metric, c.max) for c in dsp.default().criteria({"position": True, "attitude": False})] == [
        ("time_to_1m_s", None), ("final_range_m", 1.0)]


def test_json_and_toml_read_the_same(tmp_path):
    import tomllib

    p = tmp_path / "d.json"
    p.write_text(json.dumps(tomllib.loads(DISPERSION)))
    q = tmp_path / "d.toml"
    q.write_text(DISPERSION)
    assert dsp.load(p).data == dsp.load(q).data


def test_errors_name_file_entry_key_and_value(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("""
colour = "blue"
[[variable]]
name = "plant.chaser_mass"
distribution = "gaussian"
[[variable]]
name = "chaser_mass"
distribution = "uniform"
relative = -0.1
[[variable]]
names = ["plant.r0[1]"]
distribution = "direction"
magnitude = 1.0
[[variable]]
name = "plant.w0[1]"
distribution = "uniform"
low = 2.0
high = 1.0
std = 3.0
[[success]]
metric = "time_to_mars"
""")
    with pytest.raises(dsp.DispersionError) as e:
        dsp.load(p)
    text = "\n".join(e.value.problems)
    for part in ("unknown top-level key 'colour'", "variable[0]: distribution = 'gaussian'",
                 "variable[1]: name = 'chaser_mass': expected 'component.variable'", "relative = -0.1: must be >= 0",
                 "variable[2]: a direction distribution needs at least 2 names",
                 "variable[3]: key 'std' does not apply to a uniform", "low = 2.0 must be < high = 1.0",
                 "success[0]: metric = 'time_to_mars'"):
        assert part in text, (part, text)
    assert all(str(p) in x for x in e.value.problems)
    p.write_text("[[variable]\nname = 1")
    with pytest.raises(dsp.DispersionError, match="not valid TOML"):
        dsp.load(p)
    (tmp_path / "d.yaml").write_text("x: 1")
    with pytest.raises(dsp.DispersionError, match="unknown format '.yaml'"):
        dsp.load(tmp_path / "d.yaml")


def test_draws_depend_only_on_seed_and_run(disp_file):
    d = dsp.load(disp_file)
    nominal = {n: 520.0 for n in d.columns()} | {f"plant.w0[{i}]": w for i, w in
                                                 enumerate((-0.005, 0.009, 0.002), 1)}
    a = [d.sample(dsp.run_rng(SEED, i), nominal) for i in range(20)]
    b = [d.sample(dsp.run_rng(SEED, i), nominal) for i in reversed(range(20))][::-1]
    assert a == b  # any order, any subset: run i's draws are its own
    assert a[3] != a[4] and a[3] != d.sample(dsp.run_rng(SEED + 1, 3), nominal)
    for s in a:
        assert -300.0 <= s["plant.chaser_mass"] <= 1100.0
        assert all(468.0 <= s[f"plant.I_C[{i},{i}]"] <= 572.0 for i in (1, 2, 3))
        assert all(-0.01 <= s[f"plant.w0[{i}]"] <= 0.01 for i in (1, 2, 3))
        assert math.isclose(math.hypot(*(s[f"plant.tau_dist[{i}]"] for i in (1, 2, 3))), 1e-4, rel_tol=1e-12)
    # bounds truncate: a normal far outside its bounds cannot be drawn, and says so
    tight = dsp.from_dict({"variable": [{"name": "plant.x", "distribution": "normal", "mean": 0.0, "std": 1.0,
                                         "min": 50.0, "max": 51.0}]}, "t")
    with pytest.raises(dsp.DispersionError, match="no value within"):
        tight.sample(dsp.run_rng(0, 0), {"plant.x": 0.0})


def test_names_are_checked_against_the_system(fmu_dir, tmp_path):
    bad = dsp.from_dict({"variable": [
        {"name": "plnt.chaser_mass", "distribution": "uniform", "relative": 0.1},
        {"name": "plant.chaser_mas", "distribution": "uniform", "relative": 0.1},
        {"name": "plant.range", "distribution": "uniform", "relative": 0.1},
        {"name": "plant.tau[1]", "distribution": "uniform", "relative": 0.1},
        {"name": "plant.translation_model", "distribution": "uniform", "low": 0, "high": 1}]}, "bad.toml")
    with pytest.raises(CampaignError) as e:
        plan_campaign(SYSTEM, 2, 0, bad, tmp_path / "o", stop_time=2.0, fmu_dir=fmu_dir, log=lambda m: None)
    text = "\n".join(e.value.problems)
    for part in ("bad.toml: variable[0]: 'plnt.chaser_mass': no component 'plnt'",
                 "no variable 'chaser_mas' (did you mean chaser_mass", "'plant.range': is an output",
                 "'plant.tau[1]': is connected (its value comes from actuator.tau[1])",
                 "'plant.translation_model': is Integer"):
        assert part in text, (part, text)


# ----------------------------------------------------------------------------
# Campaigns
# ----------------------------------------------------------------------------
def test_serial_campaign_records_failures_and_summarises(serial):
    header, rows = read_table(serial / RUNS_FILE)
    assert [r["run"] for r in rows] == list(range(RUNS))
    failed = [r for r in rows if r["status"] == "failed"]
    done = [r for r in rows if r["status"] == "completed"]
    assert failed and done, "the seed must give both (failure injection through a negative mass)"
    for r in failed:
        assert r["plant.chaser_mass"] < 0 and "chaser_mass" in r["error"] and "must be >= 0" in r["error"]
        assert r["success"] is False and r["torque_effort_Nms"] is None
    for r in done:
        assert r["plant.chaser_mass"] > 0 and r["error"] is None and r["torque_effort_Nms"] > 0
        assert r["success"] == (r["max_torque_Nm"] <= 2.6)
    s = json.loads((serial / "summary.json").read_text())
    assert (s["runs"], s["finished"], s["failed"], s["completed"]) == (RUNS, RUNS, len(failed), len(done))
    assert s["successes"] == sum(r["success"] for r in rows)
    lo, hi = s["success_rate_ci95"]
    assert lo <= s["success_rate"] <= hi
    t = s["metrics"]["torque_effort_Nms"]
    assert t["n"] == len(done) and t["min"] <= t["p5"] <= t["p50"] <= t["p95"] <= t["max"]
    md = (serial / "summary.md").read_text()
    assert "## Failures" in md and "rendezvous run" in md and "torque_effort_Nms" in md


def test_two_worker_cluster_equals_serial(serial, fmu_dir, disp_file, tmp_path):
    out = tmp_path / "dask2"
    t = time.perf_counter()
    assert main_montecarlo(_parse(_argv(out, fmu_dir, disp_file, "--workers", "2"))) == 0
    print(f"\n2-worker LocalCluster campaign: {RUNS} runs in {time.perf_counter() - t:.1f} s (with start-up)")
    assert _table(out) == _table(serial)
    s = json.loads((out / "summary.json").read_text())
    assert s["execution"]["mode"] == "local-cluster" and s["execution"]["workers"] == 2


def test_killed_campaign_resumes_to_the_same_table(serial, fmu_dir, disp_file, tmp_path):
    """SIGKILL a 2-worker campaign (client and workers) once rows are on disk; resume on another cluster."""
    from distributed import LocalCluster

    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "orchestrator.cli", "montecarlo", *_argv(out, fmu_dir, disp_file, "--workers", "2")]
    import tempfile

    tmp = Path(tempfile.gettempdir())
    cached = set(tmp.glob("rdv-montecarlo-*.ssp")) | set(tmp.glob("rdv_mc_run_*"))  # what the workers leave
    proc = subprocess.Popen(cmd, cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    csv_path = out / RUNS_FILE
    n = 0
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if csv_path.exists():
                n = csv_path.read_bytes().count(b"\n") - 1
                if n >= 3:
                    break
            time.sleep(0.02)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)  # the campaign's client and its worker processes
        proc.wait()
    for p in (set(tmp.glob("rdv-montecarlo-*.ssp")) | set(tmp.glob("rdv_mc_run_*"))) - cached:
        if p.is_dir():  # killed workers cannot remove theirs
            shutil.rmtree(p)
        else:
            p.unlink()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()[-2000:]
    n = csv_path.read_bytes().count(b"\n") - 1
    assert 3 <= n < RUNS, n
    with open(csv_path, "ab") as fh:  # and a line cut by the crash
        fh.write(b"99,7,completed,tr")
    # resume on an existing cluster (--scheduler): different execution, same table
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        args = _parse(_argv(out, fmu_dir, disp_file, "--scheduler", cluster.scheduler_address))
        assert main_montecarlo(args) == 0
    assert _table(out) == _table(serial)
    s = json.loads((out / "summary.json").read_text())
    assert s["execution"]["runs_resumed"] == n and s["execution"]["runs_this_session"] == RUNS - n


def test_interrupt_then_resume_then_extend(serial, fmu_dir, disp_file, tmp_path, monkeypatch):
    out = tmp_path / "interrupted"
    from orchestrator.campaign.table import RunTable as Table

    append = Table.append

    def append_then_interrupt(table, row):  # Ctrl-C once the fourth row is written
        append(table, row)
        if len(table.rows) == 4:
            raise KeyboardInterrupt

    monkeypatch.setattr(Table, "append", append_then_interrupt)
    res = run_campaign(SYSTEM, RUNS, SEED, str(disp_file), out, serial=True, stop_time=float(STOP), fmu_dir=fmu_dir,
                       progress=False, plots=False, log=lambda m: None)
    monkeypatch.setattr(Table, "append", append)
    assert res.interrupted and not res.complete and len(res.rows) == 4
    assert json.loads((out / "summary.json").read_text())["complete"] is False
    assert main_montecarlo(_parse(_argv(out, fmu_dir, disp_file, "--serial"))) == 0
    assert _table(out) == _table(serial)
    # more runs later: only the new ones run, the first RUNS rows are unchanged
    more = _argv(out, fmu_dir, disp_file, "--serial")
    more[more.index(str(RUNS))] = str(RUNS + 2)
    assert main_montecarlo(_parse(more)) == 0
    assert _table(out)[: RUNS + 1] == _table(serial)
    assert len(_table(out)) == RUNS + 3


def test_retry_failed_runs_them_again(serial, fmu_dir, disp_file, tmp_path):
    out = tmp_path / "retry"
    shutil.copytree(serial, out)
    res = run_campaign(SYSTEM, RUNS, SEED, str(disp_file), out, serial=True, stop_time=float(STOP), fmu_dir=fmu_dir,
                       progress=False, plots=False, retry_failed=True, log=lambda m: None)
    failed = [r["run"] for r in res.rows if r["status"] == "failed"]
    assert res.complete and res.summary["execution"]["runs_this_session"] == len(failed) > 0
    assert _table(out) == _table(serial)  # a deterministic failure fails again, identically


def test_riccati_and_invalid_value_failures_are_rows(fmu_dir, tmp_path):
    """No stabilising Riccati solution (controller weights 0) and a NaN value: failed rows, campaign complete."""
    d = dsp.from_dict({"variable": [{"names": ["controller.Q_q", "controller.Q_w"], "distribution": "fixed",
                                     "value": 0.0},
                                    {"name": "plant.chaser_mass", "distribution": "uniform", "relative": 0.1}]},
                      "riccati")
    res = run_campaign(SYSTEM, 2, 0, d, tmp_path / "ric", serial=True, stop_time=1.0, fmu_dir=fmu_dir,
                       progress=False, plots=True, log=lambda m: None)
    assert res.complete and [r["status"] for r in res.rows] == ["failed", "failed"]
    assert all("RiccatiError" in r["error"] and "no stabilising solution" in r["error"] for r in res.rows)
    assert res.summary["failure_kinds"] and (tmp_path / "ric" / "summary.md").exists()
    d = dsp.from_dict({"variable": [{"name": "plant.chaser_mass", "distribution": "fixed", "value": math.nan}]},
                      "nan")
    res = run_campaign(SYSTEM, 1, 0, d, tmp_path / "nan", serial=True, stop_time=1.0, fmu_dir=fmu_dir,
                       progress=False, plots=False, log=lambda m: None)
    assert res.rows[0]["status"] == "failed" and "not a finite number" in res.rows[0]["error"]


def test_a_different_campaign_in_the_same_folder_is_refused(serial, fmu_dir, disp_file, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(serial, out)
    argv = _argv(out, fmu_dir, disp_file, "--serial")
    argv[argv.index(str(SEED))] = str(SEED + 1)
    with pytest.raises(CampaignError, match="holds a different campaign: seed: 7 -> 8"):
        main_montecarlo(_parse(argv))
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "montecarlo", *argv], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 2 and "holds a different campaign" in r.stderr
    bad = tmp_path / "bad.json"
    bad.write_text('{"variable": [{"name": "plant.chaser_mass", "distribution": "uniform"}]}')
    argv = _argv(tmp_path / "x", fmu_dir, bad, "--serial")
    r = subprocess.run([sys.executable, "-m", "orchestrator.cli", "montecarlo", *argv], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 2 and f"{bad}: variable[0]: a uniform distribution needs" in r.stderr, r.stderr


# ----------------------------------------------------------------------------
# Lazy planning: memory does not grow with --runs
# ----------------------------------------------------------------------------
def test_a_billion_run_plan_is_lazy(fmu_dir, disp_file, tmp_path):
    """Planning 10**9 runs and taking the first runs' specs stays small (tracemalloc peak), skips the done
    runs, and gives each run the draws of its own generator (the values of a fully planned campaign)."""
    import itertools
    import tracemalloc

    d = dsp.load(disp_file)
    tracemalloc.start()
    try:
        plan = plan_campaign(SYSTEM, 10**9, SEED, d, tmp_path / "big", stop_time=1.0, fmu_dir=fmu_dir,
                             log=lambda m: None)
        first = list(itertools.islice(plan.tasks({0, 2}), 4))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    print(f"tracemalloc peak {peak / 2**20:.1f} MiB")
    assert peak < 50 * 2**20, f"peak {peak / 2**20:.1f} MiB"
    assert plan.runs == 10**9 and [row["run"] for row, _ in first] == [1, 3, 4, 5]
    for row, task in first:
        assert (row, task) == plan.task(row["run"])
        values = d.sample(dsp.run_rng(SEED, row["run"]), plan.nominal, plan.loops)
        assert {k: row[k] for k in values} == values
        if task is not None:
            assert task["run"] == row["run"] and all(f"{n}=" in " ".join(task["sets"]) for n in values)


def test_dask_keeps_a_bounded_window_of_runs_in_flight(fmu_dir, disp_file, tmp_path):
    """The dask executor pulls runs as others finish: never more than its window submitted and unfinished."""
    import itertools

    from orchestrator.campaign import execute

    d = dsp.from_dict({"variable": [{"name": "plant.chaser_mass", "distribution": "uniform", "relative": 0.1}]},
                      "mass")
    plan = plan_campaign(SYSTEM, 10**9, SEED, d, tmp_path / "win", stop_time=0.4, fmu_dir=fmu_dir,
                         log=lambda m: None)
    pulled, in_flight, rows = [0], [], []

    def jobs():
        for job in itertools.islice(plan.tasks(), 12):
            pulled[0] += 1
            yield job

    def on_row(row):
        rows.append(row)
        in_flight.append(pulled[0] - len(rows))  # submitted and not finished (refilled before this row)

    execution = execute.Execution("local-cluster")
    execute._run_dask(plan, jobs(), on_row, execution, 1, None, lambda m: None)
    limit = max(execute.MIN_IN_FLIGHT, execute.IN_FLIGHT_PER_WORKER * execution.workers)
    assert sorted(r["run"] for r in rows) == list(range(12)) and all(r["status"] == "completed" for r in rows)
    assert max(in_flight) <= limit < 12, (in_flight, limit)


def test_a_vector_named_whole_in_a_dispersion_file_is_its_elements(fmu_dir, tmp_path):
    """``name = "plant.w0"`` disperses w0[1..3], exactly as the three names written out do."""
    whole = tmp_path / "whole.toml"
    whole.write_text('[[variable]]\nname = "plant.w0"\ndistribution = "uniform"\nrelative = 0.1\n'
                     '[[variable]]\nnames = ["plant.tau_dist"]\ndistribution = "direction"\nmagnitude = 1e-4\n')
    spelt = tmp_path / "spelt.toml"
    spelt.write_text('[[variable]]\nnames = ["plant.w0[1]", "plant.w0[2]", "plant.w0[3]"]\ndistribution = "uniform"\n'
                     'relative = 0.1\n[[variable]]\nnames = ["plant.tau_dist[1]", "plant.tau_dist[2]", '
                     '"plant.tau_dist[3]"]\ndistribution = "direction"\nmagnitude = 1e-4\n')
    plans = [plan_campaign("paper-attitude-thrusters", 3, 7, str(f), tmp_path / f.stem, stop_time=1.0,
                           fmu_dir=fmu_dir, log=lambda m: None) for f in (whole, spelt)]
    names = [f"plant.w0[{i}]" for i in (1, 2, 3)] + [f"plant.tau_dist[{i}]" for i in (1, 2, 3)]
    assert [c for c in plans[0].columns if c.startswith("plant.")] == names
    for run in range(3):
        assert plans[0].task(run)[0] == plans[1].task(run)[0]
    d = plans[0].task(0)[0]
    assert abs(math.hypot(*(d[f"plant.tau_dist[{i}]"] for i in (1, 2, 3))) - 1e-4) < 1e-18


def test_a_resume_with_nothing_to_do_says_so_and_no_lock_is_left(fmu_dir, disp_file, tmp_path):
    out = tmp_path / "mc"
    argv = _argv(out, fmu_dir, disp_file, "--serial")
    first = subprocess.run([sys.executable, "-m", "orchestrator.cli", "montecarlo", *argv], cwd=ROOT, capture_output=True,
                           text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    assert not (out / ".lock").exists()
    again = subprocess.run([sys.executable, "-m", "orchestrator.cli", "montecarlo", *argv], cwd=ROOT, capture_output=True,
                           text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "nothing to run" in again.stdout and "nothing to run" in again.stderr
    assert "worker(s)" not in again.stdout
    assert not (out / ".lock").exists()


def test_a_second_campaign_on_the_same_folder_is_refused(fmu_dir, tmp_path):
    """While a campaign runs (here: as it announces its runs, the folder locked), another process's campaign on
    the same --out is refused (an error naming the folder); the first one finishes, and leaves no .lock."""
    out = tmp_path / "mc"
    second = []

    def log(message):
        if not second and "runs, seed" in message:
            second.append(subprocess.run(
                [sys.executable, "-m", "orchestrator.cli", "montecarlo", SYSTEM, "--runs", "1", "--seed", str(SEED),
                 "--stop-time", "0.4", "--out", str(out), "--fmu-dir", str(fmu_dir), "--serial", "--quiet", "--no-plots"],
                cwd=ROOT, capture_output=True, text=True, timeout=300))

    res = run_campaign(SYSTEM, 1, SEED, out_dir=out, serial=True, stop_time=0.4, fmu_dir=fmu_dir, progress=False,
                       plots=False, log=log)
    assert second, "the campaign did not announce its runs"
    assert second[0].returncode != 0, second[0].stderr
    assert f"{out}: another campaign is running in this folder" in second[0].stderr
    assert "Traceback" not in second[0].stderr
    assert res.complete and len(res.rows) == 1
    assert not (out / ".lock").exists()
    again = subprocess.run([sys.executable, "-m", "orchestrator.cli", "montecarlo", SYSTEM, "--runs", "1",
                            "--seed", str(SEED), "--stop-time", "0.4", "--out", str(out), "--fmu-dir", str(fmu_dir), "--serial", "--quiet",
                            "--no-plots"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "nothing to run" in again.stderr, again.stderr


def test_the_seed_has_a_default_and_is_printed_and_stored(fmu_dir, tmp_path):
    from orchestrator.campaign.common import DEFAULT_SEED

    assert _parse(["paper-attitude-thrusters", "--runs", "2"]).seed == DEFAULT_SEED == 20261213
    res = run_campaign("paper-attitude-thrusters", 1, DEFAULT_SEED, out_dir=tmp_path / "s", serial=True,
                       stop_time=0.4, fmu_dir=fmu_dir, progress=False, plots=False, log=print)
    stored = json.loads((tmp_path / "s" / "campaign.json").read_text())
    assert stored["identity"]["seed"] == DEFAULT_SEED and res.summary["seed"] == DEFAULT_SEED
    from tests.docfigures import check_size, system_ssp_sizes

    for documented in system_ssp_sizes():  # what docs/montecarlo.md says of the archive it sends to the workers
        check_size((tmp_path / "s" / "system.ssp").stat().st_size, documented, "docs/montecarlo.md, system.ssp")
    # what produced the rows: each FMU by its sha256 (the file's own, independently) and GUID, and per session
    # the versions and the platform
    import hashlib
    import platform

    for c in stored["components"]:
        assert c["sha256"] == hashlib.sha256((Path(fmu_dir) / c["fmu"]).read_bytes()).hexdigest()
        assert c["guid"].startswith("{")
    assert [c["name"] for c in stored["components"]] == ["plant", "controller", "actuator"]
    session = stored["sessions"][-1]
    assert session["versions"]["python"] == platform.python_version() and session["platform"] == platform.platform()


def test_a_run_is_reproduced_by_its_command_without_a_mismatch_warning(serial, fmu_dir, disp_file, tmp_path):
    """The command the summary gives for a run (reproduce_command) runs it again through the CLI: the same
    metrics, bit for bit, and no warning although the dispersion changes the plant's copies of the system
    parameters alone (--allow-mismatch in the command: the model error is meant)."""
    import shlex

    from orchestrator.campaign import metric_names, plan_campaign, read_table, reproduce_command

    _, rows = read_table(Path(serial) / RUNS_FILE)
    row = next(r for r in rows if r["status"] == "completed")
    plan = plan_campaign(SYSTEM, RUNS, SEED, str(disp_file), str(serial), float(STOP), fmu_dir=str(fmu_dir),
                         log=lambda m: None)
    cmd = reproduce_command(plan, row)
    assert "--allow-mismatch" in cmd and "plant.chaser_mass=" in cmd
    argv = shlex.split(cmd)[1:] + ["--out", str(tmp_path / "again"), "--quiet", "--no-plots", "--fmu-dir", str(fmu_dir)]
    p = subprocess.run([sys.executable, "-m", "orchestrator.cli", *argv], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "warning" not in p.stderr, p.stderr
    metrics = json.loads((tmp_path / "again" / "metrics.json").read_text())["metrics"]
    compared = [m for m in metric_names() if isinstance(row.get(m), float) and metrics.get(m) is not None]
    assert len(compared) >= 3
    for m in compared:
        assert metrics[m] == row[m], m
    # without the flag the same command warns, naming the plant's and the controller's masses
    q = subprocess.run([sys.executable, "-m", "orchestrator.cli", *[a for a in argv if a != "--allow-mismatch"]],
                       capture_output=True, text=True, timeout=600)
    assert q.returncode == 0 and "plant.chaser_mass" in q.stderr and "controller.mass" in q.stderr, q.stderr


def test_a_campaign_below_100_percent_says_why_in_one_line(tmp_path):
    """The criteria the completed runs missed, with their counts, and the failed runs (summarize's own counts)."""
    from types import SimpleNamespace

    from orchestrator.campaign.dispersion import Criterion
    from orchestrator.campaign.summary import summarize, why_unsuccessful

    crit = (Criterion("settling_time_s", None, 300.0, "attitude"), Criterion("max_torque_Nm", None, 2.0, None))
    plan = SimpleNamespace(name="x", sha256="0", seed=1, runs=5, criteria=crit, stop_time=1.0, step=0.1,
                           algorithm="gauss-seidel", user_sets=[], nominal={}, loops=None,
                           dispersion=SimpleNamespace(source="d", description="", columns=lambda loops: [],
                                                      active=lambda loops: []))
    rows = [dict(run=i, status="completed", success=False, error=None, settling_time_s=None, max_torque_Nm=2.5,
                 wall_time_s=1.0, cpu_time_s=1.0) for i in range(3)]
    rows.append(dict(run=3, status="completed", success=True, error=None, settling_time_s=10.0, max_torque_Nm=1.0,
                     wall_time_s=1.0, cpu_time_s=1.0))
    rows.append(dict(run=4, status="failed", success=False, error="boom", wall_time_s=1.0, cpu_time_s=1.0))
    execution = SimpleNamespace(mode="serial", workers=1, address=None)
    s = summarize(plan, rows, execution, 1.0, 5, 0, True)
    assert why_unsuccessful(s) == ("not successful: settling_time_s not reached in 3 of 5 runs; max_torque_Nm <= 2 "
                                   "not met in 3 of 5 runs; 1 of 5 runs failed")
    rows = [dict(r, success=True, status="completed") for r in rows[:4]]
    assert why_unsuccessful(summarize(plan, rows, execution, 1.0, 4, 0, True)) is None
