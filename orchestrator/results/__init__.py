"""A run's results: its signals by meaning, its metrics and its plots.

:mod:`.signals`
    the only place that knows the standard components' names (``plant``, ``controller``, ``actuator``) and
    ports: signal extraction from recorded columns, the loops a system closes, the docking condition;
:mod:`.metrics`
    :func:`compute_metrics` from recorded columns;
:mod:`.plots`
    the paper's figures for a run (:func:`run_plots`).
"""

from .metrics import compute_metrics
from .plots import attitude_plots, position_plots, run_plots
from .signals import SIGNALS, docked_condition, loops, signals, vector

__all__ = ["SIGNALS", "attitude_plots", "compute_metrics", "docked_condition", "loops", "position_plots",
           "run_plots", "signals", "vector"]
