"""The standard components' signals: the one place that knows the names ``plant.*``, ``controller.*``,
``actuator.*``.

The master, the recorder and the campaign are generic: they record and pass
``component.variable`` columns. The metrics, the plots and the docking stop
condition need to know which column is the relative position, the force, the
attitude...: they find them here. A system whose components have other names
or ports still runs and records; the metrics and plots that need a missing
signal are left out.
"""

from __future__ import annotations

import numpy as np

#: The chaser's dynamics (relative position and velocity, attitude, rates, orbit).
PLANT = "plant"
#: The SDRE controller (force command, loop switches, nominal mass).
CONTROLLER = "controller"
#: The torque actuator (thrusters or reaction wheels).
ACTUATOR = "actuator"

#: ``{signal: (column prefix, size)}``; signal names as in :attr:`models.closedloop.SimulationResult.series`.
SIGNALS = {
    "r": (f"{PLANT}.r", 3),  # relative position, LVLH [m]
    "v": (f"{PLANT}.v", 3),  # relative velocity, LVLH [m/s]
    "rC_eci": (f"{PLANT}.rC_eci", 3),  # chaser position, ECI [m]
    "rT_eci": (f"{PLANT}.rT_eci", 3),  # target position, ECI [m]
    "q": (f"{PLANT}.q", 4),  # attitude error quaternion
    "w": (f"{PLANT}.w", 3),  # relative angular velocity, body [rad/s]
    "F": (f"{CONTROLLER}.F", 3),  # control force, LVLH [N]
    "tau": (f"{ACTUATOR}.tau", 3),  # control torque, body [N.m]
    "h_w": (f"{ACTUATOR}.h_w", 3),  # wheel momentum, body [N.m.s]
}


#: The controller's flag: a stabilising Riccati solution was found at that communication point.
RICCATI_OK = f"{CONTROLLER}.riccati_ok"


def riccati_fallback_steps(columns: dict):
    """Communication points at which the controller had no stabilising Riccati solution (it held its last
    gain), or None when the flag was not recorded."""
    ok = columns.get(RICCATI_OK)
    if ok is None or not len(ok):
        return None
    return int((ok == 0).sum())


def vector(columns: dict, prefix: str, n: int):
    """The recorded vector ``prefix[1..n]`` as an (N, n) array, or None when not recorded."""
    keys = [f"{prefix}[{i}]" for i in range(1, n + 1)]
    if all(k in columns for k in keys):
        return np.column_stack([columns[k] for k in keys])
    return None


def signals(columns: dict) -> dict:
    """``{signal: (N, n) array or None}`` for every signal of :data:`SIGNALS`."""
    return {k: vector(columns, prefix, n) for k, (prefix, n) in SIGNALS.items()}


def loops(system) -> dict:
    """Which loops are closed and the numbers the metrics need, from the loaded system's values.

    Each value is the ``--set`` value, else the SSD's binding, else the FMU's
    start value (:meth:`orchestrator.system.System.value`).

    Returns
    -------
    dict
        ``position``, ``attitude``: whether the controller closes that loop
        (``None`` without a controller); ``mass``: the chaser's mass [kg] or
        ``None``; ``orbit``: the plant's orbit (``perigee_altitude``,
        ``apogee_altitude``, ``earth_radius``, ``mu``) or ``None``.
    """

    def boolean(x):
        return None if x is None else bool(x)

    out = {"position": boolean(system.value(CONTROLLER, "control_position")),
           "attitude": boolean(system.value(CONTROLLER, "control_attitude"))}
    def number(x):
        return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else None

    out["mass"] = number(system.value(PLANT, "chaser_mass"))
    orbit = {k: number(system.value(PLANT, k)) for k in ("perigee_altitude", "apogee_altitude", "earth_radius", "mu")}
    out["orbit"] = orbit if None not in orbit.values() else None
    return out


def closes(loop: str, loops_: dict | None, s: dict) -> bool:
    """Whether the run closed ``loop`` ("position" or "attitude"): as the controller says, else whether its
    command (force or torque) was ever non-zero."""
    known = (loops_ or {}).get(loop)
    if known is not None:
        return known
    cmd = s["F"] if loop == "position" else s["tau"]
    return cmd is not None and bool(np.any(cmd))


def docked_condition(max_range=0.05, max_speed=1e-3):
    """The docking stop condition on the plant's relative position and velocity (``--stop-when-docked``)."""
    from ..engine.stop import Docked

    return Docked(PLANT, "r", "v", max_range, max_speed)
