"""The bench's campaign item: its figures from scripted measurements (where the right answer is known), its
pairing of the repeats, and one real campaign through the same call (no timing assertions)."""

import csv
import json
import statistics

import pytest

from orchestrator.bench import campaign, report, runner


def _result(worker, wall, loop, cpu):
    return {"worker": worker, "wall_time_s": wall, "loop_wall_s": loop, "cpu_time_s": cpu}


def test_figures_of_a_scripted_campaign():
    """Two workers, five runs: the first result of each worker after the cluster is ready at t0 + 3 s."""
    t0 = 100.0
    summary = {"execution": {"workers": 2, "startup_s": {"planning_s": 1.0, "executor_s": 2.0}}, "stop_time_s": 9.0}
    arrivals = [(t0 + 5.0, _result("a", 2.0, 1.5, 1.8)), (t0 + 5.5, _result("b", 2.5, 1.5, 2.0)),
                (t0 + 7.0, _result("a", 2.0, 1.8, 1.9)), (t0 + 8.0, _result("b", 2.5, 2.0, 2.1)),
                (t0 + 9.0, _result("a", 2.0, None, 2.2))]
    f = campaign.figures(arrivals, summary, 5, t0, 10.0, machine_busy_s=30.0, own_cpu_s=12.0, client_cpu_s=1.5)
    assert f["workers"] == 2 and f["planning_s"] == 1.0 and f["cluster_s"] == 2.0 and f["stop_time_s"] == 9.0
    # steady state: the 3 runs after the first 2, over the time from the 2nd result (t0 + 5.5) to the last
    assert f["runs_per_hour"] == pytest.approx(3 / 3.5 * 3600)
    assert f["runs_per_hour_e2e"] == pytest.approx(5 / 10.0 * 3600)
    assert f["first_result_s"] == pytest.approx(5.0 - 3.0 - 1.5)  # beyond the first run's own loop
    assert f["run_wall_s"] == 2.0 and f["run_cpu_s"] == 2.0
    assert f["run_fixed_s"] == pytest.approx(0.5)  # median of 0.5, 1.0, 0.2, 0.5 (the last run: no loop time)
    assert f["first_run_fixed_s"] == pytest.approx(0.75)  # worker a's first run 0.5, b's 1.0
    assert f["busy"] == pytest.approx(11.0 / (2 * 6.0))  # 11 s of runs over 2 workers x (t0 + 9) - (t0 + 3)
    assert f["client_cpu_s"] == pytest.approx(0.3)
    assert f["overhead_cpu_s"] == pytest.approx((12.0 - 10.0) / 5)
    assert f["runs_per_hour_cpu"] == pytest.approx(2 * f["busy"] * 3600 / 2.0)
    assert f["others_cores"] == pytest.approx((30.0 - 12.0) / 10.0)
    one = [(t0 + 4.0, _result("a", 1.0, 0.5, 0.9))]
    f1 = campaign.figures(one, dict(summary, execution={"workers": 1, "startup_s": summary["execution"]["startup_s"]}),
                          1, t0, 5.0, machine_busy_s=None, own_cpu_s=1.0, client_cpu_s=0.1)
    assert f1["runs_per_hour"] is None and f1["others_cores"] is None  # no steady state in one run


