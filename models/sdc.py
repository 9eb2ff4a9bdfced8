"""State-dependent coefficient (SDC) factorisations ``f(x) = A(x) x`` (paper eqs. 37, 43-58).

The SDRE controller (eq. 42) needs ``xdot = A(x) x + B(x) u`` with ``A(x) x``
*equal* to the drift ``f(x)``. The forms here are exact to round-off for
every state (checked by property tests); the paper's own forms (44) and
(57)-(58) are provided as :func:`paper_position_A` and :func:`paper_attitude_AB`
only to measure how far they are from the dynamics (see
:func:`sdc_residual`).

Position (eq. 3 axes: x radial, y along-track, z normal)
--------------------------------------------------------
State ``[x, y, z, xdot, ydot, zdot]``. The gravity difference is factored
through ``r_C^2 - r_T^2 = (2 r_T + x) x + y^2 + z^2`` (no cancellation), see
:func:`models.translation.gravity_difference_coefficient`. At x = 0 the
factorisation equals the Jacobian (so the SDRE gain at the origin equals the
LQR gain of the linearisation).

Attitude
--------
State ``[q1, q2, q3, w1, w2, w3]`` (eq. 59) with ``q4 = +sqrt(1 - |q_v|^2)``
and a non-rotating target (eqs. 49-51), control ``u = tau``, the torque on
the chaser body in C (with wheels, ``tau = -hdot_w``; the wheel momentum
``h_w`` enters as a coefficient, as in the paper, which keeps (A, B)
controllable):

* ``qdot_v = -1/2 skew(omega_C) q_v + 1/2 q4 D^T w``  (eq. 53; the paper's eq. 57
  omits the factor 1/2),
* ``wdot = D I_C^-1 [-skew(omega_C) I_C D^T + skew(h_w) D^T] w + D I_C^-1 tau``,

with ``omega_C = D^T w``.
"""

from __future__ import annotations

import math

import numpy as np

from .quaternion import dcm, skew
from .translation import gravity_difference_coefficient, nonlinear_rhs


# --------------------------------------------------------------------------
# Position
# --------------------------------------------------------------------------
def position_A(x, r_T: float, omega: float, omegadot: float, mu: float) -> np.ndarray:
    """Exact SDC matrix of the elliptic relative translation (replaces eq. 44)."""
    x0, x1, x2 = float(x[0]), float(x[1]), float(x[2])
    k, c, _ = gravity_difference_coefficient(r_T, (x0, x1, x2), mu)
    w2 = omega * omega
    # [[0, I], [G, C]]: the constant entries from a template, the others set (a copy and eight stores cost
    # less than an array made from nested lists)
    A = _POSITION_A0.copy()
    a = A.reshape(36)
    a[18] = w2 - k + c * (2.0 * r_T + x0)
    a[19] = omegadot + c * x1
    a[20] = c * x2
    a[22] = 2.0 * omega
    a[24] = -omegadot
    a[25] = w2 - k
    a[27] = -2.0 * omega
    a[32] = -k
    return A


_POSITION_A0 = np.zeros((6, 6))
_POSITION_A0[0, 3] = _POSITION_A0[1, 4] = _POSITION_A0[2, 5] = 1.0
_POSITION_A0.flags.writeable = False  # the template (its copies are writable)


def position_B(mass: float) -> np.ndarray:
    """Control matrix of the translation, eq. (45): ``[0; I/m]`` (u = F in N)."""
    B = np.zeros((6, 3))
    B[3:6, :] = np.eye(3) / mass
    return B


def position_f(x, r_T, omega, omegadot, mu) -> np.ndarray:
    """The drift f(x) of eq. (3) (zero control), for residual checks."""
    return nonlinear_rhs(x, r_T, omega, omegadot, mu)


#: Permutation from the eq. (3) axes (x radial, y along, z normal) to the
#: axes of the paper's eqs. (4), (44), (65): (x along, y normal, z radial).
_P_EQ3_TO_PAPER = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=float)


