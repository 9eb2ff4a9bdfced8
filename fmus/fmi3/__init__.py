"""FMI 3.0 co-simulation FMU scripts, one per component, over :class:`fmus.slave3.ComponentSlave3`; built by :func:`fmus.build.build` with ``fmi_version=3``."""