def test_bench_campaign_pairs_each_repeat_and_compares_the_tables(fmu_dir, monkeypatch):
    """Workers interleaved (1, 2, then 2, 1), each ratio over the 1-worker campaign of the same repeat, medians of
    the repeats, and ``same_table`` False for the K whose runs table differs."""
    made = []
    rate = {(1, 0): 100.0, (2, 0): 190.0, (2, 1): 150.0, (1, 1): 50.0, (1, 2): 100.0, (2, 2): 180.0}

    def fake_campaign(name, runs, workers, out_dir, stop_time=None, fmu_dir=None, seed=None):
        i = sum(1 for m in made if m[0] == name and m[1] == workers)
        made.append((name, workers, stop_time))
        r = rate[(workers, i)]
        return {"runs": runs, "workers": workers, "total_s": 1.0, "runs_per_hour": r, "runs_per_hour_e2e": r / 2,
                "planning_s": 0.1, "cluster_s": 0.2, "first_result_s": 0.3, "run_wall_s": 0.4, "run_cpu_s": 0.5,
                "run_fixed_s": 0.1, "first_run_fixed_s": 0.2, "busy": 0.9, "client_cpu_s": 0.01,
                "overhead_cpu_s": 0.02, "runs_per_hour_cpu": r * 1.1, "others_cores": 0.0, "stop_time_s": stop_time}

    monkeypatch.setattr(campaign, "campaign", fake_campaign)
    monkeypatch.setattr(campaign, "_table", lambda out: [["run"], ["1"]] if len(made) != 5 else [["run"], ["X"]])
    sizes = {"runs": 4, "repeat": 3, "stop_time": {"paper-position": 30.0}}
    rows = campaign.bench_campaign(fmu_dir=str(fmu_dir), scenarios=["paper-position"], sizes=sizes)
    assert [w for _, w, _ in made] == [1, 2, 2, 1, 1, 2] and {s for *_, s in made} == {30.0}
    one, two = rows
    assert (one["workers"], two["workers"]) == (1, 2) and two["impl"] == "2 workers"
    assert two["runs_per_hour"] == statistics.median([190.0, 150.0, 180.0])
    assert two["vs_1_worker"] == statistics.median([1.9, 3.0, 1.8])  # paired per repeat, not 180 / 100
    assert one["vs_1_worker"] == 1.0 and two["vs_1_worker_cpu"] == pytest.approx(1.9)
    assert one["same_table"] is False and two["same_table"] is True  # the 5th campaign (1 worker) differed
    g = campaign.goals(rows)
    assert g == {"paper-position: 2 workers at least 1.8x the runs per hour of 1": {
        "value": 1.9, "goal": ">= 1.8", "met": True}}


@pytest.mark.slow
def test_one_real_campaign_through_the_benchs_call(fmu_dir, tmp_path):
    """The bench's call into run_campaign (a LocalCluster of one worker, its result hook): the figures are of the
    runs the campaign wrote."""
    out = tmp_path / "c"
    f = campaign.campaign("paper-attitude-thrusters", 2, 1, str(out), stop_time=0.4, fmu_dir=str(fmu_dir))
    with open(out / "runs.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 2 and f["runs"] == 2 and f["workers"] == 1 and f["stop_time_s"] == 0.4
    assert f["run_wall_s"] == pytest.approx(statistics.median(float(r["wall_time_s"]) for r in table))
    assert f["run_cpu_s"] == pytest.approx(statistics.median(float(r["cpu_time_s"]) for r in table))
    assert 0 < f["busy"] <= 1.0 + 1e-9
    assert json.loads((out / "summary.json").read_text())["runs"] == 2


def test_runner_has_the_campaign_item(tmp_path, monkeypatch):
    rows = [{"item": "campaign", "case": "paper-attitude-thrusters", "impl": f"{k} worker{'s' if k > 1 else ''}",
             "workers": k, "runs_per_hour": 100.0 * k, "vs_1_worker": float(k)} for k in (1, 2)]
    monkeypatch.setitem(runner.RUNNERS, "campaign", lambda quick, fmu_dir, log: rows)
    assert "campaign" in runner.ITEMS
    doc = runner.run_bench(quick=True, out_dir=str(tmp_path), items=["campaign"])
    assert doc["errors"] == {} and doc["items"]["campaign"] == rows
    saved = json.loads((tmp_path / "bench-quick.json").read_text())
    assert saved["goals"]["campaign"] == {"paper-attitude-thrusters: 2 workers at least 1.8x the runs per hour "
                                          "of 1": {"value": 2.0, "goal": ">= 1.8", "met": True}}
    md = (tmp_path / "bench-quick.md").read_text()
    assert report.TITLES["campaign"] in md and "| paper-attitude-thrusters | 2 workers |" in md
