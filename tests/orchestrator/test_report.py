"""The committed docs/results are the report's output; the report's pieces are right."""

import json
import re
from pathlib import Path

import numpy as np

from orchestrator.report import CASES, dispersion, errata, markdown, verdict

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


def test_committed_readme_is_the_report_of_the_committed_summary():
    summary = json.loads((RESULTS / "summary.json").read_text())
    strip = lambda t: re.sub(r"\(\d{4}-\d{2}-\d{2}\)", "(DATE)", t)  # noqa: E731
    assert strip(markdown(summary)) == strip((RESULTS / "README.md").read_text())
    for name in CASES:
        for f in summary["cases"][name]["figures"]:
            assert (RESULTS / f).exists(), f


def test_every_headline_number_converges_within_half_a_percent():
    summary = json.loads((RESULTS / "summary.json").read_text())
    for name, rows in summary["convergence"].items():
        for key, r in rows.items():
            assert r["change"] is None or abs(r["change"]) < 0.005, (name, key, r)


def test_robustness_campaign_size_and_success():
    summary = json.loads((RESULTS / "summary.json").read_text())
    for name in ("paper-position", "paper-attitude-thrusters"):
        r = summary["robustness"][name]
        assert r["runs"] >= 50 and r["successes"] == r["runs"], (name, r["errors"])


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
