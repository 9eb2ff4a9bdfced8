"""The engine: execution order, initialisation, recorder options, stop conditions; its raw FMI calls against
its calls through fmpy on the bench's trivial FMUs, value for value."""

import numpy as np
import pytest

from orchestrator.bench.trivial import STEP, build_trivial, pair_ssd
from models import paper
from models.constants import MU_EARTH
from models.plant import PlantParams
from models.sdre import SDREPositionController
from orchestrator.engine import Execution, Observer, execution_order
from orchestrator.results.recorder import Recorder
from orchestrator.engine.algorithms import AlgebraicLoopError
from orchestrator.run import run_system
from orchestrator.scenarios import ssd_path
from orchestrator.system import (ConnectionSpec, load_system, read_system, resolve_sources,
                                 validate, write_ssd)


def spec_for(name, fmu_dir):
    spec = read_system(ssd_path(name))
    resolve_sources(spec, str(fmu_dir))
    return spec


def test_gauss_seidel_order_follows_the_feedthrough_graph(fmu_dir):
    spec = spec_for("paper-position", fmu_dir)
    mds = validate(spec).model_descriptions
    # the plant's outputs depend on its state only; the controller's and the actuator's on their inputs
    assert execution_order(spec, mds) == ["controller", "actuator", "plant"]


def test_algebraic_loop_is_reported(fmu_dir):
    spec = spec_for("paper-position", fmu_dir)
    mds = validate(spec).model_descriptions
    # a feedthrough cycle: controller.tau -> actuator.tau_cmd and actuator.tau -> controller
    spec.connections.append(ConnectionSpec("actuator", "tau[1]", "controller", "omegadot_T"))
    with pytest.raises(AlgebraicLoopError, match="algebraic loop.*controller.*actuator"):
        execution_order(spec, mds)


def test_initialisation_propagates_start_values(fmu_dir, tmp_path):
    """The first recorded command is the SDRE command of the plant's initial state (not of the inputs' starts)."""
    out = run_system("paper-position", out_dir=str(tmp_path), stop_time=20.0, fmu_dir=str(fmu_dir),
                     progress=False, plots=False)
    c = out.columns
    st = PlantParams().orbit.state(0.0)
    x0 = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    F0 = SDREPositionController(1000.0, paper.Q_position(), paper.R_position()).command(
        x0, st.r, st.omega, st.omegadot, MU_EARTH).u
    assert [c[f"controller.F[{i}]"][0] for i in (1, 2, 3)] == list(F0)
    assert c["time"][0] == 0.0 and c["plant.r[1]"][0] == paper.TABLE1_R0[0]


def test_recorder_decimation(fmu_dir, tmp_path):
    out = run_system("paper-attitude-thrusters", out_dir=str(tmp_path), stop_time=3.0, step=0.1,
                     fmu_dir=str(fmu_dir), progress=False, plots=False, decimation=5)
    assert np.allclose(out.columns["time"], np.arange(0, 3.01, 0.5))
    rows = (tmp_path / "results.csv").read_text().splitlines()
    assert rows[0].split(",")[0] == "time" and "plant.q[1]" in rows[0].split(",") and len(rows) == 1 + 7


def test_docked_stop_condition(fmu_dir, tmp_path):
    out = run_system("docking-6dof", out_dir=str(tmp_path), fmu_dir=str(fmu_dir), progress=False, plots=False,
                     stop_when_docked=True)
    assert out.result.status == "stopped"
    assert out.result.end_time < 600.0
    rng = out.columns["plant.range"]
    speed = np.linalg.norm([out.columns[f"plant.v[{i}]"] for i in (1, 2, 3)], axis=0)
    assert rng[-1] < 0.05 and speed[-1] < 1e-3                # docked at the end
    assert not (rng[-2] < 0.05 and speed[-2] < 1e-3)          # and not one step earlier
    import json

    doc = json.loads((tmp_path / "metrics.json").read_text())
    assert doc["status"] == "stopped" and doc["docked_at_s"] == out.result.end_time


# -- the compiled loops against the general loop, on the bench's trivial C FMUs -----------------------------------
@pytest.fixture(scope="module")
def trivial(tmp_path_factory):
    d = tmp_path_factory.mktemp("trivial")
    fmus = build_trivial(d)
    with load_system(pair_ssd(d / "pair.ssd", fmus)) as system:
        yield fmus, system, d


