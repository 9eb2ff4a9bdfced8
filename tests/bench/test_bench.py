"""Smoke tests of the bench (tiny sizes, no timing assertions), and the master's compiled loop against its
general loop on the bench's trivial FMUs, value for value."""

import json

import pytest

from bench import endtoend, growth, master_overhead, report, runner
from bench.master_overhead import PEERS, fmpy_wrapper_pair, ours_pair, raw_pair
from bench.trivial import STEP, build_trivial, pair_ssd
from orchestrator.master import Observer, Recorder, Simulation, _steps
from orchestrator.run import prepare
from orchestrator.ssp import write_ssd


@pytest.fixture(scope="module")
def trivial(tmp_path_factory):
    d = tmp_path_factory.mktemp("trivial")
    fmus = build_trivial(d)
    spec, mds, _ = prepare(pair_ssd(d / "pair.ssd", fmus))
    yield fmus, spec, mds, d
    spec.cleanup()


def test_trivial_fmus_are_valid_and_rebuilt_only_when_changed(trivial):
    from fmpy.validation import validate_fmu

    fmus, _, _, d = trivial
    for path in fmus.values():
        assert validate_fmu(path) == []
    mtimes = {n: (d / f"{n}.fmu").stat().st_mtime_ns for n in fmus}
    build_trivial(d)
    assert {n: (d / f"{n}.fmu").stat().st_mtime_ns for n in fmus} == mtimes


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_raw_ctypes_floor_and_fmpy_loop_give_the_masters_numbers(trivial, algorithm):
    """The floor computes what the master computes: the same outputs, bit for bit, after 300 steps."""
    fmus, spec, mds, _ = trivial
    _, x, y = ours_pair(spec, mds, 300, algorithm)
    assert 0.0 < x < 1.0 and 0.0 < y < 1.0  # the pair integrates x' = 1 - x from 0
    if algorithm == "gauss-seidel":
        assert y == 1.0 - x  # consistent values at the last point
    assert raw_pair(fmus, 300, algorithm)[1:] == (x, y)
    assert raw_pair(fmus, 300, algorithm, argtypes=True)[1:] == (x, y)
    if algorithm == "gauss-seidel":
        assert fmpy_wrapper_pair(fmus, 300)[1:] == (x, y)
        _, xr, yr = ours_pair(spec, mds, 300, algorithm, record=True)
        assert (xr, yr) == (x, y)


def _system(path, fmus, m_int, m_gain):
    """Two integrator-gain pairs with rate multiples and a linear transformation on one connection."""
    comps, conns = [], []
    for i in range(2):
        comps += [(f"int{i}", fmus["BenchIntegrator"], {"x0": ("Real", 0.25 * i)}, m_int),
                  (f"gain{i}", fmus["BenchGain"], {}, m_gain)]
        conns += [(f"int{i}", "x", f"gain{i}", "u"), (f"gain{i}", "y", f"int{i}", "u")]
    write_ssd(path, "rates", comps, conns, "", 0.0, 1.0, STEP)
    spec, mds, _ = prepare(path)
    for c in spec.connections:
        if c.start_element == "gain1":
            c.factor, c.offset = 0.7, 0.1
    return spec, mds


def _run(spec, mds, algorithm, compiled, observers=(), overrides=None, stop=0.06, native=False):
    sim = Simulation(spec, mds, STEP, stop, algorithm, overrides, list(observers), native_loop=native)
    if not compiled:
        sim._compilable = lambda: False
    res = sim.run()
    if native and compiled and not any(_steps(ob) for ob in observers):
        assert sim.loop == "native"  # the C loop ran (a C compiler is there: the FMUs need one too)
    return res.status, res.steps, res.end_time, res.error


class _Last(Observer):
    """Reads every output once the run has ended (no step(): the loop needs not call it)."""

    def start(self, sim):
        self.sim = sim

    def finish(self, sim, status):
        self.values = {}
        for n, inst in sim.instances.items():
            outs = [v.name for v in sim.mds[n].modelVariables if v.causality == "output"]
            self.values[n] = dict(zip(outs, inst.get_real(inst.vr(outs))))


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("rates", [(1, 1), (1, 2), (3, 2)])
def test_c_loop_computes_what_the_python_loops_compute(trivial, tmp_path, algorithm, rates):
    """The master's C loop (orchestrator.steploop) against its Python loops: the same outputs, bit for bit."""
    fmus = trivial[0]
    spec, mds = _system(tmp_path / "rates.ssd", fmus, *rates)
    out = []
    for compiled, native in ((True, True), (True, False), (False, False)):
        last = _Last()
        status = _run(spec, mds, algorithm, compiled, [last], stop=0.3, native=native)
        out.append((status, last.values))
    assert out[0][0] == ("completed", 300, pytest.approx(0.3), None)
    assert out[0] == out[1] == out[2]


