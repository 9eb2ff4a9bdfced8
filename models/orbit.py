"""Target orbit: Kepler's problem for the target spacecraft (paper eqs. 7-12).

Conventions
-----------
* SI units: m, s, rad.
* Time ``t`` is measured from the start of the simulation; at ``t = 0`` the
  target is at true anomaly ``theta0``.
* The orbit's inertial orientation is given by the classical angles
  ``raan``, ``inclination`` and ``arg_perigee`` (all 0 by default, so that the
  perifocal frame coincides with the ECI frame: perigee on +X, orbit normal +Z).

Errata handled here
-------------------
The paper's eq. (8) writes the orbit rate as ``sqrt(mu / r_T^3)``, which holds
only on a circular orbit. On an ellipse the exact rate is ``h / r_T^2`` with
``h = sqrt(mu p)``, and eq. (9) inherits the slip: the exact derivative is
``omegadot = -2 rdot omega / r``. This module implements the exact forms
(:meth:`KeplerOrbit.state`); :func:`paper_orbit_rate` keeps the paper's
formula so that the difference can be shown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .constants import MU_EARTH, R_EARTH
from .errors import KeplerConvergenceError, ParameterError

#: Largest eccentricity for which :func:`solve_kepler` is guaranteed.
E_MAX = 0.99


def solve_kepler(M: float, e: float, tol: float = 1e-15, maxiter: int = 60) -> float:
    """Solve Kepler's equation ``M = E - e sin E`` (eq. 11) for ``E``.

    A Newton iteration safeguarded by bisection on the bracket
    ``[M - e, M + e]`` (which always contains the root, since
    ``|E - M| = |e sin E| <= e``), so it converges for every
    ``0 <= e <= 0.99`` and every ``M``.

    Parameters
    ----------
    M : float
        Mean anomaly [rad], any real value.
    e : float
        Eccentricity, ``0 <= e <= 0.99``.
    tol : float
        Absolute tolerance on ``E - e sin E - M`` [rad].
    maxiter : int
        Iteration limit.

    Returns
    -------
    float
        Eccentric anomaly ``E`` [rad], on the same revolution as ``M``.

    Raises
    ------
    ParameterError
        If ``e`` is outside ``[0, 0.99]`` or ``M`` is not finite.
    KeplerConvergenceError
        If the tolerance is not met in ``maxiter`` iterations (never observed
        for valid input; raised instead of returning an inaccurate value).
    """
    if not (0.0 <= e <= E_MAX):
        raise ParameterError("eccentricity", e, f"must be in [0, {E_MAX}]")
    if not math.isfinite(M):
        raise ParameterError("mean_anomaly", M, "must be finite")
    if e == 0.0:
        return M
    # Reduce to [-pi, pi) for conditioning, restore the revolution at the end.
    k = math.floor((M + math.pi) / (2.0 * math.pi))
    m = M - 2.0 * math.pi * k
    lo, hi = m - e, m + e
    # Starting guess (Danby-like): good for all e.
    E = m + 0.85 * e * (1.0 if math.sin(m) >= 0.0 else -1.0) if e > 0.8 else m + e * math.sin(m)
    E = min(max(E, lo), hi)
    scale = max(1.0, abs(m))
    for _ in range(maxiter):
        s, c = math.sin(E), math.cos(E)
        f = E - e * s - m
        if abs(f) <= tol * scale:
            return E + 2.0 * math.pi * k
        if f > 0.0:
            hi = E
        else:
            lo = E
        fp = 1.0 - e * c
        E_new = E - f / fp
        if not (lo < E_new < hi):
            E_new = 0.5 * (lo + hi)
        if E_new == E:
            return E + 2.0 * math.pi * k
        E = E_new
    raise KeplerConvergenceError(
        f"Kepler's equation did not converge for M = {M!r}, e = {e!r} "
        f"in {maxiter} iterations (residual {f:.3e} rad)"
    )


def true_from_eccentric(E: float, e: float) -> float:
    """True anomaly from eccentric anomaly (eq. 12), on the same revolution [rad]."""
    k = math.floor((E + math.pi) / (2.0 * math.pi))
    Er = E - 2.0 * math.pi * k
    theta = 2.0 * math.atan2(math.sqrt(1.0 + e) * math.sin(Er / 2.0),
                             math.sqrt(1.0 - e) * math.cos(Er / 2.0))
    return theta + 2.0 * math.pi * k


def eccentric_from_true(theta: float, e: float) -> float:
    """Eccentric anomaly from true anomaly (eq. 12), on the same revolution [rad]."""
    k = math.floor((theta + math.pi) / (2.0 * math.pi))
    tr = theta - 2.0 * math.pi * k
    E = 2.0 * math.atan2(math.sqrt(1.0 - e) * math.sin(tr / 2.0),
                         math.sqrt(1.0 + e) * math.cos(tr / 2.0))
    return E + 2.0 * math.pi * k


@dataclass(frozen=True)
class OrbitState:
    """The target's orbit at one instant.

    Attributes
    ----------
    t : float
        Time since simulation start [s].
    M, E, theta : float
        Mean, eccentric and true anomaly [rad] (continuous, not wrapped).
    r : float
        Orbit radius r_T [m] (eq. 7).
    rdot : float
        Radial velocity [m/s].
    omega : float
        Orbit rate dtheta/dt = h / r^2 [rad/s] (exact form of eq. 8).
    omegadot : float
        Orbit angular acceleration -2 rdot omega / r [rad/s^2] (exact eq. 9).
    """

    t: float
    M: float
    E: float
    theta: float
    r: float
    rdot: float
    omega: float
    omegadot: float


@dataclass(frozen=True)
class KeplerOrbit:
    """A Keplerian orbit of the target about the Earth.

    Parameters
    ----------
    a : float
        Semi-major axis [m], > 0.
    e : float
        Eccentricity, ``0 <= e <= 0.99``.
    theta0 : float
        True anomaly at t = 0 [rad].
    mu : float
        Gravitational parameter [m^3/s^2], > 0.
    raan, inclination, arg_perigee : float
        Orientation of the orbit in ECI [rad] (3-1-3 rotation). Default 0.
    """

    a: float
    e: float
    theta0: float = math.pi
    mu: float = MU_EARTH
    raan: float = 0.0
    inclination: float = 0.0
    arg_perigee: float = 0.0

    def __post_init__(self):
        for name in ("a", "e", "theta0", "mu", "raan", "inclination", "arg_perigee"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ParameterError(name, v, "must be finite")
        if self.a <= 0.0:
            raise ParameterError("a", self.a, "semi-major axis must be > 0")
        if self.mu <= 0.0:
            raise ParameterError("mu", self.mu, "must be > 0")
        if not (0.0 <= self.e <= E_MAX):
            raise ParameterError("e", self.e, f"eccentricity must be in [0, {E_MAX}]")
        # the mean motion and the period must be representable (a ** 3 overflows beyond ~5e102 m)
        try:
            n = math.sqrt(self.mu / self.a ** 3)
        except OverflowError:
            n = 0.0
        if not (math.isfinite(n) and n > 0.0 and math.isfinite(2.0 * math.pi / n)):
            raise ParameterError("a", self.a, f"semi-major axis out of range for mu = {self.mu!r} "
                                 "(mean motion not representable)")

    @classmethod
    def from_altitudes(cls, perigee_altitude: float, apogee_altitude: float,
                       earth_radius: float = R_EARTH, mu: float = MU_EARTH,
                       theta0: float = math.pi, **orientation) -> "KeplerOrbit":
        """Build the orbit from perigee and apogee altitudes [m] above ``earth_radius``.

        Raises
        ------
        ParameterError
            If an altitude is not finite, the perigee radius is not positive,
            the apogee is below the perigee, or the eccentricity exceeds 0.99.
        """
        for name, v in (("perigee_altitude", perigee_altitude),
                        ("apogee_altitude", apogee_altitude),
                        ("earth_radius", earth_radius)):
            if not math.isfinite(v):
                raise ParameterError(name, v, "must be finite")
        if earth_radius <= 0:
            raise ParameterError("earth_radius", earth_radius, "must be > 0")
        rp = earth_radius + perigee_altitude
        ra = earth_radius + apogee_altitude
        if rp <= 0:
            raise ParameterError("perigee_altitude", perigee_altitude,
                                 "perigee radius earth_radius + perigee_altitude must be > 0")
        if ra < rp:
            raise ParameterError("apogee_altitude", apogee_altitude,
                                 f"must be >= perigee_altitude ({perigee_altitude!r})")
        e = (ra - rp) / (ra + rp)
        if e > E_MAX:
            raise ParameterError("apogee_altitude", apogee_altitude,
                                 f"gives eccentricity {e:.6g} > {E_MAX}")
        return cls(a=0.5 * (ra + rp), e=e, theta0=theta0, mu=mu, **orientation)

    # -- derived constants (computed once: the orbit is frozen) ---------------
    @cached_property
    def p(self) -> float:
        """Semi-latus rectum a (1 - e^2) [m]."""
        return self.a * (1.0 - self.e * self.e)

    @cached_property
    def n(self) -> float:
        """Mean motion sqrt(mu / a^3) [rad/s] (eq. 10)."""
        return math.sqrt(self.mu / self.a ** 3)

    @cached_property
    def h(self) -> float:
        """Specific angular momentum sqrt(mu p) [m^2/s]."""
        return math.sqrt(self.mu * self.p)

    @property
    def period(self) -> float:
        """Orbital period 2 pi / n [s]."""
        return 2.0 * math.pi / self.n

    @cached_property
    def M0(self) -> float:
        """Mean anomaly at t = 0 [rad]."""
        E0 = eccentric_from_true(self.theta0, self.e)
        return E0 - self.e * math.sin(E0)

    @cached_property
    def _speed_scale(self) -> float:
        """sqrt(mu / p) [m/s]: the radial and transverse speed scale."""
        return math.sqrt(self.mu / self.p)

    # -- state --------------------------------------------------------------
    def _anomalies(self, t: float):
        e = self.e
        M = self.M0 + self.n * t
        E = solve_kepler(M, e)
        theta = true_from_eccentric(E, e)
        r = self.a * (1.0 - e * math.cos(E))
        rdot = self._speed_scale * e * math.sin(theta)
        omega = self.h / (r * r)
        return M, E, theta, r, rdot, omega, -2.0 * rdot * omega / r

    def state(self, t: float) -> OrbitState:
        """Anomalies, radius, and the exact orbit rate and its derivative at ``t``."""
        return OrbitState(t, *self.anomalies(t))

    def anomalies(self, t: float) -> tuple:
        """``(M, E, theta, r, rdot, omega, omegadot)`` at ``t``: :meth:`state`'s values as a tuple.

        The last time's values are remembered: the relative dynamics ask for the
        same time more than once (a substep's last two stages, the outputs at
        the end of a step), and the result depends on ``t`` alone.
        """
        memo = self.__dict__.get("_memo")
        if memo is not None and memo[0] == t:
            return memo[1]
        a = self._anomalies(t)
        self.__dict__["_memo"] = (t, a)  # a cache, no field: the orbit stays frozen and equal to its copies
        return a

    def rates(self, t: float) -> tuple[float, float, float]:
        """``(r, omega, omegadot)`` at ``t``: what the relative dynamics need of :meth:`state`, the same values."""
        a = self.anomalies(t)
        return a[3], a[5], a[6]

    def rotation_pqw_to_eci(self) -> np.ndarray:
        """Rotation matrix from the perifocal (PQW) frame to ECI."""
        cO, sO = math.cos(self.raan), math.sin(self.raan)
        ci, si = math.cos(self.inclination), math.sin(self.inclination)
        cw, sw = math.cos(self.arg_perigee), math.sin(self.arg_perigee)
        return np.array([
            [cO * cw - sO * sw * ci, -cO * sw - sO * cw * ci, sO * si],
            [sO * cw + cO * sw * ci, -sO * sw + cO * cw * ci, -cO * si],
            [sw * si, cw * si, ci],
        ])

    @cached_property
    def _rotation(self) -> tuple:
        """:meth:`rotation_pqw_to_eci` as a 9-tuple of floats, row by row (computed once)."""
        return tuple(self.rotation_pqw_to_eci().reshape(9).tolist())

    def eci_list(self, t: float, state: OrbitState | None = None) -> tuple[list, list]:
        """:meth:`eci` as two lists of 3 floats."""
        s = self.state(t) if state is None else state
        return self.eci_of(s.theta, s.r)

    def eci_of(self, theta: float, r: float) -> tuple[list, list]:
        """:meth:`eci_list` at true anomaly ``theta`` [rad] and radius ``r`` [m] (from :meth:`anomalies`)."""
        ct, st = math.cos(theta), math.sin(theta)
        vf = self._speed_scale
        r1, r2 = r * ct, r * st
        v1, v2 = -vf * st, vf * (self.e + ct)
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = self._rotation
        # R @ [r1, r2, 0] and R @ [v1, v2, 0]
        return ([R00 * r1 + R01 * r2 + R02 * 0.0, R10 * r1 + R11 * r2 + R12 * 0.0, R20 * r1 + R21 * r2 + R22 * 0.0],
                [R00 * v1 + R01 * v2 + R02 * 0.0, R10 * v1 + R11 * v2 + R12 * 0.0, R20 * v1 + R21 * v2 + R22 * 0.0])

    def eci(self, t: float, state: OrbitState | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Target position [m] and velocity [m/s] in ECI at ``t``."""
        r, v = self.eci_list(t, state)
        return np.array(r), np.array(v)


def paper_orbit_rate(r: float, mu: float = MU_EARTH) -> float:
    """The paper's eq. (8), ``sqrt(mu / r^3)``: exact only on a circular orbit."""
    return math.sqrt(mu / r ** 3)
