"""The target's LVLH frame and the chaser's inertial state (paper eqs. 63-67).

Axes (the paper's eq. 3 convention, used everywhere in this project)
-------------------------------------------------------------------
* x: radial, along O_r = r_T / |r_T| (away from the Earth),
* y: along-track, O_theta = O_h x O_r,
* z: orbit normal, O_h = h_T / |h_T| with h_T = r_T x rdot_T (eq. 64).

The relative position is rho = r_C - r_T expressed in these axes. (The
paper's eqs. 4, 44 and 65 use a z-radial, x-along-track, y-normal labelling
instead; Table 1 is applied here in the eq. 3 axes.)

Erratum, eq. (67)
-----------------
The paper's eq. (67) mixes the two labellings and repeats a unit vector. The
correct chaser velocity, derived from r_C = (r_T + x) O_r + y O_theta + z O_h
with dO_r/dt = omega O_theta, dO_theta/dt = -omega O_r, dO_h/dt = 0, is::

    v_C = (rdot_T + xdot - omega y) O_r + (omega (r_T + x) + ydot) O_theta + zdot O_h

which :func:`relative_to_eci` implements (as v_T + C^T (rhodot + w x rho)).
"""

from __future__ import annotations

import math

import numpy as np

from .quaternion import cross


def lvlh_basis(r_T: np.ndarray, v_T: np.ndarray) -> np.ndarray:
    """Rotation matrix from ECI to LVLH: its rows are O_r, O_theta, O_h (eq. 63)."""
    r_T = np.asarray(r_T, dtype=float)
    v_T = np.asarray(v_T, dtype=float)
    o_r = r_T / np.linalg.norm(r_T)
    h = cross(r_T, v_T)
    o_h = h / np.linalg.norm(h)
    o_t = cross(o_h, o_r)
    return np.vstack((o_r, o_t, o_h))


def lvlh_rate(r_T: np.ndarray, v_T: np.ndarray) -> np.ndarray:
    """Angular velocity of the LVLH frame w.r.t. ECI, in LVLH [rad/s]: [0, 0, h/r^2]."""
    r_T = np.asarray(r_T, dtype=float)
    h = np.linalg.norm(cross(r_T, v_T))
    return np.array([0.0, 0.0, h / float(r_T @ r_T)])


def relative_to_eci_list(r_T, v_T, rho, rhodot) -> tuple[list, list]:
    """:func:`relative_to_eci` on and to sequences of 3 floats (scalar arithmetic, no array)."""
    x, y, z = r_T
    vx, vy, vz = v_T
    nr = math.sqrt(x * x + y * y + z * z)
    o1, o2, o3 = x / nr, y / nr, z / nr  # O_r
    h1, h2, h3 = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx  # h_T = r_T x v_T
    nh = math.sqrt(h1 * h1 + h2 * h2 + h3 * h3)
    n1, n2, n3 = h1 / nh, h2 / nh, h3 / nh  # O_h
    t1, t2, t3 = n2 * o3 - n3 * o2, n3 * o1 - n1 * o3, n1 * o2 - n2 * o1  # O_theta = O_h x O_r
    w = nh / (x * x + y * y + z * z)  # the LVLH rate about O_h
    a, b, c = rho
    da, db, dc = rhodot
    # rhodot + w x rho, with w = [0, 0, w]
    ua, ub, uc = da + (0.0 * c - w * b), db + (w * a - 0.0 * c), dc + (0.0 * b - 0.0 * a)
    return ([x + (o1 * a + t1 * b + n1 * c), y + (o2 * a + t2 * b + n2 * c), z + (o3 * a + t3 * b + n3 * c)],
            [vx + (o1 * ua + t1 * ub + n1 * uc), vy + (o2 * ua + t2 * ub + n2 * uc),
             vz + (o3 * ua + t3 * ub + n3 * uc)])


def relative_to_eci(r_T, v_T, rho, rhodot):
    """Chaser ECI position and velocity from the relative LVLH state (eqs. 65-67).

    Parameters
    ----------
    r_T, v_T : array_like, shape (3,)
        Target ECI position [m] and velocity [m/s].
    rho, rhodot : array_like, shape (3,)
        Relative position [m] and velocity [m/s] (derivative taken in the
        rotating LVLH frame), LVLH components.

    Returns
    -------
    r_C, v_C : ndarray, shape (3,)
        Chaser ECI position [m] and velocity [m/s]: ``r_T + C^T rho`` and
        ``v_T + C^T (rhodot + w x rho)`` (:func:`relative_to_eci_list`).
    """
    r, v = relative_to_eci_list(*(np.asarray(a, dtype=float).tolist() for a in (r_T, v_T, rho, rhodot)))
    return np.array(r), np.array(v)


def eci_to_relative(r_T, v_T, r_C, v_C):
    """Relative LVLH position and velocity of the chaser (inverse of :func:`relative_to_eci`)."""
    C = lvlh_basis(r_T, v_T)
    w = lvlh_rate(r_T, v_T)
    rho = C @ (np.asarray(r_C, dtype=float) - np.asarray(r_T, dtype=float))
    rhodot = C @ (np.asarray(v_C, dtype=float) - np.asarray(v_T, dtype=float)) - cross(w, rho)
    return rho, rhodot
