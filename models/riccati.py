"""The algebraic Riccati equation from the Hamiltonian's stable invariant subspace (paper eqs. 42, 60-61).

Solves ``P A + A^T P - P B R^-1 B^T P + Q = 0`` for the stabilising P.

The Hamiltonian ``HM = [[A, -B R^-1 B^T], [-Q, -A^T]]`` (eq. 60) has
eigenvalues symmetric about both axes. The stabilising solution exists when
exactly n of them lie in the open left half-plane; if ``[X1; X2]`` is any
basis of the corresponding invariant subspace, ``P = X2 X1^-1`` (eq. 61; the
paper names the blocks Y and X and writes P = X Y^-1).

Methods
-------
``"eigen"``
    The paper's literal method: the n stable *eigenvectors*. It breaks when a
    stable eigenvalue is repeated (an isotropic inertia gives three equal
    pairs) and the eigenvector matrix is defective or numerically singular;
    it then raises :class:`RiccatiError`.
``"schur"``
    An ordered real Schur basis of the same subspace (Laub's method): always
    well defined when the stabilising solution exists.
``"sign"``
    The matrix sign function of the Hamiltonian (Newton iteration with
    determinant scaling, Roberts/Byers): its stable subspace is the null space
    of ``sign(HM) + I``. Needs no eigenvectors, so repeated and defective
    eigenvalues are no trouble.
``"auto"`` (default)
    Fast and exact: the stable eigenvectors from one LAPACK ``dgeev`` call,
    taken as a *real* basis (a complex pair's real and imaginary parts span
    the same subspace), P from one real LU solve; accepted when that basis is
    well conditioned (:data:`COND_LIMIT`) and the residual is at round-off,
    then polished by one Newton step from the residual just computed (one
    symmetric Lyapunov solve, :func:`lyapunov_symmetric`). Otherwise
    (repeated or defective eigenvalues) the sign function, then the ordered
    Schur basis. More Newton steps (:func:`newton_refine`) follow whenever
    the relative residual exceeds :data:`REFINE_ABOVE`. Same P as every
    other method, at a residual no worse than scipy's on the paper's problems.

Warm start along a trajectory (issue 18)
----------------------------------------
The SDRE controller (eqs. 32-42) solves eq. (42) at every step, and successive
problems differ little. :class:`WarmRiccati` keeps the last solutions and
takes Newton-Kleinman steps (:func:`solve_care_warm`: one symmetric Lyapunov
solve each, ``Ak^T X + X Ak = Res(Pk)``, ``Ak = A - S Pk``) from the cubic
extrapolation of the last four; on a slowly moving state the first step is a
chord step (the Lyapunov operator inverse of an earlier exact step: one
matrix-vector product). A warm result is accepted only when

* its relative residual (:func:`riccati_residual`'s definition, computed with
  the cold path's ``S = B R^-1 B^T``) is at most :data:`WARM_ACCEPT_BELOW`,
  the bound :func:`solve_care` refines its own result to
  (:data:`REFINE_ABOVE`, 1e-14); the steps go on to the round-off level
  (:data:`WARM_POLISH_BELOW`, 1e-15) when they can;
* it is the stabilising solution, by Lyapunov's theorem: ``Ac^T P + P Ac =
  -(Q + P S P - Res)`` exactly, with ``Ac = A - S P``, so ``P > 0`` (a
  Cholesky factorisation with a round-off margin) and ``Q + P S P - Res > 0``
  (``lambda_min(Q) > |Res|`` plus a margin, else a factorisation, else the
  eigenvalues of ``Ac``) prove ``Ac`` stable;

otherwise the cold solve (``"auto"``) is taken and counted as a fallback.
Every solution returned is thus either a cold one or one that passed this
test for its own step's matrices (at least one Newton step is always taken:
never the previous solution as it is). The memory (the last solutions, the
operator inverse, the counters) is part of the controller's FMU state
(:meth:`WarmRiccati.get_state`).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla
from scipy.linalg import lapack

from .errors import RiccatiError

#: Bound on the eigenvector basis' top block's pivot ratio (a condition estimate) above which ``"auto"`` uses the sign function.
COND_LIMIT = 1e6


def hamiltonian(A, B, Q, R) -> np.ndarray:
    """The 2n x 2n Hamiltonian matrix of eq. (60)."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    S = B @ np.linalg.solve(np.asarray(R, float), B.T)
    return np.block([[A, -S], [-np.asarray(Q, float), -A.T]])


def _count_check(ev, n, scale):
    tol = 1e-12 * max(scale, 1.0)
    n_stable = int(np.sum(ev.real < -tol))
    n_axis = int(np.sum(np.abs(ev.real) <= tol))
    if n_stable != n:
        raise RiccatiError(
            f"the Hamiltonian has {n_stable} eigenvalues with negative real part "
            f"({n_axis} on the imaginary axis), {n} are needed: no stabilising solution. "
            "Change A, B, Q, R or the SDC factorisation (paper, after eq. 61)."
        )


def _graph(X1, X2, n, what):
    c = np.linalg.cond(X1)
    if not np.isfinite(c) or c > 1.0 / np.finfo(float).eps:
        raise RiccatiError(
            f"no stabilising solution: the stable invariant subspace is not the graph of a matrix "
            f"(its {what} basis has a singular top block, cond {c:.3g}); (A, B) is not stabilisable")
    P = np.linalg.solve(X1.T, X2.T).T
    return P, c