def _system(path, fmus, m_int, m_gain):
    """Two integrator-gain pairs with rate multiples and a linear transformation on one connection."""
    comps, conns = [], []
    for i in range(2):
        comps += [(f"int{i}", fmus["BenchIntegrator"], {"x0": ("Real", 0.25 * i)}, m_int),
                  (f"gain{i}", fmus["BenchGain"], {}, m_gain)]
        conns += [(f"int{i}", "x", f"gain{i}", "u"), (f"gain{i}", "y", f"int{i}", "u")]
    write_ssd(path, "rates", comps, conns, "", 0.0, 1.0, STEP)
    system = load_system(path, work_dir=str(path.parent))
    for c in system.connections:
        if c.start_element == "gain1":
            c.factor, c.offset = 0.7, 0.1
    return system


def _run(system, algorithm, compiled, observers=(), sets=(), stop=0.06):
    """One run, with raw FMI calls (``compiled``) or through fmpy; ``sets`` as ``--set`` texts."""
    own = load_system(system.file, sets) if sets else None
    sim = Execution(own or system, STEP, stop, algorithm, list(observers))
    if not compiled:
        sim._raw_possible = lambda: False
    try:
        res = sim.run()
    finally:
        if own:
            own.close()
    assert sim.loop == ("compiled" if compiled else "general")
    return res.status, res.steps, res.end_time, res.error


class _Last(Observer):
    """Reads every output once the run has ended (no step(): the loop needs not call it)."""

    def start(self, view):
        self.watches = {}
        for n in view.components:
            outs = [v for v in view.variables(n) if v.causality == "output"]
            self.watches[n] = ([v.name for v in outs], view.watch(n, "Real", [v.valueReference for v in outs]))

    def finish(self, view, status):
        self.values = {n: dict(zip(names, w.values.tolist())) for n, (names, w) in self.watches.items()}


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("rates", [(1, 1), (1, 2), (3, 2)])
def test_compiled_loop_without_observers_computes_what_the_general_loop_computes(trivial, tmp_path, algorithm,
                                                                                 rates):
    """No observer to call per step (the compiled loop's fast path) against the general loop: bit for bit."""
    fmus = trivial[0]
    system = _system(tmp_path / "rates.ssd", fmus, *rates)
    out = []
    for compiled in (True, False):
        last = _Last()
        status = _run(system, algorithm, compiled, [last], stop=0.3)
        out.append((status, last.values))
    assert out[0][0] == ("completed", 300, pytest.approx(0.3), None)
    assert out[0] == out[1]


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("rates", [(1, 1), (1, 2), (3, 2)])
def test_compiled_loop_records_what_the_general_loop_records(trivial, tmp_path, algorithm, rates):
    fmus = trivial[0]
    system = _system(tmp_path / "rates.ssd", fmus, *rates)
    out = []
    for compiled in (True, False):
        rec = Recorder(str(tmp_path / f"{compiled}.csv"))
        out.append((_run(system, algorithm, compiled, [rec]), rec.rows))
    assert out[0][0] == ("completed", 60, pytest.approx(0.06), None)
    assert out[0] == out[1]
    assert (tmp_path / "True.csv").read_bytes() == (tmp_path / "False.csv").read_bytes()


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("component,parameter", [("integrator", "fail_step_at"), ("gain", "fail_step_at"),
                                                 ("integrator", "fail_get_at"), ("gain", "fail_get_at")])
def test_compiled_loop_fails_as_the_general_loop_fails(trivial, algorithm, component, parameter):
    _, system, _ = trivial
    results = [_run(system, algorithm, compiled, obs, [f"{component}.{parameter}=0.005"], 0.01)
               for compiled in (True, False) for obs in ([], [Recorder()])]
    status, _, end, error = results[0]
    assert status == "failed" and "t = 0.005" in error and end <= 0.005
    if parameter == "fail_step_at" or algorithm == "gauss-seidel":  # Jacobi's read failures carry no log
        assert "failure requested at t = 0.005" in error
    # the same failure; the run's end is the last point observed, which the compiled loop's end-of-step read
    # (a Jacobi read failing at t = 0.005, before that point is observed) may leave one step earlier
    assert all((r[0], r[3]) == (status, error) and r[2] in (end, end - STEP) for r in results), results


