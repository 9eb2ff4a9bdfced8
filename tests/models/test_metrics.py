"""Tests of models/metrics.py against trajectories with known (closed-form) answers."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.metrics import METRIC_DOCS, compute_metrics, first_crossing_below, last_time_outside

SETTINGS = settings(max_examples=50, deadline=None)

EXPECTED_KEYS = {
    "time_to_1km_s", "time_to_10m_s", "time_to_1m_s", "target_periods_at_1m", "initial_range_m", "final_range_m",
    "final_speed_mps", "max_force_N", "max_force_axis_N", "force_effort_kNs", "delta_v_mps",
    "settling_time_s", "max_torque_Nm", "max_torque_axis_Nm", "torque_effort_Nms", "final_wheel_momentum_Nms",
}


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


# --------------------------------------------------------------------------- helpers


def test_first_crossing_linear_interpolation():
    t = [0.0, 1.0, 2.0, 3.0]
    s = [10.0, 8.0, 4.0, 0.0]
    assert first_crossing_below(t, s, 6.0) == pytest.approx(1.5, abs=1e-15)
    assert first_crossing_below(t, s, 100.0) == 0.0       # below from the start
    assert first_crossing_below(t, s, -1.0) is None        # never
    assert first_crossing_below(t, s, 8.0) == pytest.approx(1.0, abs=1e-15)  # strictly below at t = 1+


def test_first_crossing_is_first_not_last():
    t = np.arange(6.0)
    s = [5.0, 0.0, 5.0, 5.0, 0.0, 0.0]
    assert first_crossing_below(t, s, 1.0) == pytest.approx(0.8, abs=1e-15)


def test_last_time_outside_interpolation():
    t = [0.0, 1.0, 2.0, 3.0, 4.0]
    s = [-1.0, 0.5, -0.3, 0.1, 0.0]
    assert last_time_outside(t, s, 0.2) == pytest.approx(2.5, abs=1e-15)   # |s| 0.3 -> 0.1
    assert last_time_outside(t, s, 5.0) == 0.0                            # never outside: t[0]
    assert last_time_outside(t, [0, 0, 0, 0, 1.0], 0.5) is None            # outside at the end


# --------------------------------------------------------------------------- range


@pytest.mark.parametrize("r0,T", [(5000.0, 1000.0), (2.0e4, 300.0)])
def test_range_crossings_exponential(r0, T):
    dt = T / 1000.0
    t = np.arange(0.0, 12.0 * T, dt)
    rng = r0 * np.exp(-t / T)
    r = rng[:, None] * _unit([1.0, -2.0, 0.5])[None, :]
    period = 5000.0
    m = compute_metrics(t, r=r, target_period=period)
    # linear interpolation of a convex function: error about dt^2 / (8 T)
    tol = dt * dt / T
    assert m["time_to_1km_s"] == pytest.approx(T * math.log(r0 / 1e3), abs=tol)
    assert m["time_to_10m_s"] == pytest.approx(T * math.log(r0 / 10.0), abs=tol)
    assert m["time_to_1m_s"] == pytest.approx(T * math.log(r0), abs=tol)
    assert m["target_periods_at_1m"] == pytest.approx(T * math.log(r0) / period, abs=tol / period)
    assert m["final_range_m"] == pytest.approx(r0 * math.exp(-t[-1] / T), rel=1e-12)
    # not given
    for k in ("final_speed_mps", "max_force_N", "force_effort_kNs", "delta_v_mps", "settling_time_s",
              "max_torque_Nm", "torque_effort_Nms", "final_wheel_momentum_Nms"):
        assert m[k] is None


def test_range_never_below_1m():
    t = np.linspace(0.0, 100.0, 101)
    r = np.column_stack((2000.0 - 15.0 * t, np.zeros_like(t), np.zeros_like(t)))  # 2000 m -> 500 m
    m = compute_metrics(t, r=r, target_period=6000.0)
    assert m["time_to_1km_s"] == pytest.approx(1000.0 / 15.0, abs=1e-9)  # linear: exact
    assert m["time_to_10m_s"] is None
    assert m["time_to_1m_s"] is None
    assert m["target_periods_at_1m"] is None
    assert m["final_range_m"] == pytest.approx(500.0, abs=1e-9)


def test_target_periods_needs_period():
    t = np.linspace(0.0, 10.0, 11)
    r = np.column_stack((10.0 - t, 0 * t, 0 * t))
    m = compute_metrics(t, r=r)
    assert m["time_to_1m_s"] == pytest.approx(9.0, abs=1e-12)
    assert m["target_periods_at_1m"] is None


def test_final_speed():
    t = np.linspace(0.0, 1.0, 5)
    v = np.zeros((5, 3))
    v[-1] = [3.0, -4.0, 12.0]
    assert compute_metrics(t, v=v)["final_speed_mps"] == pytest.approx(13.0, abs=1e-12)


# --------------------------------------------------------------------------- force


@SETTINGS
@given(st.lists(st.floats(-1e4, 1e4), min_size=3, max_size=3).filter(lambda f: max(map(abs, f)) > 1e-3),
       st.floats(1.0, 1e5), st.integers(2, 200), st.floats(10.0, 1e4))
def test_constant_force_effort(F, T, n, mass):
    t = np.linspace(0.0, T, n + 1)
    Fa = np.tile(F, (n + 1, 1))
    nF = math.sqrt(sum(f * f for f in F))
    m = compute_metrics(t, F=Fa, mass=mass)
    assert m["force_effort_kNs"] == pytest.approx(nF * T / 1000.0, rel=1e-12)
    assert m["delta_v_mps"] == pytest.approx(nF * T / mass, rel=1e-12)
    assert m["max_force_N"] == pytest.approx(nF, rel=1e-14)
    assert m["max_force_axis_N"] == max(abs(f) for f in F)


def test_force_hold_rule_last_sample_does_not_count():
    t = np.array([0.0, 1.0, 3.0, 6.0])  # non-uniform
    F = np.array([[3.0, 4.0, 0.0],       # |F| = 5 on [0, 1)
                  [0.0, 0.0, -2.0],      # 2 on [1, 3)
                  [0.0, 0.0, 0.0],       # 0 on [3, 6)
                  [1e6, 0.0, 0.0]])      # last sample: held over nothing
    m = compute_metrics(t, F=F, mass=1000.0)
    assert m["force_effort_kNs"] == pytest.approx((5.0 * 1 + 2.0 * 2) / 1000.0, rel=1e-14)
    assert m["delta_v_mps"] == pytest.approx(9.0 / 1000.0, rel=1e-14)
    assert m["max_force_N"] == 1e6          # the peak still counts
    assert m["max_force_axis_N"] == 1e6


def test_force_norm_not_sum_of_axes():
    t = np.array([0.0, 2.0, 4.0])
    F = np.array([[3.0, -4.0, 0.0], [3.0, -4.0, 0.0], [0.0, 0.0, 0.0]])
    m = compute_metrics(t, F=F)
    assert m["force_effort_kNs"] == pytest.approx(5.0 * 4.0 / 1000.0, rel=1e-14)
    assert m["max_force_N"] == pytest.approx(5.0)
    assert m["max_force_axis_N"] == 4.0
    assert m["delta_v_mps"] is None        # no mass given


# --------------------------------------------------------------------------- torque and wheels


def test_constant_torque_effort():
    T = 150.0
    t = np.linspace(0.0, T, 1501)
    tau = np.tile([1.0, -2.0, 2.0], (len(t), 1))  # |tau| = 3
    h_w = np.zeros((len(t), 3))
    h_w[-1] = [0.0, 6.0, -8.0]
    m = compute_metrics(t, tau=tau, h_w=h_w)
    assert m["torque_effort_Nms"] == pytest.approx(3.0 * T, rel=1e-12)
    assert m["max_torque_Nm"] == pytest.approx(3.0, rel=1e-14)
    assert m["max_torque_axis_Nm"] == 2.0
    assert m["final_wheel_momentum_Nms"] == pytest.approx(10.0, rel=1e-14)


def test_decaying_torque_effort_converges_to_integral():
    # tau(t) = 2 exp(-t/10) along x; integral over [0, inf) = 20; rectangle (left) rule over-estimates by ~dt
    dt = 1e-3
    t = np.arange(0.0, 200.0 + dt / 2, dt)
    tau = np.column_stack((2.0 * np.exp(-t / 10.0), 0 * t, 0 * t))
    exact = 20.0 * (1.0 - math.exp(-t[-1] / 10.0))
    left = 2.0 * dt * (1.0 - math.exp(-t[-1] / 10.0)) / (1.0 - math.exp(-dt / 10.0))  # geometric sum
    m = compute_metrics(t, tau=tau)
    assert m["torque_effort_Nms"] == pytest.approx(left, rel=1e-9)
    assert m["torque_effort_Nms"] == pytest.approx(exact, rel=2 * dt / 10.0)


# --------------------------------------------------------------------------- settling


def _att(t, q_vec, w):
    """Quaternion (N, 4) with vector part q_vec (N, 3) and q4 = +sqrt(1 - |q_vec|^2)."""
    q4 = np.sqrt(1.0 - np.sum(q_vec ** 2, axis=1))
    return np.column_stack((q_vec, q4)), w


@pytest.mark.parametrize("tau_c", [1.0, 7.0, 20.0])
def test_settling_time_single_exponential(tau_c):
    dt = tau_c / 2000.0
    t = np.arange(0.0, 10.0 * tau_c, dt)
    z = np.zeros_like(t)
    q, w = _att(t, np.column_stack((0.2 * np.exp(-t / tau_c), z, z)), np.zeros((len(t), 3)))
    m = compute_metrics(t, q=q, w=w)
    assert m["settling_time_s"] == pytest.approx(tau_c * math.log(50.0), abs=dt * dt / tau_c)


def test_settling_time_is_the_slowest_component():
    dt = 1e-3
    t = np.arange(0.0, 60.0, dt)
    z = np.zeros_like(t)
    qv = np.column_stack((0.1 * np.exp(-t / 2.0), z, -0.05 * np.exp(-t / 3.0)))
    w = np.column_stack((z, 0.01 * np.exp(-t / 5.0), z))     # slowest: tau = 5
    q, w = _att(t, qv, w)
    m = compute_metrics(t, q=q, w=w)
    assert m["settling_time_s"] == pytest.approx(5.0 * math.log(50.0), abs=1e-5)


def test_settling_relative_to_each_signals_own_peak():
    # peak not at t = 0: s = (t/tau) exp(1 - t/tau) peaks at 1 at t = tau
    tau_c = 2.0
    dt = 1e-4
    t = np.arange(0.0, 40.0, dt)
    z = np.zeros_like(t)
    s = (t / tau_c) * np.exp(1.0 - t / tau_c)
    q, w = _att(t, np.column_stack((z, z, z)), np.column_stack((z, z, 1e-3 * s)))
    m = compute_metrics(t, q=q, w=w)
    # solve x exp(1 - x) = 0.02 for x > 1 by Newton
    x = 8.0
    for _ in range(50):
        f = x * math.exp(1.0 - x) - 0.02
        x -= f / ((1.0 - x) * math.exp(1.0 - x))
    assert m["settling_time_s"] == pytest.approx(tau_c * x, abs=1e-6)


def test_settling_other_fraction():
    dt = 1e-3
    t = np.arange(0.0, 30.0, dt)
    z = np.zeros_like(t)
    q, w = _att(t, np.column_stack((0.3 * np.exp(-t / 2.0), z, z)), np.zeros((len(t), 3)))
    m = compute_metrics(t, q=q, w=w, settle_fraction=0.05)
    assert m["settling_time_s"] == pytest.approx(2.0 * math.log(20.0), abs=1e-5)


def test_settling_none_when_still_outside_at_end():
    t = np.arange(0.0, 10.0, 1e-2)
    z = np.zeros_like(t)
    # q1 settles fast, but w2 is a sustained oscillation-free drift, still large at the end
    q, w = _att(t, np.column_stack((0.1 * np.exp(-t), z, z)), np.column_stack((z, 0.01 * (1.0 + t), z)))
    assert compute_metrics(t, q=q, w=w)["settling_time_s"] is None
    # a slowly decaying exponential that is still above 2 % at the end of the run
    q, w = _att(t, np.column_stack((0.1 * np.exp(-t / 5.0), z, z)), np.zeros((len(t), 3)))
    assert compute_metrics(t, q=q, w=w)["settling_time_s"] is None


def test_settling_at_rest_from_start():
    t = np.linspace(0.0, 10.0, 11)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (11, 1))
    m = compute_metrics(t, q=q, w=np.zeros((11, 3)))
    assert m["settling_time_s"] == 0.0


def test_settling_needs_q_and_w():
    t = np.linspace(0.0, 10.0, 11)
    q = np.tile([0.1, 0.0, 0.0, math.sqrt(0.99)], (11, 1))
    assert compute_metrics(t, q=q)["settling_time_s"] is None
    assert compute_metrics(t, w=np.ones((11, 3)))["settling_time_s"] is None


def test_settling_quaternion_sign_flip_is_same_rotation():
    dt = 1e-3
    t = np.arange(0.0, 40.0, dt)
    z = np.zeros_like(t)
    q, w = _att(t, np.column_stack((0.2 * np.exp(-t / 3.0), -0.1 * np.exp(-t / 4.0), z)),
                np.column_stack((0.01 * np.exp(-t / 2.0), z, z)))
    expected = 4.0 * math.log(50.0)
    ref = compute_metrics(t, q=q, w=w)["settling_time_s"]
    assert ref == pytest.approx(expected, abs=1e-5)
    # the whole trajectory in the other hemisphere (q4 < 0)
    assert compute_metrics(t, q=-q, w=w)["settling_time_s"] == pytest.approx(expected, abs=1e-5)
    # hemisphere jumps back and forth along the run (every other sample, and a block)
    qj = q.copy()
    qj[::2] *= -1.0
    qj[5000:9000] *= -1.0
    assert compute_metrics(t, q=qj, w=w)["settling_time_s"] == pytest.approx(expected, abs=1e-5)


def test_settling_quaternion_with_q4_negative_converging_to_minus_identity():
    # q -> (0, 0, 0, -1): the identity rotation; the vector part decays as exp(-t/2)
    dt = 1e-3
    t = np.arange(0.0, 30.0, dt)
    z = np.zeros_like(t)
    qv = np.column_stack((z, z, 0.3 * np.exp(-t / 2.0)))
    q = np.column_stack((qv, -np.sqrt(1.0 - np.sum(qv ** 2, axis=1))))
    m = compute_metrics(t, q=q, w=np.zeros((len(t), 3)))
    assert m["settling_time_s"] == pytest.approx(2.0 * math.log(50.0), abs=1e-5)


# --------------------------------------------------------------------------- keys and None


def test_metric_docs_keys():
    assert set(METRIC_DOCS) == EXPECTED_KEYS
    assert all(isinstance(v, str) and v for v in METRIC_DOCS.values())


def test_nothing_given_all_none():
    m = compute_metrics(np.linspace(0.0, 1.0, 3))
    assert set(m) == set(METRIC_DOCS)
    assert all(v is None for v in m.values())


def test_every_key_present_and_float_when_all_given():
    N = 2001
    t = np.linspace(0.0, 2000.0, N)
    rng = 3000.0 * np.exp(-t / 200.0)
    r = np.column_stack((rng, 0 * t, 0 * t))
    v = np.gradient(r, t, axis=0)
    F = np.tile([1.0, 2.0, 2.0], (N, 1))
    z = np.zeros_like(t)
    q, w = _att(t, np.column_stack((0.1 * np.exp(-t / 50.0), z, z)), np.column_stack((z, z, -1e-3 * np.exp(-t / 50.0))))
    tau = np.tile([0.0, 0.5, 0.0], (N, 1))
    h_w = np.tile([0.0, 0.0, 1.0], (N, 1))
    m = compute_metrics(t, r=r, v=v, F=F, q=q, w=w, tau=tau, h_w=h_w, mass=1000.0, target_period=6000.0)
    assert set(m) == set(METRIC_DOCS)
    for k, val in m.items():
        assert isinstance(val, float), k
        assert math.isfinite(val), k
    assert m["time_to_1m_s"] == pytest.approx(200.0 * math.log(3000.0), abs=1e-2)
    assert m["settling_time_s"] == pytest.approx(50.0 * math.log(50.0), abs=1e-2)
    assert m["force_effort_kNs"] == pytest.approx(3.0 * 2000.0 / 1000.0, rel=1e-12)
    assert m["delta_v_mps"] == pytest.approx(3.0 * 2000.0 / 1000.0, rel=1e-12)
    assert m["torque_effort_Nms"] == pytest.approx(0.5 * 2000.0, rel=1e-12)
    assert m["final_wheel_momentum_Nms"] == 1.0


def test_non_finite_result_is_none():
    t = np.linspace(0.0, 1.0, 3)
    r = np.array([[1.0, 0, 0], [1.0, 0, 0], [np.nan, 0, 0]])
    m = compute_metrics(t, r=r)
    assert m["final_range_m"] is None
