"""Warm-started Riccati solves (issue 18): truth against scipy, acceptance, fallbacks, the controller's state.

The truth is scipy's ``solve_continuous_are`` (an independent solver: ordered Schur of the
Hamiltonian pencil); the acceptance test is checked from both sides (a result it must refuse: the
anti-stabilising solution of the same equation, exact to round-off; matrices that jump).
"""

import json

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from models import closedloop, paper, riccati
from models.constants import MU_EARTH
from models.plant import PlantParams
from models.riccati import (REFINE_ABOVE, WarmRiccati, _residual_S, gain_matrix, hamiltonian, newton_refine,
                            riccati_residual, solve_care, solve_care_warm)
from models.sdc import attitude_AB, position_A, position_B
from models.sdre import SDREAttitudeController, SDREPositionController


def rel(P, Ps):
    return np.abs(P - Ps).max() / np.abs(Ps).max()


def stable(A, B, R, P):
    return np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ P)).real.max() < 0


def position_sequence(n=40, dt=10.0, rate=0.002):
    """The position controller's (A, B) along a slowly moving state (Table 1 start, a drifting orbit)."""
    x0 = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    orbit = PlantParams().orbit
    out = []
    for k in range(n):
        o = orbit.state(k * dt)
        x = x0 * (1 - rate * k) + np.array([0, 0, 0, 1.0, -0.5, 0.2]) * (500 * rate * k)
        out.append(position_A(x, o.r, o.omega, o.omegadot, MU_EARTH))
    return out, position_B(paper.CHASER_MASS), paper.Q_position(), paper.R_position()


def attitude_sequence(n=40):
    """The attitude controller's (A, B) along a slow rotation, asymmetric inertia and wheel momentum."""
    I = np.diag([520.0, 610.0, 430.0])
    Ii = np.linalg.inv(I)
    out = []
    for k in range(n):
        s = 0.02 * k
        x = np.array([0.1 * np.cos(s), -0.05 + 0.01 * s, 0.03 * np.sin(s), 0.004 - 1e-4 * k, -0.002, 0.001])
        out.append(attitude_AB(x, I, Ii, np.array([1.0, -2.0, 0.5]) * (1 + 0.01 * k)))
    return out, paper.Q_attitude(), paper.R_attitude()


def test_position_sequence_warm_matches_scipy_and_uses_the_warm_start():
    As, B, Q, R = position_sequence()
    w = WarmRiccati(Q, R)
    for A in As:
        P = w.solve(A, B)
        Ps = sla.solve_continuous_are(A, B, Q, R)
        assert rel(P, Ps) < 1e-9
        assert riccati_residual(P, A, B, Q, R) <= max(riccati_residual(Ps, A, B, Q, R), REFINE_ABOVE)
        assert stable(A, B, R, P)
        np.testing.assert_array_equal(P, P.T)
    assert (w.n_cold, w.n_warm, w.n_fallback) == (1, len(As) - 1, 0)


def test_attitude_sequence_warm_matches_scipy_with_a_state_dependent_B():
    seq, Q, R = attitude_sequence()
    w = WarmRiccati(Q, R)
    for A, B in seq:
        P = w.solve(A, B)
        Ps = sla.solve_continuous_are(A, B, Q, R)
        assert rel(P, Ps) < 1e-9
        assert riccati_residual(P, A, B, Q, R) <= max(riccati_residual(Ps, A, B, Q, R), REFINE_ABOVE)
        assert stable(A, B, R, P)
    assert (w.n_cold, w.n_warm, w.n_fallback) == (1, len(seq) - 1, 0)


def test_every_warm_result_is_a_newton_iterate_that_passed_the_measured_residual_bound():
    """At least one step is taken from the start, and the residual that is returned is the result's own."""
    As, B, Q, R = position_sequence(12)
    w = WarmRiccati(Q, R)
    w.solve(As[0], B)
    for A in As[1:]:
        P0 = w.P
        P = w.solve(A, B)
        kind, steps, r = w.last
        assert kind == "warm" and steps >= 1 and P is not P0 and not np.array_equal(P, P0)
        assert r <= REFINE_ABOVE
        # the same figure to its own evaluation's round-off (a few eps: S = F F^T here, B R^-1 B^T there)
        assert r == pytest.approx(riccati_residual(P, A, B, Q, R), rel=1e-6, abs=8 * np.finfo(float).eps)


