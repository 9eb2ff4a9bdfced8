"""Relative translation against inertial two-body truth, frames, and the CW closed form."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from models import paper
from models.constants import MU_EARTH
from models.frames import eci_to_relative, lvlh_basis, relative_to_eci
from models.orbit import KeplerOrbit
from models.plant import PlantParams, RelativeMotionPlant
from models.translation import cw_drift_free_ydot, cw_rhs, cw_solution, nonlinear_rhs

TIGHT = dict(method="DOP853", rtol=1e-13, atol=1e-7)


def two_body(t, y, accel_eci=None):
    r = y[0:3]
    a = -MU_EARTH * r / np.linalg.norm(r) ** 3
    if accel_eci is not None:
        a = a + accel_eci(t)
    return np.concatenate((y[3:6], a))


def inertial_truth(orbit, rho0, rhodot0, times, accel_lvlh=None):
    """Propagate target and chaser inertially; return the chaser's LVLH state at ``times``."""
    rT0, vT0 = orbit.eci(0.0)
    rC0, vC0 = relative_to_eci(rT0, vT0, rho0, rhodot0)
    yT = solve_ivp(two_body, (0, times[-1]), np.concatenate((rT0, vT0)), t_eval=times, **TIGHT).y.T
    acc = None
    if accel_lvlh is not None:
        def acc(t):
            rT, vT = orbit.eci(t)  # the target is on its Kepler orbit: the LVLH basis at t
            return lvlh_basis(rT, vT).T @ accel_lvlh
    yC = solve_ivp(two_body, (0, times[-1]), np.concatenate((rC0, vC0)), t_eval=times,
                   args=(acc,), **TIGHT).y.T
    out = []
    for a, b in zip(yT, yC):
        rho, rhodot = eci_to_relative(a[0:3], a[3:6], b[0:3], b[3:6])
        out.append(np.concatenate((rho, rhodot)))
    return np.array(out)


def relative_model(orbit, x0, times, accel=(0.0, 0.0, 0.0)):
    def f(t, x):
        s = orbit.state(t)
        return nonlinear_rhs(x, s.r, s.omega, s.omegadot, orbit.mu, accel)
    return solve_ivp(f, (0, times[-1]), x0, t_eval=times, **TIGHT).y.T


def table1():
    return np.array(paper.TABLE1_R0), np.array(paper.TABLE1_V0)


def test_nonlinear_model_matches_inertial_truth_over_one_orbit():
    orbit = PlantParams().orbit
    rho0, v0 = table1()
    times = np.linspace(0.0, orbit.period, 41)
    truth = inertial_truth(orbit, rho0, v0, times)
    model = relative_model(orbit, np.concatenate((rho0, v0)), times)
    err = np.linalg.norm(model[:, 0:3] - truth[:, 0:3], axis=1).max()
    verr = np.linalg.norm(model[:, 3:6] - truth[:, 3:6], axis=1).max()
    print(f"relative model vs two-body truth over one orbit: {err * 100:.3f} cm, {verr * 1e3:.4f} mm/s")
    assert err < 0.05       # centimetre level on a 3500 km separation
    assert verr < 1e-4


