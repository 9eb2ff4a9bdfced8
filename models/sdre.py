"""SDRE controllers for relative position and relative attitude (paper eqs. 30-62).

At each call the controller builds the SDC pair A(x), B(x) (:mod:`models.sdc`),
solves the algebraic Riccati equation (eq. 42) and returns
``u = -R^-1 B^T P x``, then applies the control constraint (eq. 62).

With the default ``method="auto"`` the equation is solved warm
(:class:`models.riccati.WarmRiccati`): Newton-Kleinman steps from the previous
steps' solutions, accepted at the cold solver's residual bound and with a
certificate that the solution is the stabilising one, else the cold solve
from the Hamiltonian's stable invariant subspace (eqs. 60-61,
:func:`models.riccati.solve_care`), counted in ``WarmRiccati.n_fallback``. The
explicit methods (``"eigen"``, ``"schur"``) solve cold at every step. The
warm-start memory is part of :meth:`_SDREBase.get_state` (the FMU state).

Control constraint (eq. 62)
---------------------------
Per axis, ``|u_i| <= u_max``. A raw command beyond ``u_max`` is replaced by
``+-u_max`` (saturation). The paper's rule is that the weights must be chosen
so that the raw command stays within ``10 u_max``; a raw command beyond that
is *reported* (``ControlResult.over_10x`` and the controller's counter
``n_over_10x``), not hidden, since it means Q and R need redesign.
``u_max = 0`` means unconstrained.

Fallback
--------
If no stabilising Riccati solution exists at some state, the controller uses
the last gain that was valid (``riccati_ok = False`` in the result); without
any previous gain it raises :class:`~models.errors.RiccatiError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ParameterError, RiccatiError
from .riccati import WarmRiccati, solve_care
from .sdc import attitude_AB, position_A, position_B


@dataclass(frozen=True)
class ControlResult:
    """One controller evaluation.

    Attributes
    ----------
    u : ndarray (3,)
        Applied (constrained) command [N or N.m].
    u_raw : ndarray (3,)
        Unconstrained SDRE command.
    riccati_ok : bool
        False when the stabilising solution did not exist and the last valid
        gain was used instead.
    saturated : bool
        Some axis was clipped at u_max.
    over_10x : bool
        Some raw axis exceeded 10 u_max (eq. 62: the weights need redesign).
    """

    u: np.ndarray
    u_raw: np.ndarray
    riccati_ok: bool
    saturated: bool
    over_10x: bool


def _result(u, u_raw, riccati_ok, saturated, over_10x, _new=object.__new__, _cls=ControlResult):
    """``ControlResult(u, u_raw, riccati_ok, saturated, over_10x)``, made without the frozen dataclass's
    ``__init__`` (one ``object.__setattr__`` per field): the same fields in the instance's ``__dict__``."""
    r = _new(_cls)
    r.__dict__.update(u=u, u_raw=u_raw, riccati_ok=riccati_ok, saturated=saturated, over_10x=over_10x)
    return r


def saturate(u_raw, u_max: float) -> tuple[np.ndarray, bool, bool]:
    """Per-axis constraint of eq. (62): ``(u, saturated, over_10x)``; ``u_max = 0`` is unlimited."""
    u_raw = np.asarray(u_raw, dtype=float)
    if u_max <= 0:
        return u_raw.copy(), False, False
    if u_raw.shape == (3,):  # a command within the limit (the common case), in scalar arithmetic: a NaN fails
        u0, u1, u2 = u_raw.tolist()  # every comparison and goes on to the element-wise path
        if abs(u0) <= u_max and abs(u1) <= u_max and abs(u2) <= u_max:
            return u_raw.copy(), False, False
    a = np.abs(u_raw)
    top = float(a.max())
    if top <= u_max:  # within the limit (the common case): one comparison
        return u_raw.copy(), False, False
    if top > u_max:
        return np.clip(u_raw, -u_max, u_max), True, top > 10.0 * u_max
    return np.clip(u_raw, -u_max, u_max), bool(np.any(a > u_max)), bool(np.any(a > 10.0 * u_max))  # a NaN