def paper_position_A(x_eq3, r_T, omega, omegadot, mu) -> np.ndarray:
    """The paper's eq. (44) as printed (its z-radial axes), mapped to eq. (3) axes.

    Returned in the eq. (3) state ordering so that ``A @ x`` can be compared
    with :func:`position_f` directly. Note ``r_c`` in eq. (44) is the chaser's
    orbit radius.
    """
    P = np.zeros((6, 6))
    P[0:3, 0:3] = _P_EQ3_TO_PAPER
    P[3:6, 3:6] = _P_EQ3_TO_PAPER
    xp = P @ np.asarray(x_eq3, float)
    # r_c from the paper's (x along, y normal, z radial) coordinates
    r_c = math.sqrt((r_T + xp[2]) ** 2 + xp[0] ** 2 + xp[1] ** 2)
    g = mu / r_c ** 3
    w = omega
    Ap = np.zeros((6, 6))
    Ap[0, 3] = Ap[1, 4] = Ap[2, 5] = 1.0
    Ap[3, 0] = -g + w * w
    Ap[3, 2] = omegadot
    Ap[3, 5] = 2.0 * w
    Ap[4, 1] = -g
    Ap[5, 0] = -omegadot
    Ap[5, 2] = w * w + 2.0 * g
    Ap[5, 3] = -2.0 * w
    return P.T @ Ap @ P


# --------------------------------------------------------------------------
# Attitude
# --------------------------------------------------------------------------
def attitude_quaternion(x) -> np.ndarray:
    """Full quaternion from the SDRE attitude state ``[q1, q2, q3, ...]`` (q4 >= 0)."""
    qv = np.asarray(x[0:3], float)
    s = 1.0 - float(qv @ qv)
    q4 = math.sqrt(s) if s > 0.0 else 0.0
    return np.array([qv[0], qv[1], qv[2], q4])


def _mm(X, Y):
    """The product of two 3 x 3 matrices given as nested lists of floats (row-major), as a nested list."""
    (x00, x01, x02), (x10, x11, x12), (x20, x21, x22) = X
    (y00, y01, y02), (y10, y11, y12), (y20, y21, y22) = Y
    return [[x00 * y00 + x01 * y10 + x02 * y20, x00 * y01 + x01 * y11 + x02 * y21, x00 * y02 + x01 * y12 + x02 * y22],
            [x10 * y00 + x11 * y10 + x12 * y20, x10 * y01 + x11 * y11 + x12 * y21, x10 * y02 + x11 * y12 + x12 * y22],
            [x20 * y00 + x21 * y10 + x22 * y20, x20 * y01 + x21 * y11 + x22 * y21, x20 * y02 + x21 * y12 + x22 * y22]]


