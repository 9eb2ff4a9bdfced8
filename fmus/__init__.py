"""Thin pythonfmu wrappers over :mod:`models` (FMI 2.0 co-simulation). Built in the FMU issue."""
