"""The committed docs/results are the report's output; the report's pieces are right."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from orchestrator.report import CASES, dispersion, errata, markdown, verdict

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


def test_regression_pin_robustness_campaign_size_and_success():
    """Regression pin on the committed robustness campaign (summary.json); beside it, the counts add up, each
    spread is ordered, and the nominal headline value lies inside its dispersed range."""
    summary = json.loads((RESULTS / "summary.json").read_text())
    for name in ("paper-position", "paper-attitude-thrusters"):
        r = summary["robustness"][name]
        assert r["runs"] >= 50 and r["successes"] == r["runs"], (name, r["errors"])
        assert r["successes"] + len(r["errors"]) == r["runs"]
        assert set(r["spread"]) == set(PAPER[name])
        for key, st in r["spread"].items():
            assert st["min"] <= st["mean"] <= st["max"] and st["std"] >= 0.0, (name, key, st)
            assert st["min"] <= summary["cases"][name]["metrics"][key] <= st["max"], (name, key)


def test_errata_evidence_is_recomputed():
    e = errata()
    assert abs(e["eq8_ratio_at_perigee"] - e["eq8_ratio_expected"]) < 1e-12
    assert e["eq44_residual"] > 1.0 and e["ours_position_residual"] < 1e-14
    assert e["eq57_residual"] > 0.5 and e["ours_attitude_residual"] < 1e-14
    assert e["eq54_residual"] > 0.1
    assert e["eq67_velocity_error_mps"] > 1000.0


def test_dispersion_is_seeded_and_bounded():
    a = dispersion("paper-position", np.random.default_rng(1))
    b = dispersion("paper-position", np.random.default_rng(1))
    assert a == b
    vals = dict(s.split("=") for s in a)
    m = float(vals["plant.chaser_mass"])
    assert 900.0 <= m <= 1100.0
    f = np.array([float(vals[f"plant.F_dist[{i}]"]) for i in (1, 2, 3)])
    assert abs(np.linalg.norm(f) - 1e-4) < 1e-15
    att = dict(s.split("=") for s in dispersion("paper-attitude-thrusters", np.random.default_rng(2)))
    assert all(468.0 <= float(att[f"plant.I_C[{i},{i}]"]) <= 572.0 for i in (1, 2, 3))


def test_verdicts():
    assert verdict(101.0, 100.0)[0] == "reproduced"
    assert verdict(108.0, 100.0)[0] == "close"
    assert verdict(150.0, 100.0)[0] == "not reproduced"
    assert verdict(None, 100.0) == ("not reached", None)