def test_without_a_c_compiler_or_when_switched_off_the_python_loop_runs(trivial, tmp_path, monkeypatch):
    from orchestrator import steploop

    _, spec, mds, _ = trivial
    ref = _Last()
    _run(spec, mds, "gauss-seidel", True, [ref], native=True)

    def check_python_loop_ran():
        sim = Simulation(spec, mds, STEP, 0.06, "gauss-seidel", observers=[last := _Last()])
        assert sim.run().status == "completed" and sim.loop == "compiled" and last.values == ref.values

    monkeypatch.setenv(steploop.ENV_SWITCH, "0")
    check_python_loop_ran()
    monkeypatch.delenv(steploop.ENV_SWITCH)
    # no compiler: a fresh cache and a compiler that fails; the Python loop runs, with the same values
    monkeypatch.setattr(steploop, "_lib", None)
    monkeypatch.setattr(steploop, "_lib_error", None)
    monkeypatch.setenv("RENDEZVOUS_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "false")
    with pytest.raises(steploop.NativeLoopUnavailable, match="compiling steploop.c failed"):
        steploop.library()
    check_python_loop_ran()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("rates", [(1, 1), (1, 2), (3, 2)])
def test_compiled_loop_records_what_the_general_loop_records(trivial, tmp_path, algorithm, rates):
    fmus = trivial[0]
    spec, mds = _system(tmp_path / "rates.ssd", fmus, *rates)
    out = []
    for compiled in (True, False):
        rec = Recorder(str(tmp_path / f"{compiled}.csv"))
        out.append((_run(spec, mds, algorithm, compiled, [rec]), rec.rows))
    assert out[0][0] == ("completed", 60, pytest.approx(0.06), None)
    assert out[0] == out[1]
    assert (tmp_path / "True.csv").read_bytes() == (tmp_path / "False.csv").read_bytes()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("component,parameter", [("integrator", "fail_step_at"), ("gain", "fail_step_at"),
                                                 ("integrator", "fail_get_at"), ("gain", "fail_get_at")])
def test_compiled_loop_fails_as_the_general_loop_fails(trivial, algorithm, component, parameter):
    _, spec, mds, _ = trivial
    results = [_run(spec, mds, algorithm, compiled, obs, {component: {parameter: "0.005"}}, 0.01, native)
               for compiled, native in ((True, True), (True, False), (False, False)) for obs in ([], [Recorder()])]
    status, _, end, error = results[0]
    assert status == "failed" and "t = 0.005" in error and end <= 0.005
    if parameter == "fail_step_at" or algorithm == "gauss-seidel":  # Jacobi's read failures carry no log
        assert "failure requested at t = 0.005" in error
    assert all(r == results[0] for r in results), results


def test_runner_writes_every_item_and_peer(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.setitem(master_overhead.SIZES, "quick", {"target_s": 0.002, "repeat": 1, "calibration_steps": 200,
                                                         "min_steps": 400, "max_steps": 400})
    monkeypatch.setattr(endtoend, "DURATIONS", {"paper-position": (20.0, 20.0), "docking-6dof": (0.08, 0.08)})
    monkeypatch.setitem(growth.SIZES, "quick", {"duration_s": 40.0, "pair_steps": 400, "chasers_s": 10.0,
                                                "pairs_steps": (100, 400), "pairs_steps_python": (100, 400),
                                                "repeat": 1, "repeat_trivial": 1})
    import bench.sdre

    monkeypatch.setattr(bench.sdre, "bench_sdre", lambda quick=False: [
        {"item": "sdre", "case": "position", "impl": "ours", "us_per_solve": 1.0, "error": None}])
    doc = runner.run_bench(quick=True, out_dir=str(tmp_path / "out"), fmu_dir=str(fmu_dir))
    assert doc["errors"] == {}
    saved = json.loads((tmp_path / "out" / "bench-quick.json").read_text())
    assert set(saved["items"]) == set(runner.ITEMS)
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
    assert len(cases) == 5  # duration x2, chasers, trivial pairs with the C loop and the Python loop
    assert {g for gs in saved["goals"].values() for g in gs} >= {"within 10 % of the raw-ctypes floor",
                                                                  "faster than every peer"}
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


def test_sdre_bench_gives_every_peer_and_the_floor_for_every_case():
    import bench.sdre as sdre

    rows = sdre.bench_sdre(quick=True)
    by = {(r["case"], r["impl"]): r for r in rows}
    assert set(by) == {(c, i) for c in sdre.cases() for i in ("ours", "scipy", "paper-eigen", sdre.FLOOR)}
    for case in sdre.cases():
        floor = by[(case, sdre.FLOOR)]
        assert floor["residual"] is None and floor["us_per_solve"] > 0 and floor["scipy_over_this"] > 0
        assert by[(case, "ours")]["diff_vs_scipy"] < 1e-9
    assert "linearly dependent" in by[("repeated-eigenvalues", "paper-eigen")]["error"]
    goals = sdre.goals(rows)
    assert len(goals) == 2 * len(sdre.cases())
    assert all(g["met"] for name, g in goals.items() if "residual" in name)  # the accuracy goal
