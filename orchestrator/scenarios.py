"""The shipped scenarios: the paper's four cases and a 6-DOF docking, as SSP system descriptions.

The SSD files in ``orchestrator/scenarios/`` are data, generated from the
definitions here by ``python -m orchestrator.scenarios`` (a test checks they
are up to date). In every scenario the components are named ``plant``,
``controller`` and ``actuator``. Their FMU sources are
``resources/<FMU>.fmu``, as in an SSP archive; when that file is not beside
the SSD, the master uses this project's FMU of that name from the FMU build
folder (building it when it is missing or older than its sources).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path

from models import paper
from models.constants import MU_EARTH

DIR = Path(__file__).resolve().parent / "scenarios"

R, B, I_ = "Real", "Boolean", "Integer"


#: plant -> controller, controller -> actuator/plant, actuator -> plant/controller.
CONNECTIONS = (
    [("plant", f"r[{i}]", "controller", f"r[{i}]") for i in (1, 2, 3)]
    + [("plant", f"v[{i}]", "controller", f"v[{i}]") for i in (1, 2, 3)]
    + [("plant", f"q[{i}]", "controller", f"q[{i}]") for i in (1, 2, 3, 4)]
    + [("plant", f"w[{i}]", "controller", f"w[{i}]") for i in (1, 2, 3)]
    + [("plant", n, "controller", n) for n in ("r_T", "omega_T", "omegadot_T")]
    + [("controller", f"F[{i}]", "plant", f"F[{i}]") for i in (1, 2, 3)]
    + [("controller", f"tau[{i}]", "actuator", f"tau_cmd[{i}]") for i in (1, 2, 3)]
    + [("actuator", f"tau[{i}]", "plant", f"tau[{i}]") for i in (1, 2, 3)]
    + [("actuator", f"h_w[{i}]", "plant", f"h_w[{i}]") for i in (1, 2, 3)]
    + [("actuator", f"h_w[{i}]", "controller", f"h_w[{i}]") for i in (1, 2, 3)]
)


#: The system's own parameters (SSP ``Connector kind="parameter"`` of the system), each connected to
#: every component variable that must hold the same value: name, type, value, unit, description, targets.
#: ``rendezvous run SYSTEM --set chaser_mass=1100`` changes the plant's and the controller's together.
SYSTEM_PARAMETERS = (
    [("chaser_mass", R, paper.CHASER_MASS, "kg", "chaser mass (the plant's, and the controller's model of it)",
      (("plant", "chaser_mass"), ("controller", "mass")))]
    + [(f"chaser_inertia[{i},{j}]", R, float(paper.INERTIA_C[i - 1][j - 1]), "kg.m2",
        "chaser inertia, chaser body frame (the plant's, and the controller's model of it)",
        (("plant", f"I_C[{i},{j}]"), ("controller", f"I_C[{i},{j}]")))
       for i in (1, 2, 3) for j in (1, 2, 3)]
    + [("mu", R, float(MU_EARTH), "m3/s2", "gravitational parameter of the Earth (the plant's, and the controller's "
        "model of it)", (("plant", "mu"), ("controller", "mu")))]
)


@dataclass
class ScenarioDef:
    name: str
    description: str
    stop_time: float
    step: float
    controller: dict
    actuator_fmu: str = "ThrusterActuator"
    actuator: dict = field(default_factory=dict)
    plant: dict = field(default_factory=dict)
    controller_fmu: str = "SDREController"
    rates: dict = field(default_factory=dict)


_ATT_ONLY = {"control_position": (B, False), "control_attitude": (B, True)}

SCENARIOS = {s.name: s for s in (
    ScenarioDef("paper-position",
                "relative position, Table 1 start, elliptic 500 x 10000 km target orbit, 30000 s (Figs. 2-6)",
                paper.POSITION_STOP_TIME, paper.POSITION_STEP,
                {"control_position": (B, True), "control_attitude": (B, False)}),
    ScenarioDef("paper-attitude-thrusters",
                "relative attitude with ideal thrusters, Table 2 start, Q = 1000 I, R = 0.1 I (Figs. 7-9)",
                paper.ATTITUDE_STOP_TIME, paper.ATTITUDE_STEP, dict(_ATT_ONLY)),
    ScenarioDef("paper-attitude-hr0610",
                "relative attitude with HR0610 wheels (5 N.m), Q = 1000 I, R = 0.1 I (Figs. 10-13)",
                paper.ATTITUDE_STOP_TIME, paper.ATTITUDE_STEP,
                dict(_ATT_ONLY, wheels=(B, True), tau_max=(R, paper.TAU_MAX_HR0610)),
                "ReactionWheelActuator", {"preset": ("String", "HR0610")}),
    ScenarioDef("paper-attitude-hr12",
                "relative attitude with HR12 wheels (0.2 N.m), Q = 100 I, R = 0.1 I (Figs. 14-17)",
                paper.ATTITUDE_STOP_TIME, paper.ATTITUDE_STEP,
                dict(_ATT_ONLY, wheels=(B, True), tau_max=(R, paper.TAU_MAX_HR12), Q_q=(R, paper.Q_ATT_HR12),
                     Q_w=(R, paper.Q_ATT_HR12)),
                "ReactionWheelActuator", {"preset": ("String", "HR12")}),
    ScenarioDef("docking-6dof",
                "final approach and docking from 60 m: position and attitude together, SDRE + HR0610 wheels, "
                "close-range position weights Q_r = 1, Q_v = 10, R_F = 10, 600 s",
                600.0, paper.ATTITUDE_STEP,
                {"control_position": (B, True), "control_attitude": (B, True), "wheels": (B, True),
                 "tau_max": (R, paper.TAU_MAX_HR0610), "Q_r": (R, 1.0), "Q_v": (R, 10.0), "R_F": (R, 10.0)},
                "ReactionWheelActuator", {"preset": ("String", "HR0610")},
                {f"r0[{i + 1}]": (R, x) for i, x in enumerate((30.0, -50.0, 10.0))}
                | {f"v0[{i + 1}]": (R, 0.0) for i in range(3)}),
)}


def ssd_path(name: str) -> Path:
    return DIR / f"{name}.ssd"


def write(name: str, directory: Path = DIR) -> Path:
    """Write scenario ``name`` as ``directory/name.ssd``."""
    from .system.ssd import write_ssd

    s = SCENARIOS[name]
    comps = [("plant", "resources/RelativeMotionPlant.fmu", s.plant, s.rates.get("plant", 1)),
             ("controller", f"resources/{s.controller_fmu}.fmu", s.controller, s.rates.get("controller", 1)),
             ("actuator", f"resources/{s.actuator_fmu}.fmu", s.actuator, s.rates.get("actuator", 1))]
    kinds = {}
    for a, b, c, d in CONNECTIONS:
        kinds[(a, b)] = ("output", "Real")
        kinds[(c, d)] = ("input", "Real")
    directory.mkdir(parents=True, exist_ok=True)
    params = [(n, t, v, u, d) for n, t, v, u, d, _ in SYSTEM_PARAMETERS]
    pconns = [(n, c, var) for n, *_, targets in SYSTEM_PARAMETERS for c, var in targets]
    for n, _t, _v, _u, _d, targets in SYSTEM_PARAMETERS:
        for c, var in targets:
            kinds[(c, var)] = ("parameter", "Real")
    return write_ssd(directory / f"{name}.ssd", name, comps, CONNECTIONS, s.description, 0.0, s.stop_time,
                     s.step, "gauss-seidel", kinds, params, pconns)


def main(argv=None) -> int:
    for n in SCENARIOS:
        print(f"wrote {write(n)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
