"""A run's plots as a reader sees them: units, axis names in the legends, legends that hide no curve, the
commanded and applied torque, the inertial figure of a close-range run, the campaign's histograms."""

import os
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from orchestrator.results import attitude_plots
from orchestrator.results.plots import saturation_level
from orchestrator.run import run_system

POSITION = ["relative_position.png", "range.png", "control_force.png", "relative_trajectory.png",
            "relative_velocity.png", "eci_trajectories.png"]
ATTITUDE = ["quaternions.png", "angular_velocity.png", "control_torque.png"]


@pytest.fixture
def figures(monkeypatch):
    """``{file name: matplotlib Figure}`` of every figure saved during the test (saved as usual, then kept)."""
    from matplotlib.figure import Figure

    saved, savefig = {}, Figure.savefig

    def keep(self, fname, *args, **kwargs):
        saved[os.path.basename(os.fspath(fname))] = self
        return savefig(self, fname, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    return saved


def run(name, stop_time, fmu_dir, out):
    return run_system(name, out_dir=str(out), stop_time=stop_time, fmu_dir=fmu_dir, progress=False,
                      log=lambda m: None)


def legend_texts(fig):
    return [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]


def test_docking_plots_are_in_metres_name_the_axes_and_keep_legends_off_the_curves(fmu_dir, tmp_path, figures):
    out = run("docking-6dof", 5.0, fmu_dir, tmp_path)
    names = POSITION + ATTITUDE + ["wheel_momentum.png"]
    assert sorted(os.path.basename(f) for f in out.files if f.endswith(".png")) == sorted(names)
    assert all((tmp_path / n).stat().st_size > 0 for n in names)
    assert figures["relative_position.png"].axes[0].get_ylabel() == "relative position [m]"  # 60 m, not 0.06 km
    for name in ("relative_position.png", "relative_velocity.png", "control_force.png"):
        texts = legend_texts(figures[name])
        assert [t.split(" (")[1] for t in texts] == ["radial)", "along-track)", "normal)"], (name, texts)
    # close range: the orbit for where, and the chaser relative to the target in m for how
    eci = figures["eci_trajectories.png"]
    assert len(eci.axes) == 2 and eci.axes[0].get_xlabel() == "X [km]"
    assert eci.axes[1].get_xlabel() == "X chaser - target [m]"
    start = out.columns["plant.rC_eci[1]"][0] - out.columns["plant.rT_eci[1]"][0]
    assert eci.axes[1].lines[0].get_xdata()[0] == start
    # every legend of a time history sits right of its axes
    fig = figures["wheel_momentum.png"]
    renderer = FigureCanvasAgg(fig).get_renderer()  # (closed: its pyplot canvas is gone)
    ax = fig.axes[-1]
    assert ax.get_legend().get_window_extent(renderer).x0 >= ax.get_window_extent(renderer).x1


def test_long_range_plots_are_in_km_on_one_inertial_axes(fmu_dir, tmp_path, figures):
    out = run("paper-position", 100.0, fmu_dir, tmp_path)
    assert sorted(os.path.basename(f) for f in out.files if f.endswith(".png")) == sorted(POSITION)
    assert figures["relative_position.png"].axes[0].get_ylabel() == "relative position [km]"
    assert len(figures["eci_trajectories.png"].axes) == 1


def test_hr12_torque_shows_commanded_dashed_applied_solid_and_the_saturation(fmu_dir, tmp_path, figures):
    out = run("paper-attitude-hr12", 5.0, fmu_dir, tmp_path)
    cols = out.columns
    fig = figures["control_torque.png"]
    (ax,) = fig.axes
    dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    solid = [ln for ln in ax.lines if ln.get_linestyle() == "-"]
    assert [ln.get_ydata().tolist() for ln in dashed] == [cols[f"controller.tau[{i}]"].tolist() for i in (1, 2, 3)]
    assert [ln.get_ydata().tolist() for ln in solid] == [cols[f"actuator.tau[{i}]"].tolist() for i in (1, 2, 3)]
    limits = sorted(ln.get_ydata()[0] for ln in ax.lines if ln.get_linestyle() == ":")
    assert limits == [-0.2, 0.2]  # the HR12 scenario's 0.2 N.m per axis
    texts = legend_texts(fig)
    assert {"applied (actuator.tau)", "commanded (controller.tau)", "saturation ±0.2 N.m"} <= set(texts)
    assert {"x (chaser body axis)", "y (chaser body axis)", "z (chaser body axis)"} <= set(texts)


def synthetic(n=3001, span=600.0):
    """A 600 s attitude run whose transient is over in about 16 s (as the docking run's)."""
    t = np.linspace(0.0, span, n)
    e = np.exp(-t / 4.0)[:, None]
    q = np.hstack([e * [0.01, -0.02, 0.005], np.ones((n, 1))])
    w = e * [0.01, 0.02, -0.01]
    tau = e * [1.0, -2.0, 0.5]
    return t, {"q": q, "w": w, "tau": tau, "h_w": np.cumsum(tau, axis=0) * (t[1] - t[0])}


def test_without_a_commanded_torque_the_applied_one_is_plotted_and_a_short_transient_gets_a_zoom(tmp_path, figures):
    t, s = synthetic()  # a monolithic run's series may have no tau_cmd
    files = attitude_plots(t, s, tmp_path, prefix="m_")
    assert [os.path.basename(f) for f in files] == ["m_" + n for n in ATTITUDE + ["wheel_momentum.png"]]
    fig = figures["m_control_torque.png"]
    assert len(fig.axes) == 2 and fig.axes[1].get_xlim() == (0.0, 50.0)  # twice ~16 s, rounded up
    texts = legend_texts(fig)
    assert "applied (actuator.tau)" in texts and not any("commanded" in x for x in texts)
    assert not [ln for ax in fig.axes for ln in ax.lines if ln.get_linestyle() in ("--", ":")]
    t, s = synthetic(span=60.0)  # transient a quarter of the run: one panel
    attitude_plots(t, s, tmp_path, wheels=False)
    assert len(figures["control_torque.png"].axes) == 1 and "wheel_momentum.png" not in figures


def test_saturation_level():
    cmd = np.array([[0.5, 0.1, -0.4], [0.3, 0.0, -0.1], [0.1, 0.0, 0.0]])
    assert saturation_level(np.clip(cmd, -0.2, 0.2), cmd) == 0.2  # the actuator clips
    assert saturation_level(cmd, cmd) is None  # nothing held at its peak
    held = np.clip(np.vstack([cmd] * 3), -0.2, 0.2)
    assert saturation_level(held, held) == 0.2  # the controller clips: held at 0.2 over several samples
    assert saturation_level(np.zeros_like(cmd), cmd) is None  # cut to zero (momentum limit): no level
    assert saturation_level(np.zeros((4, 3))) is None


def test_campaign_histograms_count_runs_with_units(tmp_path, figures):
    from orchestrator.campaign.summary import plot_campaign

    rows = [{"run": i, "status": "completed", "success": i % 3 > 0, "settling_time_s": 20.0 + 0.3 * i,
             "max_torque_Nm": 2.5 + 0.01 * i, "plant.chaser_mass": 900.0 + 10 * i} for i in range(7)]
    rows.append({"run": 7, "status": "failed", "success": False, "plant.chaser_mass": 990.0})
    dispersion = SimpleNamespace(columns=lambda loops: ["plant.chaser_mass"])
    plan = SimpleNamespace(name="demo", loops=None, dispersion=dispersion)
    files = plot_campaign(plan, rows, str(tmp_path))
    assert [os.path.basename(f) for f in files] == ["histograms.png", "scatter_settling_time_s.png",
                                                    "scatter_max_torque_Nm.png"]
    fig = figures["histograms.png"]
    ax = fig.axes[0]
    assert ax.get_title() == "settling_time_s" and ax.get_xlabel() == "value [s]" and ax.get_ylabel() == "runs"
    assert fig.axes[1].get_xlabel() == "value [N.m]"
    assert all(float(v).is_integer() for v in ax.get_yticks())
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["success", "completed, criteria not met"]
    scatter = figures["scatter_settling_time_s.png"]
    assert [t.get_text() for t in scatter.legends[0].get_texts()] == ["success", "criteria not met", "failed"]
