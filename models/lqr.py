"""Constant-gain LQR controllers: the linear baseline to the SDRE (drop-in alternative).

* Position: LQR on the Clohessy-Wiltshire linearisation (eq. 43, eq. 3 axes)
  at a fixed orbit rate n, same weights as the SDRE (eq. 70).
* Attitude: LQR on the attitude model linearised at the goal (q_v = 0, w = 0,
  no wheel momentum): ``qdot_v = w / 2``, ``wdot = I_C^-1 tau``.

The gains are computed once (by the same Riccati solver as the SDRE) and the
command is ``u = -K x``, constrained per axis as in eq. (62).
"""

from __future__ import annotations

import numpy as np

from .riccati import solve_care
from .sdc import position_B
from .sdre import ControlResult, check_inertia, check_weights, saturate
from .translation import cw_matrix


class LQRPositionController:
    """Constant-gain LQR on the CW model at orbit rate ``n`` [rad/s]."""

    def __init__(self, mass, Q, R, n, F_max=0.0):
        self.Q, self.R = check_weights(Q, R, 6, 3)
        self.B = position_B(mass)
        self.n = float(n)
        P = solve_care(cw_matrix(self.n), self.B, self.Q, self.R)
        self.K = np.linalg.solve(self.R, self.B.T @ P)
        self.u_max = float(F_max)

    def command(self, x) -> ControlResult:
        u_raw = -(self.K @ np.asarray(x, dtype=float))
        u, sat, over = saturate(u_raw, self.u_max)
        return ControlResult(u, u_raw, True, sat, over)


def attitude_linear_AB(I_C) -> tuple[np.ndarray, np.ndarray]:
    """The attitude model linearised at the goal: ``A = [[0, I/2], [0, 0]]``, ``B = [0; I_C^-1]``."""
    I_C = check_inertia("I_C", I_C)
    A = np.zeros((6, 6))
    A[0:3, 3:6] = 0.5 * np.eye(3)
    B = np.zeros((6, 3))
    B[3:6, :] = np.linalg.inv(I_C)
    return A, B


class LQRAttitudeController:
    """Constant-gain LQR on the attitude model linearised at the goal."""

    def __init__(self, I_C, Q, R, tau_max=0.0):
        self.Q, self.R = check_weights(Q, R, 6, 3)
        A, self.B = attitude_linear_AB(I_C)
        P = solve_care(A, self.B, self.Q, self.R)
        self.K = np.linalg.solve(self.R, self.B.T @ P)
        self.u_max = float(tau_max)

    def command(self, q, w) -> ControlResult:
        q = np.asarray(q, dtype=float)
        q = q / np.linalg.norm(q)
        if q[3] < 0:
            q = -q
        x = np.concatenate((q[0:3], np.asarray(w, dtype=float)))
        u_raw = -(self.K @ x)
        u, sat, over = saturate(u_raw, self.u_max)
        return ControlResult(u, u_raw, True, sat, over)
