"""Co-simulation components: each model with its interface declared once.

A component is a pure-Python object (no FMI) with

* ``VARIABLES``: the declaration of every parameter, input and output (name,
  type, shape, unit, start, description, and for outputs the inputs they
  depend on directly). The FMU registration, the model description, the
  docs table and the CSV columns are all generated from it.
* ``values``: the current value of every variable, keyed by name (numpy
  arrays for Reals, Python scalars otherwise).
* ``initialize(t0)``: validate the parameters (raising
  :class:`~models.errors.ParameterError` naming the variable) and build the
  models; ``compute_outputs(t)``: outputs at a communication point from the
  state and the current inputs; ``step(t, h)``: advance the state with the
  inputs held; ``get_state()``/``set_state()``: everything that determines
  the future, as JSON-serialisable data.

Drop-in alternatives share their ports by construction: they are built from
the same declarations (``CONTROLLER_PORTS``, ``ACTUATOR_PORTS``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from . import paper
from .constants import MU_EARTH, R_EARTH, RPM
from .elements import element_names
from .errors import NonFiniteError, ParameterError
from .integrate import DormandPrince
from .lqr import LQRAttitudeController, LQRPositionController
from .plant import RTOL_RANGE, PlantParams, RelativeMotionPlant
from .sdre import SDREAttitudeController, SDREPositionController
from .sdre import _norm as _quaternion_norm
from .wheels import ReactionWheelAssembly, ThrusterActuator, preset


@dataclass(frozen=True)
class Var:
    """One declared variable of a component.

    Attributes
    ----------
    name : str
        Base name (``"r"``); vector elements are ``r[1]``..., matrix elements ``I_C[1,2]``.
    causality : {"parameter", "input", "output"}
    type : {"Real", "Integer", "Boolean", "String"}
    shape : tuple
        ``()`` for a scalar, ``(3,)``, ``(3, 3)``...
    unit : str or None
        SI unit (Reals only), e.g. ``"m"``, ``"N.m"``; ``"1"`` for dimensionless.
    start : object
        Start value (scalar, or nested sequence of the shape); required for
        parameters and inputs.
    description : str
        Of a choice (``items``), followed by the items' meanings (``0 = ..., 1 = ...``).
    depends : tuple of str
        For outputs: the inputs it depends on directly at a communication
        point (direct feedthrough); ``()`` when it depends only on the state.
    min, max : float or int or None
        The smallest and the largest valid value of every element (Real and Integer parameters), inclusive,
        as FMI's ``min``/``max``; None: no bound. A bound that only the model can check (a strict ``> 0``,
        a relation between parameters) is the model's own, checked when it is built.
    items : tuple of (int, str)
        Of an Integer that is a choice: ``(value, meaning)`` for each valid value (``min``/``max`` are then
        the smallest and the largest value).
    """

    name: str
    causality: str
    type: str = "Real"
    shape: tuple = ()
    unit: str | None = None
    start: object = None
    description: str = ""
    depends: tuple = ()
    min: object = None
    max: object = None
    items: tuple = ()

    @property
    def size(self) -> int:
        return int(np.prod(self.shape)) if self.shape else 1

    def element_names(self) -> list[str]:
        """FMI structured names of the scalar elements, row-major (``I_C[1,1], I_C[1,2], ...``)."""
        return element_names(self.name, self.shape)

    def start_values(self) -> list:
        """The start value of every scalar element (flattened, row-major)."""
        if self.start is None:
            return [None] * self.size
        if not self.shape:
            return [self.start]
        return list(np.asarray(self.start, dtype=object).reshape(-1))

    def limits_text(self) -> str:
        """What a valid value is, in words (``"in [0, 0.99]"``, ``"0 or 1"``; ``""``: any value)."""
        if self.items:
            vals = [str(v) for v, _ in self.items]
            return vals[0] if len(vals) == 1 else ", ".join(vals[:-1]) + " or " + vals[-1]
        lo, hi = (None if b is None else _fmt_bound(b, self.type) for b in (self.min, self.max))
        if lo is not None and hi is not None:
            return f"in [{lo}, {hi}]"
        return f">= {lo}" if lo is not None else f"<= {hi}" if hi is not None else ""

    def check(self, element: str, x):
        """Raise :class:`ParameterError` naming ``element`` when ``x`` is outside :attr:`min`/:attr:`max`
        or not one of :attr:`items` (the FMU's side of the model description's limits)."""
        if self.items:
            ok = x in {v for v, _ in self.items}
        elif self.min is None and self.max is None:
            return
        else:
            ok = (self.min is None or x >= self.min) and (self.max is None or x <= self.max)
        if not ok:
            raise ParameterError(element, x, f"must be {self.limits_text()} ({self.description})")


def _fmt_bound(b, typ):
    return str(int(b)) if typ == "Integer" else repr(float(b))


def P(name, shape=(), unit=None, start=None, description="", type="Real", min=None, max=None, items=()):
    """A parameter. ``items``: ``{value: meaning}`` of an Integer that is a choice (its description then ends
    with the meanings, ``0 = ..., 1 = ...``, and its ``min``/``max`` are the smallest and the largest value)."""
    items = tuple(sorted(dict(items).items()))
    if items:
        meanings = ", ".join(f"{v} = {m}" for v, m in items)
        description = f"{description}: {meanings}" if description else meanings
        min, max = items[0][0], items[-1][0]
    return Var(name, "parameter", type, shape, unit, start, description, (), min, max, items)


def I(name, shape=(), unit=None, start=None, description="", type="Real"):
    """An input."""
    return Var(name, "input", type, shape, unit, start, description)


def O(name, shape=(), unit=None, description="", type="Real", depends=()):
    """An output."""
    return Var(name, "output", type, shape, unit, None, description, tuple(depends))


def _mat(a):
    return [list(map(float, row)) for row in a]


class Component:
    """Base class: value store, input checks, state helpers."""

    NAME = "Component"
    DESCRIPTION = ""
    VARIABLES: tuple = ()
    #: (start time, stop time, step) for running the component alone.
    DEFAULT_EXPERIMENT = (0.0, 10.0, 1.0)

    def __init__(self):
        self.values = {}
        for v in self.VARIABLES:
            if v.type == "Real":
                self.values[v.name] = (np.zeros(v.shape) if v.start is None
                                       else np.array(v.start, dtype=float).reshape(v.shape))
            elif v.type == "Integer":
                self.values[v.name] = int(v.start or 0)
            elif v.type == "Boolean":
                self.values[v.name] = bool(v.start)
            else:
                self.values[v.name] = str(v.start or "")
        self.initialized = False

    @classmethod
    def variables(cls, causality=None):
        return [v for v in cls.VARIABLES if causality is None or v.causality == causality]

    def __getitem__(self, name):
        return self.values[name]

    def check_inputs(self, t):
        """Raise :class:`NonFiniteError` naming the first NaN or infinite input."""
        values = self.values
        for v in self._real_inputs():
            a = values[v.name]
            # a finite sum is the common case (one call per input); a NaN or infinity makes it non-finite,
            # and so may an overflow, which the element-wise check then clears
            if not math.isfinite(a.sum()):
                if not np.all(np.isfinite(a)):
                    name, x = next((n, float(x)) for n, x in zip(v.element_names(), a.reshape(-1))
                                   if not math.isfinite(x))
                    raise NonFiniteError(f"input {name} = {x!r} is not finite at t = {t!r}")

    @classmethod
    def _real_inputs(cls):
        """The Real inputs (computed once per class)."""
        got = cls.__dict__.get("_REAL_INPUTS")
        if got is None:
            got = tuple(v for v in cls.VARIABLES if v.causality == "input" and v.type == "Real")
            cls._REAL_INPUTS = got
        return got

    def param(self, name, positive=False, nonneg=False):
        """A scalar Real parameter, validated."""
        x = float(self.values[name])
        if not math.isfinite(x):
            raise ParameterError(name, x, "must be finite")
        if positive and not x > 0:
            raise ParameterError(name, x, "must be > 0")
        if nonneg and not x >= 0:
            raise ParameterError(name, x, "must be >= 0")
        return x

    def vector(self, name):
        a = np.array(self.values[name], dtype=float)
        if not np.all(np.isfinite(a)):
            raise ParameterError(name, a.tolist(), "must be finite")
        return a

    #: True when :meth:`step` changes nothing the outputs depend on (the outputs are a function of the
    #: inputs and parameters, as for the controllers and the ideal thrusters): an FMU then keeps its
    #: outputs over a step instead of computing them again (for the SDRE controller: one Riccati solve
    #: per step, as in the monolithic run, not two).
    OUTPUTS_KEPT_OVER_STEP = False

    # lifecycle, overridden
    def initialize(self, t0: float = 0.0):
        self.initialized = True

    def compute_outputs(self, t: float):
        pass

    def step(self, t: float, h: float):
        pass

    def get_state(self):
        return None

    def set_state(self, s):
        pass

    @classmethod
    def step_changes_state(cls) -> bool:
        """False when :meth:`step` is the base class's no-op (nothing to roll back after a failed step)."""
        return cls.step is not Component.step

    def snapshot(self):
        """Everything :meth:`restore` needs to undo a failed :meth:`step` (default: :meth:`get_state`; a
        component may keep it in a cheaper, non-serialisable form)."""
        return self.get_state()

    def restore(self, s):
        """Back to a :meth:`snapshot`."""
        self.set_state(s)