def solve_eigen(A, B, Q, R, H=None):
    """The paper's literal eigenvector method (eq. 61). Returns ``(P, cond(X1))``.

    Raises
    ------
    RiccatiError
        If n stable eigenvalues do not exist or the eigenvector basis is singular.
    """
    H = hamiltonian(A, B, Q, R) if H is None else H
    n = H.shape[0] // 2
    ev, V = np.linalg.eig(H)
    _count_check(ev, n, np.abs(H).max())
    idx = np.nonzero(ev.real < 0)[0]
    Vs = V[:, idx]
    # Check the eigenvectors span an n-dimensional subspace (they do not when defective).
    sv = np.linalg.svd(Vs, compute_uv=False)
    basis_cond = sv[0] / sv[-1] if sv[-1] > 0 else np.inf
    if basis_cond > 1.0 / np.sqrt(np.finfo(float).eps):
        raise RiccatiError(
            f"the stable eigenvectors are (nearly) linearly dependent (cond {basis_cond:.3g}): "
            "repeated stable eigenvalues; use the Schur basis")
    P, c = _graph(Vs[:n], Vs[n:], n, "eigenvector")
    P = P.real
    return 0.5 * (P + P.T), max(c, basis_cond)


def solve_schur(A, B, Q, R, H=None):
    """Ordered real Schur basis of the stable subspace (Laub). Returns ``(P, cond(U11))``."""
    H = hamiltonian(A, B, Q, R) if H is None else H
    n = H.shape[0] // 2
    # Diagonal balancing (a similarity: the stable subspace of H is S times that of S^-1 H S).
    Hb, (s, _) = sla.matrix_balance(H, permute=False, separate=True)
    T, U, sdim = sla.schur(Hb, output="real", sort="lhp")
    _count_check(np.linalg.eigvals(T[:n, :n]) if sdim == n else np.linalg.eigvals(H), n,
                 np.abs(H).max())
    U = s[:, None] * U[:, :n]
    P, c = _graph(U[:n], U[n:], n, "Schur")
    return 0.5 * (P + P.T), c


#: Relative residual above which :func:`solve_care` refines with a Newton step.
REFINE_ABOVE = 1e-14


def newton_refine(P, A, B, Q, R, steps: int = 4) -> np.ndarray:
    """Newton (Kleinman) correction of an approximate stabilising solution.

    Solves ``Ak^T X + X Ak = -Res(P)`` with ``Ak = A - B R^-1 B^T P`` and
    returns ``P + X`` (repeated ``steps`` times while the residual drops).
    """
    A = np.asarray(A, float)
    Q = np.asarray(Q, float)
    S = _gain_matrix(B, R)
    res0 = _residual_S(P, A, S, Q)
    for _ in range(steps):
        Pn = _newton_step(P, A, S, Q)
        res = _residual_S(Pn, A, S, Q)
        if not res < res0:
            break
        P, res0 = Pn, res
        if res0 <= REFINE_ABOVE:
            break
    return P


def solve_care(A, B, Q, R, method: str = "auto", refine: bool = True) -> np.ndarray:
    """Stabilising solution P of the algebraic Riccati equation (eq. 42).

    Parameters
    ----------
    A : ndarray, (n, n)
    B : ndarray, (n, m)
    Q : ndarray, (n, n), symmetric positive semi-definite
    R : ndarray, (m, m), symmetric positive definite
    method : {"auto", "eigen", "sign", "schur"}
    refine : bool
        Apply a Newton correction (:func:`newton_refine`) when the relative
        residual exceeds :data:`REFINE_ABOVE` (ill-conditioned problems only;
        the paper's problems are solved to ~1e-16 without it).

    Returns
    -------
    ndarray, (n, n)
        Symmetric P.

    Raises
    ------
    RiccatiError
        If no stabilising solution exists (not exactly n stable Hamiltonian
        eigenvalues) or the basis is singular.
    ValueError
        For an unknown ``method``.
    """
    P, res = _solve(A, B, Q, R, method)
    if refine and (res if res is not None else riccati_residual(P, A, B, Q, R)) > REFINE_ABOVE:
        P = newton_refine(P, A, B, Q, R)
    return P


def _solve(A, B, Q, R, method):
    """``(P, relative residual or None)``."""
    if method in ("schur", "eigen", "sign"):
        _require_finite(A=A, B=B, Q=Q, R=R)
    if method == "schur":
        return solve_schur(A, B, Q, R)[0], None
    if method == "eigen":
        return solve_eigen(A, B, Q, R)[0], None
    if method == "sign":
        return solve_sign(A, B, Q, R)[0], None
    if method != "auto":
        raise ValueError(f"unknown Riccati method {method!r}; use 'auto', 'eigen', 'sign' or 'schur'")
    A = np.asarray(A, float)
    Q = np.asarray(Q, float)
    S = _gain_matrix(B, R)
    P = solve_real_eigen(A, S, Q)
    if P is not None:
        P, res = _polished(P, A, S, Q)
        if res <= ACCEPT_BELOW:
            return P, res
    _require_finite(A=A, B=B, Q=Q, R=R, **{"B R^-1 B^T": S})
    try:
        P = solve_sign(A, B, Q, R, S=S)[0]
        res = _residual_S(P, A, S, Q)
        if res <= ACCEPT_BELOW:
            return P, res
    except RiccatiError as exc:
        if "needed" in str(exc):
            raise
    return solve_schur(A, B, Q, R)[0], None