def check_weights(Q, R, n, m, qname="Q", rname="R"):
    """Validate weights: Q symmetric positive semi-definite (n x n), R symmetric positive definite (m x m)."""
    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    if Q.shape != (n, n) or not np.all(np.isfinite(Q)):
        raise ParameterError(qname, Q.tolist(), f"must be a finite {n}x{n} matrix")
    if R.shape != (m, m) or not np.all(np.isfinite(R)):
        raise ParameterError(rname, R.tolist(), f"must be a finite {m}x{m} matrix")
    if not np.allclose(Q, Q.T, rtol=1e-12, atol=0):
        raise ParameterError(qname, Q.tolist(), "must be symmetric")
    if not np.allclose(R, R.T, rtol=1e-12, atol=0):
        raise ParameterError(rname, R.tolist(), "must be symmetric")
    if np.linalg.eigvalsh(Q).min() < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ParameterError(qname, Q.tolist(), "must be positive semi-definite")
    if np.linalg.eigvalsh(R).min() <= 0:
        raise ParameterError(rname, R.tolist(), "must be positive definite")
    return Q, R


def check_inertia(name, I):
    """Validate an inertia matrix: finite, 3x3, symmetric, positive definite and invertible [kg.m^2]."""
    I = np.asarray(I, dtype=float)
    if I.shape != (3, 3) or not np.all(np.isfinite(I)):
        raise ParameterError(name, np.asarray(I).tolist(), "must be a finite 3x3 matrix")
    if not np.allclose(I, I.T, rtol=1e-12, atol=1e-12 * np.abs(I).max()):
        raise ParameterError(name, I.tolist(), "must be symmetric")
    ev = np.linalg.eigvalsh(I)
    if ev.min() <= 0:
        raise ParameterError(name, I.tolist(), "must be positive definite")
    if not ev.min() > ev.max() * np.finfo(float).eps:
        raise ParameterError(name, I.tolist(), f"must be invertible in floating point (eigenvalues {ev.min():.3g} "
                             f"to {ev.max():.3g}: its inverse overflows or is round-off)")
    return I


#: 0.5 as a 0-d array: the same products as by the float, without numpy's conversion of a Python scalar.
_HALF = np.array(0.5)


def _norm(q):
    """``np.linalg.norm(q)`` of a real float array, as it computes it (``sqrt(x.dot(x))`` of the raveled
    array), without its per-call checks."""
    q = q.ravel(order="K")
    return math.sqrt(q.dot(q))


