"""Quaternions, scalar last: q = [q1, q2, q3, q4] with q4 the scalar part (paper eq. 14).

``D(q)`` (eq. 14) maps vector components from the chaser frame C to the
target frame T: ``v_T = D(q) v_C``. The kinematics (eqs. 15-16) are
``qdot = 1/2 Q(q) omega_C`` with omega_C the angular velocity of C relative
to T, in C components.
"""

from __future__ import annotations

import numpy as np


def cross(a, b) -> np.ndarray:
    """``a x b`` for 3-vectors, the same arithmetic as ``np.cross`` without its generality (hot paths)."""
    a1, a2, a3 = np.asarray(a, float).tolist()
    b1, b2, b3 = np.asarray(b, float).tolist()
    return np.array([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1])


def skew(a) -> np.ndarray:
    """Cross-product matrix (eq. 19): ``skew(a) @ b == cross(a, b)``."""
    return np.array([[0.0, -a[2], a[1]],
                     [a[2], 0.0, -a[0]],
                     [-a[1], a[0], 0.0]])


def dcm(q) -> np.ndarray:
    """Rotation matrix D(q) of eq. (14), chaser frame C to target frame T.

    ``q`` need not be normalised exactly; D is computed from q as given
    (orthogonal to round-off when |q| = 1).
    """
    q1, q2, q3, q4 = q
    return np.array([
        [q1 * q1 - q2 * q2 - q3 * q3 + q4 * q4, 2.0 * (q1 * q2 - q3 * q4), 2.0 * (q1 * q3 + q2 * q4)],
        [2.0 * (q1 * q2 + q3 * q4), -q1 * q1 + q2 * q2 - q3 * q3 + q4 * q4, 2.0 * (q2 * q3 - q1 * q4)],
        [2.0 * (q1 * q3 - q2 * q4), 2.0 * (q2 * q3 + q1 * q4), -q1 * q1 - q2 * q2 + q3 * q3 + q4 * q4],
    ])


def xi(q) -> np.ndarray:
    """The 4x3 matrix Q(q) of eq. (16): ``qdot = 1/2 xi(q) @ omega_C``."""
    q1, q2, q3, q4 = q
    return np.array([[q4, -q3, q2],
                     [q3, q4, -q1],
                     [-q2, q1, q4],
                     [-q1, -q2, -q3]])


def kinematics(q, omega_C) -> np.ndarray:
    """Quaternion rate, eq. (15): ``1/2 Q(q) omega_C``."""
    return 0.5 * (xi(q) @ np.asarray(omega_C, dtype=float))


def multiply(p, q) -> np.ndarray:
    """Quaternion product for scalar-last quaternions, with ``dcm(multiply(p, q)) == dcm(p) @ dcm(q)``.

    (The composition convention matches eq. 14: D(p) maps B to A and D(q)
    maps C to B, so the product maps C to A.)
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pv, ps = p[:3], p[3]
    qv, qs = q[:3], q[3]
    v = ps * qv + qs * pv + np.cross(pv, qv)
    s = ps * qs - pv @ qv
    return np.array([v[0], v[1], v[2], s])


def conjugate(q) -> np.ndarray:
    """Inverse rotation of a unit quaternion."""
    q = np.asarray(q, dtype=float)
    return np.array([-q[0], -q[1], -q[2], q[3]])


def from_dcm(D) -> np.ndarray:
    """Unit quaternion (q4 >= 0) whose :func:`dcm` is ``D`` (Shepperd's method)."""
    D = np.asarray(D, dtype=float)
    tr = np.trace(D)
    cand = np.array([D[0, 0], D[1, 1], D[2, 2], tr])
    i = int(np.argmax(cand))
    if i == 3:
        q4 = 0.5 * np.sqrt(1.0 + tr)
        q = np.array([(D[2, 1] - D[1, 2]), (D[0, 2] - D[2, 0]), (D[1, 0] - D[0, 1]), 0.0]) / (4.0 * q4)
        q[3] = q4
    else:
        j, k = (i + 1) % 3, (i + 2) % 3
        qi = 0.5 * np.sqrt(1.0 + 2.0 * D[i, i] - tr)
        q = np.zeros(4)
        q[i] = qi
        q[j] = (D[j, i] + D[i, j]) / (4.0 * qi)
        q[k] = (D[k, i] + D[i, k]) / (4.0 * qi)
        q[3] = (D[k, j] - D[j, k]) / (4.0 * qi)
    if q[3] < 0:
        q = -q
    return q / np.linalg.norm(q)


def normalize(q) -> np.ndarray:
    """Unit quaternion in the same direction."""
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q)


def canonical(q) -> np.ndarray:
    """The same rotation with q4 >= 0 (the shorter way round)."""
    q = np.asarray(q, dtype=float)
    return -q if q[3] < 0 else q
