def slave_class(name: str, fmi_version: int = 2):
    """The slave class of FMU ``name``, from the script the build puts into the FMU (``fmus.build.fmu_script``),
    importing this checkout's ``fmus`` and ``models``: the FMU's Python side, in process.

    ``fmus.build`` is imported here, not with the package: the hosts' interpreters of the tests (without
    pythonfmu, some without scipy) import ``tests.fmus.hosts``."""
    from fmus.build import fmu_script

    ns = {"__name__": f"tests.fmus.{name}"}
    exec(compile(fmu_script(name, "", fmi_version), f"<FMU script {name}>", "exec"), ns)
    return ns[name]
