"""A run's metrics (:mod:`models.metrics`) from its recorded columns."""

from __future__ import annotations

import numpy as np

from .signals import closes, signals


def compute_metrics(columns: dict, loops=None) -> dict:
    """Run metrics (:func:`models.metrics.compute_metrics`) from recorded columns of the standard components.

    Parameters
    ----------
    columns : dict
        ``{"time": array, "component.variable": array, ...}`` (:meth:`orchestrator.engine.Recorder.columns`).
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
