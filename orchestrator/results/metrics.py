"""A run's metrics (:mod:`models.metrics`) from its recorded columns."""

from __future__ import annotations

import numpy as np

from .signals import closes, signals


def compute_metrics(columns: dict, loops=None) -> dict:
    """Run metrics (:func:`models.metrics.compute_metrics`) from recorded columns of the standard components.

    Parameters
    ----------
    columns : dict
        ``{"time": array, "component.variable": array, ...}`` (:meth:`orchestrator.results.recorder.Recorder.columns`).
    loops : dict, optional
        :func:`~.signals.loops` of the system: which loops the controller closes, the chaser's mass and
        the target's orbit (for the metrics in target periods).
    """
    from models.metrics import compute_metrics as metrics_of
    from models.orbit import KeplerOrbit

    s = signals(columns)
    pos, att = closes("position", loops, s), closes("attitude", loops, s)
    period = None
    if loops and loops.get("orbit"):
        period = KeplerOrbit.from_altitudes(**loops["orbit"]).period
    wheels = s["h_w"] is not None and bool(np.any(s["h_w"]))
    return metrics_of(columns["time"], r=s["r"] if pos else None, v=s["v"] if pos else None,
                      F=s["F"] if pos else None, q=s["q"] if att else None, w=s["w"] if att else None,
                      tau=s["tau"] if att else None, h_w=s["h_w"] if (att and wheels) else None,
                      mass=loops.get("mass") if loops else None, target_period=period)


#: Crossing metrics: the range threshold each one is about [m] (None: settling, a threshold per signal).
_CROSSINGS = {"time_to_1km_s": 1e3, "time_to_10m_s": 10.0, "time_to_1m_s": 1.0, "target_periods_at_1m": 1.0}


def _number(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def metric_lines(metrics: dict) -> list:
    """``[(key, text), ...]`` for the console: every metric that applies to the run, the ones never reached
    as ``not reached``, and a crossing at the very start as ``0 (started inside 1 km: ...)``.

    A crossing (``time_to_*``) applies when the range was recorded, the settling time when the attitude was
    controlled; the other metrics are left out when they do not apply (None)."""
    out = []
    rng0 = metrics.get("initial_range_m")
    for k, v in metrics.items():
        if k in _CROSSINGS:
            if metrics.get("final_range_m") is None:
                continue  # no range recorded: does not apply
            if k == "target_periods_at_1m" and v is None and metrics.get("time_to_1m_s") is not None:
                continue  # reached, but the orbit period is unknown
            if v is None:
                out.append((k, "not reached"))
            elif rng0 is not None and rng0 < _CROSSINGS[k] and k != "target_periods_at_1m":
                level = f"{_CROSSINGS[k]:g} m" if _CROSSINGS[k] < 1e3 else "1 km"
                out.append((k, f"{_number(v)} (the run started inside {level}: initial range {rng0:.4g} m)"))
            else:
                out.append((k, _number(v)))
        elif k == "settling_time_s":
            if metrics.get("max_torque_Nm") is None:
                continue  # no attitude control
            out.append((k, "not reached" if v is None else _number(v)))
        elif v is not None:
            out.append((k, _number(v)))
    return out
