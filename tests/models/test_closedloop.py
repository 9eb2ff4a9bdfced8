"""Monolithic closed loop: the paper's cases rendezvous and settle; parameter validation of the plant."""

import math

import numpy as np
import pytest

from models import paper
from models.closedloop import scenarios, simulate
from models.errors import NonFiniteError, ParameterError
from models.plant import PlantParams, RelativeMotionPlant


@pytest.fixture(scope="module")
def position_run():
    return simulate(scenarios()["paper-position"])


def test_position_case_rendezvous_within_30000_s(position_run):
    m = position_run.metrics
    print("paper-position:", {k: v for k, v in m.items() if v is not None})
    assert m["time_to_1m_s"] is not None and m["time_to_1m_s"] < paper.POSITION_STOP_TIME
    assert m["final_range_m"] < 1.0
    assert m["riccati_fallbacks"] == 0 and m["steps_over_10x_umax"] == 0
    # the paper reports 3390 N peak, 3716 (kN.s) effort, 1.79 target periods: same order here
    assert 2000 < m["max_force_N"] < 5000
    assert 2500 < m["force_effort_kNs"] < 5000
    assert 1.0 < m["target_periods_at_1m"] < 2.5


def test_position_run_samples_on_integer_counted_time(position_run):
    t = position_run.t
    assert np.array_equal(t, np.arange(len(t)) * paper.POSITION_STEP)


def test_attitude_cases():
    sc = scenarios()
    res = {k: simulate(sc[k]).metrics for k in ("paper-attitude-thrusters", "paper-attitude-hr0610",
                                                  "paper-attitude-hr12")}
    for k, m in res.items():
        print(k, {a: b for a, b in m.items() if b is not None})
    thr, hr0610, hr12 = res["paper-attitude-thrusters"], res["paper-attitude-hr0610"], res["paper-attitude-hr12"]
    assert thr["settling_time_s"] is not None and thr["settling_time_s"] < 60
    assert thr["steps_saturated"] == 0
    # the no-wheel effort the paper reports (7.417) at the documented 520 kg.m^2 inertia
    assert thr["torque_effort_Nms"] == pytest.approx(7.417, rel=0.01)
    assert hr0610["torque_effort_Nms"] == pytest.approx(thr["torque_effort_Nms"], rel=0.01)
    # HR12 saturates at 0.2 N.m and settles later
    assert hr12["steps_saturated"] > 0
    assert hr12["max_torque_axis_Nm"] == pytest.approx(0.2, rel=1e-9)
    assert hr12["settling_time_s"] is not None and hr12["settling_time_s"] > thr["settling_time_s"]
    # after the manoeuvre the wheels hold the chaser's initial momentum (total momentum conserved)
    H0 = 520.0 * np.linalg.norm(paper.TABLE2_W0)
    assert hr0610["final_wheel_momentum_Nms"] == pytest.approx(H0, rel=1e-3)


def test_step_halving_converges():
    base = scenarios()["paper-attitude-thrusters"].with_(stop_time=60.0)
    e = [simulate(base.with_(step=h)).metrics["torque_effort_Nms"] for h in (0.4, 0.2, 0.1)]
    d1, d2 = abs(e[0] - e[1]), abs(e[1] - e[2])
    assert d2 < d1 * 0.7  # first-order (sample-and-hold) convergence


@pytest.mark.parametrize("kw, name", [
    (dict(chaser_mass=0.0), "chaser_mass"),
    (dict(chaser_mass=float("nan")), "chaser_mass"),
    (dict(q0=(0.0, 0.0, 0.0, 2.0)), "q0"),
    (dict(I_C=((1.0, 0, 0), (0, -1.0, 0), (0, 0, 1.0))), "I_C"),
    (dict(I_T=((1.0, 0.3, 0), (0, 1.0, 0), (0, 0, 1.0))), "I_T"),
    (dict(apogee_altitude=100e3), "apogee_altitude"),
    (dict(apogee_altitude=1e12), "apogee_altitude"),
    (dict(translation_model=3), "translation_model"),
    (dict(r0=(-7e6, 0.0, 0.0), theta0=0.0, apogee_altitude=500e3), "r0"),
    (dict(w0=(1.0, float("inf"), 0.0)), "w0"),
])
def test_bad_plant_parameters_name_the_variable(kw, name):
    with pytest.raises(ParameterError) as ei:
        PlantParams(**kw)
    assert ei.value.name == name and name in str(ei.value)


def test_non_finite_input_is_an_error_not_a_nan():
    plant = RelativeMotionPlant()
    with pytest.raises(NonFiniteError, match="F"):
        plant.do_step(0.0, 10.0, F=np.array([0.0, math.nan, 0.0]))
    assert np.all(np.isfinite(plant.x_trans))
