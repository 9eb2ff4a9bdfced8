"""The committed docs/results are the report's output of the code as it is; the report's pieces are right.

The committed files are tied to the code by a fresh computation of the cheapest case
(``test_committed_thrusters_numbers_are_what_the_code_computes_now``: paper-attitude-thrusters on the
monolithic loop, which gives the co-simulation's numbers, at the headline step and at half of it); the other
tests check the committed files against independent references (the paper's numbers transcribed here, the
verdict bands, the wheel limit, the shipped dispersion) or one another."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from orchestrator import report
from orchestrator.report import CASES, SEED, errata, markdown, verdict

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


#: The paper's reported values (transcribed from the paper, independently of orchestrator.report.PAPER_VALUES).
PAPER = {
    "paper-position": {"time_to_1m_s": 20235.0, "target_periods_at_1m": 1.79, "force_effort_kNs": 3716.0,
                       "max_force_N": 3390.0},
    "paper-attitude-thrusters": {"settling_time_s": 45.0, "max_torque_Nm": 2.8, "torque_effort_Nms": 7.417},
    "paper-attitude-hr0610": {"torque_effort_Nms": 7.334},
    "paper-attitude-hr12": {"torque_effort_Nms": 12.2377},
}
#: The verdict bands the committed README states: "reproduced within 2 %, close within 10 %".
BANDS = {"reproduced": (0.0, 0.02), "close": (0.02, 0.10), "not reproduced": (0.10, math.inf)}


def readme_tables():
    """``{case: {quantity: (paper, ours, printed difference [%], verdict)}}`` from the committed README."""
    text = (RESULTS / "README.md").read_text()
    out = {}
    for case, body in re.findall(r"^### (\S+) \(communication step.*?\n\n(.*?)\n\n", text, flags=re.M | re.S):
        rows = {}
        for line in body.splitlines()[2:]:
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows[cells[0]] = (float(cells[1].split()[0]), float(cells[2].split()[0]),
                              float(cells[3].split()[0]), cells[4])
        out[case] = rows
    return out


#: how close a fresh run must come to the committed numbers: the same code gives them to a few ulps (the
#: monolithic loop and the co-simulation agree to ~1e-15 here); any change of the physics, the controller or
#: the metrics moves them by far more
FRESH_RTOL = 1e-9


@pytest.fixture(scope="module")
def fresh_thrusters():
    """paper-attitude-thrusters computed now on the report's monolithic path: ``(metrics at the committed
    headline step, metrics at half of it, settling times of the committed threshold sweep)``."""
    from models.metrics import compute_metrics

    summary = json.loads((RESULTS / "summary.json").read_text())
    step = summary["cases"]["paper-attitude-thrusters"]["step_s"]
    from models.closedloop import scenarios, simulate

    r = simulate(scenarios()["paper-attitude-thrusters"].with_(step=step))  # as report._mono, keeping the series
    at_h = r.metrics
    at_half = report._mono(("paper-attitude-thrusters", {"step": step / 2}))
    sweep = {k: compute_metrics(r.t, q=r.series["q"], w=r.series["w"], settle_fraction=float(k))["settling_time_s"]
             for k in summary["sensitivity"]["settling_threshold"]}
    return at_h, at_half, sweep


def test_committed_thrusters_numbers_are_what_the_code_computes_now(fresh_thrusters):
    """Fresh runs of the cheapest case (2 x ~1.5 s) against every committed number that case gives: its headline
    metrics, its step-halving row, its nominal-inertia sensitivity row and its settling-threshold sweep. A
    change of the results without ``rendezvous report`` regenerating docs/results fails here."""
    at_h, at_half, sweep = fresh_thrusters
    summary = json.loads((RESULTS / "summary.json").read_text())
    name = "paper-attitude-thrusters"
    close = lambda a, b: a == pytest.approx(b, rel=FRESH_RTOL, abs=1e-300)  # noqa: E731
    for key in report.HEADLINE[name]:
        assert close(summary["cases"][name]["metrics"][key], at_h[key]), key
        assert close(summary["convergence"][name][key]["H"], at_h[key]), key
        assert close(summary["convergence"][name][key]["H/2"], at_half[key]), key
    [nominal] = [row for row in summary["sensitivity"]["inertia"]
                 if row["case"] == name and row["inertia_kgm2"] == 520.0]
    for key in report.HEADLINE[name]:
        assert close(nominal[key], at_h[key]), key
    assert set(sweep) == set(summary["sensitivity"]["settling_threshold"])
    for k, v in sweep.items():
        assert close(summary["sensitivity"]["settling_threshold"][k], v), k


def test_regression_pin_committed_readme_is_the_report_of_the_committed_summary():
    """Regression pin: docs/results/README.md is `markdown()` of docs/results/summary.json (both written by
    `rendezvous report`, so this catches drift between the two, not a wrong number)."""
    summary = json.loads((RESULTS / "summary.json").read_text())
    strip = lambda t: re.sub(r"\(\d{4}-\d{2}-\d{2}\)", "(DATE)", t)  # noqa: E731
    assert strip(markdown(summary)) == strip((RESULTS / "README.md").read_text())
    for name in CASES:
        for f in summary["cases"][name]["figures"]:
            assert (RESULTS / f).exists(), f


def test_committed_readme_quotes_the_paper_and_its_verdicts_follow_the_stated_bands():
    """Independent of the report code: the paper column is the paper's numbers, each printed difference is
    (ours - paper) / paper of the printed columns, and each verdict is the band that difference falls in."""
    tables = readme_tables()
    assert {c: set(rows) for c, rows in tables.items()} == {c: set(v) for c, v in PAPER.items()}
    for case, rows in tables.items():
        for key, (paper_value, ours, diff_pct, word) in rows.items():
            assert paper_value == PAPER[case][key], (case, key)
            d = (ours - paper_value) / paper_value
            assert abs(100 * d - diff_pct) <= 0.05 + 1e-3 * abs(diff_pct), (case, key, d, diff_pct)
            lo, hi = BANDS[word]
            assert lo < abs(d) <= hi or (lo == 0.0 and abs(d) <= hi), (case, key, d, word)


def test_regression_pin_every_headline_number_converges_within_half_a_percent():
    """Regression pin on the committed step-halving table (summary.json); beside it, independently, each row's
    change is recomputed from its two values, and the H column is the committed headline run."""
    summary = json.loads((RESULTS / "summary.json").read_text())
    assert set(summary["convergence"]) == set(CASES)
    for name, rows in summary["convergence"].items():
        for key, r in rows.items():
            assert r["change"] is None or abs(r["change"]) < 0.005, (name, key, r)
            assert r["H"] == summary["cases"][name]["metrics"][key], (name, key)
            if r["change"] is not None:
                assert math.isclose(r["change"], (r["H/2"] - r["H"]) / r["H"], rel_tol=1e-9, abs_tol=1e-15)


def test_committed_hr12_torque_respects_the_wheel_limit():
    """A physical bound beside the pins: HR12 wheels give at most 0.2 N.m per axis, so |tau| <= 0.2 sqrt(3);
    the paper says the run saturates at first, so the bound is reached (at both steps)."""
    summary = json.loads((RESULTS / "summary.json").read_text())
    bound = 0.2 * math.sqrt(3.0)
    for key in ("H", "H/2"):
        assert summary["convergence"]["paper-attitude-hr12"]["max_torque_Nm"][key] == pytest.approx(bound,
                                                                                                     rel=1e-12)


def test_errata_evidence_is_recomputed():
    e = errata()
    assert abs(e["eq8_ratio_at_perigee"] - e["eq8_ratio_expected"]) < 1e-12
    assert e["eq44_residual"] > 1.0 and e["ours_position_residual"] < 1e-14
    assert e["eq57_residual"] > 0.5 and e["ours_attitude_residual"] < 1e-14
    assert e["eq54_residual"] > 0.1
    assert e["eq67_velocity_error_mps"] > 1000.0


def test_committed_robustness_is_the_campaign_with_its_default_dispersion():
    """The committed robustness runs are campaigns of orchestrator.campaign with the dispersion shipped now (its
    source, description and success criteria as the code gives them), seeded SEED, of at least 50 runs that all
    succeeded, and their spread is of the paper's quantities."""
    from orchestrator.campaign import dispersion as dsp

    summary = json.loads((RESULTS / "summary.json").read_text())
    default = dsp.default()
    loops = {"paper-position": {"position": True, "attitude": False},
             "paper-attitude-thrusters": {"position": False, "attitude": True}}
    assert set(summary["robustness"]) == set(loops)
    for name, r in summary["robustness"].items():
        assert r["dispersion"] == {"source": "orchestrator/scenarios/dispersion-paper.toml",
                                   "description": default.description}, name
        assert r["criteria"] == [c.text() for c in default.criteria(loops[name])], name
        assert r["seed"] == SEED
        assert r["runs"] >= 50 and r["successes"] == r["runs"] and r["errors"] == [], (name, r["errors"])
        assert set(r["spread"]) == set(PAPER[name])
        lo, hi = r["success_rate_ci95"]
        assert lo <= r["successes"] / r["runs"] <= hi, name


