"""Monolithic closed-loop simulation of the paper's cases (no FMI).

Plant + SDRE controller + actuator in one process: the baseline against
which co-simulation results and benchmarks are compared.

Timing, as in a co-simulation with communication step ``h``:

* time is ``t_k = k h`` from an integer counter (never accumulated),
* the controller samples the plant at ``t_k`` and its command is held on
  ``[t_k, t_k+1)`` (sample-and-hold),
* the plant (and, with wheels, the wheel assembly, coupled continuously to
  the attitude dynamics) is integrated to tolerance over each step.
"""

from __future__ import annotations

import csv
import time as _time
from dataclasses import dataclass, field, replace

import numpy as np

from . import paper
from .integrate import DormandPrince
from .metrics import compute_metrics
from .plant import PlantParams, RelativeMotionPlant
from .timegrid import number_of_steps
from .sdre import SDREAttitudeController, SDREPositionController
from .wheels import ReactionWheelAssembly, ThrusterActuator, WheelParams, preset


@dataclass(frozen=True, eq=False)
class Scenario:
    """A closed-loop case.

    Attributes
    ----------
    name, description : str
    plant : PlantParams
    stop_time, step : float
        Run length and communication step [s].
    control_position, control_attitude : bool
    Q_pos, R_pos, Q_att, R_att : ndarray
        SDRE weights.
    F_max, tau_max : float
        Per-axis limits applied by the controller [N, N.m] (0 = unlimited).
    actuator : str
        ``"thrusters"`` or a wheel preset name (``"HR0610"``, ``"HR12"``).
    wheels : WheelParams or None
        Explicit wheel parameters (overrides the preset).
    F_dist, tau_dist : tuple
        Constant disturbance force [N, LVLH] and torque [N.m, chaser frame].
    controller_mass, controller_inertia : optional
        The controller's nominal values (default: the plant's).
    """

    name: str
    description: str
    plant: PlantParams = field(default_factory=PlantParams)
    stop_time: float = paper.POSITION_STOP_TIME
    step: float = paper.POSITION_STEP
    control_position: bool = True
    control_attitude: bool = False
    Q_pos: np.ndarray = field(default_factory=paper.Q_position)
    R_pos: np.ndarray = field(default_factory=paper.R_position)
    Q_att: np.ndarray = field(default_factory=paper.Q_attitude)
    R_att: np.ndarray = field(default_factory=paper.R_attitude)
    F_max: float = 0.0
    tau_max: float = 0.0
    actuator: str = "thrusters"
    wheels: WheelParams | None = None
    F_dist: tuple = (0.0, 0.0, 0.0)
    tau_dist: tuple = (0.0, 0.0, 0.0)
    controller_mass: float | None = None
    controller_inertia: tuple | None = None
    riccati_method: str = "auto"

    def with_(self, **changes) -> "Scenario":
        """A copy with some fields changed."""
        return replace(self, **changes)


def scenarios() -> dict:
    """The paper's four cases (section 7) and the 6-DOF docking case, keyed by scenario name.

    The one definition of the shipped cases: the SSP scenarios (:mod:`orchestrator.scenarios`) are
    generated from these.
    """
    att = dict(stop_time=paper.ATTITUDE_STOP_TIME, step=paper.ATTITUDE_STEP,
               control_position=False, control_attitude=True)
    return {
        "paper-position": Scenario(
            "paper-position",
            "relative position, Table 1 start, elliptic 500 x 10000 km target orbit, 30000 s (Figs. 2-6)"),
        "paper-attitude-thrusters": Scenario(
            "paper-attitude-thrusters",
            "relative attitude with ideal thrusters, Table 2 start, Q = 1000 I, R = 0.1 I (Figs. 7-9)",
            actuator="thrusters", **att),
        "paper-attitude-hr0610": Scenario(
            "paper-attitude-hr0610",
            "relative attitude with HR0610 wheels (5 N.m), Q = 1000 I, R = 0.1 I (Figs. 10-13)",
            actuator="HR0610", tau_max=paper.TAU_MAX_HR0610, **att),
        "paper-attitude-hr12": Scenario(
            "paper-attitude-hr12",
            "relative attitude with HR12 wheels (0.2 N.m), Q = 100 I, R = 0.1 I (Figs. 14-17)",
            actuator="HR12", tau_max=paper.TAU_MAX_HR12, Q_att=paper.Q_attitude(hr12=True), **att),
        "docking-6dof": Scenario(
            "docking-6dof",
            "final approach and docking from 60 m: position and attitude together, SDRE + HR0610 wheels, "
            "close-range position weights Q_r = 1, Q_v = 10, R_F = 10, 600 s",
            plant=PlantParams(r0=(30.0, -50.0, 10.0), v0=(0.0, 0.0, 0.0)), stop_time=600.0, step=paper.ATTITUDE_STEP,
            control_position=True, control_attitude=True, actuator="HR0610", tau_max=paper.TAU_MAX_HR0610,
            Q_pos=np.diag([1.0] * 3 + [10.0] * 3), R_pos=10.0 * np.eye(3)),
    }


