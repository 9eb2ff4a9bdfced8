"""Relative attitude of the chaser C with respect to the target T (paper eqs. 13-29).

State (10 components)
---------------------
``[q1, q2, q3, q4, w1, w2, w3, wT1, wT2, wT3]``:

* ``q`` the quaternion of C relative to T, scalar last (D(q) maps C to T),
* ``w = omega^T`` the angular velocity of C relative to T, in T components
  [rad/s] (eq. 13),
* ``wT = omega_T^T`` the target's inertial angular velocity in T [rad/s]
  (zero and constant for the paper's non-rotating target; a rotating target
  evolves by Euler's equation 25b with inertia I_T).

Inputs
------
* ``tau`` [N.m]: control torque acting on the chaser body, chaser frame. A
  wheel assembly produces it as ``-d(h_w)/dt``; thrusters directly.
* ``tau_dist`` [N.m]: external disturbance torque on the chaser, chaser frame.
* ``h_w`` [N.m.s]: wheel angular momentum relative to the chaser body, chaser
  frame (eq. 24); 0 without wheels.
* ``tau_T`` [N.m]: external torque on the target, target frame (default 0).

Dynamics
--------
With omega_C = D^T (w + wT) the chaser's inertial rate in C,

* eq. (26): ``I_C omegadot_C = tau + tau_dist - omega_C x (I_C omega_C + h_w)``
  (the wheel torque -hdot_w is inside ``tau``),
* eq. (25b): ``I_T omegadot_T = tau_T - omega_T x I_T omega_T``,
* eq. (18): ``wdot = D omegadot_C - omega_T x w - omegadot_T``,
* eq. (15): ``qdot = 1/2 Q(q) D^T w``.

These reduce to the paper's eqs. (28)/(29) (whose printed signs in the
``omega_T x omega`` term are inconsistent between eqs. 18 and 28; the form
here follows from differentiating ``w = D omega_C - omega_T`` and is checked
against two independently propagated inertial attitudes in the tests).
"""

from __future__ import annotations

import numpy as np

from .quaternion import dcm


