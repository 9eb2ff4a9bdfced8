"""Plots of a run, the paper's Figs. 2-6 (position) and 7-17 (attitude) equivalents.

Every function takes ``t`` and a dict of sampled signals (keys as in
:class:`models.closedloop.SimulationResult.series`) and writes PNG files.
"""

from __future__ import annotations

import os

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _saver(plt, outdir, prefix, files):
    """A function that writes a figure as ``outdir/prefix+name`` and records the path in ``files``."""
    os.makedirs(outdir, exist_ok=True)

    def save(fig, name):
        p = os.path.join(outdir, prefix + name)
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        files.append(p)

    return save


def _lines(ax, t, y, labels, ylabel, title):
    for i, lab in enumerate(labels):
        ax.plot(t, y[:, i], label=lab)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()


def position_plots(t, s, outdir, prefix="") -> list[str]:
    """Relative position, range (log), control force, 3-D relative trajectory, relative velocity, ECI trajectories."""
    plt = _plt()
    files = []
    save = _saver(plt, outdir, prefix, files)

    xyz = ["x (radial)", "y (along-track)", "z (normal)"]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    _lines(ax, t, s["r"] / 1e3, xyz, "relative position [km]", "Relative position of the chaser (LVLH)")
    save(fig, "relative_position.png")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    rng = np.linalg.norm(s["r"], axis=1)
    ax.semilogy(t, np.maximum(rng, 1e-6), label="range |r|")
    for lvl, lab in ((1e3, "1 km"), (10.0, "10 m"), (1.0, "1 m")):
        ax.axhline(lvl, ls=":", lw=0.8, color="gray")
        ax.text(t[-1], lvl, lab, ha="right", va="bottom", fontsize=8, color="gray")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("range [m]")
    ax.set_title("Range to the target (log scale)")
    ax.grid(True, which="both", alpha=0.3)
    save(fig, "range.png")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    _lines(ax, t, s["F"], ["F_x", "F_y", "F_z"], "force [N]", "Control force (LVLH)")
    save(fig, "control_force.png")
    fig = plt.figure(figsize=(6.5, 6))
    ax = fig.add_subplot(projection="3d")
    r = s["r"] / 1e3
    ax.plot(r[:, 0], r[:, 1], r[:, 2])
    ax.scatter([r[0, 0]], [r[0, 1]], [r[0, 2]], marker="o", label="start")
    ax.scatter([0], [0], [0], marker="*", s=80, label="target")
    ax.set_xlabel("x radial [km]")
    ax.set_ylabel("y along-track [km]")
    ax.set_zlabel("z normal [km]")
    ax.set_title("Relative trajectory")
    ax.legend()
    save(fig, "relative_trajectory.png")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    _lines(ax, t, s["v"], ["vx", "vy", "vz"], "relative velocity [m/s]", "Relative velocity (LVLH)")
    save(fig, "relative_velocity.png")
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.plot(s["rT_eci"][:, 0] / 1e3, s["rT_eci"][:, 1] / 1e3, label="target")
    ax.plot(s["rC_eci"][:, 0] / 1e3, s["rC_eci"][:, 1] / 1e3, "--", label="chaser")
    th = np.linspace(0, 2 * np.pi, 200)
    ax.fill(6378.137 * np.cos(th), 6378.137 * np.sin(th), color="tab:blue", alpha=0.15, label="Earth")
    ax.set_aspect("equal")
    ax.set_xlabel("X [km]")
    ax.set_ylabel("Y [km]")
    ax.set_title("Inertial trajectories (ECI, orbit plane)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    save(fig, "eci_trajectories.png")
    return files


def attitude_plots(t, s, outdir, prefix="", wheels=True) -> list[str]:
    """Quaternions, relative angular velocity, control torque and wheel momentum."""
    plt = _plt()
    files = []
    save = _saver(plt, outdir, prefix, files)

    fig, ax = plt.subplots(figsize=(8, 4.5))
    _lines(ax, t, s["q"][:, 0:3], ["q1", "q2", "q3"], "quaternion [-]", "Relative quaternion (vector part)")
    save(fig, "quaternions.png")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    _lines(ax, t, np.degrees(s["w"]), ["w1", "w2", "w3"], "angular velocity [deg/s]",
           "Relative angular velocity (target frame)")
    save(fig, "angular_velocity.png")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    _lines(ax, t, s["tau"], ["tau_x", "tau_y", "tau_z"], "torque [N.m]", "Control torque (chaser frame)")
    save(fig, "control_torque.png")
    if wheels:
        fig, ax = plt.subplots(figsize=(8, 4.5))
        _lines(ax, t, s["h_w"], ["h_x", "h_y", "h_z"], "momentum [N.m.s]", "Wheel angular momentum (chaser frame)")
        save(fig, "wheel_momentum.png")
    return files


def run_plots(columns: dict, loops, out_dir, prefix="") -> list[str]:
    """The plots of a recorded run (:func:`position_plots` and/or :func:`attitude_plots`, for the loops it
    closed and whose signals were recorded); returns the files written."""
    from .signals import closes, signals

    s = signals(columns)
    t = columns["time"]
    files = []
    if closes("position", loops, s) and all(s[k] is not None for k in ("r", "v", "F", "rC_eci", "rT_eci")):
        files += position_plots(t, s, out_dir, prefix)
    if closes("attitude", loops, s) and all(s[k] is not None for k in ("q", "w", "tau")):
        wheels = s["h_w"] is not None and bool(np.any(s["h_w"]))
        if s["h_w"] is None:
            s["h_w"] = np.zeros((len(t), 3))
        files += attitude_plots(t, s, out_dir, prefix, wheels=wheels)
    return files