class _FakeResult:
    def __init__(self, summary, rows):
        self.summary, self.rows, self.complete, self.interrupted = summary, rows, True, False


def test_robustness_runs_one_campaign_with_the_default_dispersion(monkeypatch, tmp_path):
    """robustness() is one run_campaign call (default dispersion, seed SEED, serial or workers, a temporary
    folder removed afterwards); success is the campaign's, the spread is over the successful rows only."""
    import orchestrator.campaign

    calls = []

    def fake(system, runs, seed, dispersion=None, out_dir=None, **kw):
        calls.append(dict(system=system, runs=runs, seed=seed, dispersion=dispersion, out_dir=out_dir, **kw))
        assert Path(out_dir).is_dir()
        rows = [{"run": i, "success": i != 2, "settling_time_s": 20.0 + i, "max_torque_Nm": 2.5,
                 "torque_effort_Nms": None if i == 1 else 7.0} for i in range(4)]
        summary = {"runs": runs, "successes": 3, "failed": 1, "success_rate_ci95": [0.3, 0.95], "seed": seed,
                   "criteria": ["settling_time_s reached (not null) (attitude loop)"],
                   "failures": [{"run": 2, "status": "failed", "error": "boom"}],
                   "dispersion": {"source": "S", "description": "D"}}
        return _FakeResult(summary, rows)

    monkeypatch.setattr(orchestrator.campaign, "run_campaign", fake)
    r = report.robustness("paper-attitude-thrusters", 4, "FMUS", 1)
    r2 = report.robustness("paper-attitude-thrusters", 4, "FMUS", 3)
    assert calls[0]["system"] == "paper-attitude-thrusters" and calls[0]["runs"] == 4
    assert calls[0]["seed"] == SEED and calls[0]["dispersion"] is None and calls[0]["fmu_dir"] == "FMUS"
    assert calls[0]["serial"] is True and "workers" not in calls[0]
    assert calls[1]["workers"] == 3 and "serial" not in calls[1]
    assert not any(Path(c["out_dir"]).exists() for c in calls)
    assert r == r2
    assert (r["runs"], r["successes"], r["failed"], r["errors"]) == (4, 3, 1, ["boom"])
    assert r["success_rate_ci95"] == [0.3, 0.95] and r["seed"] == SEED
    assert r["dispersion"] == {"source": "S", "description": "D"}
    st = r["spread"]["settling_time_s"]
    assert (st["min"], st["max"]) == (20.0, 23.0) and st["mean"] == pytest.approx(64.0 / 3)  # runs 0, 1, 3
    assert st["std"] == pytest.approx(np.std([20.0, 21.0, 23.0], ddof=1))
    assert r["spread"]["torque_effort_Nms"] == {"mean": 7.0, "std": 0.0, "min": 7.0, "max": 7.0}  # runs 0, 3