def pack_state(q, w, wT=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Concatenate ``q`` (4), ``w`` (3) and ``wT`` (3) into the 10-state vector."""
    return np.concatenate((np.asarray(q, float), np.asarray(w, float), np.asarray(wT, float)))


def chaser_rate(state) -> np.ndarray:
    """The chaser's inertial angular velocity in its own frame, omega_C^C [rad/s]."""
    D = dcm(state[0:4])
    return D.T @ (state[4:7] + state[7:10])


def flat3x3(M) -> tuple:
    """A 3 x 3 matrix as the 9-tuple of its floats, row by row (for :func:`rhs_list`)."""
    return tuple(float(v) for v in np.asarray(M, dtype=float).reshape(9))


def rhs_list(state, I_C, I_C_inv, I_T, I_T_inv, torque, h_w=(0.0, 0.0, 0.0), tau_T=(0.0, 0.0, 0.0)) -> list:
    """:func:`rhs` in scalar float arithmetic: the same equations, no array.

    Parameters
    ----------
    state : sequence of 10 floats, or of 7
        See the module docstring; 7 components: a non-rotating target (``wT = 0``, no ``tau_T``), whose rate
        stays zero (the derivative then has 7 components too).
    I_C, I_C_inv, I_T, I_T_inv : 9-tuples of floats
        The matrices row by row (:func:`flat3x3`).
    torque : sequence of 3 floats
        ``tau + tau_dist`` [N.m, chaser frame].
    h_w, tau_T : sequences of 3 floats

    Returns
    -------
    list of 10 floats (7 for 7)
        The time derivative of the state.
    """
    if len(state) == 7:
        q1, q2, q3, q4, w1, w2, w3 = state
        v1 = v2 = v3 = 0.0
        if tau_T[0] or tau_T[1] or tau_T[2]:
            raise ValueError("a 7-component attitude state is for a non-rotating target: no tau_T")
    else:
        q1, q2, q3, q4, w1, w2, w3, v1, v2, v3 = state
    # D(q), eq. (14)
    d00 = q1 * q1 - q2 * q2 - q3 * q3 + q4 * q4
    d01 = 2.0 * (q1 * q2 - q3 * q4)
    d02 = 2.0 * (q1 * q3 + q2 * q4)
    d10 = 2.0 * (q1 * q2 + q3 * q4)
    d11 = -q1 * q1 + q2 * q2 - q3 * q3 + q4 * q4
    d12 = 2.0 * (q2 * q3 - q1 * q4)
    d20 = 2.0 * (q1 * q3 - q2 * q4)
    d21 = 2.0 * (q2 * q3 + q1 * q4)
    d22 = -q1 * q1 - q2 * q2 + q3 * q3 + q4 * q4
    # the chaser's inertial rate in C: D^T (w + wT)
    s1, s2, s3 = w1 + v1, w2 + v2, w3 + v3
    c1 = d00 * s1 + d10 * s2 + d20 * s3
    c2 = d01 * s1 + d11 * s2 + d21 * s3
    c3 = d02 * s1 + d12 * s2 + d22 * s3
    # eq. (26): I_C omegadot_C = torque - omega_C x (I_C omega_C + h_w)
    i00, i01, i02, i10, i11, i12, i20, i21, i22 = I_C
    H1 = i00 * c1 + i01 * c2 + i02 * c3 + h_w[0]
    H2 = i10 * c1 + i11 * c2 + i12 * c3 + h_w[1]
    H3 = i20 * c1 + i21 * c2 + i22 * c3 + h_w[2]
    r1 = torque[0] - (c2 * H3 - c3 * H2)
    r2 = torque[1] - (c3 * H1 - c1 * H3)
    r3 = torque[2] - (c1 * H2 - c2 * H1)
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = I_C_inv
    a1 = j00 * r1 + j01 * r2 + j02 * r3
    a2 = j10 * r1 + j11 * r2 + j12 * r3
    a3 = j20 * r1 + j21 * r2 + j22 * r3
    # eq. (18): wdot = D omegadot_C - omega_T x w - omegadot_T
    u1 = d00 * a1 + d01 * a2 + d02 * a3
    u2 = d10 * a1 + d11 * a2 + d12 * a3
    u3 = d20 * a1 + d21 * a2 + d22 * a3
    if v1 or v2 or v3 or tau_T[0] or tau_T[1] or tau_T[2]:
        # eq. (25b): I_T omegadot_T = tau_T - omega_T x I_T omega_T
        t00, t01, t02, t10, t11, t12, t20, t21, t22 = I_T
        g1 = t00 * v1 + t01 * v2 + t02 * v3
        g2 = t10 * v1 + t11 * v2 + t12 * v3
        g3 = t20 * v1 + t21 * v2 + t22 * v3
        p1 = tau_T[0] - (v2 * g3 - v3 * g2)
        p2 = tau_T[1] - (v3 * g1 - v1 * g3)
        p3 = tau_T[2] - (v1 * g2 - v2 * g1)
        k00, k01, k02, k10, k11, k12, k20, k21, k22 = I_T_inv
        z1 = k00 * p1 + k01 * p2 + k02 * p3
        z2 = k10 * p1 + k11 * p2 + k12 * p3
        z3 = k20 * p1 + k21 * p2 + k22 * p3
        u1 = u1 - (v2 * w3 - v3 * w2) - z1
        u2 = u2 - (v3 * w1 - v1 * w3) - z2
        u3 = u3 - (v1 * w2 - v2 * w1) - z3
    else:
        z1 = z2 = z3 = 0.0
    # eq. (15): qdot = 1/2 Q(q) D^T w
    o1 = d00 * w1 + d10 * w2 + d20 * w3
    o2 = d01 * w1 + d11 * w2 + d21 * w3
    o3 = d02 * w1 + d12 * w2 + d22 * w3
    out = [0.5 * (q4 * o1 - q3 * o2 + q2 * o3), 0.5 * (q3 * o1 + q4 * o2 - q1 * o3),
           0.5 * (-q2 * o1 + q1 * o2 + q4 * o3), 0.5 * (-q1 * o1 - q2 * o2 - q3 * o3), u1, u2, u3]
    if len(state) != 7:
        out += (z1, z2, z3)
    return out


def rhs(state, I_C, I_C_inv, I_T, I_T_inv, tau, tau_dist=(0.0, 0.0, 0.0),
        h_w=(0.0, 0.0, 0.0), tau_T=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Time derivative of the relative attitude state.

    Parameters
    ----------
    state : ndarray, shape (10,)
        See the module docstring.
    I_C, I_C_inv, I_T, I_T_inv : ndarray, shape (3, 3)
        Chaser and target inertia [kg.m^2] and their inverses.
    tau, tau_dist, h_w, tau_T : array_like, shape (3,)
        Inputs, see the module docstring.

    Returns
    -------
    ndarray, shape (10,)
        Computed by :func:`rhs_list`.
    """
    tau = np.asarray(tau, float).tolist()
    tau_dist = np.asarray(tau_dist, float).tolist()
    torque = [tau[0] + tau_dist[0], tau[1] + tau_dist[1], tau[2] + tau_dist[2]]
    return np.array(rhs_list(np.asarray(state, float).tolist(), flat3x3(I_C), flat3x3(I_C_inv), flat3x3(I_T),
                             flat3x3(I_T_inv), torque, np.asarray(h_w, float).tolist(),
                             np.asarray(tau_T, float).tolist()))


def rotational_energy(state, I_C) -> float:
    """Kinetic energy of the chaser's body rotation, 1/2 omega_C . I_C omega_C [J]."""
    wC = chaser_rate(state)
    return 0.5 * float(wC @ (I_C @ wC))


def chaser_momentum_T(state, I_C, h_w=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Total chaser angular momentum I_C omega_C + h_w (eq. 24), in target-frame components [N.m.s]."""
    D = dcm(state[0:4])
    wC = D.T @ (state[4:7] + state[7:10])
    return D @ (I_C @ wC + np.asarray(h_w, float))
