"""The plant's work per communication step is bounded: a diverging state ends the step with a clear error.

Deterministic bounds (a substep budget, divergence bounds on the state), never a wall clock; a step that
completes is unaffected bit for bit. Truth for the normal case: a torque-free spin of the spherical chaser
(the paper's inertia 520 I) about a fixed axis, D(t) = exp(t [w x]) D(0) (Rodrigues' formula).
"""

import math
import time

import numpy as np
import pytest

from models import closedloop
from models.errors import IntegrationLimitError, ModelError, NonFiniteError
from models.integrate import DormandPrince
from models.plant import MAX_BODY_RATE, MAX_SUBSTEPS, PlantParams, RelativeMotionPlant
from models.quaternion import dcm

AXIS = np.array([0.6, -0.8, 0.0])


def rodrigues(n, angle):
    n = np.asarray(n, float) / np.linalg.norm(n)
    K = np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def spinning_plant(rate):
    """Chaser spinning at ``rate`` [rad/s] about AXIS, torque-free, starting aligned with the target."""
    return RelativeMotionPlant(PlantParams(q0=(0.0, 0.0, 0.0, 1.0), w0=tuple(rate * AXIS)))


def state(p):
    return p.x_trans.copy(), p.x_att.copy(), p.int_trans.h, p.int_att.h


def test_error_is_a_model_error():
    assert issubclass(IntegrationLimitError, ModelError)
    assert not issubclass(IntegrationLimitError, NonFiniteError)


def test_fast_spin_is_integrated_to_truth_with_short_steps():
    """5 rad/s is a legal state: with 1 s steps (about 185 substeps each) it follows the exact rotation."""
    p = spinning_plant(5.0)
    for k in range(10):
        p.do_step(float(k), 1.0, translation=False)
    assert np.allclose(p.x_att[4:7], 5.0 * AXIS, rtol=0, atol=1e-12)
    assert np.allclose(dcm(p.x_att[0:4]), rodrigues(AXIS, 50.0), rtol=0, atol=1e-8)


def test_budget_stops_a_step_that_needs_too_many_substeps():
    """The same spin over one 10 s step (50 rad, about 1850 substeps) exceeds the budget: the step fails
    after at most MAX_SUBSTEPS substeps (counted by right-hand-side evaluations), naming the state, the
    time and the reason, and the plant keeps its state from before the step."""
    p = spinning_plant(5.0)
    p.do_step(0.0, 1.0, translation=False)
    before = state(p)
    n0 = p.int_att.n_eval
    with pytest.raises(IntegrationLimitError) as ei:
        p.do_step(1.0, 10.0, translation=False)
    e = ei.value
    used = p.int_att.n_eval - n0
    assert 6 * MAX_SUBSTEPS < used <= 6 * (MAX_SUBSTEPS + 1) + 1  # the budget, exactly: 7 evaluations first
    msg = str(e)
    assert msg.startswith("attitude at t = ")
    assert f"more than {MAX_SUBSTEPS} substeps in one communication step" in msg
    assert "communication step from t = 1.0 s of 10.0 s" in msg
    assert "relative angular rate |w| = 5 rad/s" in msg and "w[2] = -4 rad/s" in msg
    assert e.state_name == "attitude" and 1.0 < e.time < 11.0
    assert f"t = {e.time:.9g} s" in msg
    after = state(p)
    assert all(np.array_equal(a, b) for a, b in zip(before, after))
    # the step can be taken again, shorter
    p.do_step(1.0, 1.0, translation=False)
    assert np.allclose(dcm(p.x_att[0:4]), rodrigues(AXIS, 10.0), rtol=0, atol=1e-8)


def test_absurd_torque_hits_the_rate_bound_within_a_few_substeps():
    p = RelativeMotionPlant()
    before = state(p)
    n0 = p.int_att.n_eval
    with pytest.raises(IntegrationLimitError) as ei:
        p.do_step(0.0, 10.0, tau=np.array([0.0, 0.0, 1e12]))
    msg = str(ei.value)
    assert msg.startswith("attitude diverges at t = ")
    assert "relative angular rate |w| = " in msg and "largest component w[3] = " in msg
    assert f"exceeds the divergence bound {2 * MAX_BODY_RATE:g} rad/s" in msg
    assert 0.0 < ei.value.time < 1e-3
    assert p.int_att.n_eval - n0 < 7 * 100  # found at once, not after the budget
    assert all(np.array_equal(a, b) for a, b in zip(before, state(p)))


def test_target_rate_bound():
    p = RelativeMotionPlant(PlantParams(wT0=(0.0, 1.5 * MAX_BODY_RATE, 0.0)))
    with pytest.raises(IntegrationLimitError, match=r"target angular rate \|wT\| = 150 rad/s .*wT\[2\] = 150"):
        p.do_step(0.0, 0.01, translation=False)


