"""A run's results: its signals by meaning, its metrics, its plots, and every file a run writes.

:mod:`.signals`
    the only place that knows the standard components' names (``plant``, ``controller``, ``actuator``) and
    ports: signal extraction from recorded columns, the loops a system closes, the docking condition;
:mod:`.metrics`
    :func:`compute_metrics` from recorded columns;
:mod:`.plots`
    the paper's figures for a run (:func:`run_plots`);
:mod:`.recorder`
    the observer that reads the outputs at every communication point and hands the rows to the sinks;
:mod:`.sinks`
    every output of a run, one sink each behind one interface: the columns in memory, ``results.csv``
    (:mod:`.csvwriter`), ``results.mat`` (:mod:`.matfile`), the plots, ``system.ssd``, ``parameters.ssv``,
    ``metrics.json`` and the run record ``run.json`` (:mod:`.record`);
:mod:`.reproduce`
    a results folder run again from its record (``rendezvous run RUN_DIR``);
:mod:`.replot`
    a run's plots drawn again from its files (``rendezvous plot``).
"""

from .metrics import compute_metrics
from .plots import attitude_plots, position_plots, run_plots
from .signals import SIGNALS, docked_condition, loops, signals, vector

__all__ = ["SIGNALS", "attitude_plots", "compute_metrics", "docked_condition", "loops", "position_plots",
           "run_plots", "signals", "vector"]
