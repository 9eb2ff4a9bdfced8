"""SDC factorisations: exact for every state (ours), and how far the paper's are from the dynamics."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from models import attitude, paper
from models.constants import MU_EARTH
from models.plant import PlantParams
from models.sdc import (attitude_AB, attitude_f, paper_attitude_AB, paper_position_A, position_A, position_f,
                        sdc_residual)

finite = dict(allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(x=st.lists(st.floats(-5e6, 5e6, **finite), min_size=3, max_size=3),
       v=st.lists(st.floats(-2e3, 2e3, **finite), min_size=3, max_size=3),
       r_T=st.floats(6.6e6, 4.2e7), omega=st.floats(1e-5, 2e-3), omegadot=st.floats(-1e-6, 1e-6))
def test_position_sdc_is_exact(x, v, r_T, omega, omegadot):
    s = np.array(x + v)
    if np.linalg.norm(np.array([r_T, 0, 0]) + s[0:3]) < 1e5:
        return  # the chaser at the Earth's centre
    A = position_A(s, r_T, omega, omegadot, MU_EARTH)
    f = position_f(s, r_T, omega, omegadot, MU_EARTH)
    scale = np.abs(A) @ np.abs(s)
    assert np.all(np.abs(A @ s - f) <= 1e-12 * scale + 1e-300)  # (subnormal inputs)


def test_position_sdc_at_origin_is_the_jacobian():
    st0 = PlantParams().orbit.state(1000.0)
    args = (st0.r, st0.omega, st0.omegadot, MU_EARTH)
    J = np.zeros((6, 6))
    for i in range(6):
        d = np.zeros(6)
        d[i] = 1e-2
        J[:, i] = (position_f(d, *args) - position_f(-d, *args)) / 2e-2
    assert np.allclose(position_A(np.zeros(6), *args), J, rtol=1e-6, atol=1e-16)


def random_inertia(data):
    a = np.array(data.draw(st.lists(st.floats(-1, 1, **finite), min_size=9, max_size=9))).reshape(3, 3)
    return 300 * np.eye(3) + 100 * (a @ a.T)


@settings(max_examples=300, deadline=None)
@given(data=st.data(),
       qv=st.lists(st.floats(-0.7, 0.7, **finite), min_size=3, max_size=3),
       w=st.lists(st.floats(-0.5, 0.5, **finite), min_size=3, max_size=3),
       h=st.lists(st.floats(-20, 20, **finite), min_size=3, max_size=3),
       wheels=st.booleans())
def test_attitude_sdc_is_exact(data, qv, w, h, wheels):
    if np.dot(qv, qv) > 0.99:
        return
    I = random_inertia(data)
    Ii = np.linalg.inv(I)
    x = np.array(qv + w)
    hw = np.array(h) if wheels else None
    A, B = attitude_AB(x, I, Ii, hw)
    f = attitude_f(x, I, Ii, hw)
    assert np.linalg.norm(A @ x - f) <= 1e-13 * np.linalg.norm(A) * np.linalg.norm(x) + 1e-18
    # independent check of the drift and of B against the full 10-state relative dynamics
    q = np.array(qv + [np.sqrt(1 - np.dot(qv, qv))])
    s10 = attitude.pack_state(q, w)
    u = np.array([0.3, -0.2, 0.1])
    hw3 = np.zeros(3) if hw is None else hw
    full = attitude.rhs(s10, I, Ii, I, Ii, u, h_w=hw3)
    mine = f + B @ u
    assert np.allclose(mine[0:3], full[0:3], rtol=1e-12, atol=1e-15)
    assert np.allclose(mine[3:6], full[4:7], rtol=1e-12, atol=1e-15)


def _acc_residual(A, x, f):
    """|A x - f| / |f| over the acceleration rows (the first three rows are xdot = v in every form)."""
    return float(np.linalg.norm(A[3:] @ x - f[3:]) / np.linalg.norm(f[3:]))


def test_paper_forms_are_not_exact_factorisations():
    """Residual of the paper's eqs. (44) and (57)-(58) against the dynamics, reported (errata)."""
    o = PlantParams().orbit.state(0.0)
    x = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    args = (o.r, o.omega, o.omegadot, MU_EARTH)
    res_ours = _acc_residual(position_A(x, *args), x, position_f(x, *args))
    res_44 = _acc_residual(paper_position_A(x, *args), x, position_f(x, *args))
    # attitude: Table 2 rates, a 10-degree attitude error, non-isotropic inertia, wheel momentum
    I = np.diag([520.0, 600.0, 450.0])
    Ii = np.linalg.inv(I)
    xa = np.array([0.05, -0.04, 0.06] + list(paper.TABLE2_W0))
    h = np.array([1.0, -2.0, 0.5])
    f = attitude_f(xa, I, Ii, h)
    A, _ = attitude_AB(xa, I, Ii, h)
    Ap, _ = paper_attitude_AB(xa, I, Ii, I, Ii, h, wheels=True)
    res_att_ours = sdc_residual(A, xa, f)
    res_att_paper = sdc_residual(Ap, xa, f)
    print(f"\nSDC acceleration residual at Table 1: ours {res_ours:.2e}, paper eq. (44) {res_44:.3f}")
    print(f"SDC residual, attitude: ours {res_att_ours:.2e}, paper eqs. (57)-(58) {res_att_paper:.3f}")
    assert res_ours < 1e-14 and res_att_ours < 1e-14
    assert res_44 > 0.05
    assert res_att_paper > 0.05
