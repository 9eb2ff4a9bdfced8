"""Observers: called by the execution at every communication point; they only observe.

An observer reads values (never sets one, never steps, never stops the run:
that is a stop condition's job, :mod:`.stop`). It is handed a
:class:`~.execution.RunView`: the time, the names, the values it watches.
:class:`ProgressObserver` draws a progress bar; the recorder, which hands the
recorded rows to the results' sinks, is :class:`orchestrator.results.recorder.Recorder`.
"""

from __future__ import annotations


class Observer:
    """Called by the execution; never changes the simulation.

    ``start`` is called once the FMUs are initialised, ``observe`` at every
    communication point (from t0; an observer that does not override it is not
    called per step), ``finish`` when the run ends, however it ends. Each is
    handed a :class:`~.execution.RunView` (time, names, watched values; no
    instance, no setter). An observer that raises is dropped, and named in the
    run's result (:attr:`~.execution.RunResult.observer_errors`): it cannot end the run.
    """

    def start(self, view):
        pass

    def observe(self, view, k: int, t: float):
        pass

    def finish(self, view, status: str):
        pass


def observes(ob) -> bool:
    """Whether the loop must call ``ob.observe`` (an :class:`Observer` that does not override it need not)."""
    return not isinstance(ob, Observer) or type(ob).observe is not Observer.observe


class ProgressObserver(Observer):
    """A progress bar on stderr for runs longer than a second."""

    def __init__(self, label):
        from ..progress import ProgressBar

        self.bar = ProgressBar(label)

    def observe(self, view, k, t):
        self.bar(k, view.n_steps)

    def finish(self, view, status):
        self.bar.close()