class _Watcher(Observer):
    """Watches every output and, at every communication point, compares the watched values with a direct read."""

    def start(self, view):
        self.watches, self.checked = [], 0
        for n in view.components:
            inst = view._ex.instances[n]  # white-box: the direct read to compare with, beside the view
            vrs = [v.valueReference for v in view.variables(n) if v.causality == "output"]
            self.watches.append((inst, vrs, view.watch(n, "Real", vrs)))
            self.watches.append((inst, vrs[::-1], view.watch(n, "Real", vrs[::-1])))  # a second watch, reversed

    def observe(self, view, k, t):
        for inst, vrs, w in self.watches:
            assert list(w.values) == inst.get_real(vrs), (inst.name, k)
            self.checked += 1


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("rates", [(1, 1), (1, 2), (3, 2)])
@pytest.mark.parametrize("compiled", [True, False])
def test_watched_values_are_the_values_a_direct_read_gives(trivial, tmp_path, algorithm, rates, compiled):
    """Execution.watch (one read per component, merged with the read of its connected outputs) against an FMI read
    of the same variables at every communication point, multi-rate included."""
    system = _system(tmp_path / "rates.ssd", trivial[0], *rates)
    w = _Watcher()
    assert _run(system, algorithm, compiled, [w])[0] == "completed"
    assert w.checked == 61 * 8


def test_observers_add_no_fmi_call_for_values_the_step_reads_anyway(fmu_dir):
    """docking-6dof's macro step with the recorder and the docking monitor: 16 FMI calls, not 19. The step's own 13
    (3 steps, 10 reads and writes) read the plant's and the controller's Real outputs for the observers too; 3 reads
    are the observers' own: the Booleans of the controller and the actuator, and the actuator's outputs after its
    last input is set (before: one read per observer, component and accessor, 6)."""
    from orchestrator.results.docking import monitor_for

    with load_system("docking-6dof", fmu_dir=str(fmu_dir)) as system:
        sim = Execution(system, stop_time=0.4, observers=[Recorder(), monitor_for(system)])
        cycles = []
        raw = sim._raw_calls
        sim._raw_calls = lambda events, end: cycles.append((end, raw(events, end))) or cycles[-1][1]
        assert sim.run().status == "completed"
    (step,) = [ops for end, ops in cycles if end == 1]  # one pattern: every component steps every macro step
    fmi = [op for op in step if hasattr(op, "func")]  # the raw FMI calls (functools.partial of a C function)
    assert len(fmi) == 16


class _Failing(Observer):
    """Raises at communication point ``at`` (``None``: in ``start``)."""

    def __init__(self, at):
        self.at, self.seen = at, 0

    def start(self, view):
        if self.at is None:
            raise OSError("disk full")

    def observe(self, view, k, t):
        self.seen += 1
        if k == self.at:
            raise ValueError(f"cannot take k = {k}")


@pytest.mark.parametrize("at", [None, 0, 7])
def test_an_observer_that_raises_is_dropped_and_named_and_the_run_goes_on(trivial, at):
    """An observer cannot end a run: the run completes, the recorder beside it records every point, and the
    result names the failed observer, its error and the time."""
    _, system, _ = trivial
    bad, rec = _Failing(at), Recorder()
    sim = Execution(system, STEP, 0.06, "gauss-seidel", [bad, rec])
    res = sim.run()
    assert (res.status, res.steps, res.error) == ("completed", 60, None)
    assert len(rec.rows) == 61
    assert len(res.observer_errors) == 1
    assert "observer _Failing failed at t = " in res.observer_errors[0]
    assert ("OSError: disk full" if at is None else f"ValueError: cannot take k = {at}") in res.observer_errors[0]
    assert bad.seen == (0 if at is None else at + 1)  # not called again once it failed


def test_an_observer_sees_a_read_only_view(trivial):
    """No instance, no setter, no execution behind the observer's argument (but for its private reference)."""
    from orchestrator.engine.execution import RunView

    _, system, _ = trivial
    seen = []

    class Look(Observer):
        def start(self, view):
            seen.append(view)

    Execution(system, STEP, 0.01, "gauss-seidel", [Look()]).run()
    view = seen[0]
    assert isinstance(view, RunView)
    public = {n for n in dir(view) if not n.startswith("_")}
    assert public == {"time", "last_step", "n_steps", "t0", "step_size", "stop_time", "components", "variables",
                      "variable", "accessor", "watch"}
    with pytest.raises(AttributeError):
        view.time = 3.0
