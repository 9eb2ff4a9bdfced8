"""The Riccati solvers against scipy's solve_continuous_are, and the SDRE controllers."""

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from models import paper
from models.constants import MU_EARTH
from models.errors import ParameterError, RiccatiError
from models.plant import PlantParams
from models.riccati import lyapunov_symmetric, riccati_residual, solve_care, solve_eigen, solve_schur
from models.sdc import attitude_AB, position_A, position_B
from models.sdre import SDREAttitudeController, SDREPositionController, saturate


EPS = np.finfo(float).eps


def rel(P, Ps):
    return np.abs(P - Ps).max() / np.abs(Ps).max()


def paper_position_problem(t=0.0, scale=1.0):
    o = PlantParams().orbit.state(t)
    x = scale * np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    return position_A(x, o.r, o.omega, o.omegadot, MU_EARTH), position_B(1000.0), paper.Q_position(), paper.R_position()


def attitude_problem(I, x=None, h=None, Q=None):
    Ii = np.linalg.inv(I)
    x = np.array([0.02, -0.03, 0.01, 0.004, -0.008, 0.002]) if x is None else x
    A, B = attitude_AB(x, I, Ii, h)
    return A, B, (paper.Q_attitude() if Q is None else Q), paper.R_attitude()


PROBLEMS = {
    "position-table1": paper_position_problem(),
    "position-near-perigee": paper_position_problem(6000.0, 1e-3),
    "attitude-asymmetric-wheels": attitude_problem(np.diag([520.0, 610.0, 430.0]), h=np.array([1.0, -2.0, 0.5])),
    "attitude-isotropic-origin": attitude_problem(520.0 * np.eye(3), x=np.zeros(6)),
    "attitude-isotropic": attitude_problem(520.0 * np.eye(3)),
    "attitude-hr12-weights": attitude_problem(520.0 * np.eye(3), Q=paper.Q_attitude(hr12=True)),
}


@pytest.mark.parametrize("name", list(PROBLEMS))
@pytest.mark.parametrize("method", ["auto", "schur", "eigen", "sign"])
def test_solution_matches_scipy(name, method):
    A, B, Q, R = PROBLEMS[name]
    Ps = sla.solve_continuous_are(A, B, Q, R)
    P = solve_care(A, B, Q, R, method)
    assert rel(P, Ps) < 1e-9
    assert riccati_residual(P, A, B, Q, R) <= max(10 * riccati_residual(Ps, A, B, Q, R), 1e-14)
    assert np.all(np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ P)).real < 0)


def critically_damped_isotropic():
    """Isotropic inertia with weights that make every axis critically damped:
    three defective (Jordan) stable eigenvalue pairs, all equal."""
    J, r, qq = 520.0, 0.1, 1000.0
    qw = np.sqrt(qq * J * J * r)
    return attitude_problem(J * np.eye(3), x=np.zeros(6), Q=np.diag([qq] * 3 + [qw] * 3))


def test_literal_eigenvector_method_breaks_on_repeated_eigenvalues_and_auto_does_not():
    A, B, Q, R = critically_damped_isotropic()
    with pytest.raises(RiccatiError, match="linearly dependent"):
        solve_eigen(A, B, Q, R)
    Ps = sla.solve_continuous_are(A, B, Q, R)
    for method in ("auto", "schur", "sign"):
        P = solve_care(A, B, Q, R, method)
        assert rel(P, Ps) < 1e-9
        assert riccati_residual(P, A, B, Q, R) < 1e-14


@pytest.mark.parametrize("name", list(PROBLEMS) + ["critically-damped-isotropic"])
def test_auto_residual_is_no_worse_than_scipys_on_the_papers_problems(name):
    """The issue-7 goal, per problem: the default solver (eigenvectors, then one Newton step) is at least as exact."""
    A, B, Q, R = PROBLEMS[name] if name in PROBLEMS else critically_damped_isotropic()
    Ps = sla.solve_continuous_are(A, B, Q, R)
    P = solve_care(A, B, Q, R)
    ours, theirs = riccati_residual(P, A, B, Q, R), riccati_residual(Ps, A, B, Q, R)
    print(f"\nRiccati {name}: residual ours {ours:.2e}, scipy {theirs:.2e}; relative difference {rel(P, Ps):.1e}")
    # no worse than scipy's, or at the rounding floor of a relative residual (2 eps): a figure at 1e-16 may differ
    # by a few ulps between LAPACK builds, so "ours <= theirs" alone would compare rounding noise
    assert ours <= max(theirs, 2 * EPS)


