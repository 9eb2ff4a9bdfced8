"""The co-simulation engine, after libcosim: FMU instances, algorithms, the execution, observers, stop conditions.

:mod:`.instance`
    one FMU instance on fmpy's FMI 2.0 or 3.0 binding (:class:`FMUInstance`, :class:`FMUCallError`);
:mod:`.links`
    what moves between components (:class:`~.links.Link`) and a macro step's FMI calls as named events;
:mod:`.algorithms`
    Gauss-Seidel and Jacobi (:data:`ALGORITHMS`), each a small class that lists a macro step's events;
:mod:`.execution`
    :class:`Execution`: initialise, the step loop on an integer counter, terminate and free;
:mod:`.observers`
    observers that only observe, through a read-only :class:`~.execution.RunView`: :class:`Observer`,
    :class:`ProgressObserver` (the recorder is :class:`orchestrator.results.recorder.Recorder`);
:mod:`.stop`
    stop conditions: :class:`Docked`.
"""

from .algorithms import ALGORITHMS, GaussSeidel, Jacobi, execution_order
from .execution import Execution, RunResult, RunView
from .instance import FMUCallError, FMUInstance
from .observers import Observer, ProgressObserver
from .stop import Docked, StopCondition

__all__ = ["ALGORITHMS", "Docked", "Execution", "FMUCallError", "FMUInstance", "GaussSeidel", "Jacobi", "Observer",
           "ProgressObserver", "RunResult", "RunView", "StopCondition",
           "execution_order"]
