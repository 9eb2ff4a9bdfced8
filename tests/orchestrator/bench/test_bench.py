"""Smoke tests of the bench (tiny sizes, no timing assertions). (The master's loops against each other, on the
bench's trivial FMUs: tests/orchestrator/engine/test_execution.py.)"""

import json

import pytest

from orchestrator.bench import baseline, endtoend, growth, master_overhead, report, runner
from orchestrator.bench.master_overhead import PEERS, fmpy_wrapper_pair, ours_pair, raw_pair
from orchestrator.bench.trivial import build_trivial, pair_ssd
from orchestrator.system import load_system


@pytest.fixture(scope="module")
def trivial(tmp_path_factory):
    d = tmp_path_factory.mktemp("trivial")
    fmus = build_trivial(d)
    with load_system(pair_ssd(d / "pair.ssd", fmus)) as system:
        yield fmus, system, d


def test_trivial_fmus_are_valid_and_rebuilt_only_when_changed(trivial):
    from fmpy.validation import validate_fmu

    fmus, _, d = trivial
    for path in fmus.values():
        assert validate_fmu(path) == []
    mtimes = {n: (d / f"{n}.fmu").stat().st_mtime_ns for n in fmus}
    build_trivial(d)
    assert {n: (d / f"{n}.fmu").stat().st_mtime_ns for n in fmus} == mtimes


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_raw_ctypes_floor_and_fmpy_loop_give_the_masters_numbers(trivial, algorithm):
    """The floor computes what the master computes: the same outputs, bit for bit, after 300 steps."""
    fmus, system, _ = trivial
    _, x, y = ours_pair(system, 300, algorithm)
    assert 0.0 < x < 1.0 and 0.0 < y < 1.0  # the pair integrates x' = 1 - x from 0
    if algorithm == "gauss-seidel":
        assert y == 1.0 - x  # consistent values at the last point
    assert raw_pair(fmus, 300, algorithm)[1:] == (x, y)
    assert raw_pair(fmus, 300, algorithm, argtypes=True)[1:] == (x, y)
    if algorithm == "gauss-seidel":
        assert fmpy_wrapper_pair(fmus, 300)[1:] == (x, y)
        _, xr, yr = ours_pair(system, 300, algorithm, record=True)
        assert (xr, yr) == (x, y)


