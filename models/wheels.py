"""Reaction-wheel assembly and ideal thrusters: the attitude actuators.

Sign convention (used across the project): ``tau`` is the torque acting on
the chaser body, in the chaser body frame. A wheel assembly produces it as
``tau = -d(h_w)/dt`` where ``h_w = G h`` is the wheels' angular momentum
relative to the body (eq. 24) and ``G`` the 3 x N matrix of spin axes.

Wheel model, per wheel i (momentum h_i [N.m.s] about its spin axis g_i):

* torque request ``u_i = -(G^+ tau_cmd)_i`` (minimum-norm allocation, so a
  4-wheel pyramid works), clipped at ``+-tau_max`` (eq. 62, per axis),
* optional first-order motor lag: ``dm_i/dt = (u_i - m_i) / time_constant``
  (``time_constant = 0``: ideal motor, ``m_i = u_i``),
* friction ``f_i = c_v Omega_i + c_c tanh(Omega_i / Omega_eps)`` with the
  wheel speed ``Omega_i = h_i / J_s`` (a smooth Coulomb term),
* ``dh_i/dt = m_i - f_i``, except that a wheel at its momentum limit
  ``|h_i| >= h_max`` cannot be driven further (its motor torque is cut).

Presets (:data:`PRESETS`):

* ``HR0610``: 5 N.m per wheel, the value the paper uses. Honeywell's HR06
  datasheet momentum of 12 N.m.s at 6000 rpm is assumed for the capacity.
* ``HR12``: 0.2 N.m, 6000 rpm, 12, 25 or 50 N.m.s (Honeywell's Constellation
  series datasheet, as Basilisk's ``simIncludeRW.Honeywell_HR12`` gives; the
  Coulomb friction of 0.0005 N.m from the same source is available with
  ``with_friction=True``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .constants import RPM
from .errors import ParameterError

#: Speed scale of the smooth Coulomb friction [rad/s].
OMEGA_EPS = 0.1


def _vec(name, v, n=None):
    a = np.array(v, dtype=float)
    if not np.all(np.isfinite(a)):
        raise ParameterError(name, v, "must be finite")
    if n is not None and a.shape != (n,):
        raise ParameterError(name, v, f"must have {n} components")
    return a


@dataclass(frozen=True, eq=False)
class WheelParams:
    """Parameters of a reaction-wheel assembly (SI units).

    Attributes
    ----------
    spin_axes : ndarray, (3, N)
        Unit spin axes of the N wheels in the chaser frame (columns).
    tau_max : float
        Motor torque limit per wheel [N.m] (> 0).
    h_max : float
        Momentum limit per wheel [N.m.s] (> 0).
    omega_max : float
        Speed at ``h_max`` [rad/s]; gives the spin inertia J_s = h_max / omega_max.
    time_constant : float
        Motor lag [s] (0 = ideal).
    viscous : float
        Viscous friction coefficient [N.m.s/rad] (>= 0).
    coulomb : float
        Coulomb friction torque [N.m] (>= 0).
    h0 : ndarray, (N,)
        Initial wheel momenta [N.m.s].
    name : str
        Preset name or ``"custom"``.
    """

    spin_axes: np.ndarray = field(default_factory=lambda: np.eye(3))
    tau_max: float = 5.0
    h_max: float = 12.0
    omega_max: float = 6000.0 * RPM
    time_constant: float = 0.0
    viscous: float = 0.0
    coulomb: float = 0.0
    h0: np.ndarray | None = None
    name: str = "custom"

    def __post_init__(self):
        G = np.array(self.spin_axes, dtype=float)
        if G.ndim != 2 or G.shape[0] != 3 or G.shape[1] < 3 or not np.all(np.isfinite(G)):
            raise ParameterError("spin_axes", self.spin_axes, "must be a finite 3 x N matrix, N >= 3")
        norms = np.linalg.norm(G, axis=0)
        if np.any(norms <= 0):
            raise ParameterError("spin_axes", self.spin_axes, "a spin axis is zero")
        G = G / norms
        if np.linalg.matrix_rank(G) < 3:
            raise ParameterError("spin_axes", self.spin_axes, "must span 3-D (rank 3)")
        object.__setattr__(self, "spin_axes", G)
        for nm in ("tau_max", "h_max", "omega_max"):
            v = getattr(self, nm)
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(nm, v, "must be finite and > 0")
        for nm in ("time_constant", "viscous", "coulomb"):
            v = getattr(self, nm)
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(nm, v, "must be finite and >= 0")
        n = G.shape[1]
        h0 = np.zeros(n) if self.h0 is None else _vec("h0", self.h0, n)
        object.__setattr__(self, "h0", h0)

    @property
    def n_wheels(self) -> int:
        return self.spin_axes.shape[1]

    @property
    def spin_inertia(self) -> float:
        """Wheel spin inertia J_s = h_max / omega_max [kg.m^2]."""
        return self.h_max / self.omega_max


def hr0610(**overrides) -> WheelParams:
    """Preset HR0610: 5 N.m per wheel (paper), 12 N.m.s at 6000 rpm (assumed)."""
    p = dict(tau_max=5.0, h_max=12.0, omega_max=6000.0 * RPM, name="HR0610")
    p.update(overrides)
    return WheelParams(**p)


def hr12(momentum: float = 12.0, with_friction: bool = False, **overrides) -> WheelParams:
    """Preset HR12: 0.2 N.m, 6000 rpm, momentum option 12, 25 or 50 N.m.s."""
    if momentum not in (12.0, 25.0, 50.0):
        raise ParameterError("h_max", momentum, "HR12 comes with 12, 25 or 50 N.m.s")
    p = dict(tau_max=0.2, h_max=float(momentum), omega_max=6000.0 * RPM, name="HR12",
             coulomb=0.0005 if with_friction else 0.0)
    p.update(overrides)
    return WheelParams(**p)


#: Named presets.
PRESETS = {"HR0610": hr0610, "HR12": hr12}


def preset(name: str, **overrides) -> WheelParams:
    """A preset by name (``"HR0610"``, ``"HR12"``) or ``"custom"`` (from ``overrides``)."""
    if name == "custom":
        return WheelParams(**overrides)
    try:
        return PRESETS[name](**overrides)
    except KeyError:
        raise ParameterError("preset", name, f"unknown; use one of {sorted(PRESETS) + ['custom']}") from None


class ReactionWheelAssembly:
    """Continuous-time model of N reaction wheels.

    State: ``[h_1..h_N]`` and, with a motor lag, ``[m_1..m_N]`` appended.
    """

    def __init__(self, params: WheelParams):
        self.p = params
        self.G = params.spin_axes
        self.G_pinv = np.linalg.pinv(self.G)
        self.n = params.n_wheels
        self.has_lag = params.time_constant > 0.0
        self.n_state = 2 * self.n if self.has_lag else self.n
        # the matrices as nested lists of floats for the scalar paths (built once)
        self._G = self.G.tolist()
        self._G_pinv = self.G_pinv.tolist()

    def initial_state(self) -> np.ndarray:
        x = np.zeros(self.n_state)
        x[: self.n] = self.p.h0
        return x

    def request_list(self, tau_cmd) -> tuple[list, bool]:
        """:meth:`request` on and to lists of floats (``tau_cmd``: 3 floats)."""
        t1, t2, t3 = tau_cmd
        tm = self.p.tau_max
        u, clipped = [], False
        for g1, g2, g3 in self._G_pinv:
            x = -(g1 * t1 + g2 * t2 + g3 * t3)
            if abs(x) > tm:
                clipped = True
            u.append(min(max(x, -tm), tm))
        return u, clipped

    def request(self, tau_cmd) -> tuple[np.ndarray, bool]:
        """Per-wheel motor torque request for a desired body torque, clipped (eq. 62)."""
        u, clipped = self.request_list(np.asarray(tau_cmd, dtype=float).tolist())
        return np.array(u), clipped

    def wheel_rates(self, x, tau_cmd, request=None) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(dx/dt, hdot, saturated)`` for the state ``x`` and command ``tau_cmd``.

        ``request``: :meth:`request` of ``tau_cmd`` when the caller has it already
        (the command is held over a step: one request per step, not one per
        right-hand-side evaluation).
        """
        p = self.p
        n = self.n
        h = x[:n]
        u, sat = self.request(tau_cmd) if request is None else request
        if self.has_lag:
            m = x[n:]
            mdot = (u - m) / p.time_constant
        else:
            m = u
        hdot = m.copy()
        if p.viscous or p.coulomb:
            Om = h / p.spin_inertia
            hdot -= p.viscous * Om + p.coulomb * np.tanh(Om / OMEGA_EPS)
        at_limit = (np.abs(h) >= p.h_max) & (np.sign(hdot) == np.sign(h))
        if np.any(at_limit):
            hdot[at_limit] = 0.0
            sat = True
        if self.has_lag:
            return np.concatenate((hdot, mdot)), hdot, sat
        return hdot, hdot, sat

    def rhs(self, x, tau_cmd, request=None) -> np.ndarray:
        """Time derivative of the wheel state."""
        return self.wheel_rates(x, tau_cmd, request)[0]

    @property
    def piecewise_linear(self) -> bool:
        """True for an ideal motor without friction: with the command held, each wheel's momentum then
        changes at a constant rate until it reaches its limit, and :meth:`advance` is exact."""
        return not self.has_lag and not self.p.viscous and not self.p.coulomb

    def _rates_ideal(self, h, u) -> tuple[list, bool]:
        """``(hdot, at a limit)`` of an ideal motor without friction (:attr:`piecewise_linear`), on lists."""
        hm = self.p.h_max
        hdot, sat = [], False
        for hi, ui in zip(h, u):
            if abs(hi) >= hm and (ui > 0.0) - (ui < 0.0) == (hi > 0.0) - (hi < 0.0):
                hdot.append(0.0)
                sat = True
            else:
                hdot.append(ui)
        return hdot, sat

    def outputs_list(self, x, tau_cmd) -> tuple[list, list, bool]:
        """:meth:`outputs` of an ideal motor without friction (:attr:`piecewise_linear`) on and to lists of floats."""
        h = x[: self.n]
        u, sat = self.request_list(tau_cmd)
        hdot, lim = self._rates_ideal(h, u)
        tau, hw = [], []
        for row in self._G:
            a = b = 0.0
            for j, g in enumerate(row):
                a += g * hdot[j]
                b += g * h[j]
            tau.append(-a)
            hw.append(b)
        return tau, hw, sat or lim

    def advance_list(self, x, tau_cmd, dt) -> list:
        """:meth:`advance` on and to lists of floats."""
        if not self.piecewise_linear:
            raise ValueError("advance: the closed form needs an ideal motor without friction")
        u, _ = self.request_list(tau_cmd)
        hm = self.p.h_max
        out = []
        for hi, ui in zip(x[: self.n], u):
            end = hi + ui * dt
            out.append(min(end, max(hi, hm)) if ui > 0 else max(end, min(hi, -hm)))
        return out

    def advance(self, x, tau_cmd, dt) -> np.ndarray:
        """The wheel state ``dt`` seconds on with ``tau_cmd`` held, in closed form (needs :attr:`piecewise_linear`).

        Each wheel's momentum moves at its clipped request ``u_i`` (eq. 62) and
        stops at ``+-h_max`` when it gets there moving outwards (the motor torque
        is cut at the limit, as in :meth:`wheel_rates`); a wheel already beyond
        its limit moves back only when ``u_i`` points inwards. This is the exact
        solution of :meth:`rhs` over the step, not an approximation.
        """
        return np.array(self.advance_list(np.asarray(x, dtype=float).tolist(), np.asarray(tau_cmd, dtype=float).tolist(),
                                          float(dt)))

    def outputs(self, x, tau_cmd) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(tau, h_w, saturated)``: body torque -G hdot [N.m], momentum G h [N.m.s], flag."""
        if self.piecewise_linear:
            tau, hw, sat = self.outputs_list(np.asarray(x, dtype=float).tolist(),
                                             np.asarray(tau_cmd, dtype=float).tolist())
            return np.array(tau), np.array(hw), sat
        _, hdot, sat = self.wheel_rates(x, tau_cmd)
        return -(self.G @ hdot), self.G @ x[: self.n], sat

    def momentum(self, x) -> np.ndarray:
        """Wheel momentum in the chaser frame, G h [N.m.s]."""
        return self.G @ x[: self.n]


class ThrusterActuator:
    """Ideal thruster torques with per-axis saturation; no wheel momentum."""

    n_state = 0

    def __init__(self, tau_max: float = 0.0):
        if not (math.isfinite(tau_max) and tau_max >= 0):
            raise ParameterError("tau_max", tau_max, "must be finite and >= 0 (0 = unlimited)")
        self.tau_max = float(tau_max)

    def outputs(self, tau_cmd) -> tuple[np.ndarray, np.ndarray, bool]:
        """``(tau, h_w = 0, saturated)``."""
        t = np.asarray(tau_cmd, dtype=float)
        if self.tau_max > 0:
            sat = bool(np.any(np.abs(t) > self.tau_max))
            t = np.clip(t, -self.tau_max, self.tau_max)
        else:
            sat = False
        return t, np.zeros(3), sat


def with_h0(params: WheelParams, h0) -> WheelParams:
    """A copy of ``params`` with other initial wheel momenta."""
    return replace(params, h0=np.asarray(h0, dtype=float))
