"""Loading a system: from a scenario name or a file to one :class:`System` that owns its resources.

:func:`load_system` reads the SSD or SSP, applies ``--replace`` and
``--set``, finds this project's FMUs in the FMU folder, validates everything
against the FMUs' model descriptions (every problem reported together) and
converts every parameter value once. It builds nothing: building this project's FMUs when they are
missing or stale is the command's decision, made before it loads the system
(:func:`project_fmus` names the ones a system takes from the FMU folder; ``fmus.build.ensure_built``). The :class:`System` it returns owns the
unpacked archive and the folders its FMUs are extracted into; use it as a
context manager (or call :meth:`System.close`), so that no path, error or
interrupt, leaves them behind.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from ..interrupts import deferred, remove_tree
from .parameters import convert, parse_settings, repeated_settings
from .spec import SystemSpec, SystemSpecError, did_you_mean, group_indexed
from .ssd import read_system
from .validation import check_limits, replace_component, validate

DEFAULT_FMU_DIR = "build/fmus"


class System:
    """A loaded, validated system.

    Parameters
    ----------
    spec : SystemSpec
        The system as read (sources resolved, ``--replace`` applied).
    model_descriptions : dict
        ``{component: fmpy ModelDescription}``.
    values : dict
        ``{component: {variable: ParameterValue}}``: bindings, then the connected system parameters'
        values, then ``--set`` values, each typed once.
    work_dir : str, optional
        Where this system's temporary folder is made (default: the system's temporary folder).
    system_values : dict, optional
        ``{name: ParameterValue}`` of the system's own parameters that have a value.

    Notes
    -----
    The FMUs are extracted when an execution first needs them
    (:meth:`unzipdir`), one folder per component under this object's own
    temporary folder, and reused by every execution of the system; they and
    an ``.ssp``'s unpacked contents are removed by :meth:`close`. Close a
    system only once its FMU instances are freed (an
    :class:`~orchestrator.engine.Execution` frees them when its run ends).
    """

    def __init__(self, spec: SystemSpec, model_descriptions: dict, values: dict, work_dir=None,
                 system_values=None):
        self.spec = spec
        self.model_descriptions = model_descriptions
        self.values = values
        self.system_values = dict(system_values or {})
        self.work_dir = work_dir
        self._tmp = None
        self._unzipped = {}

    # the system's own data, by name
    name = property(lambda self: self.spec.name)
    file = property(lambda self: self.spec.file)
    description = property(lambda self: self.spec.description)
    components = property(lambda self: self.spec.components)
    connections = property(lambda self: self.spec.connections)

    def value(self, component: str, variable: str, default=None):
        """The value ``component.variable`` starts with: its ``--set`` value or binding, else its FMU's
        start value (converted to its type), else ``default`` (no such component or variable, no start)."""
        pv = self.values.get(component, {}).get(variable)
        if pv is not None:
            return pv.value
        md = self.model_descriptions.get(component)
        if md is None:
            return default
        for v in md.modelVariables:
            if v.name == variable:
                if v.start is None:
                    return default
                try:
                    return convert(v, v.start, f"{component}.{variable}")
                except ValueError:
                    return default
        return default

    def unzipdir(self, component: str) -> str:
        """The folder ``component``'s FMU is extracted into (extracted on the first call)."""
        d = self._unzipped.get(component)
        if d is None:
            from . import archive

            if self._tmp is None:
                with deferred():  # made and owned at once: an interrupt cannot fall between
                    self._tmp = tempfile.mkdtemp(prefix=f"rdv_system_{os.getpid()}_", dir=self.work_dir)
            d = os.path.join(self._tmp, f"{len(self._unzipped)}")
            try:
                archive.extract(self.spec.components[component].source, d, what=f"FMU of component {component!r}")
            except archive.ArchiveError as exc:
                raise SystemSpecError([str(exc)]) from None
            self._unzipped[component] = d
        return d

    def close(self):
        """Remove the extracted FMUs and the unpacked archive (idempotent)."""
        with deferred():  # all of it, even if the user interrupts meanwhile
            if self._tmp:
                remove_tree(self._tmp)
                self._tmp = None
                self._unzipped.clear()
            self.spec.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        # a last resort, for an interrupt between load_system's return and the caller's `with`
        try:
            self.close()
        except Exception:  # noqa: BLE001 (at interpreter exit the modules may be gone)
            pass


def read_spec(system: str, strict=True) -> SystemSpec:
    """A shipped scenario by name, or an ``.ssd``/``.ssp`` path, as read (nothing resolved or validated).

    ``strict``: as :func:`~.ssd.read_system`."""
    from ..scenarios import SCENARIOS, ssd_path

    if system in SCENARIOS:
        return read_system(ssd_path(system), strict)
    p = Path(system)
    if not p.exists():
        raise SystemSpecError([f"{system}: neither a scenario ({', '.join(SCENARIOS)}) nor an existing file"
                               + did_you_mean(system, SCENARIOS)])
    if p.is_dir():
        raise SystemSpecError([f"{system}: a folder without run.json: neither a system file nor a results folder "
                               "that rendezvous run wrote"])
    return read_system(p, strict)


