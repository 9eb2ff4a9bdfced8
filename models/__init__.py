"""Physics and control core of the rendezvous-and-docking simulation (pure numpy/scipy, no FMI).

Modules
-------
orbit        target orbit, Kepler's equation (eqs. 7-12)
frames       LVLH frame, chaser inertial state (eqs. 63-67)
translation  nonlinear relative translation and Clohessy-Wiltshire (eqs. 3-6)
quaternion   D(q), Q(q), quaternion algebra (eqs. 14-16, 19)
attitude     relative attitude dynamics with wheels and rotating target (eqs. 13-29)
sdc          exact state-dependent coefficient forms (eqs. 37, 43-58)
riccati      Riccati solution from the Hamiltonian (eqs. 42, 60-61)
sdre         SDRE position and attitude controllers, control constraint (eq. 62)
wheels       reaction-wheel assembly (presets HR0610, HR12) and ideal thrusters
integrate    the shared adaptive integrator
plant        the relative-motion plant (orbit + translation + attitude)
metrics      run metrics
elements     structured names of vector and matrix elements (r[1], I_C[1,2])
timegrid     the step count of a run, t_k = t0 + k h
closedloop   monolithic closed-loop runs and the shipped cases
paper        the paper's set-up and the choices made where it is silent
"""

from .errors import KeplerConvergenceError, ModelError, NonFiniteError, ParameterError, RiccatiError

__all__ = ["ModelError", "ParameterError", "KeplerConvergenceError", "RiccatiError", "NonFiniteError"]
__version__ = "0.1.0"