def anti_stabilising(A, B, Q, R):
    """The solution of eq. (42) from the Hamiltonian's *unstable* invariant subspace, refined to round-off."""
    n = A.shape[0]
    _, U, _ = sla.schur(hamiltonian(A, B, Q, R), sort="rhp")
    P = U[n:, :n] @ np.linalg.inv(U[:n, :n])
    return newton_refine(0.5 * (P + P.T), A, B, Q, R, steps=6)


def test_a_non_stabilising_warm_start_is_refused_and_counted():
    As, B, Q, R = position_sequence(2)
    A = As[0]
    Pa = anti_stabilising(A, B, Q, R)
    # it solves the equation to the acceptance bound: only the stabilising test can refuse it
    assert riccati_residual(Pa, A, B, Q, R) <= REFINE_ABOVE
    assert not stable(A, B, R, Pa)
    w = WarmRiccati(Q, R)
    assert solve_care_warm(Pa, A, w.gain(B), w.Q, w.q_norm, q_min=w.q_min) is None
    w.set_state([[[Pa], None, 0, 0, 0, 0], None, None])
    P = w.solve(A, B)
    assert (w.n_fallback, w.n_cold, w.n_warm) == (1, 1, 0)
    np.testing.assert_array_equal(P, solve_care(A, B, Q, R))  # the cold solve's result, exactly
    assert stable(A, B, R, P)


def test_the_stabilising_test_without_the_cheap_bound_factorises_M_and_agrees():
    As, B, Q, R = position_sequence(2)
    w = WarmRiccati(Q, R)
    P = solve_care(As[0], B, Q, R)
    got = solve_care_warm(P, As[1], w.gain(B), w.Q, w.q_norm, q_min=None)  # no lambda_min(Q): Cholesky of M
    assert got is not None and rel(got[0], sla.solve_continuous_are(As[1], B, Q, R)) < 1e-9
    Pa = anti_stabilising(As[0], B, Q, R)
    assert solve_care_warm(Pa, As[0], w.gain(B), w.Q, w.q_norm, q_min=None) is None


