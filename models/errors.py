"""Exceptions raised by the physics and control core.

Each is small and specific so that callers (the FMU adapters, the master,
the CLI) can turn them into precise messages without parsing text.
"""


class ModelError(Exception):
    """Base class of every error raised by :mod:`models`."""


class ParameterError(ModelError, ValueError):
    """A model parameter is out of its valid domain.

    Parameters
    ----------
    name : str
        The parameter's name, as the user knows it (e.g. ``"chaser_mass"``).
    value : object
        The offending value.
    reason : str
        What is wrong, in a few words (e.g. ``"must be > 0"``).
    """

    def __init__(self, name, value, reason):
        self.name = name
        self.value = value
        self.reason = reason
        super().__init__(f"parameter {name} = {value!r}: {reason}")


class KeplerConvergenceError(ModelError, ArithmeticError):
    """Kepler's equation M = E - e sin E did not converge to tolerance."""


class RiccatiError(ModelError, ArithmeticError):
    """No stabilising solution of the algebraic Riccati equation (eq. 42).

    Raised when the Hamiltonian matrix (eq. 60) does not have exactly n
    eigenvalues in the open left half-plane, or when the stable invariant
    subspace cannot be represented as a graph ``[I; P]``.
    """


class NonFiniteError(ModelError, FloatingPointError):
    """A state, input or output became NaN or infinite."""


class IntegrationLimitError(ModelError, ArithmeticError):
    """The integration over a communication step was stopped before its end.

    Either the state left its physical domain (a divergence bound, e.g. an
    angular rate no spacecraft can have), or the step needed more internal
    substeps than the integrator's budget (the motion is too fast for the
    communication step, or diverging). The message names the state, the time
    and the reason.

    Parameters
    ----------
    message : str
        The full message.
    time : float, optional
        Where the integration stopped [s].
    state : numpy.ndarray, optional
        The last accepted state there.
    state_name : str, optional
        Which state (e.g. ``"attitude"``), when the raiser knows it.
    """

    def __init__(self, message, time=None, state=None, state_name=None):
        super().__init__(message)
        self.time = time
        self.state = state
        self.state_name = state_name
