"""The co-simulation's time grid: ``t_k = t0 + k h`` from an integer counter.

One rule for every run: the monolithic baseline (:mod:`models.closedloop`), the
co-simulation master (which steps every component on this grid and never
accumulates its time: ``t += h`` would drift by one rounding per step), the
CLI's check of a run's ``--stop-time``/``--step`` before anything runs, and
the other FMI tools of :mod:`orchestrator.interop`, run for the same number
of steps.
"""

from __future__ import annotations

import math

from .errors import ParameterError

#: Largest number of macro steps a run may have.
MAX_STEPS = 50_000_000


def number_of_steps(stop_time: float, step: float) -> int:
    """The number of macro steps ``n`` of a run, with ``n * step == stop_time``.

    The grid is ``t_k = t0 + k * step`` for ``k = 0 .. n``, ``k`` an integer
    counter, so the run's last communication point is ``t0 + stop_time``.

    Parameters
    ----------
    stop_time : float
        The run's length [s], from its start time ``t0`` (so ``stop - t0`` for
        a system that does not start at 0).
    step : float
        The communication step ``h`` [s].

    Returns
    -------
    int
        ``n = round(stop_time / step)``, at least 1.

    Raises
    ------
    ParameterError
        If either is not a finite positive number, the stop time is not a
        whole number of steps (``|n * step - stop_time| > 1e-9 * stop_time``),
        or the run would have more than :data:`MAX_STEPS` steps. Its ``name``
        is ``"step"`` or ``"stop_time"``, the one to change.
    """
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ParameterError("step", step, "must be a finite number > 0")
    if not (isinstance(stop_time, (int, float)) and math.isfinite(stop_time) and stop_time > 0):
        raise ParameterError("stop_time", stop_time, "must be a finite number > 0")
    ratio = stop_time / step
    if ratio > MAX_STEPS:
        raise ParameterError("step", step, f"gives {ratio:.3g} steps for stop_time {stop_time!r}; "
                             f"at most {MAX_STEPS} are allowed")
    n = int(round(ratio))
    if n < 1:
        raise ParameterError("step", step, f"is longer than the run (stop_time {stop_time!r})")
    if abs(n * step - stop_time) > 1e-9 * stop_time:
        raise ParameterError("stop_time", stop_time, f"is not a whole number of steps of {step!r} s "
                             f"(nearest: {n * step!r} s)")
    return n
