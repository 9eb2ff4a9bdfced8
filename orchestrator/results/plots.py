"""Plots of a run, the paper's Figs. 2-6 (position) and 7-17 (attitude) equivalents.

Every function takes ``t`` and a dict of sampled signals (keys as in
:class:`models.closedloop.SimulationResult.series`: ``r``, ``v``, ``F``,
``rC_eci``, ``rT_eci``, ``q``, ``w``, ``tau`` (applied torque), ``tau_cmd``
(commanded torque, optional), ``h_w``) and writes PNG files.

What a reader would otherwise stumble over is decided from the data:

* positions are in km when the range exceeds 10 km, else in m (a 60 m approach
  is not plotted as 0.06 km);
* the inertial (ECI) figure of a close-range run, whose chaser and target
  cannot be told apart on the orbit's scale, shows the target's arc on the
  orbit beside the chaser's position relative to the target on ECI axes, in m;
* when the attitude transient is short against the run (it ends before a tenth
  of it, the 600 s docking run settles its attitude in 21 s), every attitude
  figure gets a second panel zoomed on it;
* the torque figure shows the applied torque (``actuator.tau``, solid) and,
  when recorded, the commanded one (``controller.tau``, dashed), and the
  level the torque saturates at when it does;
* legends are outside the axes, so that they hide no curve.
"""

from __future__ import annotations

import math
import os

import numpy as np

#: LVLH axes (the plant's ``r``, ``v`` and the controller's ``F``).
LVLH = ("radial", "along-track", "normal")
#: At most this range [m] is plotted in m, beyond in km.
KM_ABOVE = 1e4
#: A run is close-range (chaser and target plotted relative to each other in the ECI figure) when the
#: separation stays below this fraction of the target's orbit radius (below a pixel on the orbit's scale).
CLOSE_RANGE = 1e-3
#: The attitude figures get a zoom panel when the attitude settles within this fraction of the run.
ZOOM_BELOW = 0.1


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _saver(plt, outdir, prefix, files, label=None):
    """A function that writes a figure as ``outdir/prefix+name`` and records the path in ``files``; ``label``
    (the run as run: its system, replaced components, stop time; :func:`.record.label`) under each figure."""
    os.makedirs(outdir, exist_ok=True)

    def save(fig, name):
        p = os.path.join(outdir, prefix + name)
        fig.tight_layout()
        if label:
            fig.text(0.005, -0.01, label, fontsize=7, color="0.35", ha="left", va="top")
        from .. import interrupts

        with interrupts.deferred():  # a file whole, and known, or none
            fig.savefig(p, dpi=110, bbox_inches="tight", pad_inches=0.15)  # nothing cut: legends, equal axes
            files.append(p)
        plt.close(fig)

    return save


def _legend_outside(ax, handles=None, **kw):
    """The legend to the right of ``ax``, where it hides no curve."""
    if handles is not None:
        kw["handles"] = handles
    return ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=9, **kw)


def _figure(plt, t, zoom):
    """A time-history figure: one axes, or the whole run and a zoom on ``[t0, zoom]`` side by side."""
    if zoom is None:
        fig, ax = plt.subplots(figsize=(9, 4.5))
        return fig, [ax]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.5), sharey=True, gridspec_kw={"width_ratios": [3, 2]})
    return fig, list(axes)