def _arr(x):
    return None if x is None else np.asarray(x, dtype=float).tolist()


# ----------------------------------------------------------------------------
# Plant
# ----------------------------------------------------------------------------
_I0 = _mat(paper.INERTIA_C)


class PlantComponent(Component):
    """Orbit + relative translation + relative attitude (:class:`models.plant.RelativeMotionPlant`)."""

    NAME = "RelativeMotionPlant"
    DESCRIPTION = ("Target Kepler orbit, chaser relative translation in the target's LVLH frame "
                   "(x radial, y along-track, z orbit normal) and relative attitude (quaternion, "
                   "scalar last); Navabi & Akhromadi eqs. 3-29.")
    DEFAULT_EXPERIMENT = (0.0, 1000.0, 10.0)
    VARIABLES = (
        P("mu", (), "m3/s2", MU_EARTH, "gravitational parameter of the Earth", min=0.0),
        P("earth_radius", (), "m", R_EARTH, "Earth radius (altitudes are above it)", min=0.0),
        P("perigee_altitude", (), "m", paper.PERIGEE_ALTITUDE, "target orbit perigee altitude"),
        P("apogee_altitude", (), "m", paper.APOGEE_ALTITUDE, "target orbit apogee altitude"),
        P("theta0", (), "rad", paper.THETA0, "target true anomaly at the start time"),
        P("chaser_mass", (), "kg", paper.CHASER_MASS, "chaser mass", min=0.0),
        P("I_C", (3, 3), "kg.m2", _I0, "chaser inertia, chaser body frame"),
        P("I_T", (3, 3), "kg.m2", _mat(paper.INERTIA_T), "target inertia, target body frame"),
        P("r0", (3,), "m", list(paper.TABLE1_R0), "initial relative position, LVLH"),
        P("v0", (3,), "m/s", list(paper.TABLE1_V0), "initial relative velocity (in the rotating LVLH frame)"),
        P("q0", (4,), "1", list(paper.TABLE2_Q0), "initial relative quaternion, scalar last (unit norm)", min=-1.0,
          max=1.0),
        P("w0", (3,), "rad/s", list(paper.TABLE2_W0), "initial relative angular velocity, target frame"),
        P("wT0", (3,), "rad/s", [0.0, 0.0, 0.0], "initial target angular velocity, target frame (0: non-rotating)"),
        P("translation_model", (), None, 0, type="Integer",
          items={0: "exact nonlinear (eq. 3)", 1: "Clohessy-Wiltshire (eq. 4)"}),
        P("rtol", (), "1", 1e-11, "relative tolerance of the integrator inside a communication step (below 1e-13 "
          "double precision cannot honour it; above 1e-3 the error control no longer resolves the dynamics)",
          min=RTOL_RANGE[0], max=RTOL_RANGE[1]),
        I("F", (3,), "N", [0.0] * 3, "control force on the chaser, LVLH"),
        I("tau", (3,), "N.m", [0.0] * 3, "control torque on the chaser body, chaser frame"),
        I("h_w", (3,), "N.m.s", [0.0] * 3, "wheel angular momentum relative to the chaser body, chaser frame"),
        I("F_dist", (3,), "N", [0.0] * 3, "disturbance force on the chaser, LVLH"),
        I("tau_dist", (3,), "N.m", [0.0] * 3, "disturbance torque on the chaser, chaser frame"),
        O("r", (3,), "m", "relative position of the chaser, LVLH"),
        O("v", (3,), "m/s", "relative velocity of the chaser, LVLH (rotating-frame derivative)"),
        O("q", (4,), "1", "relative quaternion of the chaser w.r.t. the target, scalar last"),
        O("w", (3,), "rad/s", "relative angular velocity of the chaser, target frame"),
        O("range", (), "m", "distance |r| between chaser and target"),
        O("r_T", (), "m", "target orbit radius"),
        O("theta_T", (), "rad", "target true anomaly, in [0, 2 pi)"),
        O("omega_T", (), "rad/s", "target orbit rate h / r_T^2"),
        O("omegadot_T", (), "rad/s2", "derivative of the target orbit rate"),
        O("rC_eci", (3,), "m", "chaser position, ECI"),
        O("vC_eci", (3,), "m/s", "chaser velocity, ECI"),
        O("rT_eci", (3,), "m", "target position, ECI"),
        O("vT_eci", (3,), "m/s", "target velocity, ECI"),
    )

    def params(self) -> PlantParams:
        v = self.values
        kw = {}
        for name in ("mu", "earth_radius", "perigee_altitude", "apogee_altitude", "theta0", "chaser_mass", "rtol"):
            kw[name] = float(v[name])
        for name in ("I_C", "I_T"):
            kw[name] = tuple(map(tuple, v[name]))
        for name in ("r0", "v0", "q0", "w0", "wT0"):
            kw[name] = tuple(v[name])
        kw["translation_model"] = int(v["translation_model"])
        return PlantParams(**kw)

    def initialize(self, t0=0.0):
        self.t0 = float(t0)
        self.plant = RelativeMotionPlant(self.params())
        self.initialized = True

    def compute_outputs(self, t):
        # the orbit is parametrised by the time since the start
        values = self.values
        for k, val in self.plant.output_values(t - self.t0).items():
            if isinstance(val, list):
                values[k][...] = val  # the output's own array, in place
            else:
                values[k] = np.array(val)

    def step(self, t, h):
        v = self.values
        self.plant.do_step(t - self.t0, h, F=v["F"], tau=v["tau"], h_w=v["h_w"], F_dist=v["F_dist"],
                           tau_dist=v["tau_dist"])

    def get_state(self):
        xt, xa, ht, ha = self.plant.get_state()
        return {"x_trans": _arr(xt), "x_att": _arr(xa), "h_trans": ht, "h_att": ha}

    def snapshot(self):
        return self.plant.get_state()  # copies of the state arrays and the step sizes

    def restore(self, s):
        self.plant.set_state(s)

    def set_state(self, s):
        self.plant.set_state((s["x_trans"], s["x_att"], s["h_trans"], s["h_att"]))