def test_absurd_force_hits_the_range_bound():
    p = RelativeMotionPlant()
    bound = 10.0 * p.orbit.a * (1.0 + p.orbit.e)  # ten apogee radii
    assert p.range_max == bound
    with pytest.raises(IntegrationLimitError) as ei:
        p.do_step(0.0, 10.0, F=np.array([0.0, 1e15, 0.0]), attitude_=False)
    msg = str(ei.value)
    assert msg.startswith("translation diverges at t = ")
    assert "largest component r[2] = " in msg and f"divergence bound {bound:.6g} m" in msg
    assert ei.value.state_name == "translation" and 0.0 < ei.value.time < 10.0
    assert np.linalg.norm(ei.value.state[0:3]) > bound


def test_bounds_leave_completed_steps_bit_for_bit_unchanged():
    """The plant's step equals the bare integrator's (no check, the old budget of 10^6), bit for bit."""
    p = RelativeMotionPlant(PlantParams(w0=(0.02, -0.03, 0.05)))
    tau = np.array([0.05, 0.0, -0.02])
    F = np.array([25.0, -10.0, 5.0])
    it = DormandPrince(rtol=p.p.rtol, atol=1e-6, first_step=1.0, max_steps=1_000_000)
    ia = DormandPrince(rtol=p.p.rtol, atol=1e-13, first_step=1e-2, max_steps=1_000_000)
    xt, xa = p.x_trans.copy(), p.x_att.copy()
    for k in range(30):
        t = 10.0 * k
        p.do_step(t, 10.0, F=F, tau=tau)
        xt = it.integrate(lambda tt, x: p.translation_rhs(tt, x, F / p.mass), t, xt, t + 10.0)
        xa = ia.integrate(lambda tt, x: p.attitude_rhs(tt, x, tau), t, xa, t + 10.0)
        xa[0:4] /= np.linalg.norm(xa[0:4])
        assert np.array_equal(p.x_trans, xt) and np.array_equal(p.x_att, xa), k
        assert p.int_trans.h == it.h and p.int_att.h == ia.h


def test_integrator_budget_and_check_alone():
    """y' = y: the check sees every accepted substep; the budget counts substeps, not evaluations."""
    seen = []
    dp = DormandPrince(rtol=1e-10, atol=1e-12, max_steps=1_000_000)
    y = dp.integrate(lambda t, y: y, 0.0, np.array([1.0]), 1.0, check=lambda t, y: seen.append((t, y[0])))
    assert abs(y[0] - math.e) < 1e-9 and seen[-1] == (1.0, y[0])
    assert all(t0 < t1 for (t0, _), (t1, _) in zip(seen, seen[1:]))
    small = DormandPrince(rtol=1e-10, atol=1e-12, first_step=1e-3, max_steps=len(seen) - 1)
    with pytest.raises(IntegrationLimitError, match=f"more than {len(seen) - 1} substeps"):
        small.integrate(lambda t, y: y, 0.0, np.array([1.0]), 1.0)


@pytest.mark.parametrize("name,stop", [("paper-position", 200.0), ("paper-attitude-thrusters", 20.0),
                                       ("docking-6dof", 20.0)])
