"""Stop conditions: asked at every communication point whether the run has reached its end.

Unlike an observer, a stop condition decides: when one is reached, the run
ends there with status ``stopped`` (after the observers have seen that
point). The FMUs' own request (FMI 3.0 ``terminateSimulation``) ends a run
the same way.
"""

from __future__ import annotations

import math



class StopCondition:
    """``start`` once the FMUs are initialised; ``reached`` at every communication point (from t0)."""

    def start(self, view):
        pass

    def reached(self, view, k: int, t: float) -> bool:
        return False


class Docked(StopCondition):
    """Docked: the range and the relative speed are below thresholds.

    Parameters
    ----------
    component : str
        The component whose outputs ``position[1..3]`` [m] and ``velocity[1..3]`` [m/s] are the chaser's
        relative position and velocity.
    max_range : float
        [m]
    max_speed : float
        [m/s]

    Attributes
    ----------
    time : float or None
        The first communication point [s] at which the condition held.
    """

    def __init__(self, component, position="r", velocity="v", max_range=0.05, max_speed=1e-3):
        self.component, self.max_range, self.max_speed = component, max_range, max_speed
        self.names = [f"{position}[{i}]" for i in (1, 2, 3)] + [f"{velocity}[{i}]" for i in (1, 2, 3)]
        self.time = None

    def start(self, view):
        vs = [view.variable(self.component, n) for n in self.names]
        self.watched = view.watch(self.component, vs[0].type, [v.valueReference for v in vs])

    def reached(self, view, k, t):
        x = self.watched.values.tolist()
        if math.hypot(*x[0:3]) < self.max_range and math.hypot(*x[3:6]) < self.max_speed:
            self.time = t
            return True
        return False
