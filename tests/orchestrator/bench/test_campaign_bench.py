"""The bench's campaign item at tiny sizes (no timing assertions: the figures are only checked for consistency)."""

import json

from orchestrator.bench import campaign, report, runner

TINY = {"runs": 3, "repeat": 2, "stop_time": {"paper-attitude-thrusters": 0.4, "paper-position": 30.0}}


def test_campaign_item_rows_and_goals(fmu_dir):
    rows = campaign.bench_campaign(quick=True, fmu_dir=str(fmu_dir), sizes=TINY)
    assert [(r["case"], r["workers"]) for r in rows] == [(c, k) for c in campaign.SCENARIOS for k in campaign.WORKERS]
    for r in rows:
        assert r["item"] == "campaign" and r["runs"] == 3 and r["repeats"] == 2
        assert r["stop_time_s"] == TINY["stop_time"][r["case"]]
        assert r["same_table"] is True  # 1 and 2 workers, every repeat: the same table as the first campaign
        for key in ("runs_per_hour", "runs_per_hour_e2e", "runs_per_hour_cpu", "planning_s", "cluster_s",
                    "run_wall_s", "run_cpu_s", "run_fixed_s", "first_run_fixed_s", "client_cpu_s"):
            assert r[key] is not None and r[key] > 0, (key, r)
        assert r["runs_per_hour"] >= r["runs_per_hour_e2e"] * 0.5  # steady state: start-up left out
        assert 0 < r["busy"] <= 1.0 + 1e-9 and r["others_cores"] >= 0
        assert r["first_run_fixed_s"] >= 0 and r["run_fixed_s"] < r["run_wall_s"]
        if r["workers"] == 1:
            assert r["vs_1_worker"] == r["vs_1_worker_e2e"] == r["vs_1_worker_cpu"] == 1.0
        else:
            assert r["vs_1_worker"] > 0 and r["vs_1_worker_e2e"] > 0 and r["vs_1_worker_cpu"] > 0
    goals = campaign.goals(rows)
    assert set(goals) == {f"{c}: 2 workers at least 1.8x the runs per hour of 1" for c in campaign.SCENARIOS}
    for c in campaign.SCENARIOS:
        g = goals[f"{c}: 2 workers at least 1.8x the runs per hour of 1"]
        two = next(r for r in rows if r["case"] == c and r["workers"] == 2)
        assert g["value"] == two["vs_1_worker"] and g["met"] == (two["vs_1_worker"] >= 1.8) and g["goal"] == ">= 1.8"


def test_runner_has_the_campaign_item(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.setitem(campaign.SIZES, "quick", dict(TINY, repeat=1))
    monkeypatch.setattr(campaign, "SCENARIOS", ("paper-attitude-thrusters",))
    assert "campaign" in runner.ITEMS
    doc = runner.run_bench(quick=True, out_dir=str(tmp_path), fmu_dir=str(fmu_dir), items=["campaign"])
    assert doc["errors"] == {} and len(doc["items"]["campaign"]) == 2
    saved = json.loads((tmp_path / "bench-quick.json").read_text())
    assert list(saved["goals"]["campaign"]) == ["paper-attitude-thrusters: 2 workers at least 1.8x the runs per hour "
                                                "of 1"]
    md = (tmp_path / "bench-quick.md").read_text()
    assert report.TITLES["campaign"] in md and "| paper-attitude-thrusters | 2 workers |" in md