# ----------------------------------------------------------------------------
# Controllers
# ----------------------------------------------------------------------------
_NAV = ("r", "v", "r_T", "omega_T", "omegadot_T")
_ATT = ("q", "w", "h_w")

#: The ports every controller has (SDRE and its drop-in alternatives).
CONTROLLER_PORTS = (
    I("r", (3,), "m", [0.0] * 3, "relative position, LVLH"),
    I("v", (3,), "m/s", [0.0] * 3, "relative velocity, LVLH"),
    I("q", (4,), "1", [0.0, 0.0, 0.0, 1.0], "relative quaternion, scalar last"),
    I("w", (3,), "rad/s", [0.0] * 3, "relative angular velocity, target frame"),
    I("h_w", (3,), "N.m.s", [0.0] * 3, "wheel momentum, chaser frame"),
    I("r_T", (), "m", 1.6378137e7, "target orbit radius (navigation data)"),
    I("omega_T", (), "rad/s", 2.3166e-4, "target orbit rate (navigation data)"),
    I("omegadot_T", (), "rad/s2", 0.0, "derivative of the target orbit rate (navigation data)"),
    O("F", (3,), "N", "commanded control force, LVLH", depends=_NAV),
    O("tau", (3,), "N.m", "commanded control torque on the chaser body, chaser frame", depends=_ATT),
    O("riccati_ok", (), None, "false when the stabilising Riccati solution did not exist and the last "
      "valid gain was used", type="Boolean", depends=_NAV + _ATT),
)