def _decorate(fig, axes, t, ylabel, title, zoom, handles=None):
    for ax in axes:
        ax.set_xlabel("time [s]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(ylabel)
    if zoom is None:
        axes[0].set_title(title)
    else:
        fig.suptitle(title)
        axes[0].set_title("whole run", fontsize=10)
        axes[1].set_xlim(t[0], zoom)
        axes[1].set_title(f"zoom: the first {zoom:g} s (the transient)", fontsize=10)
    _legend_outside(axes[-1], handles)


def _lines(plt, t, y, labels, ylabel, title, zoom=None):
    fig, axes = _figure(plt, t, zoom)
    for ax in axes:
        for i, lab in enumerate(labels):
            ax.plot(t, y[:, i], color=f"C{i}", label=lab)
    _decorate(fig, axes, t, ylabel, title, zoom)
    return fig


def _length_unit(r):
    """``(divisor, unit)`` for positions ``r`` [m]: km beyond :data:`KM_ABOVE`, else m."""
    big = float(np.nanmax(np.abs(r))) if np.size(r) else 0.0
    return (1e3, "km") if big > KM_ABOVE else (1.0, "m")


def _nice_ceil(x):
    """The smallest of 1, 2, 5 x 10^k that is >= x (x > 0)."""
    e = 10.0 ** math.floor(math.log10(x))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * e >= x * (1 - 1e-12):
            return m * e
    return 10.0 * e


def attitude_zoom(t, s):
    """End time of the zoom panel of the attitude figures, or None (no zoom): twice the attitude's settling
    time (:data:`models.metrics.METRIC_DOCS` ``settling_time_s``), rounded up, when it settles within
    :data:`ZOOM_BELOW` of the run."""
    from models.metrics import compute_metrics

    t = np.asarray(t, float)
    span = t[-1] - t[0] if len(t) > 1 else 0.0
    if span <= 0:
        return None
    settle = compute_metrics(t, q=s["q"], w=s["w"])["settling_time_s"]
    if settle is None or settle - t[0] <= 0 or settle - t[0] >= ZOOM_BELOW * span:
        return None
    return t[0] + _nice_ceil(2.0 * (settle - t[0]))


def saturation_level(tau, cmd=None):
    """The per-axis level [N.m] the torque is held at while saturated, or None when it never is.

    Saturated: the applied torque is below the command on some axis, and it is
    at the same magnitude wherever it is (a clipped torque); or, when the
    command is clipped already (the controller's ``tau_max``, eq. 62: the
    command equals the applied torque), the largest magnitude is held exactly
    over several samples (a smooth unsaturated torque reaches its peak once).
    """
    tau = np.asarray(tau, float)
    a = np.abs(tau)
    top = float(np.nanmax(a)) if a.size else 0.0
    if cmd is not None:
        c = np.abs(np.asarray(cmd, float))
        scale = max(top, float(np.nanmax(c)) if c.size else 0.0)
        clipped = c > a + 1e-9 * scale
        if clipped.any():
            held = a[clipped]
            lim = float(held.max())
            return lim if lim > 0 and bool(np.all(held >= lim * (1 - 1e-9))) else None
    if top > 0 and int(np.count_nonzero(a >= top * (1 - 1e-12))) >= 3:
        return top
    return None


def torque_figure(plt, t, tau, cmd=None, zoom=None):
    """The control torque figure: the applied torque solid, the commanded one dashed (when recorded), one
    colour per chaser body axis, and the saturation level dotted."""
    from matplotlib.lines import Line2D

    same = cmd is not None and np.array_equal(np.asarray(cmd, float), np.asarray(tau, float))
    lim = saturation_level(tau, cmd)
    fig, axes = _figure(plt, t, zoom)
    for ax in axes:
        for i in range(3):
            if cmd is None:
                ax.plot(t, tau[:, i], color=f"C{i}", lw=1.5)
            else:  # a light wide solid line under a dark dashed one: both stay visible when they coincide
                ax.plot(t, tau[:, i], color=f"C{i}", lw=3.0, alpha=0.45, label=f"applied {'xyz'[i]}")
                ax.plot(t, cmd[:, i], color=f"C{i}", lw=1.2, ls="--", label=f"commanded {'xyz'[i]}")
        if lim is not None:
            for sign in (1, -1):
                ax.axhline(sign * lim, color="k", ls=":", lw=1.0)
    handles = [Line2D([], [], color=f"C{i}", lw=2, label=f"{'xyz'[i]} (chaser body axis)") for i in range(3)]
    if cmd is None:
        title = "Applied control torque (chaser body frame)"
        handles.append(Line2D([], [], color="gray", lw=1.5, label="applied (actuator.tau)"))
    else:
        title = "Control torque, commanded and applied (chaser body frame)"
        handles += [Line2D([], [], color="gray", lw=3.0, alpha=0.45, label="applied (actuator.tau)"),
                    Line2D([], [], color="gray", lw=1.2, ls="--", label="commanded (controller.tau)")]
        if same:
            title += "\ncommanded = applied at every sample"
            if lim is not None:
                title += " (the controller clips its command)"
    if lim is not None:
        handles.append(Line2D([], [], color="k", ls=":", lw=1.0, label=f"saturation ±{lim:g} N.m"))
    _decorate(fig, axes, t, "torque [N.m]", title, zoom, handles)
    return fig


def _eci_figure(plt, t, s):
    """Inertial trajectories: the orbit plane with the Earth; a close-range run (:data:`CLOSE_RANGE`) also
    the chaser relative to the target on ECI axes, in m."""
    rT, rC = s["rT_eci"], s["rC_eci"]
    sep = np.linalg.norm(rC - rT, axis=1)
    radius = float(np.min(np.linalg.norm(rT, axis=1)))
    close = radius > 0 and float(np.max(sep)) < CLOSE_RANGE * radius
    th = np.linspace(0, 2 * np.pi, 200)
    if not close:
        fig, ax = plt.subplots(figsize=(7.5, 6))
        ax.plot(rT[:, 0] / 1e3, rT[:, 1] / 1e3, label="target")
        ax.plot(rC[:, 0] / 1e3, rC[:, 1] / 1e3, "--", label="chaser")
        ax.fill(6378.137 * np.cos(th), 6378.137 * np.sin(th), color="tab:blue", alpha=0.15, label="Earth")
        ax.set_aspect("equal")
        ax.set_xlabel("X [km]")
        ax.set_ylabel("Y [km]")
        ax.set_title("Inertial trajectories (ECI, X-Y plane)")
        ax.grid(True, alpha=0.3)
        _legend_outside(ax)
        return fig
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 6))
    ax.fill(6378.137 * np.cos(th), 6378.137 * np.sin(th), color="tab:blue", alpha=0.15, label="Earth")
    ax.plot(rT[:, 0] / 1e3, rT[:, 1] / 1e3, color="C1", lw=2.5, label="target (and chaser) during the run")
    ax.plot([rT[0, 0] / 1e3], [rT[0, 1] / 1e3], "o", color="C1", label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("X [km]")
    ax.set_ylabel("Y [km]")
    ax.set_title(f"Where on the orbit (ECI, X-Y plane): the chaser stays within {np.max(sep):.3g} m\n"
                 "of the target, the two coincide at this scale", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    d = rC - rT
    ax2.plot(d[:, 0], d[:, 1], color="C0", label="chaser")
    ax2.plot([d[0, 0]], [d[0, 1]], "o", color="C0", label="start")
    ax2.plot([0], [0], "*", color="C1", ms=12, label="target")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("X chaser - target [m]")
    ax2.set_ylabel("Y chaser - target [m]")
    ax2.set_title("The chaser relative to the target, on ECI axes (X-Y plane)", fontsize=10)
    ax2.grid(True, alpha=0.3)
    _legend_outside(ax2)
    fig.suptitle("Inertial trajectories (ECI)")
    return fig


def position_plots(t, s, outdir, prefix="", label=None) -> list[str]:
    """Relative position, range (log), control force, 3-D relative trajectory, relative velocity, ECI trajectories."""
    plt = _plt()
    files = []
    save = _saver(plt, outdir, prefix, files, label)

    div, unit = _length_unit(s["r"])
    xyz = [f"{a} ({n})" for a, n in zip("xyz", LVLH)]
    save(_lines(plt, t, s["r"] / div, xyz, f"relative position [{unit}]", "Relative position of the chaser (LVLH)"),
         "relative_position.png")
    fig, ax = plt.subplots(figsize=(9, 4.5))
    rng = np.linalg.norm(s["r"], axis=1)
    ax.semilogy(t, np.maximum(rng, 1e-6), label="range |r|")
    lo, hi = float(np.min(rng)), float(np.max(rng))
    for lvl, lab in ((1e3, "1 km"), (10.0, "10 m"), (1.0, "1 m")):
        if lo <= lvl <= 2 * hi:  # the levels the run goes through, not one far above its start
            ax.axhline(lvl, ls=":", lw=0.8, color="gray")
            ax.text(t[-1], lvl, lab, ha="right", va="bottom", fontsize=8, color="gray")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("range |r| [m]")
    ax.set_title("Range to the target (log scale)")
    ax.grid(True, which="both", alpha=0.3)
    save(fig, "range.png")
    save(_lines(plt, t, s["F"], [f"F_{a} ({n})" for a, n in zip("xyz", LVLH)], "force [N]",
                "Control force (LVLH)"), "control_force.png")
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    r = s["r"] / div
    ax.plot(r[:, 0], r[:, 1], r[:, 2], label="chaser")
    ax.scatter([r[0, 0]], [r[0, 1]], [r[0, 2]], marker="o", label="start")
    ax.scatter([0], [0], [0], marker="*", s=80, label="target")
    ax.set_xlabel(f"x radial [{unit}]")
    ax.set_ylabel(f"y along-track [{unit}]")
    ax.set_zlabel(f"z normal [{unit}]")
    ax.set_title("Relative trajectory (LVLH)")
    ax.legend(loc="upper left", fontsize=9)
    save(fig, "relative_trajectory.png")
    save(_lines(plt, t, s["v"], [f"v_{a} ({n})" for a, n in zip("xyz", LVLH)], "relative velocity [m/s]",
                "Relative velocity (LVLH)"), "relative_velocity.png")
    save(_eci_figure(plt, t, s), "eci_trajectories.png")
    return files


def attitude_plots(t, s, outdir, prefix="", wheels=True, label=None) -> list[str]:
    """Quaternions, relative angular velocity, control torque (applied, and commanded when ``s`` has
    ``tau_cmd``) and wheel momentum; each with a zoom panel on a short transient (:func:`attitude_zoom`)."""
    plt = _plt()
    files = []
    save = _saver(plt, outdir, prefix, files, label)
    zoom = attitude_zoom(t, s)

    save(_lines(plt, t, s["q"][:, 0:3], ["q1", "q2", "q3"], "quaternion [-]",
                "Relative attitude quaternion, vector part (scalar part q4 not shown)", zoom), "quaternions.png")
    save(_lines(plt, t, np.degrees(s["w"]), ["w_x", "w_y", "w_z"], "angular velocity [deg/s]",
                "Relative angular velocity (target frame)", zoom), "angular_velocity.png")
    save(torque_figure(plt, t, s["tau"], s.get("tau_cmd"), zoom), "control_torque.png")
    if wheels:
        save(_lines(plt, t, s["h_w"], ["h_x", "h_y", "h_z"], "momentum [N.m.s]",
                    "Wheel angular momentum (chaser body frame)", zoom), "wheel_momentum.png")
    return files


def run_plots(columns: dict, loops, out_dir, prefix="", label=None) -> list[str]:
    """The plots of a recorded run (:func:`position_plots` and/or :func:`attitude_plots`, for the loops it
    closed and whose signals were recorded), ``label`` under each; returns the files written."""
    from .signals import CONTROLLER, closes, signals, vector

    s = signals(columns)
    if s.get("tau_cmd") is None:  # the commanded torque, when results.signals does not name it
        s["tau_cmd"] = vector(columns, f"{CONTROLLER}.tau", 3)
    t = columns["time"]
    files = []
    if closes("position", loops, s) and all(s[k] is not None for k in ("r", "v", "F", "rC_eci", "rT_eci")):
        files += position_plots(t, s, out_dir, prefix, label)
    if closes("attitude", loops, s) and all(s[k] is not None for k in ("q", "w", "tau")):
        wheels = s["h_w"] is not None and bool(np.any(s["h_w"]))
        if s["h_w"] is None:
            s["h_w"] = np.zeros((len(t), 3))
        files += attitude_plots(t, s, out_dir, prefix, wheels=wheels, label=label)
    return files