def test_shipped_scenarios_need_a_small_fraction_of_the_budget(monkeypatch, name, stop):
    """Measured here: the largest number of substeps in one call stays below a twentieth of the budget
    (the full runs: 10 for paper-position's attitude, 3 for its translation, 2 at 0.04 s steps)."""
    most = [0]
    orig = DormandPrince._run  # what integrate and integrate_list both run

    def counting(self, f, t0, y, t1, check, shape):
        n0 = self.n_eval
        try:
            return orig(self, f, t0, y, t1, check, shape)
        finally:
            most[0] = max(most[0], (self.n_eval - n0 - 1) // 6)

    monkeypatch.setattr(DormandPrince, "_run", counting)
    closedloop.simulate(closedloop.scenarios()[name].with_(stop_time=stop))
    assert 1 <= most[0] <= MAX_SUBSTEPS // 20


def test_diverging_closed_loop_fails_fast():
    """paper-attitude-thrusters at a 10 s communication step diverges: the plant's step from t = 30 s
    fails by the budget (it used to take 10^6 substeps, minutes, per step)."""
    sc = closedloop.scenarios()["paper-attitude-thrusters"].with_(step=10.0, stop_time=200.0)
    w0 = time.perf_counter()
    with pytest.raises(IntegrationLimitError) as ei:
        closedloop.simulate(sc)
    wall = time.perf_counter() - w0
    msg = str(ei.value)
    assert msg.startswith("attitude at t = 3") and "communication step from t = 30.0 s of 10.0 s" in msg
    assert f"more than {MAX_SUBSTEPS} substeps" in msg and "relative angular rate |w| = " in msg
    assert 30.0 < ei.value.time < 40.0
    assert wall < 5.0  # a symptom check only: the work is bounded by the substep count


def test_plant_fmu_fails_the_step_and_logs_why(tmp_path):
    """The built plant FMU through fmpy: an absurd torque, then a too fast spin for the step, make doStep
    return an error with a log line naming the state, the time and the reason; a shorter step then works."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, calloc, free)

    from fmus.build import build

    fmu = build("RelativeMotionPlant", tmp_path)
    md = read_model_description(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    log = []

    def logger(env, instance, status, category, message):
        log.append((status, message.decode()))

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    unzipped = extract(fmu, unzipdir=tmp_path / "plant")

    def instance(name, **start):
        f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        f.instantiate(callbacks=callbacks)
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        if start:
            f.setReal([vr[k] for k in start], list(start.values()))
        f.exitInitializationMode()
        return f

    w0 = time.perf_counter()
    f = instance("torqued")
    f.setReal([vr["tau[3]"]], [1e12])
    with pytest.raises(Exception, match="fmi2DoStep"):
        f.doStep(currentCommunicationPoint=0.0, communicationStepSize=10.0)
    errors = [m for s, m in log if s >= 3]
    assert any("torqued (RelativeMotionPlant), doStep at t = 0.0: IntegrationLimitError: attitude diverges at "
               "t = " in m and "relative angular rate |w| = " in m and "divergence bound 200 rad/s" in m
               for m in errors), log
    f.freeInstance()  # after fmi2Error: no fmi2Terminate (FMI 2.0's error state)

    log.clear()
    g = instance("spinning", **{"w0[1]": 5.0 * AXIS[0], "w0[2]": 5.0 * AXIS[1], "w0[3]": 0.0})
    qvr = [vr[f"q[{i}]"] for i in (1, 2, 3, 4)]
    q0 = g.getReal(qvr)
    saved = g.getFMUstate()
    with pytest.raises(Exception, match="fmi2DoStep"):
        g.doStep(currentCommunicationPoint=0.0, communicationStepSize=10.0)
    errors = [m for s, m in log if s >= 3]
    assert any("spinning (RelativeMotionPlant), doStep at t = 0.0: IntegrationLimitError: attitude at t = " in m
               and f"more than {MAX_SUBSTEPS} substeps in one communication step" in m
               and "relative angular rate |w| = 5 rad/s" in m for m in errors), log
    wall = time.perf_counter() - w0
    # the instance kept its state (read in FMI's error state, where reads are allowed); back to the state
    # stored before the step (FMI 2.0.4, 2.1.3), the step, shorter, goes on from t = 0
    assert g.getReal(qvr) == q0
    g.setFMUstate(saved)
    g.freeFMUstate(saved)
    g.doStep(currentCommunicationPoint=0.0, communicationStepSize=1.0)
    q = g.getReal(qvr)
    assert np.allclose(dcm(np.array(q)), rodrigues(AXIS, 5.0), rtol=0, atol=1e-8)
    g.terminate()
    g.freeInstance()
    assert wall < 5.0  # symptom check; the work is bounded by the substep count


@pytest.mark.parametrize("rtol", [0.0, 1e-20, 9.9e-14, 1.1e-3, 0.5])
def test_a_tolerance_the_integrator_cannot_honour_is_refused_with_the_range(rtol):
    from models.errors import ParameterError
    from models.plant import RTOL_RANGE, PlantParams

    with pytest.raises(ParameterError, match=r"rtol.*must be in \[1e-13, 0.001\].*double precision"):
        PlantParams(rtol=rtol)
    assert RTOL_RANGE == (1e-13, 1e-3)


@pytest.mark.parametrize("rtol", [1e-13, 1e-3])
def test_both_ends_of_the_tolerance_range_run(rtol):
    """The range's ends are honoured: a tumbling attitude and the orbit integrate without running out of
    substeps, and the tighter end agrees with the default to far better than the looser end."""
    from models.closedloop import scenarios, simulate
    from models.plant import PlantParams

    sc = scenarios()["paper-attitude-thrusters"].with_(stop_time=2.0)
    ref = simulate(sc).series["w"][-1]
    import dataclasses

    got = simulate(sc.with_(plant=dataclasses.replace(sc.plant, rtol=rtol))).series["w"][-1]
    assert np.max(np.abs(got - ref)) < (1e-12 if rtol == 1e-13 else 1e-4)