_CONTROLLER_PARAMS = (
    P("mu", (), "m3/s2", MU_EARTH, "gravitational parameter used by the controller", min=0.0),
    P("mass", (), "kg", paper.CHASER_MASS, "chaser mass used by the controller", min=0.0),
    P("I_C", (3, 3), "kg.m2", _I0, "chaser inertia used by the controller"),
    P("Q_r", (), "1", paper.Q_R, "position weight (eq. 70)", min=0.0),
    P("Q_v", (), "1", paper.Q_V, "velocity weight (eq. 70)", min=0.0),
    P("R_F", (), "1", paper.R_F, "force weight (eq. 70)", min=0.0),
    P("Q_q", (), "1", paper.Q_ATT, "quaternion weight (eq. 71; 100 for HR12, eq. 72)", min=0.0),
    P("Q_w", (), "1", paper.Q_ATT, "angular velocity weight (eq. 71; 100 for HR12, eq. 72)", min=0.0),
    P("R_tau", (), "1", paper.R_TAU, "torque weight (eqs. 71-72)", min=0.0),
    P("F_max", (), "N", 0.0, "per-axis force limit, eq. (62) (0 = unlimited)", min=0.0),
    P("tau_max", (), "N.m", 0.0, "per-axis torque limit, eq. (62) (0 = unlimited)", min=0.0),
    P("control_position", (), None, True, "compute the force command", type="Boolean"),
    P("control_attitude", (), None, True, "compute the torque command", type="Boolean"),
    P("wheels", (), None, False, "the chaser has reaction wheels (h_w enters the SDC model)", type="Boolean"),
)