@dataclass
class SimulationResult:
    """Trajectories and metrics of a run.

    Attributes
    ----------
    scenario : Scenario
    t : ndarray (N,)
        Sample times [s].
    series : dict[str, ndarray]
        ``"r", "v"`` (N, 3) LVLH; ``"q"`` (N, 4); ``"w"`` (N, 3);
        ``"F"`` (N, 3) applied force; ``"tau"`` (N, 3) applied torque;
        ``"tau_cmd"`` (N, 3); ``"h_w"`` (N, 3); ``"rC_eci", "rT_eci"`` (N, 3);
        ``"riccati_ok"``, ``"saturated"`` (N,) booleans.
    metrics : dict
        :func:`models.metrics.compute_metrics` plus counters.
    wall_time_s : float
    """

    scenario: Scenario
    t: np.ndarray
    series: dict
    metrics: dict
    wall_time_s: float = 0.0

    #: CSV column groups: (series key, component.variable prefix, size).
    COLUMNS = (("r", "plant.r", 3), ("v", "plant.v", 3), ("q", "plant.q", 4), ("w", "plant.w", 3),
               ("range", "plant.range", 1), ("rC_eci", "plant.rC_eci", 3), ("rT_eci", "plant.rT_eci", 3),
               ("F", "controller.F", 3), ("tau_cmd", "controller.tau", 3),
               ("tau", "actuator.tau", 3), ("h_w", "actuator.h_w", 3))

    def columns(self) -> dict:
        """``{"time": t, "component.variable[i]": values, ...}``: the co-simulation's column names."""
        out = {"time": self.t}
        for key, prefix, size in self.COLUMNS:
            a = self.series[key]
            if size == 1:
                out[prefix] = a
            else:
                for i in range(size):
                    out[f"{prefix}[{i + 1}]"] = a[:, i]
        return out

    def to_csv(self, path):
        """Write ``time`` and one column per recorded variable (``component.variable[i]``)."""
        cols = self.columns()
        names = list(cols)
        data = np.column_stack([cols[n] for n in names])
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            for row in data:
                w.writerow([repr(float(x)) for x in row])


def _actuator(sc: Scenario):
    if sc.actuator == "thrusters":
        return ThrusterActuator(sc.tau_max)
    params = sc.wheels if sc.wheels is not None else preset(sc.actuator)
    return ReactionWheelAssembly(params)


