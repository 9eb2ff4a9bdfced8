"""The shipped scenarios: the paper's four cases and a 6-DOF docking, as SSP system descriptions.

Each case is defined once, in :func:`models.closedloop.scenarios` (the monolithic runs use it);
:func:`fmu_settings` turns it into the FMUs and parameter values of its system.

The SSD files in ``orchestrator/scenarios/`` are data, generated from the
definitions here by ``python -m tools.generate`` (:mod:`tools.scenario_ssds`;
a test checks they are up to date). This module imports only :mod:`models`:
loading a system (``orchestrator.system``) finds a scenario's file here. In every scenario the components are named ``plant``,
``controller`` and ``actuator``. Their FMU sources are
``resources/<FMU>.fmu``, as in an SSP archive; when that file is not beside
the SSD, the master uses this project's FMU of that name from the FMU build
folder (building it when it is missing or older than its sources).
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np

from models import closedloop, paper
from models.constants import MU_EARTH
from models.plant import PlantParams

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


#: The shipped scenarios: :func:`models.closedloop.scenarios`, the one definition of each case. The
#: monolithic runs use it as it is; the SSD files are written from it by :func:`write`.
SCENARIOS = closedloop.scenarios()


def _weights(name: str, matrix, sizes: tuple) -> tuple:
    """The scalar weights of a block-diagonal weight matrix (one scalar per block of ``sizes``)."""
    m = np.asarray(matrix, dtype=float)
    values, k = [], 0
    for n in sizes:
        block = m[k:k + n, k:k + n]
        values.append(float(block[0, 0]))
        k += n
    expected = np.diag(np.repeat(values, sizes))
    if m.shape != expected.shape or not np.array_equal(m, expected):
        raise ValueError(f"scenario weight {name} is not diagonal with one value per block {sizes}: "
                         "the SDREController FMU cannot express it")
    return tuple(values)


def fmu_settings(sc: closedloop.Scenario) -> dict:
    """The FMUs and the parameter values that run scenario ``sc`` as a co-simulation.

    Only values that differ from the FMUs' own start values are given, in a fixed order.

    Returns
    -------
    dict
        component name -> ``(FMU name, {variable: (type, value)})``.

    Raises
    ------
    ValueError
        If the scenario uses a setting the FMUs have no parameter for.
    """
    base = closedloop.Scenario("", "")
    for name in ("F_max", "F_dist", "tau_dist", "controller_mass", "controller_inertia", "riccati_method",
                 "wheels"):
        if getattr(sc, name) != getattr(base, name):
            raise ValueError(f"scenario {sc.name}: {name} = {getattr(sc, name)!r} has no FMU parameter here")
    plant = {}
    for f in fields(PlantParams):
        if not f.init:
            continue
        value, default = getattr(sc.plant, f.name), getattr(base.plant, f.name)
        if np.array_equal(np.asarray(value, dtype=float), np.asarray(default, dtype=float)):
            continue
        a = np.asarray(value)
        t = I_ if f.name == "translation_model" else R
        for idx in np.ndindex(*a.shape):
            suffix = f"[{','.join(str(i + 1) for i in idx)}]" if a.shape else ""
            plant[f"{f.name}{suffix}"] = (t, a[idx].item())
    wheels = sc.actuator != "thrusters"
    controller = {"control_position": (B, sc.control_position), "control_attitude": (B, sc.control_attitude)}
    if wheels:
        controller["wheels"] = (B, True)
    if sc.tau_max:
        controller["tau_max"] = (R, float(sc.tau_max))
    for names, value, default, sizes in ((("Q_r", "Q_v"), sc.Q_pos, base.Q_pos, (3, 3)),
                                         (("R_F",), sc.R_pos, base.R_pos, (3,)),
                                         (("Q_q", "Q_w"), sc.Q_att, base.Q_att, (3, 3)),
                                         (("R_tau",), sc.R_att, base.R_att, (3,))):
        for n, v, d in zip(names, _weights(names[0], value, sizes), _weights(names[0], default, sizes)):
            if v != d:
                controller[n] = (R, v)
    actuator = ("ReactionWheelActuator", {"preset": ("String", sc.actuator)}) if wheels else ("ThrusterActuator", {})
    return {"plant": ("RelativeMotionPlant", plant), "controller": ("SDREController", controller),
            "actuator": actuator}


def ssd_path(name: str) -> Path:
    return DIR / f"{name}.ssd"