class _ControllerBase(Component):
    DEFAULT_EXPERIMENT = (0.0, 10.0, 1.0)
    OUTPUTS_KEPT_OVER_STEP = True  # sample-and-hold: the command changes only with the inputs

    def weights(self):
        qr, qv = self.param("Q_r", nonneg=True), self.param("Q_v", nonneg=True)
        rf = self.param("R_F", positive=True)
        qq, qw = self.param("Q_q", nonneg=True), self.param("Q_w", nonneg=True)
        rt = self.param("R_tau", positive=True)
        return (np.diag([qr] * 3 + [qv] * 3), rf * np.eye(3), np.diag([qq] * 3 + [qw] * 3), rt * np.eye(3))

    def common(self):
        self.mu = self.param("mu", positive=True)
        self.mass = self.param("mass", positive=True)
        self.F_max = self.param("F_max", nonneg=True)
        self.tau_max = self.param("tau_max", nonneg=True)
        self.I_C = self.vector("I_C")
        self.do_pos = bool(self.values["control_position"])
        self.do_att = bool(self.values["control_attitude"])
        self.wheels = bool(self.values["wheels"])


class SDREControllerComponent(_ControllerBase):
    """SDRE position and attitude controller (:mod:`models.sdre`), sample-and-hold."""

    NAME = "SDREController"
    DESCRIPTION = ("SDRE relative-position and relative-attitude controller: exact SDC factorisation, "
                   "Riccati from the Hamiltonian's stable subspace, per-axis constraint (eqs. 30-62).")
    VARIABLES = _CONTROLLER_PARAMS + (
        P("riccati_method", (), None, 0, "Riccati solver", type="Integer",
          items={0: "auto", 1: "eigenvectors (the paper's)", 2: "ordered Schur"}),
    ) + CONTROLLER_PORTS

    METHODS = {0: "auto", 1: "eigen", 2: "schur"}

    def initialize(self, t0=0.0):
        self.common()
        Qp, Rp, Qa, Ra = self.weights()
        m = int(self.values["riccati_method"])
        if m not in self.METHODS:
            raise ParameterError("riccati_method", m, "must be 0 (auto), 1 (eigen) or 2 (schur)")
        self.pos = SDREPositionController(self.mass, Qp, Rp, self.F_max, self.METHODS[m]) if self.do_pos else None
        try:
            self.att = (SDREAttitudeController(self.I_C, Qa, Ra, self.tau_max, self.wheels, self.METHODS[m])
                        if self.do_att else None)
        except ParameterError as e:
            raise ParameterError("I_C" if e.name == "I_C" else e.name, e.value, e.reason) from None
        self.initialized = True

    def compute_outputs(self, t):
        v = self.values
        ok = True
        if self.pos is not None:
            r_T = float(v["r_T"])
            if r_T > 0:
                x = np.concatenate((v["r"], v["v"]))
                r = self.pos.command(x, r_T, float(v["omega_T"]), float(v["omegadot_T"]), self.mu, key=t)
                v["F"] = r.u
                ok = r.riccati_ok
            else:  # no navigation data yet (e.g. a master reading outputs before connecting): no command
                v["F"] = np.zeros(3)
                ok = False
        if self.att is not None:
            q = np.asarray(v["q"], dtype=float)
            n = _quaternion_norm(q)  # np.linalg.norm(q), computed once for the test and the command
            if n > 0:
                r = self.att._command(q, n, v["w"], v["h_w"], t)
                v["tau"] = r.u
                ok = ok and r.riccati_ok
            else:  # a zero quaternion is no attitude: no command
                v["tau"] = np.zeros(3)
                ok = False
        v["riccati_ok"] = bool(ok)

    def get_state(self):
        s = {}
        for key, c in (("pos", self.pos), ("att", self.att)):
            if c is not None:
                s[key] = list(c.get_state())  # JSON-ready: the gain, the counters, the warm start's memory
        return s

    def set_state(self, s):
        for key, c in (("pos", self.pos), ("att", self.att)):
            if c is not None and key in s:
                c.set_state(tuple(s[key]))


