"""The scalar-arithmetic hot paths (issue 18) against the numpy formulas they replaced.

Each reference below is the array form that the hot path replaced, written out with numpy. The
integrator and the error norm must agree bit for bit (the same IEEE operations in the same order);
the 3 x 3 products agree to round-off (BLAS orders and fuses them differently).
"""

import math

import numpy as np
import pytest

from models import attitude, sdc
from models.frames import lvlh_basis, lvlh_rate, relative_to_eci, relative_to_eci_list
from models.integrate import DormandPrince, _sum
from models.orbit import KeplerOrbit
from models.plant import PlantParams, RelativeMotionPlant
from models.quaternion import dcm, skew, xi
from models.translation import cw_rhs, cw_rhs_list, nonlinear_rhs, nonlinear_rhs_list
from models.wheels import ReactionWheelAssembly, hr0610, WheelParams

RNG = np.random.default_rng(20261216)


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1e-300))


def ref_attitude_rhs(state, I_C, I_T, tau, h_w, tau_T):
    """The array form of eqs. (15), (18), (25b), (26)."""
    q, w, wT = state[0:4], state[4:7], state[7:10]
    D = dcm(q)
    wC = D.T @ (w + wT)
    wCdot = np.linalg.inv(I_C) @ (tau - np.cross(wC, I_C @ wC + h_w))
    wTdot = np.linalg.inv(I_T) @ (tau_T - np.cross(wT, I_T @ wT))
    return np.concatenate((0.5 * (xi(q) @ (D.T @ w)), D @ wCdot - np.cross(wT, w) - wTdot, wTdot))


def _inertia():
    I = np.diag(RNG.uniform(100.0, 900.0, 3))
    I[0, 1] = I[1, 0] = RNG.uniform(-20.0, 20.0)
    return I


@pytest.mark.parametrize("rotating", [False, True])
def test_attitude_rhs_list_is_the_array_form(rotating):
    for _ in range(300):
        q = RNG.standard_normal(4)
        q /= np.linalg.norm(q)
        state = np.concatenate((q, 0.1 * RNG.standard_normal(3), (0.01 * RNG.standard_normal(3) if rotating
                                                                  else np.zeros(3))))
        I_C, I_T = _inertia(), _inertia()
        tau, h_w = RNG.standard_normal(3), RNG.standard_normal(3)
        tau_T = RNG.standard_normal(3) if rotating else np.zeros(3)
        ref = ref_attitude_rhs(state, I_C, I_T, tau, h_w, tau_T)
        got = attitude.rhs(state, I_C, np.linalg.inv(I_C), I_T, np.linalg.inv(I_T), tau, np.zeros(3), h_w, tau_T)
        assert _rel(ref, got) < 1e-14
        flat = [attitude.flat3x3(M) for M in (I_C, np.linalg.inv(I_C), I_T, np.linalg.inv(I_T))]
        lst = attitude.rhs_list(state.tolist(), *flat, tau.tolist(), h_w.tolist(), tau_T.tolist())
        assert isinstance(lst, list) and np.array_equal(np.array(lst), got)


def test_translation_rhs_lists_are_the_array_forms():
    o = KeplerOrbit.from_altitudes(500e3, 10000e3)
    for _ in range(200):
        x = np.concatenate((RNG.uniform(-1e4, 1e4, 3), RNG.uniform(-10, 10, 3)))
        s = o.state(RNG.uniform(0, 3e4))
        a = RNG.standard_normal(3) * 1e-3
        assert nonlinear_rhs_list(x.tolist(), s.r, s.omega, s.omegadot, o.mu, a.tolist()) == \
            nonlinear_rhs(x, s.r, s.omega, s.omegadot, o.mu, a).tolist()
        n = o.n
        ref = np.array([x[3], x[4], x[5], 3 * n * n * x[0] + 2 * n * x[4] + a[0], -2 * n * x[3] + a[1],
                        -n * n * x[2] + a[2]])
        assert np.array_equal(cw_rhs(x, n, a), ref) and cw_rhs_list(x.tolist(), n, a.tolist()) == ref.tolist()


@pytest.mark.parametrize("n", list(range(1, 21)) + [64, 129, 300])
def test_error_norm_sum_is_numpys_to_the_bit(n):
    for _ in range(200):
        a = (RNG.standard_normal(n) * 10.0 ** RNG.integers(-8, 8, n)) ** 2
        assert _sum(a.tolist()) == np.add.reduce(a)