def test_committed_readme_pairs_each_settling_threshold_with_its_value():
    """Independent of markdown(): the settling thresholds printed in the README, each with its value, are the
    summary.json sweep (keys are fractions; the text gives percentages, largest first)."""
    summary = json.loads((RESULTS / "summary.json").read_text())
    text = (RESULTS / "README.md").read_text()
    line = next(x for x in text.splitlines() if x.startswith("* **Settling time**"))
    printed = re.findall(r"(\d+(?:\.\d+)?) %: (\d+(?:\.\d+)?) s", line)
    sweep = {100 * float(k): v for k, v in summary["sensitivity"]["settling_threshold"].items()}
    assert [float(p) for p, _ in printed] == sorted(sweep, reverse=True) == [5.0, 2.0, 1.0, 0.5]
    for pct, value in printed:
        assert float(value) == pytest.approx(sweep[float(pct)], rel=5e-4), (pct, value)
    # a looser threshold settles earlier
    assert [float(v) for _, v in printed] == sorted(float(v) for _, v in printed)


def test_committed_readme_initial_angular_momentum():
    """The README's I |w0| is Table 2's (|w0| = sqrt(0.3^2 + 0.5^2 + 0.1^2) deg/s), and it is the HR0610
    wheels' final momentum."""
    summary = json.loads((RESULTS / "summary.json").read_text())
    text = (RESULTS / "README.md").read_text()
    m = re.search(r"initial angular momentum 520 kg\.m\^2 x (\d\.\d{4}) deg/s = (\d+\.\d+) N\.m\.s", text)
    assert m, "initial angular momentum not found"
    assert float(m.group(1)) == pytest.approx(math.sqrt(0.35), abs=5e-5)
    assert float(m.group(2)) == pytest.approx(520.0 * math.radians(math.sqrt(0.35)), rel=5e-4)
    h = summary["cases"]["paper-attitude-hr0610"]["metrics"]["final_wheel_momentum_Nms"]
    assert float(m.group(2)) == pytest.approx(h, rel=1e-3)


