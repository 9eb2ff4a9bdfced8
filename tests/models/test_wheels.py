"""Tests of models/wheels.py: presets, saturation, momentum exchange, lag, friction, validation.

Every expected value is computed independently (hand values, closed forms,
momentum conservation), never taken from the code under test.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from models.errors import ParameterError
from models.wheels import (
    PRESETS,
    ReactionWheelAssembly,
    ThrusterActuator,
    WheelParams,
    hr0610,
    hr12,
    preset,
    with_h0,
)

RPM_6000 = 6000.0 * 2.0 * math.pi / 60.0  # 628.3185307 rad/s
assert abs(RPM_6000 - 628.3185307179587) < 1e-12

#: 4-wheel pyramid: elevation atan(1/sqrt 2) = 35.26 deg from the x-y plane,
#: i.e. 54.74 deg from the z axis (the classic NASA-standard pyramid), azimuths 45 + k 90 deg.
_EL = math.radians(35.26438968)
_AZ = np.radians([45.0, 135.0, 225.0, 315.0])
PYRAMID = np.vstack((math.cos(_EL) * np.cos(_AZ), math.cos(_EL) * np.sin(_AZ), math.sin(_EL) * np.ones(4)))

SETTINGS = settings(max_examples=60, deadline=None)


def _tau(rwa, x, cmd):
    return rwa.outputs(np.asarray(x, float), cmd)


# --------------------------------------------------------------------------- presets


def test_hr0610_numbers():
    p = hr0610()
    assert p.name == "HR0610"
    assert p.tau_max == 5.0
    assert p.h_max == 12.0
    assert p.omega_max == pytest.approx(628.3185307179587, rel=1e-12)
    assert p.spin_inertia == pytest.approx(12.0 / 628.3185307179587, rel=1e-12)  # 0.0190986 kg.m^2
    assert p.spin_inertia == pytest.approx(0.019098593171, rel=1e-9)
    assert p.n_wheels == 3
    np.testing.assert_array_equal(p.h0, np.zeros(3))
    assert p.viscous == 0.0 and p.coulomb == 0.0 and p.time_constant == 0.0


@pytest.mark.parametrize("h", [12, 12.0, 25.0, 50, 50.0])
def test_hr12_momentum_options(h):
    p = hr12(momentum=h)
    assert p.name == "HR12"
    assert p.tau_max == 0.2
    assert p.h_max == float(h)
    assert p.omega_max == pytest.approx(628.3185, abs=1e-4)
    assert p.spin_inertia == pytest.approx(h / RPM_6000, rel=1e-12)
    assert p.coulomb == 0.0


def test_hr12_default_is_12_and_friction_option():
    assert hr12().h_max == 12.0
    p = hr12(25.0, with_friction=True)
    assert p.coulomb == 0.0005
    assert p.h_max == 25.0


@pytest.mark.parametrize("h", [0.0, 11.9, 13.0, 24.0, 30.0, 100.0, -12.0, float("nan"), float("inf")])
def test_hr12_other_momentum_rejected(h):
    with pytest.raises(ParameterError):
        hr12(momentum=h)


def test_preset_by_name():
    assert set(PRESETS) >= {"HR0610", "HR12"}
    a = preset("HR0610")
    assert a.tau_max == 5.0 and a.h_max == 12.0
    b = preset("HR12", momentum=50.0)
    assert b.tau_max == 0.2 and b.h_max == 50.0
    c = preset("custom", tau_max=1.5, h_max=3.0)
    assert c.tau_max == 1.5 and c.h_max == 3.0 and c.name == "custom"
    with pytest.raises(ParameterError):
        preset("HR12", momentum=30.0)


@pytest.mark.parametrize("name", ["HR99", "hr12", "", "thrusters"])
def test_unknown_preset_names_it(name):
    with pytest.raises(ParameterError) as ei:
        preset(name)
    assert ei.value.value == name
    assert repr(name) in str(ei.value)


# --------------------------------------------------------------------------- torque saturation


def test_within_limits_applied_equals_command_exactly():
    rwa = ReactionWheelAssembly(hr0610())
    cmd = np.array([1.25, -4.5, 0.0])
    tau, h_w, sat = _tau(rwa, rwa.initial_state(), cmd)
    np.testing.assert_array_equal(tau, cmd)
    assert sat is False
    np.testing.assert_array_equal(h_w, np.zeros(3))


def test_at_exact_limit_not_saturated():
    rwa = ReactionWheelAssembly(hr0610())
    cmd = np.array([5.0, -5.0, 5.0])
    tau, _, sat = _tau(rwa, rwa.initial_state(), cmd)
    np.testing.assert_array_equal(tau, cmd)
    assert sat is False


def test_beyond_limits_clipped_per_axis():
    rwa = ReactionWheelAssembly(hr0610())
    tau, _, sat = _tau(rwa, rwa.initial_state(), [10.0, -0.1, -7.0])
    np.testing.assert_allclose(tau, [5.0, -0.1, -5.0], rtol=0, atol=1e-15)
    assert sat is True
    rwa = ReactionWheelAssembly(hr12())
    tau, _, sat = _tau(rwa, rwa.initial_state(), [0.0, 0.3, -0.19])
    np.testing.assert_allclose(tau, [0.0, 0.2, -0.19], rtol=0, atol=1e-15)
    assert sat is True


@SETTINGS
@given(st.lists(st.floats(-50.0, 50.0), min_size=3, max_size=3))
def test_clip_property_orthogonal_wheels(cmd):
    rwa = ReactionWheelAssembly(hr0610())
    tau, _, sat = _tau(rwa, rwa.initial_state(), cmd)
    expected = [min(5.0, max(-5.0, c)) for c in cmd]
    np.testing.assert_allclose(tau, expected, rtol=1e-15, atol=1e-15)
    assert sat == any(abs(c) > 5.0 for c in cmd)


def test_sign_convention_wheel_rate_opposes_body_torque():
    # body torque +x means the x wheel spins up in -x
    rwa = ReactionWheelAssembly(hr0610())
    dx = rwa.rhs(rwa.initial_state(), [2.0, 0.0, -1.0])
    np.testing.assert_allclose(dx, [-2.0, 0.0, 1.0], atol=1e-15)


@pytest.mark.parametrize("axes", ["identity", "pyramid"])
def test_momentum_exchange_constant_command(axes):
    G = np.eye(3) if axes == "identity" else PYRAMID
    h0 = np.array([1.0, -2.0, 0.5]) if axes == "identity" else np.array([1.0, -2.0, 0.5, 0.25])
    p = WheelParams(spin_axes=G, tau_max=5.0, h_max=100.0, h0=h0)
    rwa = ReactionWheelAssembly(p)
    cmd = np.array([0.8, -1.1, 0.3])
    T = 7.5
    sol = solve_ivp(lambda t, x: rwa.rhs(x, cmd), (0.0, T), rwa.initial_state(), rtol=1e-10, atol=1e-12)
    assert sol.success
    hw0 = G @ h0
    hwT = rwa.momentum(sol.y[:, -1])
    np.testing.assert_allclose(hwT - hw0, -cmd * T, rtol=0, atol=1e-9)
    # and the same with a simple explicit loop (exact for a constant rate)
    x = rwa.initial_state()
    dt = 0.05
    for _ in range(int(round(T / dt))):
        x = x + dt * rwa.rhs(x, cmd)
    np.testing.assert_allclose(rwa.momentum(x) - hw0, -cmd * T, rtol=0, atol=1e-9)
    # applied torque reported at the end equals the command
    tau, h_w, sat = rwa.outputs(x, cmd)
    np.testing.assert_allclose(tau, cmd, atol=1e-12)
    np.testing.assert_allclose(h_w, rwa.momentum(x), atol=0)
    assert sat is False


# --------------------------------------------------------------------------- momentum saturation


def test_wheel_at_momentum_limit_cannot_be_driven_further():
    p = hr12(h0=[12.0, -12.0, 3.0])
    rwa = ReactionWheelAssembly(p)
    x = rwa.initial_state()
    # body torque -x drives wheel 1 towards +h (further), +y drives wheel 2 towards -h (further)
    dx = rwa.rhs(x, [-0.1, 0.1, 0.05])
    assert dx[0] == 0.0 and dx[1] == 0.0
    assert dx[2] == pytest.approx(-0.05, abs=1e-15)
    tau, _, sat = rwa.outputs(x, [-0.1, 0.1, 0.05])
    np.testing.assert_allclose(tau, [0.0, 0.0, 0.05], atol=1e-15)
    assert sat is True


def test_wheel_beyond_limit_cut_as_well():
    rwa = ReactionWheelAssembly(hr12(h0=[12.5, 0.0, 0.0]))
    dx, hdot, sat = rwa.wheel_rates(rwa.initial_state(), [-0.1, 0.0, 0.0])
    assert hdot[0] == 0.0 and sat is True


def test_wheel_at_limit_can_be_driven_back():
    rwa = ReactionWheelAssembly(hr12(h0=[12.0, -12.0, 0.0]))
    x = rwa.initial_state()
    cmd = [0.1, -0.15, 0.0]  # drives wheel 1 to -h, wheel 2 to +h: back from the limits
    dx = rwa.rhs(x, cmd)
    np.testing.assert_allclose(dx, [-0.1, 0.15, 0.0], atol=1e-15)
    tau, _, sat = rwa.outputs(x, cmd)
    np.testing.assert_allclose(tau, cmd, atol=1e-15)
    assert sat is False


def test_integrating_into_momentum_saturation_stops_at_h_max():
    rwa = ReactionWheelAssembly(hr12())
    cmd = np.array([-0.2, 0.0, 0.0])  # 0.2 N.m: 12 N.m.s reached after 60 s
    dt = 0.1
    x = rwa.initial_state()
    for _ in range(1000):  # 100 s
        x = x + dt * rwa.rhs(x, cmd)
    assert 12.0 <= x[0] <= 12.0 + 0.2 * dt + 1e-12
    tau, _, sat = rwa.outputs(x, cmd)
    assert sat is True and tau[0] == 0.0


def test_pyramid_wheel_at_limit_is_cut_others_still_work():
    p = WheelParams(spin_axes=PYRAMID, tau_max=1.0, h_max=5.0, h0=[5.0, 0.0, 0.0, 0.0])
    rwa = ReactionWheelAssembly(p)
    g1 = PYRAMID[:, 0]
    # body torque -g1 -> wheel 1 request +: further into the limit
    dx, hdot, sat = rwa.wheel_rates(rwa.initial_state(), -0.5 * g1)
    assert hdot[0] == 0.0 and sat is True
    assert np.any(hdot[1:] != 0.0)
    # body torque +g1 -> wheel 1 request -: back out
    dx, hdot, sat = rwa.wheel_rates(rwa.initial_state(), 0.5 * g1)
    assert hdot[0] < 0.0 and sat is False



# --------------------------------------------------------------------------- closed form over a held step


def test_advance_hand_values_into_and_out_of_the_limit():
    rwa = ReactionWheelAssembly(hr12())  # tau_max 0.2 N.m, h_max 12 N.m.s, ideal motor
    assert rwa.piecewise_linear
    cmd = np.array([-0.2, 0.1, 0.0])  # wheel rates +0.2, -0.1, 0 N.m (hdot = -G+ tau)
    x = rwa.advance(np.array([11.0, 0.5, 3.0]), cmd, 10.0)
    assert x.tolist() == [12.0, -0.5, 3.0]  # wheel 1 stops at h_max after 5 s
    x = rwa.advance(np.array([12.0, -12.0, 0.0]), -cmd, 10.0)  # back out of the limit, and into the other
    np.testing.assert_allclose(x, [10.0, -11.0, 0.0], atol=1e-15)
    x = rwa.advance(np.array([13.0, -12.5, 0.0]), cmd, 1.0)  # beyond the limit, pushed further: held
    assert x.tolist() == [13.0, -12.5, 0.0]


@SETTINGS
@given(st.lists(st.floats(-14.0, 14.0), min_size=3, max_size=3), st.lists(st.floats(-0.5, 0.5), min_size=3,
       max_size=3), st.floats(0.01, 40.0))
def test_advance_is_the_exact_solution_of_rhs(h0, cmd, dt):
    """The closed form against an independent integration of :meth:`rhs` (scipy, tight tolerances)."""
    rwa = ReactionWheelAssembly(hr12())
    x0 = np.array(h0)
    # an explicit method: the right-hand side jumps where a wheel reaches its limit (an implicit one can stall
    # there); the error control shortens the steps around the kink
    sol = solve_ivp(lambda t, x: rwa.rhs(x, cmd), (0.0, dt), x0, method="RK45", rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(rwa.advance(x0, cmd, dt), sol.y[:, -1], atol=2e-6 * max(1.0, dt))


def test_advance_refuses_lag_and_friction():
    for p in (hr12(with_friction=True), hr0610(time_constant=0.05)):
        rwa = ReactionWheelAssembly(p)
        assert not rwa.piecewise_linear
        with pytest.raises(ValueError, match="closed form"):
            rwa.advance(rwa.initial_state(), np.zeros(3), 0.1)


# --------------------------------------------------------------------------- pyramid allocation


def test_pyramid_axes_are_unit_and_at_54_74_deg_from_z():
    p = WheelParams(spin_axes=PYRAMID)
    np.testing.assert_allclose(np.linalg.norm(p.spin_axes, axis=0), 1.0, rtol=1e-14)
    np.testing.assert_allclose(np.degrees(np.arccos(p.spin_axes[2])), 54.7356, atol=1e-4)
    assert p.n_wheels == 4


def test_spin_axes_normalised():
    p = WheelParams(spin_axes=2.0 * PYRAMID)
    np.testing.assert_allclose(p.spin_axes, PYRAMID, rtol=1e-14, atol=1e-15)


@SETTINGS
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3))
def test_pyramid_realises_in_limit_torque_exactly(v):
    tau_max = 2.0
    rwa = ReactionWheelAssembly(WheelParams(spin_axes=PYRAMID, tau_max=tau_max, h_max=50.0))
    cmd = np.asarray(v, float)
    # independent minimum-norm allocation: u = G^T (G G^T)^-1 cmd
    u = PYRAMID.T @ np.linalg.solve(PYRAMID @ PYRAMID.T, cmd)
    umax = np.abs(u).max()
    if umax > tau_max:  # scale into the wheel limits
        cmd = cmd * (0.999 * tau_max / umax)
        u = u * (0.999 * tau_max / umax)
    tau, _, sat = rwa.outputs(rwa.initial_state(), cmd)
    np.testing.assert_allclose(tau, cmd, rtol=0, atol=1e-12)
    assert sat is False
    # wheel rates: hdot = -u (minimum norm, so no null-space component)
    np.testing.assert_allclose(rwa.rhs(rwa.initial_state(), cmd), -u, rtol=0, atol=1e-12)
    null = np.array([1.0, -1.0, 1.0, -1.0])  # the pyramid's null space
    np.testing.assert_allclose(PYRAMID @ null, 0.0, atol=1e-15)
    assert abs(null @ rwa.rhs(rwa.initial_state(), cmd)) < 1e-12


# --------------------------------------------------------------------------- motor lag


@pytest.mark.parametrize("T_m", [0.05, 0.5, 2.0])
def test_motor_lag_step_response(T_m):
    # h_max large enough that no wheel reaches its momentum limit (|h| <= 4 N.m x 10 s)
    rwa = ReactionWheelAssembly(hr0610(time_constant=T_m, h_max=100.0))
    assert rwa.n_state == 6
    cmd = np.array([1.5, -0.5, 4.0])
    x0 = rwa.initial_state()
    np.testing.assert_array_equal(x0, np.zeros(6))
    ts = np.linspace(0.0, 5.0 * T_m, 41)
    sol = solve_ivp(lambda t, x: rwa.rhs(x, cmd), (0.0, ts[-1]), x0, t_eval=ts, rtol=1e-10, atol=1e-13,
                    method="DOP853")
    assert sol.success
    for k, t in enumerate(ts):
        x = sol.y[:, k]
        tau, _, sat = rwa.outputs(x, cmd)
        np.testing.assert_allclose(tau, cmd * (1.0 - math.exp(-t / T_m)), rtol=0, atol=1e-8)
        # wheel momentum: integral of the lagged torque, h = -cmd (t - T_m (1 - exp(-t/T_m)))
        np.testing.assert_allclose(x[:3], -cmd * (t - T_m * (1.0 - math.exp(-t / T_m))), rtol=0, atol=1e-8)
    # after 5 time constants the response is within exp(-5) of the command
    assert np.all(np.abs(tau - cmd) <= math.exp(-5) * np.abs(cmd) + 1e-8)


def test_no_lag_state_size():
    assert ReactionWheelAssembly(hr0610()).n_state == 3
    assert ReactionWheelAssembly(WheelParams(spin_axes=PYRAMID, time_constant=0.1)).n_state == 8


# --------------------------------------------------------------------------- friction


@pytest.mark.parametrize("c_v", [1e-4, 1e-3, 5e-3])
def test_viscous_friction_decay(c_v):
    h0 = np.array([6.0, -3.0, 0.5])
    p = hr0610(viscous=c_v, h0=h0)
    rwa = ReactionWheelAssembly(p)
    J_s = 12.0 / RPM_6000
    T = 3.0 * J_s / c_v  # three time constants
    ts = np.linspace(0.0, T, 13)
    sol = solve_ivp(lambda t, x: rwa.rhs(x, np.zeros(3)), (0.0, T), rwa.initial_state(), t_eval=ts,
                    rtol=1e-10, atol=1e-13, method="DOP853")
    assert sol.success
    expected = h0[:, None] * np.exp(-c_v * ts / J_s)[None, :]
    np.testing.assert_allclose(sol.y, expected, rtol=1e-7, atol=1e-10)
    # the momentum lost by the wheels goes into the body: tau = -hdot = +c_v Omega
    tau, _, _ = rwa.outputs(rwa.initial_state(), np.zeros(3))
    np.testing.assert_allclose(tau, c_v * h0 / J_s, rtol=1e-12)


def test_coulomb_friction_hr12():
    rwa = ReactionWheelAssembly(hr12(with_friction=True, h0=[6.0, -6.0, 0.0]))
    hdot = rwa.rhs(rwa.initial_state(), np.zeros(3))
    # Omega = 6 / (12/628.3) = 314 rad/s >> OMEGA_EPS: tanh = 1 to machine precision
    np.testing.assert_allclose(hdot, [-0.0005, 0.0005, 0.0], rtol=1e-12, atol=1e-18)


def test_no_friction_free_wheel_keeps_momentum():
    rwa = ReactionWheelAssembly(hr0610(h0=[3.0, -2.0, 1.0]))
    np.testing.assert_array_equal(rwa.rhs(rwa.initial_state(), np.zeros(3)), np.zeros(3))


# --------------------------------------------------------------------------- validation


@pytest.mark.parametrize("field,value", [
    ("tau_max", 0.0), ("tau_max", -1.0), ("tau_max", float("nan")), ("tau_max", float("inf")),
    ("h_max", 0.0), ("h_max", -12.0), ("h_max", float("nan")),
    ("omega_max", 0.0), ("omega_max", float("nan")),
    ("viscous", -1e-6), ("viscous", float("nan")),
    ("coulomb", -1e-6), ("coulomb", float("nan")),
    ("time_constant", -0.1), ("time_constant", float("nan")),
])
def test_bad_scalar_parameters_rejected(field, value):
    with pytest.raises(ParameterError) as ei:
        WheelParams(**{field: value})
    assert ei.value.name == field


@pytest.mark.parametrize("G", [
    [[1, 0, 1], [0, 1, 1], [0, 0, 0]],                    # all in the x-y plane: rank 2
    [[1, 2, 3, 4], [1, 2, 3, 4], [0, 0, 0, 1]],           # rank 2
    [[1, 0], [0, 1], [0, 0]],                             # only two wheels
    [[1, 0, 0], [0, 1, 0], [0, 0, 0.0]],                  # a zero axis
    [[1, 0, 0], [0, 1, 0], [0, 0, float("nan")]],        # NaN
    [[1, 0, 0], [0, 1, 0]],                               # 2 x 3
    [1.0, 0.0, 0.0],                                      # 1-D
])
def test_bad_spin_axes_rejected(G):
    with pytest.raises(ParameterError) as ei:
        WheelParams(spin_axes=G)
    assert ei.value.name == "spin_axes"


@pytest.mark.parametrize("h0", [[0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, float("nan"), 0.0], [float("inf"), 0, 0]])
def test_bad_initial_momentum_rejected(h0):
    with pytest.raises(ParameterError):
        WheelParams(h0=h0)
    with pytest.raises(ParameterError):
        with_h0(hr0610(), h0)


def test_with_h0_copy():
    p = with_h0(hr12(25.0), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(p.h0, [1.0, 2.0, 3.0])
    assert p.h_max == 25.0 and p.tau_max == 0.2


def test_preset_overrides_validated():
    with pytest.raises(ParameterError):
        hr0610(tau_max=-5.0)
    with pytest.raises(ParameterError):
        preset("HR12", viscous=-1.0)


# --------------------------------------------------------------------------- thrusters


def test_thrusters_clip_per_axis():
    th = ThrusterActuator(2.8)
    tau, h_w, sat = th.outputs([3.0, -10.0, 1.0])
    np.testing.assert_array_equal(tau, [2.8, -2.8, 1.0])
    np.testing.assert_array_equal(h_w, np.zeros(3))
    assert sat is True
    tau, h_w, sat = th.outputs([2.8, -2.8, 0.0])
    np.testing.assert_array_equal(tau, [2.8, -2.8, 0.0])
    assert sat is False
    assert th.n_state == 0


@SETTINGS
@given(st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3), st.floats(1e-3, 100.0))
def test_thrusters_clip_property(cmd, tmax):
    tau, h_w, sat = ThrusterActuator(tmax).outputs(cmd)
    np.testing.assert_array_equal(tau, [min(tmax, max(-tmax, c)) for c in cmd])
    np.testing.assert_array_equal(h_w, np.zeros(3))
    assert sat == any(abs(c) > tmax for c in cmd)


@SETTINGS
@given(st.lists(st.floats(-1e9, 1e9), min_size=3, max_size=3))
def test_thrusters_unlimited(cmd):
    for th in (ThrusterActuator(0.0), ThrusterActuator()):
        tau, h_w, sat = th.outputs(cmd)
        np.testing.assert_array_equal(tau, cmd)
        np.testing.assert_array_equal(h_w, np.zeros(3))
        assert sat is False


@pytest.mark.parametrize("v", [-1.0, -1e-12, float("nan"), float("inf")])
def test_thrusters_bad_limit_rejected(v):
    with pytest.raises(ParameterError):
        ThrusterActuator(v)