def attitude_AB(x, I_C, I_C_inv, h_w=None) -> tuple[np.ndarray, np.ndarray]:
    """Exact SDC pair (A, B) of the relative attitude (replaces eqs. 52-58).

    Parameters
    ----------
    x : array_like, shape (6,)
        ``[q1, q2, q3, w1, w2, w3]``, |q_v| <= 1.
    I_C, I_C_inv : ndarray, shape (3, 3)
        Chaser inertia and inverse.
    h_w : array_like, shape (3,), optional
        Wheel momentum in C [N.m.s]; ``None`` or zeros without wheels.

    Notes
    -----
    Built in scalar float arithmetic on the 3 x 3 blocks (numpy's per-call
    cost dominates at this size) and made into arrays once at the end.
    """
    q1, q2, q3, w1, w2, w3 = np.asarray(x, dtype=float).tolist()
    s = 1.0 - (q1 * q1 + q2 * q2 + q3 * q3)
    q4 = math.sqrt(s) if s > 0.0 else 0.0
    # D(q), eq. (14), and its transpose
    D = [[q1 * q1 - q2 * q2 - q3 * q3 + q4 * q4, 2.0 * (q1 * q2 - q3 * q4), 2.0 * (q1 * q3 + q2 * q4)],
         [2.0 * (q1 * q2 + q3 * q4), -q1 * q1 + q2 * q2 - q3 * q3 + q4 * q4, 2.0 * (q2 * q3 - q1 * q4)],
         [2.0 * (q1 * q3 - q2 * q4), 2.0 * (q2 * q3 + q1 * q4), -q1 * q1 - q2 * q2 + q3 * q3 + q4 * q4]]
    Dt = [list(c) for c in zip(*D)]
    a, b, c = (r[0] * w1 + r[1] * w2 + r[2] * w3 for r in Dt)  # omega_C = D^T w
    DIi = _mm(D, np.asarray(I_C_inv, dtype=float).tolist())
    # M = -skew(omega_C) I_C (+ skew(h_w))
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = np.asarray(I_C, dtype=float).tolist()
    M = [[c * i10 - b * i20, c * i11 - b * i21, c * i12 - b * i22],
         [a * i20 - c * i00, a * i21 - c * i01, a * i22 - c * i02],
         [b * i00 - a * i10, b * i01 - a * i11, b * i02 - a * i12]]
    if h_w is not None:
        h1, h2, h3 = np.asarray(h_w, dtype=float).tolist()
        M[0][1] -= h3
        M[0][2] += h2
        M[1][0] += h3
        M[1][2] -= h1
        M[2][0] -= h2
        M[2][1] += h1
    W = _mm(_mm(DIi, M), Dt)
    hq = 0.5 * q4
    z3 = [0.0, 0.0, 0.0]
    A = np.array([[0.0, 0.5 * c, -0.5 * b, hq * Dt[0][0], hq * Dt[0][1], hq * Dt[0][2]],
                  [-0.5 * c, 0.0, 0.5 * a, hq * Dt[1][0], hq * Dt[1][1], hq * Dt[1][2]],
                  [0.5 * b, -0.5 * a, 0.0, hq * Dt[2][0], hq * Dt[2][1], hq * Dt[2][2]],
                  z3 + W[0], z3 + W[1], z3 + W[2]])
    B = np.array([z3, z3, z3, DIi[0], DIi[1], DIi[2]])
    return A, B


def attitude_f(x, I_C, I_C_inv, h_w=None) -> np.ndarray:
    """The drift f(x) of the 6-state attitude model (non-rotating target, zero torque)."""
    q = attitude_quaternion(x)
    D = dcm(q)
    w = np.asarray(x[3:6], float)
    wC = D.T @ w
    H = I_C @ wC + (np.zeros(3) if h_w is None else np.asarray(h_w, float))
    wdot = D @ (I_C_inv @ (-np.cross(wC, H)))
    qv, q4 = q[0:3], q[3]
    qdot = 0.5 * (q4 * wC + np.cross(qv, wC))
    return np.concatenate((qdot, wdot))


def paper_attitude_AB(x, I_C, I_C_inv, I_T, I_T_inv, h_w=None, wheels=False):
    """The paper's eqs. (56)-(58) as printed, for comparison only."""
    q = attitude_quaternion(x)
    D = dcm(q)
    Dt = D.T
    w = np.asarray(x[3:6], float)
    wC = Dt @ w
    CO = -skew(D @ I_C_inv @ Dt @ w) @ I_C @ Dt
    hw = np.zeros(3) if h_w is None else np.asarray(h_w, float)
    FO = I_T_inv @ skew(hw) @ I_T @ D @ I_C_inv @ Dt
    GO = (-1.0 if wheels else 1.0) * D @ I_C_inv
    A = np.zeros((6, 6))
    A[0:3, 0:3] = -skew(wC)
    A[0:3, 3:6] = q[3] * Dt
    A[3:6, 3:6] = FO + CO
    B = np.zeros((6, 3))
    B[3:6, :] = GO
    return A, B


def sdc_residual(A, x, f) -> float:
    """Relative residual ``|A x - f| / |f|`` (absolute when f = 0)."""
    r = A @ np.asarray(x, float) - f
    nf = float(np.linalg.norm(f))
    return float(np.linalg.norm(r)) / nf if nf > 0 else float(np.linalg.norm(r))