def test_plant_integrator_matches_inertial_truth_with_long_steps():
    """The plant's own integrator, driven with 600 s communication steps, stays centimetre-accurate."""
    p = PlantParams()
    orbit = p.orbit
    rho0, v0 = table1()
    H = 600.0
    n = int(round(orbit.period // H))
    times = np.arange(n + 1) * H
    truth = inertial_truth(orbit, rho0, v0, times)
    plant = RelativeMotionPlant(p)
    errs = []
    for k in range(n + 1):
        errs.append(np.linalg.norm(plant.x_trans[0:3] - truth[k, 0:3]))
        if k < n:
            plant.do_step(k * H, H, attitude_=False)
    print(f"plant (H = 600 s) vs two-body truth: max {max(errs) * 100:.3f} cm")
    assert max(errs) < 0.05


def test_control_force_enters_in_lvlh_axes():
    """A constant LVLH thrust: the relative model agrees with thrust applied to the inertial truth."""
    p = PlantParams()
    orbit = p.orbit
    rho0, v0 = table1()
    accel = np.array([0.3, -0.2, 0.1]) / p.chaser_mass * 1000  # 0.3 m/s^2-ish
    times = np.linspace(0.0, 3000.0, 7)
    truth = inertial_truth(orbit, rho0, v0, times, accel_lvlh=accel)
    plant = RelativeMotionPlant(p)
    F = accel * p.chaser_mass
    for k in range(len(times) - 1):
        plant.do_step(times[k], times[k + 1] - times[k], F=F, attitude_=False)
    err = np.linalg.norm(plant.x_trans[0:3] - truth[-1, 0:3])
    drift = np.linalg.norm(truth[-1, 0:3] - inertial_truth(orbit, rho0, v0, times)[-1, 0:3])
    assert drift > 1e5           # the thrust matters (hundreds of km)
    assert err < 0.05


@settings(max_examples=50, deadline=None)
@given(rho=st.lists(st.floats(-1e7, 1e7), min_size=3, max_size=3),
       rhodot=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3),
       t=st.floats(0, 1e5))
def test_frames_roundtrip(rho, rhodot, t):
    orbit = KeplerOrbit.from_altitudes(500e3, 10000e3, raan=0.4, inclination=1.0, arg_perigee=2.0)
    rT, vT = orbit.eci(t)
    rC, vC = relative_to_eci(rT, vT, rho, rhodot)
    r2, v2 = eci_to_relative(rT, vT, rC, vC)
    assert np.allclose(r2, rho, rtol=0, atol=1e-6)
    assert np.allclose(v2, rhodot, rtol=0, atol=1e-9)


def test_corrected_eq67_components():
    """v_C = (rdot + xdot - w y) O_r + (w (r + x) + ydot) O_theta + zdot O_h (the corrected eq. 67)."""
    orbit = KeplerOrbit.from_altitudes(500e3, 10000e3)
    t = 777.0
    s = orbit.state(t)
    rT, vT = orbit.eci(t)
    x, y, z, xd, yd, zd = 1.0e5, -2.0e5, 3.0e5, 10.0, -20.0, 5.0
    _, vC = relative_to_eci(rT, vT, [x, y, z], [xd, yd, zd])
    C = lvlh_basis(rT, vT)
    expected = (s.rdot + xd - s.omega * y) * C[0] + (s.omega * (s.r + x) + yd) * C[1] + zd * C[2]
    assert np.allclose(vC, expected, rtol=1e-13, atol=1e-9)


def test_cw_numerical_matches_closed_form():
    n = 1.1e-3
    x0 = np.array([100.0, -50.0, 20.0, 0.1, -0.05, 0.02])
    times = np.linspace(0, 3 * 2 * math.pi / n, 25)
    sol = solve_ivp(lambda t, x: cw_rhs(x, n), (0, times[-1]), x0, t_eval=times, **TIGHT).y.T
    closed = np.array([cw_solution(x0, n, t) for t in times])
    assert np.abs(sol - closed).max() < 1e-6


def test_cw_drift_free_orbit_is_periodic():
    n = 1.1e-3
    x0 = np.array([100.0, 0.0, 10.0, 0.05, cw_drift_free_ydot(100.0, n), 0.0])
    assert np.allclose(cw_solution(x0, n, 2 * math.pi / n), x0, atol=1e-9)
    x_drift = x0.copy()
    x_drift[4] += 0.01
    assert abs(cw_solution(x_drift, n, 2 * math.pi / n)[1] - x0[1]) > 10.0


def test_nonlinear_tends_to_cw_for_small_separation_on_a_circle():
    circ = KeplerOrbit.from_altitudes(500e3, 500e3, theta0=0.0)
    n = circ.n
    times = np.linspace(0, circ.period, 21)
    rel_errs = []
    for scale in (10.0, 1e3, 1e5):
        x0 = scale * np.array([1.0, -0.5, 0.3, 0.0, 0.0, 0.0]) + np.array([0, 0, 0, 1e-3, -2e-3, 1e-3]) * scale
        nl = relative_model(circ, x0, times)
        cw = np.array([cw_solution(x0, n, t) for t in times])
        rel_errs.append(np.linalg.norm(nl[:, 0:3] - cw[:, 0:3], axis=1).max() / scale)
    print("nonlinear vs CW relative error for 10 m, 1 km, 100 km:", rel_errs)
    assert rel_errs[0] < 1e-4
    # the discrepancy grows in proportion to the separation (quadratic terms)
    assert rel_errs[1] == pytest.approx(100 * rel_errs[0], rel=0.2)
    assert rel_errs[2] > 1e-2


def test_cw_and_nonlinear_diverge_for_table1():
    p = PlantParams()
    rho0, v0 = table1()
    a = RelativeMotionPlant(p)
    b = RelativeMotionPlant(p.replace(translation_model=1))
    for k in range(10):
        a.do_step(k * 600.0, 600.0, attitude_=False)
        b.do_step(k * 600.0, 600.0, attitude_=False)
    assert np.linalg.norm(a.x_trans[0:3] - b.x_trans[0:3]) > 1e5