def _require_finite(**arrays):
    bad = [name for name, a in arrays.items() if not np.all(np.isfinite(np.asarray(a, float)))]
    if bad:
        raise RiccatiError(f"no stabilising solution can be computed: {', '.join(bad)} "
                           f"{'has' if len(bad) == 1 else 'have'} infinite or NaN entries")


#: Relative residual up to which ``"auto"`` accepts a basis' P (above: the next method).
ACCEPT_BELOW = 1e-11


def gain_matrix(B, R):
    """``S = B R^-1 B^T`` (symmetric): a Cholesky solve when R is positive definite, as it must be."""
    B = np.asarray(B, float)
    R = np.asarray(R, float)
    _, X, info = lapack.dposv(R, B.T)
    if info != 0:
        X = np.linalg.solve(R, B.T)  # not positive definite: the general solve (and its error if singular)
    S = B @ X
    return 0.5 * (S + S.T)


_gain_matrix = gain_matrix


def _hamiltonian_F(A, S, Q):
    n = A.shape[0]
    H = np.empty((2 * n, 2 * n), order="F")
    H[:n, :n] = A
    H[:n, n:] = -S
    H[n:, :n] = -Q
    H[n:, n:] = -A.T
    return H


def _fro(M) -> float:
    return math.sqrt(np.vdot(M, M))


def _polished(P, A, S, Q):
    """``(P + X, relative residual of P)``: one Newton step from the residual that the acceptance test computes anyway.

    Newton's step from a P accurate to round-off costs one symmetric
    Lyapunov solve and removes the eigenvector basis' round-off (a residual
    of about 1e-15 becomes about 1e-16 on the paper's problems). The residual
    returned is the input's, an upper bound of the result's; P is returned
    unchanged when the residual is not small or the Lyapunov solve fails.
    """
    SP = S @ P
    PA = P @ A
    PA = PA + PA.T
    PSP = P @ SP
    Res = PA - PSP + Q
    res = _fro(Res)
    den = _fro(PA) + _fro(PSP) + _fro(Q)
    r = res / den if den > 0 else res
    if not math.isfinite(r):
        return P, math.inf
    if r <= ACCEPT_BELOW:
        try:
            P = P + lyapunov_symmetric(A - SP, -Res)
        except np.linalg.LinAlgError:
            pass
    return P, r


def _residual_S(P, A, S, Q) -> float:
    """:func:`riccati_residual` with ``S = B R^-1 B^T`` given."""
    PA = P @ A
    PA = PA + PA.T
    PSP = P @ S @ P
    res = _fro(PA - PSP + Q)
    den = _fro(PA) + _fro(PSP) + _fro(Q)
    r = res / den if den > 0 else res
    return r if math.isfinite(r) else math.inf


def solve_real_eigen(A, S, Q):
    """P from a real basis of the stable eigenvectors (one ``dgeev``, one LU), or None if that basis is singular or ill-conditioned.

    ``S = B R^-1 B^T``. LAPACK returns a complex pair's eigenvectors as the
    real and imaginary parts of one of them, two real columns spanning the
    pair's invariant subspace; the selected columns are thus a real basis of
    the stable subspace with no complex arithmetic.

    Raises
    ------
    RiccatiError
        If the Hamiltonian does not have exactly n stable eigenvalues.
    """
    n = A.shape[0]
    H = _hamiltonian_F(A, S, Q)
    wr, wi, _, vr, info = lapack.dgeev(H, compute_vl=0, overwrite_a=1)
    if info != 0:
        return None
    stable = wr < 0
    aw = np.abs(wr)
    # eigenvalues come in pairs +-lambda: exactly n with Re < 0, none near the axis, or no solution
    if np.count_nonzero(stable) != n or aw.min() <= 1e-12 * max(aw.max(), 1.0):
        _count_check(wr, n, max(np.abs(A).max(), np.abs(S).max(), np.abs(Q).max()))
    X = vr[:, stable]
    lu, piv, info = lapack.dgetrf(X[:n].T)
    if info != 0:
        return None
    d = np.abs(lu.diagonal())
    if not d.min() * COND_LIMIT > d.max():
        # nearly dependent eigenvectors (repeated or defective eigenvalues) or a nearly singular top
        # block: a P of round-off accuracy is not assured; the sign function needs no eigenvectors
        return None
    Pt, info = lapack.dgetrs(lu, piv, X[n:].T)  # finite: the pivots are finite and well away from zero
    if info != 0:
        return None
    return 0.5 * (Pt + Pt.T)


