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
``"auto"`` (default)
    The eigenvector basis when it is well conditioned, otherwise the Schur
    basis. Same P either way.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from .errors import RiccatiError

#: Basis condition number above which ``"auto"`` switches to the Schur basis.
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
    S = B @ np.linalg.solve(np.asarray(R, float), np.asarray(B, float).T)
    res0 = riccati_residual(P, A, B, Q, R)
    for _ in range(steps):
        Ak = A - S @ P
        Res = P @ A + A.T @ P - P @ S @ P + Q
        X = sla.solve_continuous_lyapunov(Ak.T, -Res)
        Pn = P + 0.5 * (X + X.T)
        res = riccati_residual(Pn, A, B, Q, R)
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
    method : {"auto", "eigen", "schur"}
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
    P = _solve(A, B, Q, R, method)
    if refine and riccati_residual(P, A, B, Q, R) > REFINE_ABOVE:
        P = newton_refine(P, A, B, Q, R)
    return P


def _solve(A, B, Q, R, method):
    if method == "schur":
        return solve_schur(A, B, Q, R)[0]
    if method == "eigen":
        return solve_eigen(A, B, Q, R)[0]
    if method != "auto":
        raise ValueError(f"unknown Riccati method {method!r}; use 'auto', 'eigen' or 'schur'")
    H = hamiltonian(A, B, Q, R)
    try:
        P, c = solve_eigen(A, B, Q, R, H)
        if c <= COND_LIMIT:
            return P
    except RiccatiError as exc:
        if "needed" in str(exc):
            raise
    return solve_schur(A, B, Q, R, H)[0]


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
