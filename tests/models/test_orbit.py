"""Kepler's equation and the target orbit against textbook data and closed forms."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models.errors import ParameterError
from models.orbit import KeplerOrbit, eccentric_from_true, paper_orbit_rate, solve_kepler, true_from_eccentric

MU_KM = 398600.0e9  # Curtis's mu [m^3/s^2]


@settings(max_examples=400, deadline=None)
@given(M=st.floats(-50.0, 50.0), e=st.floats(0.0, 0.99))
def test_kepler_identity_to_roundoff(M, e):
    E = solve_kepler(M, e)
    assert abs(E - e * math.sin(E) - M) <= 4e-15 * max(1.0, abs(M))


def test_kepler_grid_including_hard_corner():
    # near-parabolic and near-perigee is the hard corner for Newton's method
    for e in np.linspace(0.0, 0.99, 34):
        for M in np.concatenate((np.linspace(-3.2, 3.2, 129), [1e-12, -1e-12, 1e-6, math.pi])):
            E = solve_kepler(M, e)
            assert abs(E - e * math.sin(E) - M) < 1e-14


def test_vallado_example_2_1():
    # Vallado, Fundamentals of Astrodynamics, Example 2-1: M = 235.4 deg, e = 0.4 -> E = 220.512074767522 deg
    E = solve_kepler(math.radians(235.4), 0.4)
    assert math.degrees(E) % 360 == pytest.approx(220.512074767522, abs=1e-9)


def test_curtis_example_3_1():
    # Curtis, Orbital Mechanics for Engineering Students, Example 3.1: rp = 9600 km, ra = 21000 km,
    # time from perigee to theta = 120 deg is 4077 s; e = 0.37255, period 18834 s.
    orb = KeplerOrbit(a=0.5 * (9600e3 + 21000e3), e=(21000 - 9600) / (21000 + 9600), theta0=0.0, mu=MU_KM)
    assert orb.e == pytest.approx(0.37255, abs=1e-5)
    assert orb.period == pytest.approx(18834, abs=1)
    E = eccentric_from_true(math.radians(120), orb.e)
    t = (E - orb.e * math.sin(E)) / orb.n
    assert t == pytest.approx(4077, abs=1)
    assert math.degrees(orb.state(t).theta) == pytest.approx(120.0, abs=1e-9)


@given(theta=st.floats(-20.0, 20.0), e=st.floats(0.0, 0.99))
def test_true_eccentric_roundtrip(theta, e):
    assert true_from_eccentric(eccentric_from_true(theta, e), e) == pytest.approx(theta, abs=1e-9)


def paper_orbit():
    return KeplerOrbit.from_altitudes(500e3, 10000e3)


def test_orbit_from_altitudes():
    o = paper_orbit()
    rp, ra = 6378137.0 + 500e3, 6378137.0 + 10000e3
    assert o.a == pytest.approx((rp + ra) / 2)
    assert o.e == pytest.approx((ra - rp) / (ra + rp))
    assert o.state(0.0).r == pytest.approx(ra, rel=1e-14)  # theta0 = pi: apogee
    assert o.state(o.period / 2).r == pytest.approx(rp, rel=1e-12)


def test_exact_rate_and_derivative_against_finite_differences():
    o = paper_orbit()
    for t in np.linspace(0.0, o.period, 17):
        h = 1e-2
        th = [o.state(t + k * h).theta for k in (-2, -1, 1, 2)]
        dth = (th[0] - 8 * th[1] + 8 * th[2] - th[3]) / (12 * h)
        s = o.state(t)
        assert s.omega == pytest.approx(dth, rel=1e-8)
        hh = 1.0
        w = [o.state(t + k * hh).omega for k in (-2, -1, 1, 2)]
        dw = (w[0] - 8 * w[1] + 8 * w[2] - w[3]) / (12 * hh)
        assert s.omegadot == pytest.approx(dw, rel=1e-6, abs=1e-15)


def test_paper_eq8_is_wrong_on_the_ellipse():
    # at perigee the exact rate is h / rp^2 = sqrt(mu (1 + e) / rp^3): eq. (8) is off by sqrt(1 + e)
    o = paper_orbit()
    s = o.state(o.period / 2)
    assert s.omega / paper_orbit_rate(s.r) == pytest.approx(math.sqrt(1 + o.e), rel=1e-12)
    # and it is exact on a circle
    c = KeplerOrbit.from_altitudes(500e3, 500e3)
    s = c.state(1234.0)
    assert s.omega == pytest.approx(paper_orbit_rate(s.r), rel=1e-14)


def test_eci_state_invariants():
    o = KeplerOrbit.from_altitudes(500e3, 10000e3, raan=0.3, inclination=0.9, arg_perigee=1.1)
    for t in np.linspace(0, 2 * o.period, 23):
        r, v = o.eci(t)
        s = o.state(t)
        assert np.linalg.norm(r) == pytest.approx(s.r, rel=1e-13)
        assert 0.5 * v @ v - o.mu / np.linalg.norm(r) == pytest.approx(-o.mu / (2 * o.a), rel=1e-12)
        assert np.linalg.norm(np.cross(r, v)) == pytest.approx(o.h, rel=1e-12)
        assert (r @ v) / s.r == pytest.approx(s.rdot, rel=1e-9, abs=1e-9)
        dt = 1e-3
        vn = (o.eci(t + dt)[0] - o.eci(t - dt)[0]) / (2 * dt)
        assert np.allclose(vn, v, rtol=0, atol=1e-4)


@pytest.mark.parametrize("kw, name", [
    (dict(perigee_altitude=500e3, apogee_altitude=400e3), "apogee_altitude"),
    (dict(perigee_altitude=-7000e3, apogee_altitude=400e3), "perigee_altitude"),
    (dict(perigee_altitude=500e3, apogee_altitude=2e10), "apogee_altitude"),
    (dict(perigee_altitude=float("nan"), apogee_altitude=400e3), "perigee_altitude"),
])
def test_bad_orbits_rejected_with_the_parameter_named(kw, name):
    with pytest.raises(ParameterError) as ei:
        KeplerOrbit.from_altitudes(**kw)
    assert ei.value.name == name
    assert name in str(ei.value)


def test_kepler_rejects_bad_eccentricity():
    with pytest.raises(ParameterError):
        solve_kepler(1.0, 0.995)
    with pytest.raises(ParameterError):
        solve_kepler(float("nan"), 0.1)
