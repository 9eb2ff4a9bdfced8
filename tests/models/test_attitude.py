"""Relative attitude: quaternion algebra, invariants, and a rotating-target inertial truth."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from models import attitude, paper
from models.plant import PlantParams, RelativeMotionPlant
from models.quaternion import conjugate, dcm, from_dcm, kinematics, multiply, normalize, skew
from models.wheels import ReactionWheelAssembly, hr0610

TIGHT = dict(method="DOP853", rtol=1e-12, atol=1e-14)
quat = st.lists(st.floats(-1, 1, allow_nan=False), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1).map(normalize)

I_ASYM = np.array([[520.0, 12.0, -8.0], [12.0, 610.0, 5.0], [-8.0, 5.0, 430.0]])


@settings(max_examples=100, deadline=None)
@given(p=quat, q=quat)
def test_quaternion_algebra(p, q):
    D = dcm(q)
    assert np.allclose(D @ D.T, np.eye(3), atol=1e-12) and np.linalg.det(D) == pytest.approx(1.0)
    assert np.allclose(dcm(multiply(p, q)), dcm(p) @ dcm(q), atol=1e-12)
    assert np.allclose(dcm(conjugate(q)), D.T, atol=1e-12)
    qq = from_dcm(D)
    assert np.allclose(dcm(qq), D, atol=1e-12)
    assert np.allclose(skew(p[:3]) @ q[:3], np.cross(p[:3], q[:3]))


def test_dcm_maps_chaser_to_target():
    # a rotation of +90 deg about z: the chaser's x axis points along the target's y axis
    q = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    assert np.allclose(dcm(q) @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)


def rel_state(I_C=I_ASYM, w0=(0.02, -0.03, 0.05), wT0=(0.0, 0.0, 0.0)):
    q0 = normalize([0.1, -0.2, 0.3, 0.9])
    return attitude.pack_state(q0, w0, wT0)


def integrate_rel(x0, T, I_C, I_T, tau=np.zeros(3), h_w=np.zeros(3), times=None):
    Ii, Iti = np.linalg.inv(I_C), np.linalg.inv(I_T)
    f = lambda t, x: attitude.rhs(x, I_C, Ii, I_T, Iti, tau, h_w=h_w)
    return solve_ivp(f, (0, T), x0, t_eval=times, **TIGHT)


def test_torque_free_invariants_non_rotating_target():
    x0 = rel_state()
    h_w = np.array([2.0, -1.0, 3.0])  # constant wheel momentum (no wheel torque)
    sol = integrate_rel(x0, 600.0, I_ASYM, I_ASYM, h_w=h_w, times=np.linspace(0, 600, 61))
    E0 = attitude.rotational_energy(x0, I_ASYM)
    H0 = attitude.chaser_momentum_T(x0, I_ASYM, h_w)
    for x in sol.y.T:
        assert np.linalg.norm(x[0:4]) == pytest.approx(1.0, abs=1e-10)
        assert attitude.rotational_energy(x, I_ASYM) == pytest.approx(E0, rel=1e-9)
        # the target frame is inertial: the total momentum is constant in its components
        assert np.allclose(attitude.chaser_momentum_T(x, I_ASYM, h_w), H0, rtol=0, atol=1e-9 * np.linalg.norm(H0))


def test_wheel_momentum_exchange_conserves_total_momentum():
    """Wheels driven by a commanded torque: I_C w_C + h_w is conserved (internal torque)."""
    wheels = ReactionWheelAssembly(hr0610())
    x0 = np.concatenate((rel_state(), wheels.initial_state()))
    tau_cmd = np.array([0.5, -0.3, 0.2])
    Ii = np.linalg.inv(I_ASYM)

    def f(t, z):
        xa, xw = z[:10], z[10:]
        dxw, hdot, _ = wheels.wheel_rates(xw, tau_cmd)
        return np.concatenate((attitude.rhs(xa, I_ASYM, Ii, I_ASYM, Ii, -wheels.G @ hdot, h_w=wheels.G @ xw), dxw))

    sol = solve_ivp(f, (0, 20.0), x0, t_eval=np.linspace(0, 20, 11), **TIGHT)
    H0 = attitude.chaser_momentum_T(x0[:10], I_ASYM, wheels.G @ x0[10:])
    for z in sol.y.T:
        H = attitude.chaser_momentum_T(z[:10], I_ASYM, wheels.G @ z[10:])
        assert np.allclose(H, H0, atol=1e-9)
    assert np.linalg.norm(sol.y[10:, -1]) > 5.0  # the wheels did take up momentum


def inertial_attitude(q0, w0_body, I, T, times, torque=np.zeros(3)):
    """Independent truth: a rigid body's attitude (body to inertial) and body rate."""
    Ii = np.linalg.inv(I)

    def f(t, y):
        q, w = y[0:4], y[4:7]
        return np.concatenate((kinematics(q, w), Ii @ (torque - np.cross(w, I @ w))))

    return solve_ivp(f, (0, T), np.concatenate((q0, w0_body)), t_eval=times, **TIGHT).y.T


