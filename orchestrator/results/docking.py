"""Docking, measured in every run: the first time the docking criterion holds (an observer: it stops nothing)."""

from __future__ import annotations

from ..engine.observers import Observer
from .signals import PLANT, docked_condition


class DockingMonitor(Observer):
    """Records :attr:`time`, the first communication point at which the chaser is docked
    (:func:`~.signals.docked_condition`: range < 0.05 m and relative speed < 1 mm/s), or None.

    It only reads the plant's outputs; with ``--stop-when-docked`` the same criterion is the run's stop
    condition instead.
    """

    def __init__(self):
        self.condition = docked_condition()
        self.time = None

    def start(self, view):
        self.condition.start(view)

    def observe(self, view, k, t):
        if self.time is None and self.condition.reached(view, k, t):
            self.time = t


def monitor_for(system):
    """A :class:`DockingMonitor` when the system's plant has the relative position and velocity, else None."""
    md = system.model_descriptions.get(PLANT)
    if md is None:
        return None
    names = {v.name for v in md.modelVariables if v.causality == "output"}
    if not all(f"{x}[{i}]" in names for x in ("r", "v") for i in (1, 2, 3)):
        return None
    return DockingMonitor()
