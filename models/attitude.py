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

from .quaternion import cross, dcm, xi

N_STATE = 10


def pack_state(q, w, wT=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Concatenate ``q`` (4), ``w`` (3) and ``wT`` (3) into the 10-state vector."""
    return np.concatenate((np.asarray(q, float), np.asarray(w, float), np.asarray(wT, float)))


def chaser_rate(state) -> np.ndarray:
    """The chaser's inertial angular velocity in its own frame, omega_C^C [rad/s]."""
    D = dcm(state[0:4])
    return D.T @ (state[4:7] + state[7:10])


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
    """
    q = state[0:4]
    w = state[4:7]
    wT = state[7:10]
    D = dcm(q)
    wC = D.T @ (w + wT)
    torque = np.asarray(tau, float) + np.asarray(tau_dist, float)
    H = I_C @ wC + np.asarray(h_w, float)
    wCdot = I_C_inv @ (torque - cross(wC, H))
    if wT.any() or np.any(tau_T):
        wTdot = I_T_inv @ (np.asarray(tau_T, float) - cross(wT, I_T @ wT))
    else:
        wTdot = np.zeros(3)
    wdot = D @ wCdot - cross(wT, w) - wTdot
    qdot = 0.5 * (xi(q) @ (D.T @ w))
    out = np.empty(N_STATE)
    out[0:4] = qdot
    out[4:7] = wdot
    out[7:10] = wTdot
    return out


def rotational_energy(state, I_C) -> float:
    """Kinetic energy of the chaser's body rotation, 1/2 omega_C . I_C omega_C [J]."""
    wC = chaser_rate(state)
    return 0.5 * float(wC @ (I_C @ wC))


def chaser_momentum_T(state, I_C, h_w=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Total chaser angular momentum I_C omega_C + h_w (eq. 24), in target-frame components [N.m.s]."""
    D = dcm(state[0:4])
    wC = D.T @ (state[4:7] + state[7:10])
    return D @ (I_C @ wC + np.asarray(h_w, float))