def test_decoupled_axes_stay_exactly_decoupled():
    """Three identical, independent axes: the solution's cross-axis entries are exact zeros, as scipy's are."""
    A, B, Q, R = critically_damped_isotropic()
    P = solve_care(A, B, Q, R)
    axis = np.arange(6) % 3
    coupled = axis[:, None] == axis[None, :]
    assert np.all(P[~coupled] == 0.0)
    assert np.all(P[coupled] != 0.0)
    np.testing.assert_array_equal(sla.solve_continuous_are(A, B, Q, R)[~coupled], 0.0)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 9), stable=st.booleans())
def test_symmetric_lyapunov_solve_matches_bartels_stewart(seed, n, stable):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    if stable:
        M -= (np.linalg.eigvals(M).real.max() + 0.5) * np.eye(n)
    C = rng.normal(size=(n, n))  # not symmetric: the equation is solved with its symmetric part
    Cs = 0.5 * (C + C.T)
    Xs = sla.solve_continuous_lyapunov(M.T, Cs)
    # (nearly) singular operator, eigenvalues a and -a: no well-defined solution to compare
    assume(np.all(np.isfinite(Xs)) and np.linalg.cond(np.kron(np.eye(n), M.T) + np.kron(M.T, np.eye(n))) <= 1e8)
    X = lyapunov_symmetric(M, C)
    np.testing.assert_array_equal(X, X.T)
    assert rel(X, Xs) < 1e-9
    assert np.abs(M.T @ X + X @ M - Cs).max() <= 1e-10 * max(1.0, np.abs(Cs).max())


def test_symmetric_lyapunov_solve_for_large_n_uses_bartels_stewart():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(14, 14)) - 8 * np.eye(14)
    C = rng.normal(size=(14, 14))
    X = lyapunov_symmetric(M, C)
    np.testing.assert_allclose(M.T @ X + X @ M, 0.5 * (C + C.T), atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 8), m=st.integers(1, 4))
@example(seed=483582, n=7, m=1)  # residuals ~1e-11 for both solvers: agreement to 1.06e-9 only
def test_random_stabilisable_problems_match_scipy(seed, n, m):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(n, n))
    Q = C @ C.T + 1e-3 * np.eye(n)
    D = rng.normal(size=(m, m))
    R = D @ D.T + 0.1 * np.eye(m)
    Ps = sla.solve_continuous_are(A, B, Q, R)
    assume(np.linalg.cond(Ps) <= 1e10)  # hopelessly ill-conditioned: neither solver is meaningful
    P = solve_care(A, B, Q, R)
    res, res_scipy = riccati_residual(P, A, B, Q, R), riccati_residual(Ps, A, B, Q, R)
    assert res <= 10 * res_scipy + 1e-14
    # well-conditioned and solved to round-off by both: the two solutions agree closely (a problem that
    # neither solves below ~1e-11, such as seed 483582, n 7, m 1, agrees only to ~1e-9: its solutions are
    # that sensitive, and ours has the smaller residual)
    if np.linalg.cond(Ps) < 1e6 and max(res, res_scipy) <= 1e-13:
        assert rel(P, Ps) < 1e-9


def test_no_stabilising_solution_raises_a_specific_error():
    A = np.array([[1.0, 0.0], [0.0, 2.0]])
    B = np.array([[1.0], [0.0]])  # the second mode is unstable and uncontrollable
    for method in ("auto", "schur", "eigen", "sign"):
        with pytest.raises(RiccatiError, match="no stabilising solution.*not stabilisable"):
            solve_care(A, B, np.eye(2), np.eye(1), method)
    # an undamped, unobserved mode puts eigenvalues on the imaginary axis
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])
    for method in ("auto", "schur", "eigen", "sign"):
        with pytest.raises(RiccatiError, match="0 eigenvalues with negative real part .4 on the imaginary axis.*2 are needed"):
            solve_care(A, np.zeros((2, 1)), np.zeros((2, 2)), np.eye(1), method)


def test_unknown_method():
    A, B, Q, R = PROBLEMS["attitude-isotropic"]
    with pytest.raises(ValueError, match="unknown Riccati method"):
        solve_care(A, B, Q, R, "newton")


def test_sdre_gain_at_origin_equals_lqr_on_the_linearisation():
    o = PlantParams().orbit.state(2000.0)
    ctrl = SDREPositionController(1000.0, paper.Q_position(), paper.R_position())
    eps = 1e-3
    x = eps * np.array([1.0, -2.0, 0.5, 1e-3, 2e-3, -1e-3])
    u = ctrl.command(x, o.r, o.omega, o.omegadot, MU_EARTH).u
    # the Jacobian at the origin (finite differences of the drift) and scipy's LQR
    from models.sdc import position_f
    J = np.zeros((6, 6))
    for i in range(6):
        d = np.zeros(6)
        d[i] = 1.0
        J[:, i] = (position_f(d, o.r, o.omega, o.omegadot, MU_EARTH)
                   - position_f(-d, o.r, o.omega, o.omegadot, MU_EARTH)) / 2
    B = position_B(1000.0)
    P = sla.solve_continuous_are(J, B, paper.Q_position(), paper.R_position())
    K = np.linalg.solve(paper.R_position(), B.T @ P)
    assert np.allclose(u, -K @ x, rtol=1e-6, atol=0)