def _ours(path) -> str | None:
    """The name of this project's FMU a missing source ``path`` stands for (``<Name>.fmu``), else None."""
    from models.components import COMPONENTS  # the FMUs this project builds: one per declared component

    p = Path(path)
    return p.stem if not p.exists() and p.suffix == ".fmu" and p.stem in COMPONENTS else None


def project_fmus(spec: SystemSpec | None, replaces=()) -> list:
    """The names of this project's FMUs that ``spec`` (None: none) and its ``--replace`` texts take from the FMU
    folder: its components whose source is missing and named after one of them, and the ``--replace`` targets
    that name one. What a command builds (when stale) before it loads the system."""
    from models.components import COMPONENTS

    names = [n for n in (_ours(c.source) for c in spec.components.values()) if n] if spec is not None else []
    names += [r.split("=", 1)[1].strip() for r in replaces if "=" in r and r.split("=", 1)[1].strip() in COMPONENTS]
    return sorted(set(names))


def resolve_sources(spec: SystemSpec, fmu_dir=DEFAULT_FMU_DIR):
    """Point every component whose source is missing and named after one of this project's FMUs at that FMU in
    ``fmu_dir`` (validation reports it when it is not there either)."""
    for c in spec.components.values():
        name = _ours(c.source)
        if name:
            c.source = str(Path(fmu_dir) / f"{name}.fmu")


def resolve_fmu_argument(text: str, fmu_dir=DEFAULT_FMU_DIR) -> str:
    """``--replace`` target: a path to an ``.fmu``, or the name of one of this project's FMUs (in ``fmu_dir``)."""
    from models.components import COMPONENTS

    if text in COMPONENTS:
        p = Path(fmu_dir) / f"{text}.fmu"
        if not p.exists():
            raise SystemSpecError([f"--replace {text}: this project's FMU {text} is not in {fmu_dir} "
                                   f"('rendezvous build --out {fmu_dir} {text}' builds it)"])
        return str(p)
    if not Path(text).exists():
        raise SystemSpecError([f"--replace: {text!r} is neither an FMU file nor one of {', '.join(COMPONENTS)}"])
    return text


def load_system(system, sets=(), replaces=(), fmu_dir=DEFAULT_FMU_DIR, log=None, work_dir=None,
                allow_mismatch=False, fmi_version=None, sources=None) -> System:
    """Load a system, apply ``--replace`` and ``--set``, find its FMUs, validate it and type its values.

    Parameters
    ----------
    system : str
        A shipped scenario's name, or an ``.ssd``/``.ssp`` path.
    sets : sequence of str
        ``COMPONENT.VARIABLE=VALUE`` and ``NAME=VALUE`` (a system parameter) texts (``--set``).
    replaces : sequence of str
        ``COMPONENT=FMU`` texts (``--replace``): an FMU path or one of this project's FMUs.
    work_dir : str, optional
        The folder the system's own temporary folder is made in (:class:`System`).
    allow_mismatch : bool
        Say nothing when the variables that a system parameter connects start with different values
        (``--allow-mismatch``: a model-error study); by default each such parameter is a warning.
    fmi_version : {None, 2, 3}
        The FMI version of this project's FMUs the system uses (``--fmi-version``): what the command built into
        ``fmu_dir`` before loading (``fmus.build.ensure_built``); not used here.
    sources : dict, optional
        ``{component: FMU path}``: where the components' FMUs are, instead of the sources the file gives
        (a reproduced run: the FMUs found by their recorded sha256, :mod:`orchestrator.results.reproduce`).

    Raises
    ------
    SystemSpecError
        With every problem found, from all the steps together; nothing is left behind.
    """
    log = log or (lambda m: print(m, file=sys.stderr))
    spec = None
    try:
        with deferred():  # so that an interrupt cannot fall between the reading and spec: it comes after
            spec = read_spec(system, strict=False)
        problems = list(spec.problems)  # the description's own, reported with the FMUs' (all together)
        for cname, path in (sources or {}).items():
            if cname in spec.components:
                spec.components[cname].source = str(path)
        settings = parse_settings(sets, problems)
        for m in repeated_settings(settings):
            log(f"warning: {m}")
        resolve_sources(spec, fmu_dir)
        for r in replaces:
            if "=" not in r:
                problems.append(f"--replace {r!r}: expected COMPONENT=FMU")
                continue
            cname, fmu = (x.strip() for x in r.split("=", 1))
            try:
                path = resolve_fmu_argument(fmu, fmu_dir)
            except SystemSpecError as exc:
                problems += exc.problems
                continue
            problems += replace_component(spec, cname, path, lambda m: log(f"warning: {m}"), label=fmu,
                                          note=lambda m: log(f"note: {m}"))
        checked = None
        replaced = {r.split("=", 1)[0].strip() for r in replaces if "=" in r}
        try:
            checked = validate(spec, settings, replaced)
        except SystemSpecError as exc:
            problems += exc.problems
        else:
            problems += check_limits(spec, checked.model_descriptions, checked.values)
        if problems:
            raise SystemSpecError(group_indexed(problems))  # a vector's elements reported once, as a range
    except BaseException:
        if spec is not None:
            spec.cleanup()
        raise
    if not allow_mismatch:
        for m in checked.mismatches:
            log(f"warning: {m}")
    return System(spec, checked.model_descriptions, checked.values, work_dir, checked.system_values)