def test_semidefinite_Q_is_decided_by_the_closed_loop_eigenvalues():
    """Q = diag(1, 0) with an observable double integrator: M is singular-ish, the eigenvalue test decides."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Q, R = np.diag([1.0, 0.0]), np.eye(1)
    w = WarmRiccati(Q, R)
    w.solve(A, B)
    A2 = A + np.array([[0.0, 0.0], [-1e-3, -1e-3]])
    P = w.solve(A2, B)
    assert w.n_warm == 1 and rel(P, sla.solve_continuous_are(A2, B, Q, R)) < 1e-9 and stable(A2, B, R, P)


def test_a_jump_in_the_matrices_falls_back_to_the_cold_solve_and_is_counted():
    As, B, Q, R = position_sequence(2)
    o = PlantParams().orbit.state(9000.0)
    far = position_A(1e-3 * np.array(paper.TABLE1_R0 + paper.TABLE1_V0), o.r, o.omega, o.omegadot, MU_EARTH)
    w = WarmRiccati(Q, R, max_steps=2)
    w.solve(As[0], B)
    P = w.solve(far, B)
    assert (w.n_fallback, w.n_cold, w.n_warm) == (1, 2, 0) and w.last[0] == "cold"
    np.testing.assert_array_equal(P, solve_care(far, B, Q, R))


def test_a_garbage_warm_start_falls_back():
    As, B, Q, R = position_sequence(2)
    for bad in (np.full((6, 6), np.nan), np.zeros((6, 6)), -np.eye(6)):
        w = WarmRiccati(Q, R)
        w.set_state([[[bad], None, 0, 0, 0, 0], None, None])
        P = w.solve(As[0], B)
        assert w.n_fallback == 1 and rel(P, sla.solve_continuous_are(As[0], B, Q, R)) < 1e-9


def test_no_tolerance_left_means_every_warm_start_falls_back():
    """The bound is what decides: with tol = 0 no warm result is ever good enough."""
    As, B, Q, R = position_sequence(6)
    w = WarmRiccati(Q, R, tol=0.0)
    for A in As:
        np.testing.assert_array_equal(w.solve(A, B), solve_care(A, B, Q, R))
    assert (w.n_warm, w.n_fallback, w.n_cold) == (0, len(As) - 1, len(As))


def test_chord_steps_are_taken_on_a_slow_sequence_and_give_the_same_solutions():
    As, B, Q, R = position_sequence(30, dt=0.04, rate=1e-6)
    w = WarmRiccati(Q, R)
    for A in As:
        P = w.solve(A, B)
        assert rel(P, sla.solve_continuous_are(A, B, Q, R)) < 1e-9 and stable(A, B, R, P)
        assert riccati_residual(P, A, B, Q, R) <= REFINE_ABOVE
    assert w.n_chord > len(As) // 2 and w.n_fallback == 0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 7), m=st.integers(1, 3),
       eps=st.sampled_from([1e-8, 1e-5, 1e-3, 1e-1]))
def test_warm_solve_of_a_perturbed_random_problem_matches_scipy_or_falls_back(seed, n, m, eps):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(n, n))
    Q = C @ C.T + 1e-2 * np.eye(n)
    D = rng.normal(size=(m, m))
    R = D @ D.T + 0.1 * np.eye(m)
    A2 = A + eps * rng.normal(size=(n, n))
    try:
        Ps = sla.solve_continuous_are(A2, B, Q, R)
        P1s = sla.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError):
        assume(False)
    assume(np.all(np.isfinite(Ps)) and np.linalg.cond(Ps) <= 1e6 and np.linalg.cond(P1s) <= 1e6)
    w = WarmRiccati(Q, R)
    w.solve(A, B)
    P = w.solve(A2, B)
    assert w.n_warm + w.n_fallback == 1
    assert rel(P, Ps) < 1e-8
    assert stable(A2, B, R, P)
    if w.n_warm:
        # the bound, measured as the cold path measures it (its S = B R^-1 B^T)...
        assert _residual_S(P, A2, gain_matrix(B, R), w.Q) <= REFINE_ABOVE
        # ... and as good as the cold solve and scipy under another evaluation (S formed another way: the
        # data's own round-off, about eps cond(R), is then the floor)
        Pc = solve_care(A2, B, Q, R)
        floor = max(riccati_residual(Pc, A2, B, Q, R), riccati_residual(Ps, A2, B, Q, R), REFINE_ABOVE)
        assert riccati_residual(P, A2, B, Q, R) <= 10 * floor


def run(ctrl, inputs):
    return [ctrl.command(*a).u.tolist() for a in inputs]


def position_inputs(n, k0=0):
    orbit = PlantParams().orbit
    x0 = np.array(paper.TABLE1_R0 + paper.TABLE1_V0)
    out = []
    for k in range(k0, k0 + n):
        o = orbit.state(10.0 * k)
        out.append((x0 * (1 - 0.001 * k), o.r, o.omega, o.omegadot, MU_EARTH))
    return out


@pytest.mark.parametrize("kind", ["position", "attitude"])
def test_controller_state_restores_the_warm_memory_bitwise(kind):
    if kind == "position":
        make = lambda: SDREPositionController(1000.0, paper.Q_position(), paper.R_position())  # noqa: E731
        inputs = position_inputs(25)
    else:
        make = lambda: SDREAttitudeController(np.diag([520.0, 610.0, 430.0]), paper.Q_attitude(),  # noqa: E731
                                              paper.R_attitude(), tau_max=5.0, wheels=True)
        inputs = [(np.array([0.1 - 0.002 * k, -0.05, 0.02, 1.0]), np.array([0.004, -0.002 + 1e-4 * k, 0.001]),
                   np.array([1.0, -2.0, 0.5])) for k in range(25)]
    c = make()
    run(c, inputs[:10])
    saved = json.loads(json.dumps(c.get_state()))  # the FMU state is JSON
    first = run(c, inputs[10:])
    c.set_state(saved)
    again = run(c, inputs[10:])
    assert again == first  # bitwise
    other = make()
    other.set_state(saved)
    assert run(other, inputs[10:]) == first
    assert other.riccati.n_warm == c.riccati.n_warm
    # the memory matters: the same steps without it start cold and differ in the last bits, or count differently
    fresh = make()
    fresh_out = run(fresh, inputs[10:])
    assert fresh_out != first or fresh.riccati.n_cold != c.riccati.n_cold
    np.testing.assert_allclose(fresh_out, first, rtol=1e-9, atol=1e-12)


def test_a_state_without_the_warm_memory_starts_cold():
    c = SDREPositionController(1000.0, paper.Q_position(), paper.R_position())
    run(c, position_inputs(5))
    K, n10, nfb, _ = c.get_state()
    c.set_state((K, n10, nfb))
    run(c, position_inputs(1, 5))
    assert c.riccati.n_cold == 1 and c.riccati.n_warm == 0


def test_explicit_methods_are_not_warm_started():
    for method in ("eigen", "schur"):
        c = SDREPositionController(1000.0, paper.Q_position(), paper.R_position(), method=method)
        assert c.riccati is None
        run(c, position_inputs(3))
        assert c.get_state()[3] is None


@pytest.mark.parametrize("name, stop", [("paper-position", 3000.0), ("docking-6dof", 40.0)])
def test_closed_loop_metrics_with_warm_starts_equal_the_cold_solves_to_1e_9(name, stop, monkeypatch):
    """The issue's bound on results: every metric of a (shortened) shipped scenario within 1e-9 relative of the
    same run with every Riccati equation solved cold, as before the warm start."""
    sc = closedloop.scenarios()[name].with_(stop_time=stop)
    warm = closedloop.simulate(sc)
    monkeypatch.setattr(riccati, "solve_care_warm", lambda *a, **k: None)  # every warm start refused: cold
    cold = closedloop.simulate(sc)
    assert warm.metrics.keys() == cold.metrics.keys()
    checked = 0
    for key, a in warm.metrics.items():
        b = cold.metrics[key]
        if isinstance(a, float) and np.isfinite(a):
            assert a == pytest.approx(b, rel=1e-9, abs=1e-300), key
            checked += 1
        else:
            assert a == b, key
    assert checked >= 3
    dr = np.abs(warm.series["r"] - cold.series["r"]).max()
    assert dr <= 1e-9 * np.abs(cold.series["r"]).max()


def test_solving_again_at_the_same_point_replaces_the_solve_there():
    """A master that evaluates the outputs twice at a point (other inputs first, then the final ones) ends
    with the same memory, and computes the same bits afterwards, as one that evaluates once."""
    As, B, Q, R = position_sequence(12, dt=0.04, rate=1e-6)
    once, twice = WarmRiccati(Q, R), WarmRiccati(Q, R)
    for k, A in enumerate(As):
        a = once.solve(A, B, key=0.04 * k)
        twice.solve(As[0] if k % 3 else As[-1], B, key=0.04 * k)  # an evaluation with other inputs first
        b = twice.solve(A, B, key=0.04 * k)
        np.testing.assert_array_equal(a, b)
    assert (once.n_warm, once.n_cold, once.n_chord) == (twice.n_warm, twice.n_cold, twice.n_chord)
    assert json.dumps(once.get_state()) == json.dumps(twice.get_state())
    # without keys, the extra evaluations enter the memory (and the bits may differ): the key is what decides
    plain = WarmRiccati(Q, R)
    for k, A in enumerate(As):
        plain.solve(As[0] if k % 3 else As[-1], B)
        plain.solve(A, B)
    assert plain.n_warm + plain.n_cold == 2 * len(As)


def test_inverses_kept_for_chord_steps_that_never_come_are_no_longer_computed(monkeypatch):
    """paper-position's 10 s steps: the starts are often slow enough to keep the Lyapunov operator's inverse
    (CHORD_KEEP_BELOW) but never close enough for a chord step (CHORD_BELOW); once a kept inverse goes unused,
    the solver stops computing them (``cool``) until a chord step is taken again. The solutions are the ones
    computed with every inverse kept, bit for bit here, and within the acceptance bound in any case."""
    from scipy.linalg import lapack

    inverses = []
    real = lapack.dgesv

    def counting(a, b, *args):
        inverses.append(b.ndim == 2)  # the right-hand side with the identity beside it: the inverse too
        return real(a, b, *args)

    runs = {}
    for cool in (True, False):
        inverses.clear()
        if not cool:  # every inverse kept, as before the rule
            monkeypatch.setattr(riccati, "solve_care_warm",
                                lambda *a, _f=riccati.solve_care_warm, **k: _f(*a[:9], True, **k))
        monkeypatch.setattr(riccati.lapack, "dgesv", counting)
        runs[cool] = (closedloop.simulate(closedloop.scenarios()["paper-position"].with_(stop_time=6000.0)),
                      sum(inverses), len(inverses))
        monkeypatch.undo()
    (res_cool, kept_cool, n_cool), (res_all, kept_all, n_all) = runs[True], runs[False]
    assert n_cool == n_all >= 600 and kept_all >= 100  # one exact step or more per controller step
    assert kept_cool <= 5 < kept_all
    assert res_cool.metrics == res_all.metrics
