"""The paper's simulation set-up (section 7, Tables 1-2, eqs. 70-72), stated in one place.

Everything the paper leaves open is chosen here, with the reason:

* Axes: Table 1 is applied in the eq. (3) axes (x radial, y along-track,
  z orbit normal).
* Target initial true anomaly: pi (apogee). The paper gives none; the apogee
  start is the one consistent with its reported effort and peak force.
* Inertias: chaser isotropic 520 kg.m^2 (the paper gives none; the value at
  which the no-wheel attitude effort matches), target equal to the chaser.
* Control effort: integral of ||u|| dt (kN.s for position, N.m.s for
  attitude), the definition under which the paper's numbers are consistent,
  whatever units its text prints.
* mu and the Earth radius: :mod:`models.constants` (WGS-84).
* Disturbances: 1e-4 N and 1e-4 N.m (the paper gives no unit).
"""

import math

import numpy as np

from .constants import DEG

#: Chaser mass [kg].
CHASER_MASS = 1000.0
#: Target perigee and apogee altitudes [m].
PERIGEE_ALTITUDE = 500e3
APOGEE_ALTITUDE = 10000e3
#: Target true anomaly at t = 0 [rad] (apogee; see module docstring).
THETA0 = math.pi
#: Table 1, relative position [m] and velocity [m/s], eq. (3) axes.
TABLE1_R0 = (960e3, -590e3, 3290e3)
TABLE1_V0 = (0.0, -550.0, 0.0)
#: Table 2, relative quaternion (scalar last) and angular velocity [rad/s].
TABLE2_Q0 = (0.0, 0.0, 0.0, 1.0)
TABLE2_W0 = (-0.3 * DEG, 0.5 * DEG, 0.1 * DEG)
#: Chaser and target inertia [kg.m^2] (assumed, see module docstring).
INERTIA_C = tuple(map(tuple, 520.0 * np.eye(3)))
INERTIA_T = INERTIA_C
#: Position weights, eq. (70).
Q_R, Q_V, R_F = 0.01, 0.001, 1e4
#: Attitude weights, eq. (71) (thrusters, HR0610) and eq. (72) (HR12).
Q_ATT, Q_ATT_HR12, R_TAU = 1000.0, 100.0, 0.1
#: Wheel torque limits [N.m] (HR0610, HR12).
TAU_MAX_HR0610, TAU_MAX_HR12 = 5.0, 0.2
#: Simulation lengths [s] and default communication steps [s].
POSITION_STOP_TIME = 30000.0
POSITION_STEP = 10.0
ATTITUDE_STOP_TIME = 150.0
ATTITUDE_STEP = 0.04
#: Disturbance force [N] and torque [N.m]; state and parameter uncertainty (fraction).
DISTURBANCE_FORCE = 1e-4
DISTURBANCE_TORQUE = 1e-4
UNCERTAINTY = 0.1

#: Values the paper reports (section 7), by shipped scenario: (metric key of
#: :func:`models.metrics.compute_metrics`, the paper's value, unit, what it is). ``rendezvous report``
#: compares its runs with these.
REPORTED = {
    "paper-position": [
        ("time_to_1m_s", 20235.0, "s", "rendezvous time; ours: first time the range is below 1 m (interpolated)"),
        ("target_periods_at_1m", 1.79, "-", "rendezvous time / target period (12 479 s here)"),
        ("force_effort_kNs", 3716.0, "kN.s", "integral of norm(F) dt / 1000 (the paper prints kJ)"),
        ("max_force_N", 3390.0, "N", "maximum over time of norm(F)"),
    ],
    "paper-attitude-thrusters": [
        ("settling_time_s", 45.0, "s", "last time any of q1..q3, w1..w3 is outside 2 % of its peak"),
        ("max_torque_Nm", 2.8, "N.m", "maximum over time of norm(tau)"),
        ("torque_effort_Nms", 7.417, "N.m.s", "integral of norm(tau) dt (the paper prints J)"),
    ],
    "paper-attitude-hr0610": [
        ("torque_effort_Nms", 7.334, "N.m.s", "integral of norm(tau) dt (the paper prints N.m)"),
    ],
    "paper-attitude-hr12": [
        ("torque_effort_Nms", 12.2377, "N.m.s", "integral of norm(tau) dt (the paper prints J)"),
    ],
}


def Q_position():
    """Eq. (70) state weight, 6x6."""
    return np.diag([Q_R] * 3 + [Q_V] * 3)


def R_position():
    """Eq. (70) control weight, 3x3."""
    return R_F * np.eye(3)


def Q_attitude(hr12=False):
    """Eq. (71) (or eq. 72 for HR12) state weight, 6x6."""
    return (Q_ATT_HR12 if hr12 else Q_ATT) * np.eye(6)


def R_attitude():
    """Eqs. (71)-(72) control weight, 3x3."""
    return R_TAU * np.eye(3)
