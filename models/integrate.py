"""Integrators shared by every component (one module, used by all).

:class:`DormandPrince` is an adaptive embedded Runge-Kutta 5(4) integrator
(Dormand & Prince 1980, with the step-size control of Hairer, Norsett and
Wanner, *Solving ODEs I*, II.4). It is deterministic (same inputs, same
steps), carries its last accepted step size from one call to the next (part
of a component's state), and always lands exactly on the requested end time,
so that a communication step of any length is integrated to tolerance.
:func:`rk4` is a classical fixed-step Runge-Kutta for simple uses.

Bounded work: :meth:`DormandPrince.integrate` takes at most ``max_steps``
substeps (accepted or rejected) per call, and calls an optional ``check`` on
every accepted substep, so that a state that diverges (ever smaller
substeps) ends the call with :class:`~models.errors.IntegrationLimitError`
after a fixed amount of work, the same on every machine. Neither changes a
result that completes: the budget is no part of the integrator's state, and
the check only reads the state.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import IntegrationLimitError, NonFiniteError

# Dormand-Prince 5(4) tableau.
_C = (0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0, 1.0)
_A = (
    (),
    (1 / 5,),
    (3 / 40, 9 / 40),
    (44 / 45, -56 / 15, 32 / 9),
    (19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729),
    (9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656),
    (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84),
)
_B = (35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84, 0.0)
_E = (71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40)


def rk4(f, t: float, y: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of ``y' = f(t, y)``."""
    k1 = f(t, y)
    k2 = f(t + 0.5 * h, y + 0.5 * h * k1)
    k3 = f(t + 0.5 * h, y + 0.5 * h * k2)
    k4 = f(t + h, y + h * k3)
    return y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class DormandPrince:
    """Adaptive RK5(4) integrator with per-component tolerances.

    Parameters
    ----------
    rtol : float
        Relative tolerance.
    atol : float or array_like
        Absolute tolerance (scalar or one per state component, in the
        component's unit).
    max_step : float
        Largest internal step [s] (``inf`` for none).
    first_step : float
        Initial step guess [s].
    max_steps : int
        Budget of internal steps (accepted and rejected) per :meth:`integrate`
        call; more raise :class:`~models.errors.IntegrationLimitError`.
    """

    def __init__(self, rtol=1e-10, atol=1e-12, max_step=math.inf, first_step=1e-2,
                 max_steps=1_000_000):
        self.rtol = float(rtol)
        self.atol = np.asarray(atol, dtype=float)
        self.max_step = float(max_step)
        self.h = float(first_step)  # last accepted step size: part of the state
        self.max_steps = int(max_steps)
        self.n_eval = 0

    def integrate(self, f, t0: float, y0: np.ndarray, t1: float, check=None) -> np.ndarray:
        """Integrate ``y' = f(t, y)`` from ``t0`` to exactly ``t1``; return ``y(t1)``.

        Parameters
        ----------
        f : callable(t, y) -> ndarray
        t0, t1 : float
        y0 : array_like
        check : callable(t, y), optional
            Called with the time and the state after every accepted substep
            (it must not modify ``y``); it raises, e.g.
            :class:`~models.errors.IntegrationLimitError`, when the state is
            beyond a divergence bound, which ends the call.

        Raises
        ------
        NonFiniteError
            If the state or its derivative becomes NaN or infinite.
        IntegrationLimitError
            If the call needs more than ``max_steps`` substeps; its ``time``
            and ``state`` are those of the last accepted substep.
        """
        y = np.array(y0, dtype=float)
        span = t1 - t0
        if span <= 0.0:
            return y
        t = t0
        h = min(self.h, self.max_step, span)
        k1 = f(t, y)
        self.n_eval += 1
        if not np.all(np.isfinite(k1)):
            raise NonFiniteError(f"non-finite derivative at t = {t!r}")
        steps = 0
        A, C, B, E = _A, _C, _B, _E
        rtol, atol = self.rtol, self.atol
        while True:
            remaining = t1 - t
            last = h >= remaining * (1.0 - 1e-12)
            if last:
                h = remaining
            k = [k1]
            for s in range(1, 6):
                a = A[s]
                dy = a[0] * k[0]
                for j in range(1, s):
                    if a[j] != 0.0:
                        dy = dy + a[j] * k[j]
                k.append(f(t + C[s] * h, y + h * dy))
            b = B
            y_new = y + h * (b[0] * k[0] + b[2] * k[2] + b[3] * k[3] + b[4] * k[4] + b[5] * k[5])
            k7 = f(t + h, y_new)
            self.n_eval += 6
            err = h * (E[0] * k[0] + E[2] * k[2] + E[3] * k[3] + E[4] * k[4] + E[5] * k[5] + E[6] * k7)
            sc = atol + rtol * np.maximum(np.abs(y), np.abs(y_new))
            en = math.sqrt(float(np.mean((err / sc) ** 2)))
            if not math.isfinite(en):
                if h < 1e-12 * max(1.0, abs(t)):
                    raise NonFiniteError(f"non-finite state while integrating at t = {t!r}")
                h *= 0.1
                continue
            if en <= 1.0:
                t = t1 if last else t + h
                y = y_new
                k1 = k7
                if check is not None and not last:
                    check(t, y)
                fac = 0.9 * en ** -0.2 if en > 0 else 5.0
                h_next = h * min(5.0, max(0.2, fac))
                if not last:
                    self.h = min(h_next, self.max_step)
                elif h_next > self.h:
                    # the last step was shortened to land on t1: keep the larger estimate
                    self.h = min(h_next, self.max_step)
                if last:
                    if not np.all(np.isfinite(y)):
                        raise NonFiniteError(f"non-finite state at t = {t!r}")
                    if check is not None:
                        check(t, y)
                    return y
                h = self.h
            else:
                h *= max(0.2, 0.9 * en ** -0.2)
            steps += 1
            if steps > self.max_steps:
                raise IntegrationLimitError(
                    f"more than {self.max_steps} substeps in one call from t = {t0!r} to {t1!r} s (stopped "
                    f"at t = {t!r} s, substep {h:.3g} s): the dynamics are too fast for this step, or diverging",
                    time=t, state=y.copy())
