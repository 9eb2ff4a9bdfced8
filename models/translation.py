"""Relative translation of the chaser in the target's LVLH frame (paper eqs. 3-6).

Axes: x radial, y along-track, z orbit normal (eq. 3; see :mod:`models.frames`).
State ``x = [x, y, z, xdot, ydot, zdot]`` [m, m/s]; control acceleration
``a = (F + F_dist) / m`` [m/s^2] with F in LVLH components [N].

Two models:

* :func:`nonlinear_rhs`: the exact relative two-body dynamics (eq. 3), valid
  on any Keplerian target orbit provided the exact orbit rate h/r^2 and its
  derivative are used (see :mod:`models.orbit`);
* :func:`cw_rhs` and :func:`cw_solution`: the Clohessy-Wiltshire (Hill)
  linearisation about a circular orbit of rate n (eq. 4) and its closed-form
  solution (eq. 5).
"""

from __future__ import annotations

import math

import numpy as np


def gravity_difference_coefficient(r_T: float, rho: np.ndarray, mu: float) -> tuple[float, float, float]:
    """Coefficients of the exact, cancellation-free gravity difference.

    With r_C = |r_T e_x + rho| and k = mu / r_C^3, the radial gravity
    difference is ``mu / r_T^2 - k (r_T + x) = c * s - k x`` where
    ``s = (2 r_T + x) x + y^2 + z^2 = r_C^2 - r_T^2`` and
    ``c = mu r_T (r_C^2 + r_C r_T + r_T^2) / (r_T^3 r_C^3 (r_C + r_T))``.
    This form has no cancellation at small separations.

    Returns
    -------
    k, c, r_C : float
    """
    x, y, z = rho[0], rho[1], rho[2]
    rx = r_T + x
    r_C = math.sqrt(rx * rx + y * y + z * z)
    k = mu / (r_C * r_C * r_C)
    c = mu * r_T * (r_C * r_C + r_C * r_T + r_T * r_T) / (r_T ** 3 * r_C ** 3 * (r_C + r_T))
    return k, c, r_C


def nonlinear_rhs_list(state, r_T: float, omega: float, omegadot: float, mu: float,
                       accel=(0.0, 0.0, 0.0)) -> list:
    """:func:`nonlinear_rhs` on and to sequences of floats (the same arithmetic, no array)."""
    x, y, z, vx, vy, vz = state
    rx = r_T + x
    r_C = math.sqrt(rx * rx + y * y + z * z)
    k = mu / (r_C * r_C * r_C)
    c = mu * r_T * (r_C * r_C + r_C * r_T + r_T * r_T) / (r_T ** 3 * r_C ** 3 * (r_C + r_T))
    s = (2.0 * r_T + x) * x + y * y + z * z
    w2 = omega * omega
    return [vx, vy, vz,
            2.0 * omega * vy + omegadot * y + w2 * x + c * s - k * x + accel[0],
            -2.0 * omega * vx - omegadot * x + w2 * y - k * y + accel[1],
            -k * z + accel[2]]


def nonlinear_rhs(state, r_T: float, omega: float, omegadot: float, mu: float,
                  accel=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Exact nonlinear relative dynamics (eq. 3).

    Parameters
    ----------
    state : array_like, shape (6,)
        ``[x, y, z, xdot, ydot, zdot]`` [m, m/s].
    r_T : float
        Target orbit radius [m].
    omega, omegadot : float
        Exact orbit rate [rad/s] and its derivative [rad/s^2].
    mu : float
        Gravitational parameter [m^3/s^2].
    accel : array_like, shape (3,)
        Non-gravitational acceleration of the chaser (control + disturbance)
        minus that of the target, LVLH [m/s^2].

    Returns
    -------
    ndarray, shape (6,)
        Time derivative of the state (:func:`nonlinear_rhs_list`; the gravity
        difference as :func:`gravity_difference_coefficient` gives it).
    """
    return np.array(nonlinear_rhs_list(np.asarray(state, float).tolist(), float(r_T), float(omega),
                                       float(omegadot), float(mu), np.asarray(accel, float).tolist()))


def cw_rhs_list(state, n: float, accel=(0.0, 0.0, 0.0)) -> list:
    """:func:`cw_rhs` on and to sequences of floats."""
    x, y, z, vx, vy, vz = state
    return [vx, vy, vz,
            3.0 * n * n * x + 2.0 * n * vy + accel[0],
            -2.0 * n * vx + accel[1],
            -n * n * z + accel[2]]


def cw_rhs(state, n: float, accel=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Clohessy-Wiltshire dynamics about a circular orbit of rate ``n`` (eq. 4, eq. 3 axes).

    ``xddot = 3 n^2 x + 2 n ydot + ax``, ``yddot = -2 n xdot + ay``,
    ``zddot = -n^2 z + az``.
    """
    return np.array(cw_rhs_list(np.asarray(state, float).tolist(), float(n), np.asarray(accel, float).tolist()))


def cw_matrix(n: float) -> np.ndarray:
    """The constant system matrix of the CW model (eq. 43, in eq. 3 axes)."""
    A = np.zeros((6, 6))
    A[0:3, 3:6] = np.eye(3)
    A[3, 0] = 3.0 * n * n
    A[3, 4] = 2.0 * n
    A[4, 3] = -2.0 * n
    A[5, 2] = -n * n
    return A


def cw_stm(n: float, t: float) -> np.ndarray:
    """State transition matrix of the CW model: ``x(t) = Phi(t) x(0)`` (eq. 5).

    Closed form (e.g. Vallado, *Fundamentals of Astrodynamics*, sec. 6.8,
    with x radial, y along-track, z normal).
    """
    c, s = math.cos(n * t), math.sin(n * t)
    nt = n * t
    return np.array([
        [4.0 - 3.0 * c, 0.0, 0.0, s / n, 2.0 * (1.0 - c) / n, 0.0],
        [6.0 * (s - nt), 1.0, 0.0, -2.0 * (1.0 - c) / n, (4.0 * s - 3.0 * nt) / n, 0.0],
        [0.0, 0.0, c, 0.0, 0.0, s / n],
        [3.0 * n * s, 0.0, 0.0, c, 2.0 * s, 0.0],
        [-6.0 * n * (1.0 - c), 0.0, 0.0, -2.0 * s, 4.0 * c - 3.0, 0.0],
        [0.0, 0.0, -n * s, 0.0, 0.0, c],
    ])


def cw_solution(state0, n: float, t: float) -> np.ndarray:
    """Closed-form free CW motion from ``state0`` after time ``t`` (eq. 5)."""
    return cw_stm(n, t) @ np.asarray(state0, dtype=float)


def cw_drift_free_ydot(x0: float, n: float) -> float:
    """Along-track velocity that cancels the secular drift of eq. (5b).

    In the eq. (3) axes the condition is ``ydot0 = -2 n x0`` (the paper's
    eq. 6 is written for its other labelling).
    """
    return -2.0 * n * x0