def solve_sign(A, B, Q, R, S=None, tol: float = 1e-13, maxiter: int = 60):
    """Stabilising P from the matrix sign function of the Hamiltonian. Returns ``(P, iterations)``.

    Newton's iteration ``Z <- (c Z + Z^-1 / c) / 2`` with determinant scaling
    ``c = |det Z|^(-1/2n)`` converges to ``W = sign(HM)``; the stable subspace
    is the null space of ``W + I``, and P solves the consistent overdetermined
    system ``[W12; W22 + I] P = -[W11 + I; W21]`` (least squares, QR), polished
    by one Newton step.

    Raises
    ------
    RiccatiError
        If the iteration meets a singular matrix (eigenvalues on the imaginary
        axis: no stabilising solution) or does not converge.
    """
    A = np.asarray(A, float)
    Q = np.asarray(Q, float)
    S = _gain_matrix(B, R) if S is None else S
    n = A.shape[0]
    N = 2 * n
    Z = _hamiltonian_F(A, S, Q)
    for k in range(1, maxiter + 1):
        lu, piv, info = lapack.dgetrf(Z)
        det = abs(float(np.prod(lu.diagonal())))
        if info != 0 or not det > 0 or not math.isfinite(det):
            d = np.abs(lu.diagonal())
            if not np.all(np.isfinite(Z)):
                raise RiccatiError("no stabilising solution can be computed: the Hamiltonian has infinite or NaN "
                                   "entries (A, B R^-1 B^T or Q is not finite)")
            if info != 0 or not np.all(d > 0):  # singular: eigenvalues on the imaginary axis (the count says so)
                _count_check(np.linalg.eigvals(_hamiltonian_F(A, S, Q)), n, np.abs(Z).max())
                raise RiccatiError("the Hamiltonian has eigenvalues on the imaginary axis: no stabilising solution")
            c = math.exp(-float(np.log(d).sum()) / N)  # the product under- or overflowed
        else:
            c = det ** (-1.0 / N)
        Zi, info = lapack.dgetri(lu, piv, overwrite_lu=1)
        Zi *= 0.5 / c
        Zi += (0.5 * c) * Z  # Zi is now the next iterate
        Z -= Zi
        done = np.abs(Z).max() <= tol * np.abs(Zi).max()
        Z = Zi
        if done:
            break
    else:
        raise RiccatiError(f"the sign-function iteration did not converge in {maxiter} steps")
    Z.flat[::N + 1] += 1.0  # W + I: its columns span the stable subspace
    lsq, x, info = lapack.dgels(Z[:, n:], Z[:, :n])
    dR = np.abs(lsq[:n].diagonal())
    if info != 0 or not dR.min() > N * np.finfo(float).eps * dR.max():
        raise RiccatiError("no stabilising solution: the stable invariant subspace of the sign function is not "
                           "the graph of a matrix; (A, B) is not stabilisable")
    P = x[:n]
    P = _newton_step(-0.5 * (P + P.T), A, S, Q)
    return P, k


def _newton_step(P, A, S, Q):
    """One Newton (Kleinman) step: ``P + X`` with ``Ak^T X + X Ak = -Res(P)``, ``Ak = A - S P``."""
    SP = S @ P
    PA = P @ A
    Res = PA + PA.T - P @ SP + Q
    return P + lyapunov_symmetric(A - SP, -Res)


_LYAP_INDEX: dict = {}


def _lyap_index(n):
    """Index maps of the symmetric Lyapunov operator on the ``n(n+1)/2`` upper-triangle unknowns.

    Row ``e = (i, j)``, ``i <= j``, of ``M^T X + X M`` has, for the unknown
    ``p = (k, l)``, ``k <= l`` (``X[k, l] = X[l, k] = x_p``), the coefficient
    ``M[k, i] [j = l] + M[l, i] [j = k, k != l] + M[l, j] [i = k] + M[k, j] [i = l, k != l]``.
    Returned as (flat destination in the m x m matrix, flat source in M) pairs,
    with the upper- and lower-triangle positions and the map back to the full matrix.
    """
    got = _LYAP_INDEX.get(n)
    if got is None:
        iu, ju = np.triu_indices(n)
        m = len(iu)
        dest, src = [], []
        for e, (i, j) in enumerate(zip(iu.tolist(), ju.tolist())):
            for p, (k, l) in enumerate(zip(iu.tolist(), ju.tolist())):
                terms = []
                if j == l:
                    terms.append(k * n + i)
                if k != l and j == k:
                    terms.append(l * n + i)
                if i == k:
                    terms.append(l * n + j)
                if k != l and i == l:
                    terms.append(k * n + j)
                dest += [e * m + p] * len(terms)
                src += terms
        full = np.empty((n, n), dtype=np.intp)
        full[iu, ju] = np.arange(m)
        full[ju, iu] = np.arange(m)
        got = _LYAP_INDEX[n] = (np.array(dest, dtype=np.intp), np.array(src, dtype=np.intp), m,
                                iu * n + ju, ju * n + iu, full)
    return got


def lyapunov_symmetric(M, C) -> np.ndarray:
    """Symmetric X with ``M^T X + X M = (C + C^T) / 2``, as one ``n(n+1)/2`` linear system.

    The Kronecker form restricted to the upper triangle: 21 unknowns for
    n = 6, one LU solve, and X exactly symmetric by construction. For n > 12,
    :func:`scipy.linalg.solve_continuous_lyapunov` (Bartels-Stewart).

    Raises
    ------
    numpy.linalg.LinAlgError
        If the operator is singular (M has eigenvalues ``a`` and ``-a``).
    """
    n = M.shape[0]
    if n > 12:
        X = sla.solve_continuous_lyapunov(M.T, C)
        return 0.5 * (X + X.T)
    dest, src, m, up, low, full = _lyap_index(n)
    K = np.bincount(dest, weights=M.ravel()[src], minlength=m * m).reshape(m, m)
    C = C.ravel()
    # the symmetric part of C: a Riccati residual's asymmetry is round-off that an upper
    # triangle alone would take for data (X then solves the equation with C's symmetric part)
    _, _, x, info = lapack.dgesv(K, 0.5 * (C[up] + C[low]))
    if info != 0:
        raise np.linalg.LinAlgError("singular Lyapunov operator")
    return x[full]