def test_runner_writes_every_item_and_peer(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.setitem(master_overhead.SIZES, "quick", {"target_s": 0.002, "repeat": 1, "calibration_steps": 200,
                                                         "min_steps": 400, "max_steps": 400})
    monkeypatch.setattr(endtoend, "DURATIONS", {"paper-position": (20.0, 20.0), "docking-6dof": (0.08, 0.08)})
    monkeypatch.setitem(growth.SIZES, "quick", {"duration_s": 40.0, "pair_steps": 400, "chasers_s": 10.0,
                                                "pairs_steps": (100, 400),
                                                "repeat": 1, "repeat_trivial": 1})
    # the items with tests of their own (test_baseline, test_campaign_bench, test_profile) give canned rows here,
    # one of them failing: the runner reports it and goes on
    monkeypatch.setitem(runner.RUNNERS, "campaign", lambda quick, fmu_dir, log: [
        {"item": "campaign", "case": "paper-position", "impl": f"{k} workers", "workers": k, "vs_1_worker": 1.0 * k}
        for k in (1, 2)])
    monkeypatch.setitem(runner.RUNNERS, "baseline", lambda quick, fmu_dir, log: [
        {"item": "baseline", "case": "paper-position", "impl": "this tree", "speedup_paired": 3.5}])

    def failing_profile(quick, fmu_dir, log):
        raise RuntimeError("a canned failure")

    monkeypatch.setitem(runner.RUNNERS, "profile", failing_profile)
    from orchestrator.bench import isolation

    monkeypatch.setattr(isolation, "DURATION", (0.4, 0.4))
    monkeypatch.setattr(isolation, "CALLS", (200, 200))
    monkeypatch.setattr(isolation, "REPEATS", (1, 1))
    import orchestrator.bench.sdre

    monkeypatch.setattr(orchestrator.bench.sdre, "bench_sdre", lambda quick=False, *a, **kw: [
        {"item": "sdre", "case": "position", "impl": "ours", "us_per_solve": 1.0, "error": None}])
    doc = runner.run_bench(quick=True, out_dir=str(tmp_path / "out"), fmu_dir=str(fmu_dir))
    assert doc["errors"] == {"profile": "RuntimeError: a canned failure"}
    saved = json.loads((tmp_path / "out" / "bench-quick.json").read_text())
    assert set(saved["items"]) == set(runner.ITEMS) and saved["items"]["profile"] == []
    assert saved["goals"]["baseline"] == {f"paper-position: rendezvous run at least 3x faster than {baseline.BASE}": {
        "value": 3.5, "goal": ">= 3", "met": True}}
    assert saved["goals"]["campaign"]["paper-position: 2 workers at least 1.8x the runs per hour of 1"]["met"]
    md = (tmp_path / "out" / "bench-quick.md").read_text()
    for title in report.TITLES.values():
        assert title in md
    over = {r["impl"]: r for r in saved["items"]["master-overhead"]}
    assert set(over) == set(PEERS)
    for peer, r in over.items():
        assert r["us_per_step"] is not None or r["error"], peer
        assert f"| {peer} |" in md
    assert over["raw-ctypes"]["vs_floor"] == 1.0
    assert over["raw-ctypes"]["vs_floor_paired"] in (1.0, None)  # None: no round with T(n2) > T(n1) at this size
    e2e = saved["items"]["end-to-end"]
    assert {(r["case"], r["impl"]) for r in e2e} == {(c, i) for c in endtoend.DURATIONS
                                                     for i in ("co-simulation", "monolithic")}
    assert all(r["max_diff_r_m"] < 1e-6 for r in e2e)  # the same physics in both
    cases = {r["case"] for r in saved["items"]["growth"]}
    assert len(cases) == 4  # duration x2, chasers, trivial pairs
    assert {g for gs in saved["goals"].values() for g in gs} >= {"within 10 % of the raw-ctypes floor",
                                                                  "faster than every peer"}
    iso = {(r["case"], r["impl"]): r for r in saved["items"]["isolation"]}
    one, each = "every FMU, one model process", "every FMU, a model process each"
    assert set(iso) == {("fmi2GetReal(3)", "forwarded call"), ("docking-6dof (gauss-seidel)", one),
                        ("docking-6dof (gauss-seidel)", each), ("docking-6dof (jacobi)", one)}
    assert iso[("fmi2GetReal(3)", "forwarded call")]["isolated_us"] > 0
    assert all(r["isolated_s"] > 0 and r["in_process_s"] > 0 for r in saved["items"]["isolation"] if "ratio" in r)
    assert any("docking-6dof isolated" in g for gs in saved["goals"].values() for g in gs)
    assert "## Goals" in md


def test_report_renders_generic_rows():
    rows = [{"item": "x", "case": "a", "impl": "p", "t": 1.23456, "n": 3, "err": None},
            {"item": "x", "case": "b", "impl": "q", "t": 1e-7, "n": 4, "err": "no | way"},
            {"item": "x", "case": "c", "impl": "r", "other": True}]
    text = report.tables(rows)
    assert text.count("| case |") == 2  # a new table where the columns change
    assert "| a | p | 1.235 | 3 | - |" in text and "1.000e-07" in text and "no \\| way" in text
    assert "| c | r | yes |" in text
    with pytest.raises(ValueError, match="unknown bench item"):
        runner.run_bench(items=["nope"])


def test_sdre_bench_gives_every_peer_and_the_floor_for_every_case(fmu_dir, monkeypatch):
    import orchestrator.bench.sdre as sdre

    monkeypatch.setattr(sdre, "SEQUENCES", {"paper-position": (200.0, 200.0), "docking-6dof": (4.0, 4.0)})
    rows = sdre.bench_sdre(quick=True, fmu_dir=str(fmu_dir))
    by = {(r["case"], r["impl"]): r for r in rows if r["case"] in sdre.cases()}
    assert set(by) == {(c, i) for c in sdre.cases() for i in ("ours", "scipy", "paper-eigen", sdre.FLOOR)}
    # issue 18: the closed-loop sequences (warm, cold, scipy on the same matrices) and the FMU figure
    seq = {(r["case"], r["impl"]): r for r in rows if r["case"].endswith("sequence")}
    assert set(seq) == {(f"{s}: {loop} sequence", i) for s, loop in
                        (("paper-position", "position"), ("docking-6dof", "position"), ("docking-6dof", "attitude"))
                        for i in ("warm", "cold", "scipy")}
    for (case, impl), r in seq.items():
        assert r["us_per_step"] > 0 and r["diff_vs_scipy_max"] < 1e-9, (case, impl)
        assert r["residual_max"] < (1e-10 if impl == "scipy" else 1e-14), (case, impl)
        if impl == "warm":
            assert r["cold_solves"] == 1 and r["fallbacks"] == 0 and r["newton_steps_mean"] >= 1
    fmu = [r for r in rows if r["impl"] == "fmu-doStep+read"]
    assert len(fmu) == 2 and all(r["us_per_step"] > 0 and r["scipy_over_this_paired"] > 0 for r in fmu)
    for case in sdre.cases():
        floor = by[(case, sdre.FLOOR)]
        assert floor["residual"] is None and floor["us_per_solve"] > 0 and floor["scipy_over_this"] > 0
        assert by[(case, "ours")]["diff_vs_scipy"] < 1e-9
    assert "linearly dependent" in by[("repeated-eigenvalues", "paper-eigen")]["error"]
    goals = sdre.goals(rows)
    assert len(goals) == 2 * len(sdre.cases()) + 2 * 3 + 1
    assert all(g["met"] for name, g in goals.items() if "residual" in name)  # the accuracy goal