def test_verdicts():
    assert verdict(101.0, 100.0)[0] == "reproduced"
    assert verdict(108.0, 100.0)[0] == "close"
    assert verdict(150.0, 100.0)[0] == "not reproduced"
    assert verdict(None, 100.0) == ("not reached", None)


def test_a_report_case_runs_in_memory_and_records_what_produced_it(fmu_dir, tmp_path, monkeypatch):
    """The report's co-simulations go through the run pipeline with no results folder; each case carries its
    run record (the system file's sha256, every FMU's sha256, the values, the versions)."""
    import hashlib
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    r = report._cosim("paper-attitude-thrusters", str(fmu_dir), step=0.3)
    rec = r["record"]
    ssd = Path(report.__file__).parent / "scenarios" / "paper-attitude-thrusters.ssd"
    assert rec["system"]["sha256"] == hashlib.sha256(ssd.read_bytes()).hexdigest()
    assert rec["command"] == ["rendezvous", "report"] and rec["files"] == []
    for c in rec["components"]:
        assert c["sha256"] == hashlib.sha256(Path(c["fmu"]).read_bytes()).hexdigest()
    assert rec["master"]["step_s"] == 0.3 and rec["macro_steps"] == 500 and r["status"] == "completed"
    assert not [p for p in tmp_path.iterdir() if not p.name.startswith("rdv_system_")]  # no results folder made
