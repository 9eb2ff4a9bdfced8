"""Performance metrics of a rendezvous or docking run, from sampled trajectories.

Commands are sample-and-hold: the value recorded at ``t_k`` acts on
``[t_k, t_k+1)``, so integrals are exact rectangle sums over the samples.
Threshold crossings are interpolated linearly between samples (so that they
converge as the step shrinks). Quantities that do not apply to a run (no
force recorded, no attitude) are ``None``.
"""

from __future__ import annotations

import math

import numpy as np

#: Every metric key with its definition and unit.
METRIC_DOCS = {
    "time_to_1km_s": ("first time the range |r| drops below 1 km [s], interpolated linearly between samples; "
                      "the start time when the run starts inside 1 km (initial_range_m says so); null if never"),
    "time_to_10m_s": "first time the range drops below 10 m [s], as time_to_1km_s (null if never)",
    "time_to_1m_s": "first time the range drops below 1 m [s], as time_to_1km_s (null if never); the rendezvous time",
    "target_periods_at_1m": "time_to_1m_s divided by the target's orbital period [-]",
    "initial_range_m": "range |r| at the start of the run [m]",
    "final_range_m": "range |r| at the end of the run [m]",
    "final_speed_mps": "relative speed |v| at the end of the run [m/s]",
    "max_force_N": "maximum over time of the control force magnitude ||F|| [N]",
    "max_force_axis_N": "maximum over time and axes of |F_i| [N]",
    "force_effort_kNs": "control effort, integral of ||F|| dt / 1000 [kN.s]",
    "delta_v_mps": "integral of ||F|| / m dt [m/s]",
    "settling_time_s": ("last time any of q1..q3, w1..w3 is outside 2 % of its own peak magnitude [s], "
                        "interpolated linearly between samples (null if still outside at the end of the run)"),
    "max_torque_Nm": "maximum over time of the control torque magnitude ||tau|| [N.m]",
    "max_torque_axis_Nm": "maximum over time and axes of |tau_i| [N.m]",
    "torque_effort_Nms": "control effort, integral of ||tau|| dt [N.m.s]",
    "final_wheel_momentum_Nms": "wheel momentum magnitude ||h_w|| at the end of the run [N.m.s]",
}


def first_crossing_below(t, s, level):
    """First time the signal ``s`` is below ``level`` (linear interpolation), or None."""
    t = np.asarray(t, float)
    s = np.asarray(s, float)
    below = np.nonzero(s < level)[0]
    if below.size == 0:
        return None
    i = int(below[0])
    if i == 0:
        return float(t[0])
    s0, s1 = s[i - 1], s[i]
    return float(t[i - 1] + (s0 - level) / (s0 - s1) * (t[i] - t[i - 1]))


def last_time_outside(t, s, level):
    """Last time ``|s|`` is above ``level`` (interpolated), ``t[0]`` if never, None if at the end."""
    t = np.asarray(t, float)
    a = np.abs(np.asarray(s, float))
    out = np.nonzero(a > level)[0]
    if out.size == 0:
        return float(t[0])
    i = int(out[-1])
    if i == len(t) - 1:
        return None
    a0, a1 = a[i], a[i + 1]
    return float(t[i] + (a0 - level) / (a0 - a1) * (t[i + 1] - t[i]))


def _hold_integral(t, y):
    dt = np.diff(np.asarray(t, float))
    return float(np.sum(np.asarray(y, float)[:-1] * dt))


def _f(x):
    return None if x is None else float(x)


def compute_metrics(t, r=None, v=None, F=None, q=None, w=None, tau=None, h_w=None,
                    mass=None, target_period=None, settle_fraction=0.02) -> dict:
    """All metrics of :data:`METRIC_DOCS` from sampled signals.

    Parameters
    ----------
    t : ndarray (N,)
        Sample times [s], increasing.
    r, v, F : ndarray (N, 3), optional
        Relative position [m], velocity [m/s], control force [N].
    q : ndarray (N, 4), optional
        Relative quaternion, scalar last.
    w, tau, h_w : ndarray (N, 3), optional
        Relative angular velocity [rad/s], control torque [N.m], wheel momentum [N.m.s].
    mass : float, optional
        Chaser mass [kg], for delta-v.
    target_period : float, optional
        Target orbital period [s].
    """
    m = {k: None for k in METRIC_DOCS}
    t = np.asarray(t, float)
    if r is not None:
        rng = np.linalg.norm(np.asarray(r, float), axis=1)
        m["time_to_1km_s"] = first_crossing_below(t, rng, 1e3)
        m["time_to_10m_s"] = first_crossing_below(t, rng, 10.0)
        m["time_to_1m_s"] = first_crossing_below(t, rng, 1.0)
        if m["time_to_1m_s"] is not None and target_period:
            m["target_periods_at_1m"] = m["time_to_1m_s"] / target_period
        m["initial_range_m"] = float(rng[0])
        m["final_range_m"] = float(rng[-1])
    if v is not None:
        m["final_speed_mps"] = float(np.linalg.norm(np.asarray(v, float)[-1]))
    if F is not None:
        F = np.asarray(F, float)
        nF = np.linalg.norm(F, axis=1)
        m["max_force_N"] = float(nF.max())
        m["max_force_axis_N"] = float(np.abs(F).max())
        m["force_effort_kNs"] = _hold_integral(t, nF) / 1000.0
        if mass:
            m["delta_v_mps"] = _hold_integral(t, nF) / mass
    if q is not None and w is not None:
        q = np.asarray(q, float)
        # the same rotation with q4 >= 0, so that q1..q3 -> 0 at the goal
        q = np.where(q[:, 3:4] < 0, -q, q)
        sig = np.hstack((q[:, 0:3], np.asarray(w, float)))
        times = []
        for j in range(sig.shape[1]):
            peak = np.abs(sig[:, j]).max()
            if peak == 0:
                continue
            times.append(last_time_outside(t, sig[:, j], settle_fraction * peak))
        m["settling_time_s"] = None if any(x is None for x in times) else (max(times) if times else float(t[0]))
    if tau is not None:
        tau = np.asarray(tau, float)
        nt = np.linalg.norm(tau, axis=1)
        m["max_torque_Nm"] = float(nt.max())
        m["max_torque_axis_Nm"] = float(np.abs(tau).max())
        m["torque_effort_Nms"] = _hold_integral(t, nt)
    if h_w is not None:
        m["final_wheel_momentum_Nms"] = float(np.linalg.norm(np.asarray(h_w, float)[-1]))
    return {k: _f(v) if not isinstance(v, float) or math.isfinite(v) else None for k, v in m.items()}
