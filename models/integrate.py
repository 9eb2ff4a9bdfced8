"""Integrators shared by every component (one module, used by all).

:class:`DormandPrince` is an adaptive embedded Runge-Kutta 5(4) integrator
(Dormand & Prince 1980, with the step-size control of Hairer, Norsett and
Wanner, *Solving ODEs I*, II.4). It is deterministic (same inputs, same
steps), carries its last accepted step size from one call to the next (part
of a component's state), and always lands exactly on the requested end time,
so that a communication step of any length is integrated to tolerance.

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


def _sum(a) -> float:
    """``numpy.add.reduce`` of a 1-D float64 sequence of up to 128 values, in numpy's order (its pairwise
    summation: one accumulator below 8 values, eight above), so that the error norm is the one numpy gave."""
    n = len(a)
    if n < 8:
        r = 0.0
        for v in a:
            r += v
        return r
    if n > 128:
        return float(np.add.reduce(np.asarray(a, dtype=float)))
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0:8]
    i = 8
    end = n - n % 8
    while i < end:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for v in a[i:]:
        res += v
    return res


_SUBSTEPS = {}  # number of components -> its substep function (_substep)


def _substep(n: int):
    """The stages, solution and scaled squared errors of one Dormand-Prince substep on ``n`` components.

    ``substep(f, t, h, y, k1, atols, rtol) -> (y_new, k7, squares)``: the state and the right-hand side
    are lists (or sequences) of ``n`` floats. The function is generated once per ``n``, one line per
    component and stage with the tableau's coefficients as literals (``repr``: the same doubles), so
    that no list is zipped and no comprehension runs per stage; every element is computed by the same
    IEEE operations in the same order as the component-by-component form
    ``y_i + h * (a_s1 k1_i + a_s2 k2_i + ...)``, so the results are the same bit for bit.
    """
    fn = _SUBSTEPS.get(n)
    if fn is not None:
        return fn
    r = repr
    a, b, e, c = _A, _B, _E, _C
    idx = range(n)

    def unpack(names, src):
        return f"    {', '.join(names)}{',' if n == 1 else ''} = {src}" if n else f"    {src}"

    lines = ["def substep(f, t, h, y, k1, atols, rtol):", unpack([f"y{i}" for i in idx], "y"),
             unpack([f"p1_{i}" for i in idx], "k1")]
    for st in range(2, 7):  # k2 .. k6
        coef = a[st - 1]
        terms = lambda i: " + ".join(f"{r(coef[j])} * p{j + 1}_{i}" for j in range(st - 1))
        args = ", ".join(f"y{i} + h * ({terms(i)})" for i in idx)
        tt = "t + h" if st == 6 else f"t + {r(c[st - 1])} * h"
        lines.append(f"    k{st} = f({tt}, [{args}])")
        lines.append(unpack([f"p{st}_{i}" for i in idx], f"k{st}"))
    bsum = lambda i: " + ".join(f"{r(b[j])} * p{j + 1}_{i}" for j in (0, 2, 3, 4, 5))
    lines.append(f"    y_new = [{', '.join(f'y{i} + h * ({bsum(i)})' for i in idx)}]")
    lines.append("    k7 = f(t + h, y_new)")
    lines.append(unpack([f"p7_{i}" for i in idx], "k7"))
    lines.append(unpack([f"yn{i}" for i in idx], "y_new"))
    lines.append(unpack([f"at{i}" for i in idx], "atols"))
    esum = lambda i: " + ".join(f"{r(e[j])} * p{j + 1}_{i}" for j in (0, 2, 3, 4, 5, 6))
    for i in idx:
        # the error estimate scaled by atol + rtol max(|y|, |y_new|) (max as numpy's: NaN wins)
        lines.append(f"    a = abs(y{i}); b = abs(yn{i})")
        lines.append(f"    q{i} = h * ({esum(i)}) / (at{i} + rtol * (a if a >= b or b != b else b))")
    # squared as e * e, not e ** 2 (C's pow, which differs from numpy's square in the last bit)
    lines.append(f"    return y_new, k7, [{', '.join(f'q{i} * q{i}' for i in idx)}]")
    ns = {}
    exec(compile("\n".join(lines) + "\n", f"<Dormand-Prince substep, {n} components>", "exec"), ns)
    fn = _SUBSTEPS[n] = ns["substep"]
    return fn


def _finite(a) -> bool:
    """Whether every value of the float sequence ``a`` is finite (a finite sum first: one call)."""
    return math.isfinite(sum(a)) or all(map(math.isfinite, a))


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
    pad : int
        Phantom components (default 0): the state stands for one with ``pad``
        more components after it that are zero and stay zero (their derivative
        is zero). They are not integrated; the error norm counts them as the
        exact zeros they would give (``pad`` more terms of the mean, summed in
        numpy's order), so the substeps, the step size and the results are bit
        for bit those of the full state. Settable between calls.
    lists : bool
        How :meth:`integrate` passes the state to ``f`` and ``check``: ``False``
        (default) as a numpy array (``f`` returns an array), ``True`` as a list
        of floats (``f`` returns a sequence of floats). Both compute the same
        numbers: the stages are formed in scalar float arithmetic, element by
        element in the same order either way; lists save the conversions when
        ``f`` is scalar code (the plant's right-hand sides).

    Notes
    -----
    The stages are formed one component at a time in Python floats (on 6 to
    16 components, numpy's per-call overhead costs more than the arithmetic),
    with no array allocated per stage; the arithmetic is that of the former
    array form, in the same order (IEEE double operations on each element),
    including the error norm's summation (:func:`_sum`, numpy's pairwise
    order), so the substeps and the results are the same bit for bit.
    """

    def __init__(self, rtol=1e-10, atol=1e-12, max_step=math.inf, first_step=1e-2,
                 max_steps=1_000_000, lists=False, pad=0):
        self.rtol = float(rtol)
        self.atol = np.asarray(atol, dtype=float)
        self.max_step = float(max_step)
        self.h = float(first_step)  # last accepted step size: part of the state
        self.max_steps = int(max_steps)
        self.lists = bool(lists)
        self.pad = int(pad)
        self.n_eval = 0
        self._atols = {}  # state shape -> atol per component (a list of floats)

    def integrate(self, f, t0: float, y0, t1: float, check=None) -> np.ndarray:
        """Integrate ``y' = f(t, y)`` from ``t0`` to exactly ``t1``; return ``y(t1)``.

        Parameters
        ----------
        f : callable(t, y) -> ndarray (or sequence of floats with ``lists``)
        t0, t1 : float
        y0 : array_like
        check : callable(t, y), optional
            Called with the time and the state after every accepted substep
            (it must not modify ``y``); it raises, e.g.
            :class:`~models.errors.IntegrationLimitError`, when the state is
            beyond a divergence bound, which ends the call.

        Returns
        -------
        ndarray
            ``y(t1)``, of the shape of ``y0``.

        Raises
        ------
        NonFiniteError
            If the state or its derivative becomes NaN or infinite.
        IntegrationLimitError
            If the call needs more than ``max_steps`` substeps; its ``time``
            and ``state`` are those of the last accepted substep.
        """
        y0 = np.array(y0, dtype=float)
        shape = y0.shape
        span = t1 - t0
        if span <= 0.0:
            return y0
        if not self.lists:
            g, chk = f, check

            def f(t, y):
                return np.asarray(g(t, np.array(y).reshape(shape)), dtype=float).ravel().tolist()

            if chk is not None:
                def check(t, y):
                    chk(t, np.array(y).reshape(shape))
        return np.array(self._run(f, t0, y0.ravel().tolist(), t1, check, shape)).reshape(shape)

    def integrate_list(self, f, t0: float, y0: list, t1: float, check=None) -> list:
        """:meth:`integrate` of a 1-D state given and returned as a list of floats (``lists`` only): the same
        substeps and numbers, without the conversions to and from an array.

        Raises
        ------
        ValueError
            Without ``lists``.
        """
        if not self.lists:
            raise ValueError("integrate_list: the integrator passes arrays (lists=False)")
        if t1 - t0 <= 0.0:
            return list(y0)
        return self._run(f, t0, list(y0), t1, check, (len(y0),))

    def _run(self, f, t0, y, t1, check, shape) -> list:
        """The integration from ``t0`` to ``t1`` of the state ``y`` (a list of floats, of the state's ``shape``)."""
        n = len(y)
        if self.pad < 0:
            raise ValueError(f"pad = {self.pad!r}: must be >= 0")
        zeros = [0.0] * self.pad  # the phantom components' squared errors (exact zeros)
        nn = n + self.pad
        atols = self._atols.get(shape)
        if atols is None:  # the tolerances per component, as floats (once per shape)
            atol = self.atol
            atols = self._atols[shape] = ([float(atol)] * n if atol.ndim == 0
                                          else np.broadcast_to(atol, shape).ravel().tolist())
        rtol = self.rtol
        t = t0
        h = min(self.h, self.max_step, t1 - t0)
        k1 = f(t, y)
        self.n_eval += 1
        if not _finite(k1):
            raise NonFiniteError(f"non-finite derivative at t = {t!r}")
        steps = 0
        substep = _substep(n)
        while True:
            remaining = t1 - t
            last = h >= remaining * (1.0 - 1e-12)
            if last:
                h = remaining
            # the stages: y + h * (a_s1 k1 + a_s2 k2 + ...), summed left to right as the array form did
            y_new, k7, squares = substep(f, t, h, y, k1, atols, rtol)
            self.n_eval += 6
            en = math.sqrt(_sum(squares + zeros) / nn)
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
                    if not _finite(y):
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
                    time=t, state=np.array(y).reshape(shape))
