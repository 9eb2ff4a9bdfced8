"""FMI 3.0 co-simulation FMU scripts (pythonfmu3), one per component; built by :mod:`fmus.build3`."""
