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
