"""System tests: co-simulation of the FMUs under the master against the monolithic run of models/."""

import numpy as np
import pytest

from models.closedloop import scenarios, simulate
from orchestrator.run import run_system


def cosim(name, fmu_dir, tmp_path, **kw):
    out = run_system(name, out_dir=str(tmp_path / f"{name}-{kw.get('algorithm', 'gs')}-{kw.get('step')}"),
                     fmu_dir=str(fmu_dir), progress=False, plots=False, **kw)
    assert out.result.status == "completed", out.result.error
    return out


def col(cols, prefix, n):
    return np.column_stack([cols[f"{prefix}[{i}]"] for i in range(1, n + 1)])


def mono(name, **kw):
    return simulate(scenarios()[name].with_(**kw))


@pytest.mark.parametrize("name", ["paper-position", "paper-attitude-thrusters", "paper-attitude-hr0610",
                                  "paper-attitude-hr12", "docking-6dof"])
def test_scenario_cosimulation_agrees_with_monolithic(name, fmu_dir, tmp_path, documented):
    stop = {"paper-position": 30000.0, "docking-6dof": 600.0}.get(name, 150.0)
    co = cosim(name, fmu_dir, tmp_path, stop_time=stop)
    mo = mono(name, stop_time=stop)
    c = co.columns
    assert np.array_equal(c["time"], mo.t)
    # (the monolithic run does not propagate the uncontrolled translation of the attitude cases)
    pos = mo.scenario.control_position
    r_err = np.abs(col(c, "plant.r", 3) - mo.series["r"]).max() if pos else 0.0
    r_scale = np.abs(mo.series["r"]).max()
    q_err = np.abs(col(c, "plant.q", 4) - mo.series["q"]).max()
    w_err = np.abs(col(c, "plant.w", 3) - mo.series["w"]).max()
    tau_err = np.abs(col(c, "actuator.tau", 3) - mo.series["tau"]).max()
    print(f"\n{name}: max |dr| {r_err:.3g} m (of {r_scale:.3g}), |dq| {q_err:.3g}, |dw| {w_err:.3g} rad/s, "
          f"|dtau| {tau_err:.3g} N.m")
    wheels = name in ("paper-attitude-hr0610", "paper-attitude-hr12", "docking-6dof")
    if not wheels:
        # the same sample-and-hold loop: the same numbers to round-off
        assert r_err <= 1e-9 * r_scale and q_err < 1e-12 and w_err < 1e-12 and tau_err < 1e-9
    else:
        # the plant holds the wheel momentum over a step (co-simulation coupling error, O(H))
        assert r_err <= 1e-6 * max(r_scale, 1.0) + 1e-6
        assert q_err < 1e-3 and w_err < 1e-4 and tau_err < 5e-3
    for key in ("time_to_1m_s", "force_effort_kNs", "torque_effort_Nms", "settling_time_s"):
        a, b = co.metrics.get(key), mo.metrics.get(key)
        if a is not None or b is not None:
            assert a == pytest.approx(b, rel=2e-3), key
    # and a regression pin: the co-simulation's headline numbers are the documented ones (docs/results/summary.json,
    # written by this code); the independent check beside it is the monolithic comparison above
    from orchestrator.report import HEADLINE

    for key in HEADLINE[name]:
        assert co.metrics[key] == pytest.approx(documented["cases"][name]["metrics"][key], rel=PIN_TOLERANCE), key


def error_vs_reference(name, fmu_dir, tmp_path, H, algorithm, ref, stop):
    co = cosim(name, fmu_dir, tmp_path, stop_time=stop, step=H, algorithm=algorithm)
    t = co.columns["time"]
    w = col(co.columns, "plant.w", 3)
    w_ref = np.column_stack([np.interp(t, ref.t, ref.series["w"][:, i]) for i in range(3)])
    return np.abs(w - w_ref).max()


@pytest.mark.parametrize("name", ["paper-attitude-thrusters", "paper-attitude-hr12"])
def test_gauss_seidel_and_jacobi_converge_to_the_monolithic_result(name, fmu_dir, tmp_path):
    stop = 40.0
    ref = mono(name, stop_time=stop, step=0.0125)  # the continuous closed loop, nearly
    errs = {a: [error_vs_reference(name, fmu_dir, tmp_path, H, a, ref, stop) for H in (0.4, 0.2, 0.1)]
            for a in ("gauss-seidel", "jacobi")}
    print(f"\n{name}: max |w - w_ref| [rad/s] for H = 0.4, 0.2, 0.1: {errs}")
    for a, e in errs.items():
        assert e[2] < e[1] < e[0], a
        assert e[2] < 0.7 * e[1], a  # at least first order
    # Gauss-Seidel resolves the controller's direct feedthrough within the step: smaller error than Jacobi
    assert errs["gauss-seidel"][2] < errs["jacobi"][2]


