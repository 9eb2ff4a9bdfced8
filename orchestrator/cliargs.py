"""What the ``rendezvous`` subcommands' arguments share: value types and choices (argparse)."""

from __future__ import annotations

import argparse

#: ``--algorithm``: the master algorithms (:data:`orchestrator.engine.algorithms.ALGORITHMS`, without
#: importing the engine for ``--help``; a test keeps the two equal).
ALGORITHM_CHOICES = ("gauss-seidel", "jacobi")


def positive(option: str):
    """An argparse type: a finite number > 0, or an error naming ``option`` and the value."""
    def conv(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number, got {s!r}") from None
        if not (0 < v < float("inf")):
            raise argparse.ArgumentTypeError(f"{option} must be a finite number > 0, got {s!r}")
        return v

    return conv


def integer(option: str, low: int):
    """An argparse type: an integer >= ``low``, or an error naming ``option`` and the value."""
    def conv(s):
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be an integer, got {s!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"{option} must be >= {low}, got {s!r}")
        return v

    return conv