#: The LQR's own descriptions of shared declarations it uses differently (nothing else of them differs).
_LQR_DESCRIPTIONS = {
    "wheels": "no effect on the LQR (accepted for drop-in compatibility): its attitude model is linearised "
              "at zero wheel momentum, h_w is not used",
    "h_w": "wheel momentum, chaser frame (not used by the LQR)",
    "riccati_ok": "always true: the gains are constant, one Riccati solution each (attitude: when the "
                  "component is built, on leaving initialisation mode or at the first output read; position: "
                  "at the first output evaluation); no stabilising solution is an FMU error then, never false",
}


class LQRControllerComponent(_ControllerBase):
    """Constant-gain LQR (CW position model, linearised attitude): a drop-in for the SDRE controller."""

    NAME = "LQRController"
    DESCRIPTION = ("Constant-gain LQR on the Clohessy-Wiltshire model (position) and on the attitude model "
                   "linearised at the goal, same weights and ports as SDREController.")
    VARIABLES = tuple(replace(v, description=_LQR_DESCRIPTIONS.get(v.name, v.description))
                      for v in _CONTROLLER_PARAMS + (
        P("orbit_rate", (), "rad/s", 0.0, "orbit rate of the CW model (0: the omega_T input at the first "
          "evaluation)", min=0.0),
    ) + CONTROLLER_PORTS)

    def initialize(self, t0=0.0):
        self.common()
        self.Qp, self.Rp, Qa, Ra = self.weights()
        self.n = self.param("orbit_rate", nonneg=True)
        self.pos = None
        self.att = LQRAttitudeController(self.I_C, Qa, Ra, self.tau_max) if self.do_att else None
        self.initialized = True

    def _position(self):
        if self.pos is None:
            n = self.n if self.n > 0 else float(self.values["omega_T"])
            if not (math.isfinite(n) and n > 0):
                raise NonFiniteError(f"orbit rate for the CW model is {n!r}: set orbit_rate or connect omega_T")
            self.n_used = n
            self.pos = LQRPositionController(self.mass, self.Qp, self.Rp, n, self.F_max)
        return self.pos

    def compute_outputs(self, t):
        v = self.values
        if self.do_pos:
            v["F"] = self._position().command(np.concatenate((v["r"], v["v"]))).u
        if self.att is not None:
            v["tau"] = self.att.command(v["q"], v["w"]).u
        v["riccati_ok"] = True

    def get_state(self):
        return {"n_used": getattr(self, "n_used", None) if self.pos is not None else None}

    def set_state(self, s):
        self.pos = None
        n = s.get("n_used")
        if n is not None:
            self.n_used = n
            self.pos = LQRPositionController(self.mass, self.Qp, self.Rp, n, self.F_max)