def test_multirate_controller_holds_its_command(fmu_dir, tmp_path):
    """The controller stepping every 4th macro step equals a single-rate run with a 4x longer controller step."""
    from orchestrator.system import read_system, write_ssd
    from orchestrator.scenarios import ssd_path

    spec = read_system(ssd_path("paper-attitude-thrusters"))
    ssd = tmp_path / "multirate.ssd"
    comps = [(n, c.source_text, {k: (p.type, p.value) for k, p in c.parameters.items()}, 4 if n == "controller" else 1)
             for n, c in spec.components.items()]
    conns = [(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in spec.connections]
    write_ssd(ssd, "multirate", comps, conns, stop_time=4.0, step=0.1)
    # the FMUs: resources/<name>.fmu beside the SSD
    (tmp_path / "resources").mkdir()
    for fmu in ("RelativeMotionPlant", "SDREController", "ThrusterActuator"):
        (tmp_path / "resources" / f"{fmu}.fmu").write_bytes((fmu_dir / f"{fmu}.fmu").read_bytes())
    out = run_system(str(ssd), out_dir=str(tmp_path / "out"), fmu_dir=str(fmu_dir), progress=False, plots=False)
    assert out.result.status == "completed"
    tau = col(out.columns, "controller.tau", 3)
    # the command changes only every 4th macro step (held in between)
    changes = np.nonzero(np.any(np.diff(tau, axis=0) != 0, axis=1))[0] + 1
    assert len(changes) > 5 and np.all(changes % 4 == 0)
    # the plant steps every macro step
    q = col(out.columns, "plant.q", 4)
    assert np.all(np.any(np.diff(q[:10], axis=0) != 0, axis=1))
    # and each held command is the SDRE command of the plant state at its sampling time
    from models import paper
    from models.sdre import SDREAttitudeController

    ctrl = SDREAttitudeController(520.0 * np.eye(3), paper.Q_attitude(), paper.R_attitude())
    w = col(out.columns, "plant.w", 3)
    for j in range(0, len(tau), 4):
        assert np.allclose(tau[j], ctrl.command(q[j], w[j]).u, rtol=1e-12, atol=1e-15)
        assert np.array_equal(tau[j:j + 4], np.repeat(tau[j:j + 1], len(tau[j:j + 4]), axis=0))


#: Tolerance (relative) of the pinned headline metrics against the documented values.
PIN_TOLERANCE = 1e-3


@pytest.fixture(scope="module")
def documented():
    import json
    from pathlib import Path

    return json.loads((Path(__file__).resolve().parents[2] / "docs" / "results" / "summary.json").read_text())


def check_metrics_against_the_series(res):
    """Each headline metric recomputed here from the run's own time series (not by models.metrics):
    efforts are the integrals of the held |F| and |tau| (the control is constant over each step), maxima are
    the largest sampled magnitudes, the rendezvous time is bracketed by the first sample below 1 m, and the
    settling time by the last sample where q1..q3 or w1..w3 is outside 2 % of its peak."""
    t, S, m = res.t, res.series, res.metrics
    dt = np.diff(t)
    checked = []
    for key, series, scale in (("force_effort_kNs", "F", 1e-3), ("torque_effort_Nms", "tau", 1.0)):
        if m.get(key) is not None:
            held = np.linalg.norm(S[series], axis=1)[:-1]
            assert m[key] == pytest.approx(scale * np.dot(held, dt), rel=1e-12), key
            checked.append(key)
    for key, series in (("max_force_N", "F"), ("max_torque_Nm", "tau")):
        if m.get(key) is not None:
            assert m[key] == pytest.approx(np.linalg.norm(S[series], axis=1).max(), rel=1e-14), key
            checked.append(key)
    if m.get("time_to_1m_s") is not None:
        rng = np.linalg.norm(S["r"], axis=1)
        i = int(np.argmax(rng < 1.0))
        assert rng[i] < 1.0 and np.all(rng[:i] >= 1.0)
        assert t[max(i - 1, 0)] <= m["time_to_1m_s"] <= t[i]
        checked.append("time_to_1m_s")
    if m.get("settling_time_s") is not None:
        q = np.where(S["q"][:, 3:4] < 0, -S["q"], S["q"])
        sig = np.abs(np.hstack((q[:, :3], S["w"])))
        outside = np.any(sig > 0.02 * sig.max(axis=0), axis=1)
        last = int(np.nonzero(outside)[0][-1])
        assert t[last] <= m["settling_time_s"] <= t[last + 1]
        checked.append("settling_time_s")
    return checked


@pytest.mark.parametrize("name", ["paper-position", "paper-attitude-thrusters", "paper-attitude-hr0610",
                                  "paper-attitude-hr12", "docking-6dof"])
def test_regression_pin_headline_metrics_match_the_documented_results(name, documented):
    """Regression pin: a fresh run against docs/results/summary.json, which `rendezvous report` wrote from this
    same code, so it catches a change, not an error. Beside it, the independent check: every headline
    metric of the fresh run recomputed from its own time series."""
    from orchestrator.report import HEADLINE

    doc = documented["cases"][name]["metrics"]
    res = mono(name)  # the monolithic loop: equal to the co-simulation (test above)
    got = res.metrics
    for key in HEADLINE[name]:
        assert got[key] == pytest.approx(doc[key], rel=PIN_TOLERANCE), key
    checked = check_metrics_against_the_series(res)
    assert set(HEADLINE[name]) - {"target_periods_at_1m"} <= set(checked), checked