def test_attitude_controller_uses_the_short_way_round():
    ctrl = SDREAttitudeController(520 * np.eye(3), paper.Q_attitude(), paper.R_attitude())
    q = np.array([0.1, -0.2, 0.05, 0.0])
    q[3] = np.sqrt(1 - q @ q)
    u1 = ctrl.command(q, [0.01, 0.0, 0.0]).u
    u2 = ctrl.command(-q, [0.01, 0.0, 0.0]).u
    assert np.allclose(u1, u2, rtol=1e-12, atol=1e-15)


def test_saturation_rule_eq62():
    u, sat, over = saturate([0.1, -0.3, 2.5], 0.2)
    assert np.allclose(u, [0.1, -0.2, 0.2]) and sat and over
    u, sat, over = saturate([0.1, -0.3, 1.5], 0.2)
    assert sat and not over
    u, sat, over = saturate([10.0, -30.0, 2.5], 0.0)
    assert np.allclose(u, [10.0, -30.0, 2.5]) and not sat and not over


def test_over_10x_is_counted_not_hidden():
    ctrl = SDREAttitudeController(520 * np.eye(3), paper.Q_attitude(), paper.R_attitude(), tau_max=0.01)
    r = ctrl.command([0.0, 0.0, 0.0, 1.0], [0.0, 0.05, 0.0])
    assert r.over_10x and r.saturated and ctrl.n_over_10x == 1
    assert np.abs(r.u).max() == pytest.approx(0.01)
    assert np.abs(r.u_raw).max() > 0.1


def test_fallback_uses_the_last_valid_gain():
    ctrl = SDREPositionController(1000.0, paper.Q_position(), paper.R_position())
    o = PlantParams().orbit.state(0.0)
    x = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    r1 = ctrl.command(x, o.r, o.omega, o.omegadot, MU_EARTH)
    assert r1.riccati_ok
    ctrl.B = np.zeros((6, 3))  # no control authority: no stabilising solution
    r2 = ctrl.command(x, o.r, o.omega, o.omegadot, MU_EARTH)
    assert not r2.riccati_ok and ctrl.n_fallback == 1
    assert np.allclose(r2.u, r1.u)
    fresh = SDREPositionController(1000.0, paper.Q_position(), paper.R_position())
    fresh.B = np.zeros((6, 3))
    with pytest.raises(RiccatiError):
        fresh.command(x, o.r, o.omega, o.omegadot, MU_EARTH)


@pytest.mark.parametrize("kw, name", [
    (dict(Q=-np.eye(6)), "Q"),
    (dict(R=np.zeros((3, 3))), "R"),
    (dict(R=np.array([[1.0, 2.0, 0], [0, 1, 0], [0, 0, 1]])), "R"),
    (dict(mass=0.0), "mass"),
    (dict(mass=float("nan")), "mass"),
])
def test_bad_weights_rejected(kw, name):
    args = dict(mass=1000.0, Q=paper.Q_position(), R=paper.R_position())
    args.update(kw)
    with pytest.raises(ParameterError) as ei:
        SDREPositionController(**args)
    assert ei.value.name == name


def test_bad_inertia_rejected():
    with pytest.raises(ParameterError, match="I_C.*positive definite"):
        SDREAttitudeController(np.diag([1.0, -1.0, 1.0]), paper.Q_attitude(), paper.R_attitude())
    with pytest.raises(ParameterError, match="symmetric"):
        SDREAttitudeController(np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]), paper.Q_attitude(),
                               paper.R_attitude())
    with pytest.raises(ParameterError, match="I_C.*invertible in floating point"):
        SDREAttitudeController(np.diag([5e-324, 520.0, 520.0]), paper.Q_attitude(), paper.R_attitude())


@pytest.mark.parametrize("method", ["auto", "schur", "eigen", "sign"])
def test_non_finite_data_is_a_riccati_error_that_names_the_matrix(method):
    A, B, Q, R = PROBLEMS["attitude-isotropic"]
    A = A.copy()
    A[4, 2] = np.nan
    with pytest.raises(RiccatiError, match="A has infinite or NaN entries"):
        solve_care(A, B, Q, R, method)
    B = B.copy()
    B[3, 0] = np.inf
    with pytest.raises(RiccatiError, match="B.* infinite or NaN"):
        solve_care(PROBLEMS["attitude-isotropic"][0], B, Q, R, method)