class _SDREBase:
    """What the position and attitude controllers share: the weights, the Riccati solve, the gain, eq. (62).

    Parameters
    ----------
    Q, R : ndarray
        Weights of eq. (30) (validated by :func:`check_weights`).
    u_max : float
        Per-axis limit of eq. (62); 0 = unlimited.
    method : {"auto", "eigen", "schur"}
        Riccati solver; ``"auto"`` is warm-started when ``warm``.
    n : int
        State dimension.
    warm : bool
        Warm-start the ``"auto"`` solves (:class:`models.riccati.WarmRiccati`).

    Attributes
    ----------
    riccati : WarmRiccati or None
        The warm-started solver and its counters (``n_warm``, ``n_cold``, ``n_fallback``, ``n_chord``).
    n_fallback : int
        Steps without a stabilising solution (the last valid gain held).
    n_over_10x : int
        Steps whose raw command exceeded 10 u_max (eq. 62).
    """

    def __init__(self, Q, R, u_max, method, n, warm=True):
        self.Q, self.R = check_weights(Q, R, n, 3)
        if not (math.isfinite(u_max) and u_max >= 0):
            raise ParameterError("u_max", u_max, "must be finite and >= 0 (0 = unlimited)")
        self.u_max = float(u_max)
        self.method = method
        self.R_inv = np.linalg.inv(self.R)
        self.K_last: np.ndarray | None = None
        self.n_over_10x = 0
        self.n_fallback = 0
        #: The warm-started solver (``method="auto"`` with ``warm``), else None: every solve cold.
        self.riccati = WarmRiccati(self.Q, self.R) if (warm and method == "auto") else None
        self._of = self._S = self._RiBt = None
        self._K_list = None

    def _constants(self, B):
        """``(B R^-1 B^T, R^-1 B^T)`` of a constant B (:meth:`models.riccati.WarmRiccati.gain`, and the gain's
        left factor), made again whenever B is another object (B is never changed in place)."""
        if B is not self._of:
            self._S = None if self.riccati is None else self.riccati.gain(B)
            self._RiBt = self.R_inv @ B.T
            self._of = B
        return self._S, self._RiBt

    def _riccati(self, A, B, constant_B=False):
        """The stabilising P of eq. (42) at this state: warm-started (:class:`models.riccati.WarmRiccati`) or cold."""
        if self.riccati is None:
            return solve_care(A, B, self.Q, self.R, self.method)
        return self.riccati.solve(A, B, self._constants(B)[0] if constant_B else None)

    def _solve(self, A, B, x, constant_B=False, key=None) -> ControlResult:
        ok = True
        try:
            if constant_B:
                S, RiBt = (self._S, self._RiBt) if B is self._of else self._constants(B)
            else:
                RiBt = self.R_inv.dot(B.T)
                S = None
                if self.riccati is not None:  # B R^-1 B^T from the gain's factor, symmetric
                    S = B.dot(RiBt)
                    S = S + S.T  # the same sums as in place, without numpy's copy of the overlapping S.T
                    S *= _HALF
            # the same solve as _riccati (ndarray.dot: for these small matrices @ costs as much as the product)
            P = (solve_care(A, B, self.Q, self.R, self.method) if self.riccati is None
                 else self.riccati.solve(A, B, S, key))
            K = RiBt.dot(P)
            self.K_last = K
            self._K_list = None
        except RiccatiError:
            if self.K_last is None:
                raise
            ok = False
            self.n_fallback += 1
            K = self.K_last
        u_raw = -K.dot(x)
        u_max = self.u_max
        if u_max <= 0:  # unlimited
            return _result(u_raw.copy(), u_raw, ok, False, False)
        if u_raw.shape == (3,):  # within the limit (the common case): saturate()'s scalar test
            u0, u1, u2 = u_raw.tolist()
            if abs(u0) <= u_max and abs(u1) <= u_max and abs(u2) <= u_max:
                return _result(u_raw.copy(), u_raw, ok, False, False)
        u, sat, over = saturate(u_raw, u_max)
        if over:
            self.n_over_10x += 1
        return _result(u, u_raw, ok, sat, over)

    def get_state(self):
        """Everything that determines future outputs, as JSON-serialisable data (for the FMU state):
        ``(K_last as nested lists or None, n_over_10x, n_fallback, warm)``, ``warm`` the warm start's memory
        (:meth:`models.riccati.WarmRiccati.get_state`) or None. (``K_last`` is never changed in place: its
        list is made once.)"""
        K = self._K_list
        if K is None and self.K_last is not None:
            K = self._K_list = self.K_last.tolist()
        return (K, self.n_over_10x, self.n_fallback, None if self.riccati is None else self.riccati.get_state())

    def set_state(self, s):
        """Restore :meth:`get_state`'s data (a state without the warm start's memory makes the next solve cold)."""
        K, self.n_over_10x, self.n_fallback = s[:3]
        self.K_last = None if K is None else np.array(K, dtype=float)
        self._K_list = None
        if self.riccati is not None:
            warm = s[3] if len(s) > 3 else None
            if warm is None:  # a state without the warm start's memory: the next solve is cold
                self.riccati.set_state([[[], None, 0, 0, 0, 0], None, None])
            else:
                self.riccati.set_state(warm)