def test_relative_model_against_two_inertially_propagated_bodies_rotating_target():
    I_C = I_ASYM
    I_T = np.diag([800.0, 500.0, 650.0])
    tau = np.array([0.02, -0.01, 0.015])
    qC0 = normalize([0.2, 0.1, -0.3, 0.9])  # chaser body -> inertial
    qT0 = normalize([-0.1, 0.3, 0.05, 0.95])  # target body -> inertial
    wC0 = np.array([0.01, -0.02, 0.03])      # chaser rate, chaser frame
    wT0 = np.array([0.02, 0.01, -0.015])     # target rate, target frame
    times = np.linspace(0, 300, 31)
    C = inertial_attitude(qC0, wC0, I_C, 300, times, tau)
    T = inertial_attitude(qT0, wT0, I_T, 300, times)
    # relative initial state: D(q) = D_T^T D_C maps chaser to target; w = D wC - wT
    q_rel0 = multiply(conjugate(qT0), qC0)
    w_rel0 = dcm(q_rel0) @ wC0 - wT0
    sol = integrate_rel(attitude.pack_state(q_rel0, w_rel0, wT0), 300, I_C, I_T, tau=tau, times=times)
    for k in range(len(times)):
        D_truth = dcm(T[k, 0:4]).T @ dcm(C[k, 0:4])
        x = sol.y[:, k]
        assert np.allclose(dcm(x[0:4]), D_truth, atol=1e-9)
        assert np.allclose(x[4:7], D_truth @ C[k, 4:7] - T[k, 4:7], atol=1e-11)
        assert np.allclose(x[7:10], T[k, 4:7], atol=1e-11)


def test_plant_preserves_quaternion_norm_and_matches_direct_integration():
    p = PlantParams(I_C=I_ASYM, w0=(0.02, -0.03, 0.05), q0=tuple(normalize([0.1, -0.2, 0.3, 0.9])))
    plant = RelativeMotionPlant(p)
    tau = np.array([0.05, 0.0, -0.02])
    for k in range(60):
        plant.do_step(k * 5.0, 5.0, tau=tau, translation=False)
        assert abs(np.linalg.norm(plant.x_att[0:4]) - 1) < 1e-14
    ref = integrate_rel(attitude.pack_state(p.q0, p.w0), 300.0, I_ASYM, np.array(p.I_T), tau=tau)
    assert np.allclose(plant.x_att, ref.y[:, -1], atol=1e-8)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1),
       st.lists(st.floats(-50.0, 50.0), min_size=3, max_size=3))
def test_attitude_at_rest_is_a_fixed_point(q, h_w):
    """No rate and no torque: the right-hand side is exactly zero (any attitude, any wheel momentum), the plant
    skips the integration, and a rate or a torque is integrated as before."""
    q = tuple(normalize(q))
    plant = RelativeMotionPlant(PlantParams(I_C=I_ASYM, q0=q, w0=(0.0, 0.0, 0.0), wT0=(0.0, 0.0, 0.0)))
    x0 = plant.x_att.copy()
    assert plant.attitude_at_rest()
    assert not np.any(plant.attitude_rhs(0.0, x0, np.zeros(3), np.zeros(3), np.array(h_w)))
    plant.do_step(0.0, 10.0, h_w=np.array(h_w), translation=False)
    assert np.array_equal(plant.x_att, x0)
    tau = np.array([0.0, 1e-3, 0.0])
    assert not plant.attitude_at_rest(tau)
    plant.do_step(10.0, 10.0, tau=tau, translation=False)
    ref = integrate_rel(x0, 10.0, I_ASYM, np.array(plant.p.I_T), tau=tau)
    assert np.allclose(plant.x_att, ref.y[:, -1], atol=1e-9) and not np.array_equal(plant.x_att, x0)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1e8, 1e8), min_size=6, max_size=6))
def test_cross_is_numpys_cross_bit_for_bit(v):
    from models.quaternion import cross

    a, b = np.array(v[:3]), np.array(v[3:])
    assert np.array_equal(cross(a, b), np.cross(a, b))