def riccati_residual(P, A, B, Q, R) -> float:
    """Relative residual of eq. (42): ``|PA + A'P - PBR^-1B'P + Q| / (|PA + A'P| + |PBR^-1B'P| + |Q|)`` (Frobenius)."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    PA = P @ A
    S = B @ np.linalg.solve(np.asarray(R, float), B.T)
    PSP = P @ S @ P
    res = PA + PA.T - PSP + Q
    den = np.linalg.norm(PA + PA.T) + np.linalg.norm(PSP) + np.linalg.norm(Q)
    return float(np.linalg.norm(res) / den) if den > 0 else float(np.linalg.norm(res))


# ----------------------------------------------------------------------------
# Warm start: Newton-Kleinman from the previous solution of a sequence
# ----------------------------------------------------------------------------
#: Newton steps :func:`solve_care_warm` takes at most before it gives up (the cold solve then takes over).
WARM_MAX_STEPS = 3

#: The acceptance bound of a warm result's relative residual: the cold path's own (:data:`REFINE_ABOVE`).
WARM_ACCEPT_BELOW = REFINE_ABOVE

#: Newton steps go on (within :data:`WARM_MAX_STEPS`) until the relative residual is at most this, the
#: round-off level of the cold path's polished results (about 1e-16 on the paper's problems, 4.5 eps here).
WARM_POLISH_BELOW = 1e-15

_EPS = float(np.finfo(float).eps)


def solve_care_warm(P0, A, S, Q, q_norm=None, tol: float = WARM_ACCEPT_BELOW, max_steps: int = WARM_MAX_STEPS,
                    q_min=None, K_inv=None, keep_slow=True):
    """Newton-Kleinman steps for eq. (42) from a warm start ``P0``; the accepted iterate or None.

    ``P0`` is (a prediction of) the stabilising solution from a nearby
    problem (the previous controller steps'). Each step solves one symmetric
    Lyapunov equation in its ``n(n+1)/2`` unknowns (the upper triangle, as
    :func:`lyapunov_symmetric`),
    ``Ak^T X + X Ak = Res(Pk)``, ``Ak = A - S Pk``, ``P(k+1) = Pk - X``,
    where ``Res(P) = P A + A^T P - P S P + Q`` and ``S = B R^-1 B^T``
    (Kleinman's iteration, which converges quadratically from a stabilising
    start; see also Saluzzi & Strazzullo, arXiv 2501.07439, for Newton-Kleinman
    along a family of Riccati equations).

    The first step may be a *chord* step: with ``K_inv``, the inverse of the
    Lyapunov operator of an earlier exact step (a nearby ``Ak``), when the
    start's residual is small (``|Res(P0)| <= CHORD_BELOW (|P0 S P0| + |Q|)``, its upper triangle): one
    matrix-vector product instead of forming and factorising the operator.
    Its error is the operator's change times the (small) correction, and its
    result passes the same acceptance test as any other; if not accepted,
    exact steps follow. An exact step keeps its operator's inverse for the
    next call when the sequence moves slowly (a start's residual at most
    :data:`CHORD_KEEP_BELOW`, or a chord step that was not accepted), and
    drops it otherwise; with ``keep_slow`` false, a start's residual must be
    small enough for a chord step itself (:data:`CHORD_BELOW`), for a
    sequence whose inverses kept on a slow start went unused
    (:class:`WarmRiccati`).

    Steps go on while the residual decreases, until it is at most
    :data:`WARM_POLISH_BELOW` (the round-off level of the cold path's
    polished results) or ``max_steps`` are taken; the result is the first
    iterate at the round-off level, else the last one within ``tol``. An
    iterate ``Pk`` with ``k >= 1`` (never the start itself: at least one
    step is taken) is accepted when both hold:

    1. its relative residual (the definition of :func:`riccati_residual`,
       ``|Res| / (|PA + A^T P| + |PSP| + |Q|)``, Frobenius, computed from
       this problem's matrices with the cold path's S) is at most ``tol``, by default
       :data:`REFINE_ABOVE`, the bound to which the cold :func:`solve_care`
       refines its own result;
    2. it is the stabilising solution, shown by Lyapunov's theorem: with
       ``Ac = A - S Pk``, ``Ac^T Pk + Pk Ac = -M``, ``M = Q + Pk S Pk - Res(Pk)``,
       exactly, so ``Pk > 0`` and ``M > 0`` prove ``Ac`` stable. ``Pk > 0``
       is checked by a Cholesky factorisation of ``Pk - t I``, with a margin
       ``t = 2 n (n + 1) eps |Pk|`` (Frobenius) that covers the
       factorisation's round-off.
       ``M > 0`` needs no factorisation when Q is positive definite: ``P S P``
       is positive semi-definite, so ``lambda_min(M) >= lambda_min(Q) - |Res|``,
       and ``lambda_min(Q) > (r + 8 n eps) d`` (``r`` the relative residual,
       ``d`` its denominator, the margin covering the residual's own
       round-off) proves it; otherwise a Cholesky factorisation of M with the
       same margin, and if M is singular (a Q that is only semi-definite),
       the eigenvalues of ``Ac`` decide. A non-stabilising solution of eq.
       (42) fails this test (for ``Q > 0`` the stabilising solution is the
       only positive semi-definite one).

    Parameters
    ----------
    P0 : ndarray, (n, n)
        Symmetric warm start.
    A : ndarray, (n, n)
    S : ndarray, (n, n)
        ``B R^-1 B^T``, formed as the cold path forms it (:func:`gain_matrix`), so that both measure
        the residual of the same equation.
    Q : ndarray, (n, n)
        Symmetric (only its upper triangle enters the Newton steps).
    q_norm : float, optional
        ``|Q|`` (Frobenius), if known.
    tol : float
        Acceptance bound of the relative residual.
    max_steps : int
        Newton steps at most.
    q_min : float, optional
        The smallest eigenvalue of Q, if known (else the test of M always factorises it).
    K_inv : ndarray, (n(n+1)/2, n(n+1)/2), optional
        An earlier exact step's Lyapunov operator inverse, for a chord first step (n <= 12 only).
    keep_slow : bool
        Whether an exact step keeps its operator's inverse on a start's residual at most
        :data:`CHORD_KEEP_BELOW` (else only at most :data:`CHORD_BELOW`).

    Returns
    -------
    tuple or None
        ``(P, relative residual, steps, K_inv, chord)``: ``K_inv`` the
        operator inverse to keep (the one given, the last exact step's, or None),
        ``chord`` whether the first step was one; or None when no iterate
        up to ``max_steps`` is accepted, the residual grows or is not finite,
        or a Lyapunov operator is singular: the caller then solves cold.
    """
    n = A.shape[0]
    if q_norm is None:
        q_norm = _fro(Q)
    P = P0
    r_prev = math.inf
    lyap = _LYAP_T.get(n) or (_lyap_t(n) if n <= 12 else None)
    if lyap is None:
        K_inv = None
    chord = False
    best = None
    polish = min(tol, WARM_POLISH_BELOW)
    # (ndarray.dot, not @: for 6 x 6 matrices the operator's dispatch costs as much as the product)
    for k in range(max_steps + 1):
        SP = S.dot(P)
        PSP = P.dot(SP)
        PA = P.dot(A)
        H = PA + PA.T
        Res = H - PSP
        Res += Q
        if k:
            den = math.sqrt(np.vdot(H, H)) + math.sqrt(np.vdot(PSP, PSP)) + q_norm
            r = math.sqrt(np.vdot(Res, Res)) / den if den > 0 else math.inf
            if not r < r_prev:  # no progress, or not finite: the best iterate within the bound, if any
                break
            if r <= polish:
                return (P, r, k, K_inv, chord) if _stabilising(P, PSP, Res, Q, A, SP, r, den, n, q_min) else None
            if r <= tol:
                best = (P, PSP, Res, SP, r, den, k)
            r_prev = r
        if k == max_steps:
            break
        if lyap is None:
            try:
                X = lyapunov_symmetric(A - SP, Res)
            except np.linalg.LinAlgError:
                return None
        else:
            destT, src, m, up, full, rhs_I = lyap
            rhs = Res.take(up)
            if k == 0:
                small = math.sqrt(rhs.dot(rhs)) / (math.sqrt(np.vdot(PSP, PSP)) + q_norm)  # (1-D: dot, vdot's sum)
                # a slowly moving sequence: chord steps will pay
                slow = small <= (CHORD_KEEP_BELOW if keep_slow else CHORD_BELOW)
            if k == 0 and K_inv is not None and small <= CHORD_BELOW:
                x = K_inv.dot(rhs)
                chord = True
            else:
                Ak = A - SP
                KT = np.bincount(destT, weights=Ak.take(src), minlength=m * m).reshape(m, m)
                if slow or chord:  # the solution and the operator's inverse, for the next calls' chord steps
                    b = rhs_I.copy()
                    b[:, 0] = rhs
                    _, _, xb, info = lapack.dgesv(KT.T, b, 1, 1)  # overwrite_a, overwrite_b (positional: cheaper)
                    x, K_inv = xb[:, 0], xb[:, 1:]
                else:
                    _, _, x, info = lapack.dgesv(KT.T, rhs, 1, 1)
                    K_inv = None  # a fast-moving sequence: an inverse from here would not serve the next step
                if info != 0:
                    return None
            X = x[full]
        P = P - X
    if best is None:
        return None
    P, PSP, Res, SP, r, den, k = best
    return (P, r, k, K_inv, chord) if _stabilising(P, PSP, Res, Q, A, SP, r, den, n, q_min) else None


#: A chord first step (:func:`solve_care_warm`) is taken only when the start's residual is at most this times
#: ``|P S P| + |Q|`` (a lower bound of the relative residual's denominator).
CHORD_BELOW = 1e-11

#: An exact first step keeps its operator's inverse (for the next calls' chord steps) only when the start's
#: residual is at most this times ``|P S P| + |Q|``; otherwise it drops any it had.
CHORD_KEEP_BELOW = 1e-10


def _stabilising(P, PSP, Res, Q, A, SP, r, den, n, q_min) -> bool:
    """Lyapunov's certificate of :func:`solve_care_warm` that ``A - S P`` is stable (see there)."""
    I = _eye(n)
    # (lower=0, clean=1, overwrite_a=1, positional: f2py parses keywords at a cost comparable to a 6 x 6 product)
    _, info = lapack.dpotrf(P - (2.0 * n * (n + 1) * _EPS * math.sqrt(np.vdot(P, P))) * I, 0, 1, 1)
    if info != 0:
        return False
    margin = 8.0 * n * _EPS * den
    if q_min is not None and q_min > r * den + margin:
        return True
    M = Q + PSP
    M -= Res
    _, info = lapack.dpotrf(M - margin * I, 0, 1, 1)
    if info == 0:
        return True
    # M not (safely) positive definite: Q is only semi-definite; the closed loop's eigenvalues decide
    ev = np.linalg.eigvals(A - SP)
    return bool(np.all(np.isfinite(ev)) and ev.real.max() < 0)


_EYE: dict = {}


def _eye(n):
    got = _EYE.get(n)
    if got is None:
        got = _EYE[n] = np.eye(n)
    return got


_LYAP_T: dict = {}


def _lyap_t(n):
    """:func:`_lyap_index` arranged for the warm Newton step: the operator's transpose in C order (so
    that its ``.T`` is the Fortran-ordered operator LAPACK takes without a copy), and the upper triangle."""
    dest, src, m, up, _, full = _lyap_index(n)
    destT = (dest % m) * m + dest // m
    rhs_I = np.zeros((m, m + 1), order="F")  # [right-hand side | I]: the solution and the operator's inverse
    rhs_I[:, 1:] = np.eye(m)
    got = _LYAP_T[n] = (destT, src, m, up, full, rhs_I)
    return got


#: The factors of :meth:`WarmRiccati._predict` as 0-d arrays (never changed).
_FOUR, _SIX = np.array(4.0), np.array(6.0)


class WarmRiccati:
    """The stabilising solutions of a sequence of Riccati equations (eq. 42) with fixed Q and R, warm-started.

    The SDRE controller (eqs. 32-42) solves one equation per step, with
    ``A(x)`` and ``B(x)`` changing little from one step to the next.
    :meth:`solve` takes Newton-Kleinman steps (:func:`solve_care_warm`)
    from a prediction of this step's solution: the quadratic extrapolation
    ``3 P1 - 3 P2 + P3`` through the last three solutions (an error of
    third order in the step along a smooth trajectory at a uniform step),
    else the last solution (too little history); if that start is not
    accepted, from the last solution; if neither is accepted, it solves cold
    (:func:`solve_care`, ``"auto"``) and counts a fallback. The start only
    decides how many Newton steps are needed: every solution returned is
    either a cold one or a warm one that passed the acceptance test of
    :func:`solve_care_warm` for this step's matrices.

    Parameters
    ----------
    Q : ndarray, (n, n)
        Symmetric positive semi-definite (its symmetric part is used).
    R : ndarray, (m, m)
        Symmetric positive definite.
    tol, max_steps
        As in :func:`solve_care_warm`.

    Attributes
    ----------
    history : list of ndarray
        The last (up to) :data:`HISTORY` solutions, oldest first: the warm start of the next :meth:`solve`.
    n_warm : int
        Solves accepted from a warm start.
    n_cold : int
        Cold solves (the first, and every fallback).
    n_fallback : int
        Solves whose warm starts were not accepted (each followed by a cold solve).
    n_chord : int
        Accepted warm solves whose first step was a chord step (:func:`solve_care_warm`).
    K_inv : ndarray or None
        The inverse of the last exact Newton step's Lyapunov operator, for chord steps.
    cool : bool
        An inverse kept for a solve went unused (its start was too far for a chord step): until a
        chord step is taken again, an exact step keeps its inverse only when its own start is close
        enough for a chord step (``keep_slow=False`` of :func:`solve_care_warm`). A sequence moving
        too fast for chord steps (``paper-position``'s 10 s steps) then stops paying for inverses it
        never uses; one that takes them (``docking-6dof``'s 0.04 s steps) keeps them as before.
    last : tuple
        ``("warm", steps, residual)`` or ``("cold", None, None)``: how the last solve went.
    """

    #: Solutions kept for the prediction.
    HISTORY = 4

    def __init__(self, Q, R, tol: float = WARM_ACCEPT_BELOW, max_steps: int = WARM_MAX_STEPS):
        Q = np.asarray(Q, float)
        self.Q = 0.5 * (Q + Q.T)
        self.R = np.asarray(R, float)
        self.q_norm = _fro(self.Q)
        self.q_min = float(np.linalg.eigvalsh(self.Q).min()) if np.all(np.isfinite(self.Q)) else None
        self.tol = float(tol)
        self.max_steps = int(max_steps)
        self.history: list = []
        self._lists: list = []  # the history as lists, made when the state is first asked for
        self.K_inv = None  # the last exact Newton step's Lyapunov operator inverse (chord steps)
        self.cool = False  # an inverse kept went unused: keep none on a merely slow start until a chord step
        self._K_inv_list = None
        self._key = None  # the communication point of the last solve, and the memory from before it
        self._snap = None
        self.n_warm = self.n_cold = self.n_fallback = self.n_chord = 0
        self.last = ("cold", None, None)

    @property
    def P(self):
        """The last solution, or None."""
        return self.history[-1] if self.history else None

    def gain(self, B) -> np.ndarray:
        """``S = B R^-1 B^T`` for this R, as the cold path forms it (:func:`gain_matrix`)."""
        return _gain_matrix(B, self.R)

    def solve(self, A, B, S=None, key=None) -> np.ndarray:
        """The stabilising P for ``(A, B)``: warm when accepted, else cold.

        Parameters
        ----------
        A : ndarray, (n, n)
        B : ndarray, (n, m)
        S : ndarray, (n, n), optional
            :meth:`gain` of B, when the caller has it (a constant B).
        key : float, optional
            The communication point of this solve. Solving again with the key of the last solve
            solves from the memory as it was before that solve, and replaces it: the memory holds one
            solution per communication point, the last one computed there, however often a master
            evaluates the outputs at that point (so two masters that differ only in their extra
            evaluations compute the same bits). Without a key every solve is a new point.

        Raises
        ------
        RiccatiError
            From the cold solve: no stabilising solution (the history is kept).
        """
        if key is not None:
            if key == self._key and self._snap is not None:
                self._restore(self._snap)
            else:
                self._key = key
                self._snap = self._memory()
        h = self.history
        if h:
            if S is None:
                S = _gain_matrix(B, self.R)
            P1 = h[-1]
            got = None
            if len(h) == self.HISTORY:
                P0 = self._predict(h)
                got = solve_care_warm(P0, A, S, self.Q, self.q_norm, self.tol, self.max_steps, self.q_min,
                                      self.K_inv, not self.cool)
            if got is None:
                got = solve_care_warm(P1, A, S, self.Q, self.q_norm, self.tol, self.max_steps, self.q_min,
                                      self.K_inv, not self.cool)
            if got is not None:
                P = got[0]
                self._push(P)
                if got[4]:  # a chord step: the inverses pay
                    self.cool = False
                elif self.K_inv is not None:  # an inverse kept for this solve went unused
                    self.cool = True
                if got[3] is not self.K_inv:
                    self.K_inv, self._K_inv_list = got[3], None
                self.n_warm += 1
                self.n_chord += got[4]
                self.last = ("warm", got[2], got[1])
                return P
            self.n_fallback += 1
        P = solve_care(A, B, self.Q, self.R)
        self.n_cold += 1
        self._push(P)
        self.last = ("cold", None, None)
        return P

    @staticmethod
    def _predict(h):
        """The cubic through the last four solutions, at the next step: ``4 P1 - 6 P2 + 4 P3 - P4``.

        (The factors as 0-d arrays, :data:`_FOUR` and :data:`_SIX`: the same products as by the floats,
        without numpy's conversion of a Python scalar at each call.)"""
        P0 = h[3] + h[1]
        P0 *= _FOUR
        P6 = h[2] * _SIX
        P6 += h[0]
        P0 -= P6
        return P0

    def _push(self, P):
        h, lists = self.history, self._lists
        if len(h) == self.HISTORY:
            del h[0], lists[0]
        h.append(P)
        lists.append(None)

    def _memory(self):
        """Everything a solve changes (the arrays are never changed in place: shallow copies suffice)."""
        return (list(self.history), list(self._lists), self.K_inv, self._K_inv_list,
                self.n_warm, self.n_cold, self.n_fallback, self.n_chord, self.cool)

    def _restore(self, m):
        (h, lists, self.K_inv, self._K_inv_list,
         self.n_warm, self.n_cold, self.n_fallback, self.n_chord, *cool) = m
        self.cool = bool(cool[0]) if cool else False  # a memory from before the flag: False
        self.history, self._lists = list(h), list(lists)

    @staticmethod
    def _json(m):
        """A memory (:meth:`_memory`) as JSON-serialisable data, converting each matrix once."""
        h, lists = m[0], m[1]
        for i, L in enumerate(lists):
            if L is None:
                lists[i] = h[i].tolist()
        K_inv, K_list = m[2], m[3]
        if K_list is None and K_inv is not None:
            K_list = K_inv.tolist()
        return [list(lists), K_list, *m[4:]], K_list

    @staticmethod
    def _from_json(d):
        hist, K_inv, *counts = d
        h = [np.array(P, dtype=float) for P in hist]
        K = None if K_inv is None else np.array(K_inv, dtype=float, order="F")
        return (h, [P.tolist() for P in h], K, None if K is None else K.tolist(), *counts)

    def get_state(self):
        """The warm start's memory and the counters, as JSON-serialisable data (for the FMU state):
        ``[memory, key, memory before the solve at key]``, a memory being ``[history as nested lists,
        K_inv as nested lists or None, n_warm, n_cold, n_fallback, n_chord, cool]``.

        Each matrix is converted once (the arrays are never changed in place): asking for the state at
        every step, as an FMU's ``doStep`` does for its rollback, costs one conversion.
        """
        cur, self._K_inv_list = self._json((self.history, self._lists, self.K_inv, self._K_inv_list,
                                            self.n_warm, self.n_cold, self.n_fallback, self.n_chord, self.cool))
        snap = None
        if self._snap is not None:
            snap, K_list = self._json(self._snap)
            self._snap = self._snap[:3] + (K_list,) + self._snap[4:]
        return [cur, self._key, snap]

    def set_state(self, s):
        """Restore :meth:`get_state`'s data."""
        cur, self._key, snap = s
        self._restore(self._from_json(cur))
        self._snap = None if snap is None else self._from_json(snap)
