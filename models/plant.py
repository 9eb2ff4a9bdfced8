"""The relative-motion plant: target orbit + relative translation + relative attitude.

One component with continuous state ``[rho (3), rhodot (3)]`` (LVLH, eq. 3
axes) and ``[q (4), w (3), wT (3)]`` (see :mod:`models.attitude`), integrated
between communication points by the shared adaptive integrator with the
inputs held. Translation and attitude are decoupled (as in the paper, when
gravity-gradient coupling is neglected) and are integrated separately, each
with its own step size.

Bounded work per communication step
-----------------------------------
A closed loop that diverges (e.g. attitude control at a communication step
far beyond its stability limit) spins the chaser ever faster, and the
adaptive integrator takes ever smaller substeps: without a bound, one
``doStep`` takes minutes. Two deterministic bounds (no wall clock: the same
run fails at the same point on every machine) end such a step with
:class:`~models.errors.IntegrationLimitError`, naming the state, the time
and the reason; neither changes a step that completes (the check only reads
the state, the budget is no part of the state):

* a substep budget, :data:`MAX_SUBSTEPS` per state (translation, attitude)
  and communication step;
* divergence bounds checked on every accepted substep:
  :data:`MAX_BODY_RATE` on the angular rates and :data:`RANGE_FACTOR` times
  the target's apogee radius on the relative position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from . import attitude, paper
from .constants import MU_EARTH, R_EARTH
from .errors import IntegrationLimitError, NonFiniteError, ParameterError
from .frames import relative_to_eci_list
from .integrate import DormandPrince, _finite
from .orbit import KeplerOrbit
from .sdre import check_inertia
from .translation import cw_rhs_list, nonlinear_rhs_list

NONLINEAR, CLOHESSY_WILTSHIRE = 0, 1

#: The relative tolerances the plant's integrator can honour: 1e-13 is about 500 times double precision's
#: epsilon (2.2e-16); below it the error estimate is round-off, and the step shrinks until the substep budget
#: runs out. Every shipped scenario runs at both ends (checked: 1e-13 and 1e-3; the default is 1e-11).
#: Above 1e-3 the result is too coarse to mean anything for a rendezvous.
RTOL_RANGE = (1e-13, 1e-3)

#: Substeps (accepted and rejected) the integrator may take per state in one communication step.
#: Measured maxima per communication step: the shipped scenarios need at most 10 (paper-position's
#: free-tumbling attitude, 0.01 rad/s over 10 s steps; its nonlinear translation 3; the attitude
#: scenarios and docking-6dof at 0.04 s steps 2), the model tests at most 35 (600 s translation
#: steps). At the default tolerance (rtol 1e-11) a rotation takes about 37 substeps per radian, so 1000
#: allow about 27 rad (4 turns) within one communication step: 100 times the shipped maximum. At 0.2-0.6 ms
#: per attitude substep, a step that exhausts the budget fails within about half a second.
MAX_SUBSTEPS = 1000
#: Divergence bound on the angular rates [rad/s]. Spin-stabilised spacecraft turn at up to about 10 rad/s
#: (100 rpm); 100 rad/s (about 950 rpm) is beyond any spacecraft body. The target's rate ``wT`` is checked
#: against it and the relative rate ``w = D omega_C - wT`` against twice it: ``|w| <= |omega_C| + |wT|``,
#: so a relative rate beyond 200 rad/s means that one of the bodies turns faster than 100 rad/s.
MAX_BODY_RATE = 100.0
#: Divergence bound on the relative position, in units of the target's apogee radius: a chaser this far
#: from the target (10 orbit radii, e.g. 1.6e8 m for the paper's orbit) is in no rendezvous, and an
#: absurd force input gets there within a step.
RANGE_FACTOR = 10.0


def _tuple(v):
    return tuple(float(x) for x in np.asarray(v, dtype=float).ravel())


@dataclass(frozen=True, eq=False)
class PlantParams:
    """Parameters of :class:`RelativeMotionPlant` (SI units). Defaults: the paper's case (:mod:`models.paper`).

    Attributes
    ----------
    mu : float
        Gravitational parameter [m^3/s^2].
    earth_radius : float
        [m], to turn altitudes into radii.
    perigee_altitude, apogee_altitude : float
        Target orbit [m].
    theta0 : float
        Target true anomaly at t = 0 [rad].
    chaser_mass : float
        [kg].
    I_C, I_T : 3x3
        Chaser and target inertia [kg.m^2], symmetric positive definite.
    r0, v0 : 3
        Initial relative position [m] and velocity [m/s], LVLH.
    q0 : 4
        Initial relative quaternion (scalar last), unit norm.
    w0 : 3
        Initial relative angular velocity [rad/s], target frame.
    wT0 : 3
        Initial target angular velocity [rad/s], target frame (0: non-rotating).
    translation_model : int
        0 = exact nonlinear (eq. 3), 1 = Clohessy-Wiltshire (eq. 4, at the
        target's mean motion).
    rtol : float
        Integrator relative tolerance, in :data:`RTOL_RANGE`.
    """

    mu: float = MU_EARTH
    earth_radius: float = R_EARTH
    perigee_altitude: float = paper.PERIGEE_ALTITUDE
    apogee_altitude: float = paper.APOGEE_ALTITUDE
    theta0: float = paper.THETA0
    chaser_mass: float = paper.CHASER_MASS
    I_C: tuple = paper.INERTIA_C
    I_T: tuple = paper.INERTIA_T
    r0: tuple = paper.TABLE1_R0
    v0: tuple = paper.TABLE1_V0
    q0: tuple = paper.TABLE2_Q0
    w0: tuple = paper.TABLE2_W0
    wT0: tuple = (0.0, 0.0, 0.0)
    translation_model: int = NONLINEAR
    rtol: float = 1e-11
    orbit: KeplerOrbit = field(init=False, repr=False)

    def __post_init__(self):
        for f in ("mu", "earth_radius", "perigee_altitude", "apogee_altitude", "theta0",
                  "chaser_mass", "rtol"):
            v = getattr(self, f)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ParameterError(f, v, "must be a finite number")
        if self.chaser_mass <= 0:
            raise ParameterError("chaser_mass", self.chaser_mass, "must be > 0")
        if not (RTOL_RANGE[0] <= self.rtol <= RTOL_RANGE[1]):
            raise ParameterError("rtol", self.rtol, f"must be in [{RTOL_RANGE[0]:g}, {RTOL_RANGE[1]:g}]: below, "
                                 "double precision (epsilon 2.2e-16) cannot honour it; above, the "
                                 "integrator's error control no longer resolves the dynamics")
        for name, n in (("r0", 3), ("v0", 3), ("q0", 4), ("w0", 3), ("wT0", 3)):
            a = np.asarray(getattr(self, name), dtype=float).ravel()
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise ParameterError(name, getattr(self, name), f"must be {n} finite numbers")
            object.__setattr__(self, name, _tuple(a))
        nq = math.sqrt(sum(x * x for x in self.q0))
        if abs(nq - 1.0) > 1e-6:
            raise ParameterError("q0", self.q0, f"must be a unit quaternion (norm {nq:.9g})")
        for name in ("I_C", "I_T"):
            I = check_inertia(name, getattr(self, name))
            object.__setattr__(self, name, tuple(map(tuple, I)))
        if self.translation_model not in (NONLINEAR, CLOHESSY_WILTSHIRE):
            raise ParameterError("translation_model", self.translation_model,
                                 "must be 0 (nonlinear) or 1 (Clohessy-Wiltshire)")
        orbit = KeplerOrbit.from_altitudes(self.perigee_altitude, self.apogee_altitude,
                                           self.earth_radius, self.mu, self.theta0)
        object.__setattr__(self, "orbit", orbit)
        r_C = np.linalg.norm(np.array([orbit.state(0.0).r, 0.0, 0.0]) + np.array(self.r0))
        if r_C <= self.earth_radius:
            raise ParameterError("r0", self.r0, f"puts the chaser inside the Earth (|r_C| = {r_C:.6g} m)")

    def replace(self, **changes) -> "PlantParams":
        """A copy with some parameters changed (validated again)."""
        kw = {f.name: getattr(self, f.name) for f in fields(self) if f.init}
        kw.update(changes)
        return PlantParams(**kw)


ZERO3 = np.zeros(3)
_Z3 = [0.0, 0.0, 0.0]


def _full_attitude(x):
    """A 7-component attitude state (a non-rotating target, integrated without its rate) as the 10 components."""
    x = np.asarray(x, dtype=float)
    return np.concatenate((x, np.zeros(3))) if x.shape == (7,) else x


class RelativeMotionPlant:
    """Orbit + relative translation + relative attitude, integrated with inputs held.

    Inputs (each 3 components): ``F`` [N, LVLH] control force, ``tau`` [N.m,
    chaser frame] control torque on the body, ``h_w`` [N.m.s, chaser frame]
    wheel momentum, ``F_dist`` [N, LVLH], ``tau_dist`` [N.m, chaser frame].
    """

    def __init__(self, params: PlantParams | None = None):
        self.p = params or PlantParams()
        self.orbit = self.p.orbit
        self.I_C = np.array(self.p.I_C)
        self.I_T = np.array(self.p.I_T)
        self.I_C_inv = np.linalg.inv(self.I_C)
        self.I_T_inv = np.linalg.inv(self.I_T)
        # the matrices as 9-tuples of floats for the scalar right-hand side (built once)
        self._inertia = tuple(attitude.flat3x3(M) for M in (self.I_C, self.I_C_inv, self.I_T, self.I_T_inv))
        self.mass = self.p.chaser_mass
        self.mu = self.p.mu
        self.n_mean = self.orbit.n
        #: divergence bound on |rho| [m] (see RANGE_FACTOR)
        self.range_max = RANGE_FACTOR * self.orbit.a * (1.0 + self.orbit.e)
        self.reset()

    def reset(self):
        """Back to the initial state (t = 0)."""
        p = self.p
        self.x_trans = np.array(p.r0 + p.v0)
        self.x_att = attitude.pack_state(p.q0, p.w0, p.wT0)
        self.int_trans = DormandPrince(rtol=p.rtol, atol=1e-6, first_step=1.0, max_steps=MAX_SUBSTEPS, lists=True)
        self.int_att = DormandPrince(rtol=p.rtol, atol=1e-13, first_step=1e-2, max_steps=MAX_SUBSTEPS, lists=True)

    # -- right-hand sides ---------------------------------------------------
    def translation_rhs_list(self, accel):
        """The translation's right-hand side ``f(t, x) -> list`` for a held acceleration (3 floats, LVLH)."""
        if self.p.translation_model == CLOHESSY_WILTSHIRE:
            n = self.n_mean
            return lambda t, x: cw_rhs_list(x, n, accel)
        anomalies, mu = self.orbit.anomalies, self.mu

        def f(t, x):
            a = anomalies(t)  # remembered for the last time (a substep's last two stages share it)
            return nonlinear_rhs_list(x, a[3], a[5], a[6], mu, accel)
        return f

    def attitude_rhs_list(self, torque, h_w):
        """The attitude's right-hand side ``f(t, x) -> list`` for a held torque ``tau + tau_dist`` and ``h_w``."""
        I_C, I_C_inv, I_T, I_T_inv = self._inertia
        rhs = attitude.rhs_list
        return lambda t, x: rhs(x, I_C, I_C_inv, I_T, I_T_inv, torque, h_w)

    def translation_rhs(self, t, x, accel) -> np.ndarray:
        """d/dt of ``[rho, rhodot]`` at time ``t`` for an acceleration [m/s^2, LVLH]."""
        f = self.translation_rhs_list(np.asarray(accel, float).tolist())
        return np.array(f(float(t), np.asarray(x, float).tolist()))

    def attitude_rhs(self, t, x, tau, tau_dist=ZERO3, h_w=ZERO3) -> np.ndarray:
        """d/dt of the 10-component attitude state."""
        tau, tau_dist = np.asarray(tau, float).tolist(), np.asarray(tau_dist, float).tolist()
        f = self.attitude_rhs_list([tau[0] + tau_dist[0], tau[1] + tau_dist[1], tau[2] + tau_dist[2]],
                                   np.asarray(h_w, float).tolist())
        return np.array(f(float(t), np.asarray(x, float).tolist()))

    # -- stepping -----------------------------------------------------------
    def do_step(self, t, h, F=ZERO3, tau=ZERO3, h_w=ZERO3, F_dist=ZERO3, tau_dist=ZERO3,
                translation=True, attitude_=True):
        """Advance the state from ``t`` to ``t + h`` with the inputs held constant.

        Raises
        ------
        NonFiniteError
            If an input is not finite, or the state becomes NaN or infinite.
        IntegrationLimitError
            If the state diverges (beyond :data:`MAX_BODY_RATE` or the range
            bound) or the step needs more than :data:`MAX_SUBSTEPS` substeps.
            The state is then the one before the step.
        """
        ins = [np.asarray(v, float).ravel().tolist() for v in (F, tau, h_w, F_dist, tau_dist)]
        if not _finite([x for v in ins for x in v]):
            for name, v in zip(("F", "tau", "h_w", "F_dist", "tau_dist"), ins):
                if not _finite(v):
                    raise NonFiniteError(f"input {name} = {v} is not finite at t = {t!r}")
        F_, tau_, h_w_, F_dist_, tau_dist_ = ins
        x_trans, x_att = self.x_trans, self.x_att
        h_trans, h_att = self.int_trans.h, self.int_att.h
        try:
            if translation:
                m = self.mass
                accel = [(F_[0] + F_dist_[0]) / m, (F_[1] + F_dist_[1]) / m, (F_[2] + F_dist_[2]) / m]
                x_trans = np.array(self._integrate("translation", self.int_trans, self.translation_rhs_list(accel),
                                                   t, x_trans.tolist(), h, self._check_translation))
            xa = x_att.tolist()
            if attitude_ and (any(xa[4:10]) or any(tau_) or any(tau_dist_)):
                torque = [tau_[0] + tau_dist_[0], tau_[1] + tau_dist_[1], tau_[2] + tau_dist_[2]]
                f = self.attitude_rhs_list(torque, h_w_)
                ia = self.int_att
                if any(xa[7:10]):  # a rotating target
                    x_att = np.array(self._integrate("attitude", ia, f, t, xa, h, self._check_attitude))
                else:
                    # a non-rotating target stays so (no torque on it: its rate's derivative is exactly zero):
                    # the first 7 components are integrated, the target's rate is the integrator's phantom
                    # zeros (the same substeps and results, bit for bit, as the 10 components)
                    ia.pad = 3
                    try:
                        x7 = self._integrate("attitude", ia, f, t, xa[0:7], h, self._check_attitude)
                    finally:
                        ia.pad = 0
                    x_att = np.array(x7 + _Z3)
                # keep |q| = 1 (the integrator drifts at the tolerance level)
                q = x_att[0:4]
                q /= math.sqrt(q.dot(q))  # np.linalg.norm(q) as it computes it (sqrt of dot), without its checks
        except Exception:
            self.int_trans.h, self.int_att.h = h_trans, h_att  # the step did not happen
            raise
        self.x_trans, self.x_att = x_trans, x_att

    # -- bounded work (see the module docstring) ------------------------------
    def _integrate(self, which, integrator, f, t, x, h, check):
        """``integrator.integrate_list`` of the list ``x`` over ``[t, t + h]`` (a list), its errors naming the
        state ``which``."""
        try:
            # a trial substep of a diverging state may overflow: the integrator rejects it (and shrinks the
            # substep) or names the state (the right-hand sides are float arithmetic: no numpy warning)
            return integrator.integrate_list(f, t, x, t + h, check)
        except IntegrationLimitError as e:
            if which == "attitude" and e.state is not None:
                e.state = _full_attitude(e.state)
            if e.state_name is not None:  # a divergence bound: the message is complete
                raise
            tt = e.time
            raise IntegrationLimitError(
                f"{which} at t = {tt:.9g} s ({tt - t:.6g} s into the communication step from t = {t!r} s of "
                f"{h!r} s): more than {integrator.max_steps} substeps in one communication step "
                f"(substep down to {integrator.h:.3g} s; {self._describe(which, e.state)}): the motion is "
                f"too fast for this communication step, or diverging; use a shorter step",
                time=tt, state=e.state, state_name=which) from None
        except NonFiniteError as e:
            raise NonFiniteError(f"{which}: {e} (communication step from t = {t!r} s of {h!r} s)") from None

    @staticmethod
    def _largest(name, v):
        i = int(np.argmax(np.abs(v)))
        return f"largest component {name}[{i + 1}] = {float(v[i]):.6g}"

    def _describe(self, which, x):
        if which == "translation":
            r, v = x[0:3], x[3:6]
            return (f"|r| = {float(np.linalg.norm(r)):.6g} m, {self._largest('r', r)} m, "
                    f"|v| = {float(np.linalg.norm(v)):.6g} m/s")
        w, wT = x[4:7], x[7:10]
        return (f"relative angular rate |w| = {float(np.linalg.norm(w)):.6g} rad/s, {self._largest('w', w)} "
                f"rad/s, q = [{', '.join(f'{float(c):.6g}' for c in x[0:4])}]"
                + (f", target rate |wT| = {float(np.linalg.norm(wT)):.6g} rad/s" if wT.any() else ""))

    def _check_translation(self, t, x):
        """Divergence bound on the relative position (called on every accepted substep)."""
        r0, r1, r2 = x[0], x[1], x[2]
        d = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
        if d > self.range_max:
            x = np.array(x, dtype=float)
            r = x[0:3]
            raise IntegrationLimitError(
                f"translation diverges at t = {t:.9g} s: relative position |r| = {d:.6g} m "
                f"({self._largest('r', r)} m) exceeds the divergence bound {self.range_max:.6g} m "
                f"({RANGE_FACTOR:g} times the target's apogee radius)", time=t, state=x.copy(),
                state_name="translation")

    def _check_attitude(self, t, x):
        """Divergence bounds on the angular rates (called on every accepted substep)."""
        for name, (a, b, c), bound, what in (("w", x[4:7], 2.0 * MAX_BODY_RATE, "relative angular rate"),
                                             ("wT", x[7:10] or _Z3, MAX_BODY_RATE, "target angular rate")):
            n = math.sqrt(a * a + b * b + c * c)
            if n > bound:
                x = _full_attitude(x)
                v = x[4:7] if name == "w" else x[7:10]
                raise IntegrationLimitError(
                    f"attitude diverges at t = {t:.9g} s: {what} |{name}| = {n:.6g} rad/s "
                    f"({self._largest(name, v)} rad/s) exceeds the divergence bound {bound:g} rad/s "
                    f"(no spacecraft body turns faster than {MAX_BODY_RATE:g} rad/s)", time=t, state=x.copy(),
                    state_name="attitude")

    def attitude_at_rest(self, tau=ZERO3, tau_dist=ZERO3) -> bool:
        """True when the attitude state is a fixed point of :meth:`attitude_rhs` for these inputs.

        With no relative rate, no target rate and no torque, every term of
        eq. (52)-(58) is zero (whatever the wheel momentum: the chaser's rate is
        zero), so the state stays as it is, exactly: :meth:`do_step` then has
        nothing to integrate (the position-only scenarios).
        """
        x = self.x_att
        return not (x[4:10].any() or np.any(tau) or np.any(tau_dist))

    # -- outputs ------------------------------------------------------------
    def output_values(self, t) -> dict:
        """:meth:`outputs` as lists of floats and floats (no array made)."""
        _, _, theta, r_T, _, omega, omegadot = self.orbit.anomalies(t)  # orbit.state(t)'s values, no object
        rT, vT = self.orbit.eci_of(theta, r_T)
        r = self.x_trans[0:3]
        xt = self.x_trans.tolist()
        xa = self.x_att.tolist()
        rho, rhodot = xt[0:3], xt[3:6]
        rC, vC = relative_to_eci_list(rT, vT, rho, rhodot)
        return {
            "r": rho, "v": rhodot, "q": xa[0:4], "w": xa[4:7],
            "range": math.sqrt(r.dot(r)),  # np.linalg.norm(r) as it computes it (sqrt of dot)
            "r_T": r_T, "theta_T": theta % (2.0 * math.pi),
            "omega_T": omega, "omegadot_T": omegadot,
            "rC_eci": rC, "vC_eci": vC, "rT_eci": rT, "vT_eci": vT,
        }

    def outputs(self, t) -> dict:
        """All plant outputs at time ``t`` (names as the FMU ports)."""
        return {k: (np.array(v) if isinstance(v, list) else v) for k, v in self.output_values(t).items()}

    def get_state(self):
        """Everything that determines the future (for FMU state)."""
        return (self.x_trans.copy(), self.x_att.copy(), self.int_trans.h, self.int_att.h)

    def set_state(self, s):
        xt, xa, ht, ha = s
        self.x_trans = np.array(xt, dtype=float)
        self.x_att = np.array(xa, dtype=float)
        self.int_trans.h = float(ht)
        self.int_att.h = float(ha)