def _old_integrate(f, t0, y0, t1, rtol, atol, h):
    """The former array form of the Dormand-Prince loop (without the budget and the checks): the reference."""
    from models.integrate import _A, _B, _C, _E

    y = np.array(y0, dtype=float)
    t = t0
    h = min(h, t1 - t0)
    k1 = f(t, y)
    while True:
        remaining = t1 - t
        last = h >= remaining * (1.0 - 1e-12)
        if last:
            h = remaining
        k = [k1]
        for s in range(1, 6):
            a = _A[s]
            dy = a[0] * k[0]
            for j in range(1, s):
                if a[j] != 0.0:
                    dy = dy + a[j] * k[j]
            k.append(f(t + _C[s] * h, y + h * dy))
        b = _B
        y_new = y + h * (b[0] * k[0] + b[2] * k[2] + b[3] * k[3] + b[4] * k[4] + b[5] * k[5])
        k7 = f(t + h, y_new)
        E = _E
        err = h * (E[0] * k[0] + E[2] * k[2] + E[3] * k[3] + E[4] * k[4] + E[5] * k[5] + E[6] * k7)
        sc = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
        en = math.sqrt(float(np.mean((err / sc) ** 2)))
        if en <= 1.0:
            t = t1 if last else t + h
            y, k1 = y_new, k7
            fac = 0.9 * en ** -0.2 if en > 0 else 5.0
            h_next = h * min(5.0, max(0.2, fac))
            if last:
                return y
            h = h_next
        else:
            h *= max(0.2, 0.9 * en ** -0.2)


@pytest.mark.parametrize("lists", [False, True])
def test_integrator_is_the_former_array_form_bit_for_bit(lists):
    p = RelativeMotionPlant(PlantParams(w0=(0.02, -0.03, 0.05)))
    tau = np.array([0.05, 0.0, -0.02])
    fa = p.attitude_rhs_list(tau.tolist(), [0.0, 0.0, 0.0])
    ref = _old_integrate(lambda t, x: p.attitude_rhs(t, x, tau), 0.0, p.x_att, 25.0, 1e-11, 1e-13, 1e-2)
    dp = DormandPrince(rtol=1e-11, atol=1e-13, first_step=1e-2, lists=lists)
    got = dp.integrate(fa if lists else (lambda t, x: p.attitude_rhs(t, x, tau)), 0.0, p.x_att, 25.0)
    assert isinstance(got, np.ndarray) and got.shape == (10,)
    assert np.array_equal(got, ref)
    # per-component atol, 2-D state in numpy mode
    dp2 = DormandPrince(rtol=1e-9, atol=[1e-9, 1e-12], first_step=0.1)
    y = dp2.integrate(lambda t, y: np.array([[y[0, 1], -y[0, 0]]]), 0.0, np.array([[1.0, 0.0]]), 1.0)
    assert y.shape == (1, 2) and abs(y[0, 0] - math.cos(1.0)) < 1e-8


def test_attitude_sdc_build_is_the_array_form():
    for k in range(300):
        x = np.concatenate((RNG.uniform(-0.5, 0.5, 3), 0.1 * RNG.standard_normal(3)))
        I_C = _inertia()
        Ii = np.linalg.inv(I_C)
        h_w = RNG.standard_normal(3) if k % 2 else None
        q = sdc.attitude_quaternion(x)
        D = dcm(q)
        wC = D.T @ x[3:6]
        M = -skew(wC) @ I_C + (skew(h_w) if h_w is not None else 0.0)
        A_ref = np.zeros((6, 6))
        A_ref[0:3, 0:3] = -0.5 * skew(wC)
        A_ref[0:3, 3:6] = 0.5 * q[3] * D.T
        A_ref[3:6, 3:6] = D @ Ii @ M @ D.T
        B_ref = np.zeros((6, 3))
        B_ref[3:6] = D @ Ii
        A, B = sdc.attitude_AB(x, I_C, Ii, h_w)
        assert A.shape == (6, 6) and B.shape == (6, 3)
        assert _rel(A_ref, A) < 1e-14 and _rel(B_ref, B) < 1e-14
        assert _rel(sdc.attitude_f(x, I_C, Ii, h_w), A @ x) < 1e-12  # still an exact factorisation


def test_relative_to_eci_list_is_the_array_form():
    o = KeplerOrbit.from_altitudes(500e3, 10000e3, inclination=0.7, raan=0.3, arg_perigee=1.1)
    for _ in range(100):
        rT, vT = o.eci(RNG.uniform(0, 3e4))
        rho, rhod = RNG.uniform(-1e4, 1e4, 3), RNG.uniform(-10, 10, 3)
        C, w = lvlh_basis(rT, vT), lvlh_rate(rT, vT)
        r_ref, v_ref = rT + C.T @ rho, vT + C.T @ (rhod + np.cross(w, rho))
        r, v = relative_to_eci(rT, vT, rho, rhod)
        assert _rel(r_ref, r) < 1e-15 and _rel(v_ref, v) < 1e-14
        rl, vl = relative_to_eci_list(rT.tolist(), vT.tolist(), rho.tolist(), rhod.tolist())
        assert rl == r.tolist() and vl == v.tolist()