class SDREPositionController(_SDREBase):
    """SDRE relative-position controller on the exact elliptic SDC model.

    Parameters
    ----------
    mass : float
        Chaser mass used by the controller [kg].
    Q : ndarray (6, 6)
        State weight (eq. 70: diag(0.01 I3, 0.001 I3)).
    R : ndarray (3, 3)
        Control weight (eq. 70: 1e4 I3), u = F in N.
    F_max : float
        Per-axis force limit [N]; 0 = unlimited.
    method : {"auto", "eigen", "schur"}
        Riccati solver (:func:`models.riccati.solve_care`).
    """

    def __init__(self, mass, Q, R, F_max=0.0, method="auto"):
        if not (math.isfinite(mass) and mass > 0):
            raise ParameterError("mass", mass, "must be finite and > 0")
        super().__init__(Q, R, F_max, method, 6)
        self.mass = float(mass)
        self.B = position_B(self.mass)

    def command(self, x, r_T, omega, omegadot, mu, key=None) -> ControlResult:
        """Force command [N, LVLH] for the relative state ``x = [r, v]`` and navigation data.

        ``key``: the communication point, if any (:meth:`models.riccati.WarmRiccati.solve`).
        """
        x = np.asarray(x, dtype=float)
        A = position_A(x, r_T, omega, omegadot, mu)
        return self._solve(A, self.B, x, True, key)


class SDREAttitudeController(_SDREBase):
    """SDRE relative-attitude controller (non-rotating target, eqs. 49-59).

    Parameters
    ----------
    I_C : ndarray (3, 3)
        Chaser inertia used by the controller [kg.m^2].
    Q : ndarray (6, 6)
        State weight on ``[q1, q2, q3, w]`` (eq. 71: 1000 I6; eq. 72: 100 I6).
    R : ndarray (3, 3)
        Control weight (0.1 I3).
    tau_max : float
        Per-axis torque limit [N.m]; 0 = unlimited.
    wheels : bool
        Include the wheel momentum h_w in A(x) (eq. 52's FO term).
    """

    def __init__(self, I_C, Q, R, tau_max=0.0, wheels=False, method="auto"):
        self.I_C = check_inertia("I_C", I_C)
        self.I_C_inv = np.linalg.inv(self.I_C)
        super().__init__(Q, R, tau_max, method, 6)
        self.wheels = bool(wheels)

    def command(self, q, w, h_w=None, key=None) -> ControlResult:
        """Torque command [N.m, chaser frame] for quaternion ``q`` (4) and relative rate ``w`` (3, T frame).

        ``key``: the communication point, if any (:meth:`models.riccati.WarmRiccati.solve`).
        """
        q = np.asarray(q, dtype=float)
        return self._command(q, _norm(q), w, h_w, key)

    def _command(self, q, n, w, h_w, key):
        """:meth:`command` for a float array ``q`` of norm ``n`` (:func:`_norm`)."""
        if q.shape == (4,) and n != 0.0:  # in scalar arithmetic: the same divisions and signs as the arrays'
            q0, q1, q2, q3 = q.tolist()
            q0, q1, q2, q3 = q0 / n, q1 / n, q2 / n, q3 / n
            w0, w1, w2 = np.asarray(w, dtype=float).tolist()
            x = (np.array([-q0, -q1, -q2, w0, w1, w2]) if q3 < 0 else np.array([q0, q1, q2, w0, w1, w2]))
        else:
            q = q / n
            if q[3] < 0:
                q = -q
            x = np.concatenate((q[0:3], np.asarray(w, dtype=float)))
        A, B = attitude_AB(x, self.I_C, self.I_C_inv, h_w if self.wheels else None)
        return self._solve(A, B, x, False, key)