def simulate(sc: Scenario, progress=None) -> SimulationResult:
    """Run a scenario monolithically.

    Parameters
    ----------
    sc : Scenario
    progress : callable(k, n), optional
        Called every macro step with the step index and the number of steps.
    """
    wall0 = _time.perf_counter()
    n = number_of_steps(sc.stop_time, sc.step)
    h = sc.step
    plant = RelativeMotionPlant(sc.plant)
    pos = att = None
    if sc.control_position:
        pos = SDREPositionController(sc.controller_mass or sc.plant.chaser_mass, sc.Q_pos, sc.R_pos,
                                     sc.F_max, sc.riccati_method)
    actuator = _actuator(sc)
    wheels = isinstance(actuator, ReactionWheelAssembly)
    if sc.control_attitude:
        I_ctrl = sc.controller_inertia if sc.controller_inertia is not None else sc.plant.I_C
        att = SDREAttitudeController(I_ctrl, sc.Q_att, sc.R_att, sc.tau_max, wheels, sc.riccati_method)
    xw = actuator.initial_state() if wheels else None
    int_aw = DormandPrince(rtol=sc.plant.rtol, atol=1e-13, first_step=1e-2) if wheels else None
    F_dist = np.asarray(sc.F_dist, float)
    tau_dist = np.asarray(sc.tau_dist, float)
    zeros = np.zeros(3)

    N = n + 1
    S = {k: np.zeros((N, m)) for k, m in (("r", 3), ("v", 3), ("q", 4), ("w", 3), ("F", 3), ("tau", 3),
                                           ("tau_cmd", 3), ("h_w", 3), ("rC_eci", 3), ("rT_eci", 3))}
    S["range"] = np.zeros(N)
    S["riccati_ok"] = np.ones(N, dtype=bool)
    S["saturated"] = np.zeros(N, dtype=bool)
    t_arr = np.zeros(N)
    na = 10

    def coupled(t, z, tau_cmd, req):
        xa, xw_ = z[:na], z[na:]
        dxw, hdot, _ = actuator.wheel_rates(xw_, tau_cmd, req)
        tau_b = -(actuator.G @ hdot)
        h_w = actuator.G @ xw_[: actuator.n]
        return np.concatenate((plant.attitude_rhs(t, xa, tau_b, tau_dist, h_w), dxw))

    for k in range(N):
        t = k * h
        o = plant.outputs(t)
        ok = True
        F = zeros
        if pos is not None:
            cr = pos.command(o["r"].tolist() + o["v"].tolist(), o["r_T"], o["omega_T"], o["omegadot_T"],
                             sc.plant.mu)
            F, ok = cr.u, cr.riccati_ok
        h_w = actuator.momentum(xw) if wheels else zeros
        tau_cmd = zeros
        sat = False
        if att is not None:
            ca = att.command(o["q"], o["w"], h_w)
            tau_cmd, ok = ca.u, ok and ca.riccati_ok
            sat = ca.saturated
        if wheels:
            tau_app, _, sat_w = actuator.outputs(xw, tau_cmd)
        else:
            tau_app, _, sat_w = actuator.outputs(tau_cmd)
        t_arr[k] = t
        for key in ("r", "v", "q", "w", "rC_eci", "rT_eci"):
            S[key][k] = o[key]
        S["range"][k] = o["range"]
        S["F"][k], S["tau"][k], S["tau_cmd"][k], S["h_w"][k] = F, tau_app, tau_cmd, h_w
        S["riccati_ok"][k], S["saturated"][k] = ok, sat or sat_w
        if progress is not None:
            progress(k, n)
        if k == n:
            break
        if sc.control_position or np.any(F_dist):
            plant.do_step(t, h, F=F, F_dist=F_dist, attitude_=False)
        if wheels:
            z = np.concatenate((plant.x_att, xw))
            req = actuator.request(tau_cmd)  # held over the step: one request, not one per evaluation
            z = int_aw.integrate(lambda tt, zz: coupled(tt, zz, tau_cmd, req), t, z, t + h)
            plant.x_att = z[:na]
            plant.x_att[0:4] /= np.linalg.norm(plant.x_att[0:4])
            xw = z[na:]
        elif sc.control_attitude or np.any(tau_dist) or np.any(plant.x_att[4:10]):
            plant.do_step(t, h, tau=tau_app, tau_dist=tau_dist, translation=False)

    metrics = compute_metrics(
        t_arr,
        r=S["r"] if sc.control_position else None, v=S["v"] if sc.control_position else None,
        F=S["F"] if sc.control_position else None,
        q=S["q"] if sc.control_attitude else None, w=S["w"] if sc.control_attitude else None,
        tau=S["tau"] if sc.control_attitude else None,
        h_w=S["h_w"] if (sc.control_attitude and wheels) else None,
        mass=sc.plant.chaser_mass, target_period=plant.orbit.period)
    metrics["riccati_fallbacks"] = int((pos.n_fallback if pos else 0) + (att.n_fallback if att else 0))
    metrics["steps_over_10x_umax"] = int((pos.n_over_10x if pos else 0) + (att.n_over_10x if att else 0))
    metrics["steps_saturated"] = int(S["saturated"].sum())
    return SimulationResult(sc, t_arr, S, metrics, _time.perf_counter() - wall0)