def test_orbit_memory_gives_the_fresh_values_and_leaves_the_orbit_equal():
    o = KeplerOrbit.from_altitudes(500e3, 10000e3)
    fresh = KeplerOrbit.from_altitudes(500e3, 10000e3)
    for t in (0.0, 12.5, 12.5, 3e4, 0.0):
        assert o.anomalies(t) == fresh._anomalies(t)
        s = o.state(t)
        assert (s.r, s.omega, s.omegadot) == o.rates(t)
    assert o == fresh and hash(o) == hash(fresh)
    assert (o.n, o.h, o.p, o.M0) == (math.sqrt(o.mu / o.a ** 3), math.sqrt(o.mu * o.p),
                                     o.a * (1 - o.e * o.e), fresh.M0)


def _ref_wheels(G, tau_max, h_max, x, tau_cmd, dt):
    """The array forms of the ideal wheels' request, rates, outputs and closed-form step."""
    u = -(np.linalg.pinv(G) @ tau_cmd)
    sat = bool(np.any(np.abs(u) > tau_max))
    u = np.clip(u, -tau_max, tau_max)
    h = x.copy()
    hdot = u.copy()
    lim = (np.abs(h) >= h_max) & (np.sign(hdot) == np.sign(h))
    hdot[lim] = 0.0
    end = h + u * dt
    adv = np.where(u > 0, np.minimum(end, np.maximum(h, h_max)), np.maximum(end, np.minimum(h, -h_max)))
    return -(G @ hdot), G @ h, sat or bool(np.any(lim)), adv


@pytest.mark.parametrize("pyramid", [False, True])
def test_ideal_wheel_paths_are_the_array_forms(pyramid):
    if pyramid:
        b = math.radians(54.74)
        G = np.array([[math.cos(b), 0, -math.cos(b), 0], [0, math.cos(b), 0, -math.cos(b)],
                      [math.sin(b)] * 4])
        p = WheelParams(spin_axes=G, tau_max=0.2, h_max=12.0)
    else:
        p = hr0610()
    rw = ReactionWheelAssembly(p)
    for _ in range(300):
        x = RNG.uniform(-14.0, 14.0, rw.n)
        x[RNG.integers(0, rw.n)] = p.h_max * RNG.choice([-1.0, 1.0])  # exactly at a limit
        cmd = RNG.standard_normal(3) * RNG.choice([0.01, 1.0, 10.0])
        tau_r, hw_r, sat_r, adv_r = _ref_wheels(rw.G, p.tau_max, p.h_max, x, cmd, 0.04)
        tau, hw, sat = rw.outputs(x, cmd)
        tol = 1e-15 if pyramid else 0.0  # identity axes: exact
        assert _rel(tau_r, tau) <= tol * 10 and _rel(hw_r, hw) <= tol * 10 and sat == sat_r
        assert _rel(adv_r, rw.advance(x, cmd, 0.04)) <= tol * 10
        tl, hl, sl = rw.outputs_list(x.tolist(), cmd.tolist())
        assert (tl, hl, sl) == (tau.tolist(), hw.tolist(), sat)


def test_non_rotating_target_integrated_on_7_components_is_the_10_component_run_bit_for_bit():
    p = RelativeMotionPlant(PlantParams(w0=(0.02, -0.03, 0.05)))
    tau = [0.05, 0.0, -0.02]
    f = p.attitude_rhs_list(tau, [0.1, 0.2, 0.3])
    x10 = p.x_att.tolist()
    assert f(0.0, x10[0:7]) == f(0.0, x10)[0:7] and f(0.0, x10)[7:10] == [0.0, 0.0, 0.0]
    full = DormandPrince(rtol=1e-11, atol=1e-13, first_step=1e-2, lists=True)
    short = DormandPrince(rtol=1e-11, atol=1e-13, first_step=1e-2, lists=True, pad=3)
    y10, y7 = np.array(x10), np.array(x10[0:7])
    for k in range(20):
        y10 = full.integrate(f, 10.0 * k, y10, 10.0 * k + 10.0)
        y7 = short.integrate(f, 10.0 * k, y7, 10.0 * k + 10.0)
        assert np.array_equal(y10[0:7], y7) and y10[7:10].tolist() == [0.0, 0.0, 0.0]
        assert full.h == short.h and full.n_eval == short.n_eval
    with pytest.raises(ValueError, match="non-rotating"):
        attitude.rhs_list(x10[0:7], *p._inertia, [0.0] * 3, [0.0] * 3, [1.0, 0.0, 0.0])