# ----------------------------------------------------------------------------
# Actuators
# ----------------------------------------------------------------------------
#: The ports every attitude actuator has.
ACTUATOR_PORTS = (
    I("tau_cmd", (3,), "N.m", [0.0] * 3, "desired torque on the chaser body, chaser frame"),
    O("tau", (3,), "N.m", "torque actually applied to the chaser body, chaser frame", depends=("tau_cmd",)),
    O("h_w", (3,), "N.m.s", "wheel angular momentum relative to the body, chaser frame"),
    O("saturated", (), None, "a torque or momentum limit is active", type="Boolean", depends=("tau_cmd",)),
)

_AXES = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]


class ReactionWheelComponent(Component):
    """Reaction-wheel assembly (:mod:`models.wheels`), integrated over each step with the command held."""

    NAME = "ReactionWheelActuator"
    DESCRIPTION = ("Reaction-wheel assembly: up to four wheels with a spin-axis matrix, torque and momentum "
                   "limits, optional motor lag and friction; presets HR0610 (5 N.m) and HR12 (0.2 N.m).")
    DEFAULT_EXPERIMENT = (0.0, 10.0, 0.1)
    VARIABLES = (
        P("preset", (), None, "HR0610", "wheel type: HR0610, HR12 or custom", type="String"),
        P("tau_max", (), "N.m", 0.0, "motor torque limit per wheel (0: the preset's)", min=0.0),
        P("h_max", (), "N.m.s", 0.0, "momentum limit per wheel (0: the preset's; HR12: 12, 25 or 50)", min=0.0),
        P("omega_max", (), "rad/s", 6000.0 * RPM, "wheel speed at h_max", min=0.0),
        P("time_constant", (), "s", 0.0, "first-order motor lag (0: ideal motor)", min=0.0),
        P("viscous_friction", (), "N.m.s/rad", 0.0, "viscous friction coefficient", min=0.0),
        P("coulomb_friction", (), "N.m", 0.0, "Coulomb friction torque", min=0.0),
        P("h_w0", (3,), "N.m.s", [0.0] * 3, "initial wheel momentum, chaser frame"),
        P("spin_axes", (3, 4), "1", _AXES, "spin axes of up to 4 wheels (columns, chaser frame; a zero "
          "column is no wheel)"),
    ) + ACTUATOR_PORTS

    def wheel_params(self):
        v = self.values
        name = str(v["preset"])
        G = self.vector("spin_axes")
        cols = [j for j in range(G.shape[1]) if np.linalg.norm(G[:, j]) > 0]
        if len(cols) < 3:
            raise ParameterError("spin_axes", G.tolist(), "needs at least 3 non-zero columns")
        G = G[:, cols]
        over = dict(spin_axes=G, time_constant=self.param("time_constant", nonneg=True),
                    viscous=self.param("viscous_friction", nonneg=True),
                    coulomb=self.param("coulomb_friction", nonneg=True),
                    omega_max=self.param("omega_max", positive=True))
        tmax, hmax = self.param("tau_max", nonneg=True), self.param("h_max", nonneg=True)
        if name == "custom":
            if tmax <= 0 or hmax <= 0:
                raise ParameterError("tau_max" if tmax <= 0 else "h_max", tmax if tmax <= 0 else hmax,
                                     "must be > 0 with preset = custom")
        if tmax > 0:
            over["tau_max"] = tmax
        if hmax > 0:
            if name == "HR12":
                over["momentum"] = hmax
            else:
                over["h_max"] = hmax
        h0_body = self.vector("h_w0")
        over["h0"] = np.linalg.pinv(G / np.linalg.norm(G, axis=0)) @ h0_body
        return preset(name, **over)

    def initialize(self, t0=0.0):
        self.rw = ReactionWheelAssembly(self.wheel_params())
        self.x = self.rw.initial_state()
        self.integrator = DormandPrince(rtol=1e-11, atol=1e-12, first_step=1e-2)
        self.initialized = True

    def compute_outputs(self, t):
        if self.rw.piecewise_linear:  # scalar arithmetic on 3-vectors (numpy's per-call cost dominates there)
            tau, hw, sat = self.rw.outputs_list(self.x.tolist(), self.values["tau_cmd"].tolist())
            tau, h = np.array(tau), np.array(hw)
        else:
            tau, h, sat = self.rw.outputs(self.x, self.values["tau_cmd"])
        self.values["tau"], self.values["h_w"], self.values["saturated"] = tau, h, bool(sat)

    def step(self, t, h):
        if self.rw.piecewise_linear:  # ideal motor, no friction: the exact solution, in closed form
            self.x = np.array(self.rw.advance_list(self.x.tolist(), self.values["tau_cmd"].tolist(), h))
            return
        cmd = np.array(self.values["tau_cmd"], dtype=float)
        req = self.rw.request(cmd)
        self.x = self.integrator.integrate(lambda tt, x: self.rw.rhs(x, cmd, req), t, self.x, t + h)

    def get_state(self):
        return {"x": _arr(self.x), "h": self.integrator.h}

    def set_state(self, s):
        self.x = np.array(s["x"], dtype=float)
        self.integrator.h = float(s["h"])


class ThrusterComponent(Component):
    """Ideal thruster torques with per-axis saturation: a drop-in for the wheel actuator (h_w = 0)."""

    NAME = "ThrusterActuator"
    DESCRIPTION = "Ideal attitude thrusters: the commanded torque, clipped per axis; no wheel momentum."
    DEFAULT_EXPERIMENT = (0.0, 10.0, 0.1)
    VARIABLES = (P("tau_max", (), "N.m", 0.0, "per-axis torque limit (0 = unlimited)", min=0.0),) + ACTUATOR_PORTS
    OUTPUTS_KEPT_OVER_STEP = True  # no state: tau is the clipped tau_cmd

    def initialize(self, t0=0.0):
        self.thr = ThrusterActuator(self.param("tau_max", nonneg=True))
        self.initialized = True

    def compute_outputs(self, t):
        tau, h, sat = self.thr.outputs(self.values["tau_cmd"])
        self.values["tau"], self.values["h_w"], self.values["saturated"] = tau, h, bool(sat)


#: Every component, keyed by its FMU model name.
COMPONENTS = {c.NAME: c for c in (PlantComponent, SDREControllerComponent, ReactionWheelComponent,
                                  LQRControllerComponent, ThrusterComponent)}
