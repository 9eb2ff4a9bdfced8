"""Loading a system: from a scenario name or a file to one :class:`System` that owns its resources.

:func:`load_system` reads the SSD or SSP, applies ``--replace`` and
``--set``, builds this project's FMUs when missing, validates everything
against the FMUs' model descriptions (every problem reported together) and
converts every parameter value once. The :class:`System` it returns owns the
unpacked archive and the folders its FMUs are extracted into; use it as a
context manager (or call :meth:`System.close`), so that no path, error or
interrupt, leaves them behind.
"""

from __future__ import annotations

import os
import shutil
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


def ensure_fmus(names, fmu_dir=DEFAULT_FMU_DIR, log=None, fmi_version=None) -> dict:
    """Build this project's FMUs ``names`` into ``fmu_dir`` when missing or older than their sources.

    An FMU is rebuilt as the kind it was: a standalone FMU (``rendezvous build --standalone``) stays
    standalone, an FMI 3.0 FMU stays FMI 3.0. ``fmi_version`` (2 or 3, ``--fmi-version``): the version
    to build a missing FMU as, and to rebuild one of the other version as; None: FMI 2.0 when missing.
    """
    from fmus.build import build, fmi_version_of, is_standalone, sources_mtime

    newest = sources_mtime()
    out = {}
    for n in names:
        p = Path(fmu_dir) / f"{n}.fmu"
        have = fmi_version_of(p) if p.exists() else None
        want = fmi_version or have or 2
        if not p.exists() or p.stat().st_mtime < newest or have != want:
            standalone = p.exists() and is_standalone(p)
            if log:
                kind = ", ".join(k for k, on in (("FMI 3.0", want == 3), ("standalone", standalone)) if on)
                log(f"building {p}" + (f" ({kind})" if kind else ""))
            build(n, fmu_dir, standalone=standalone, fmi_version=want)
        out[n] = str(p)
    return out


def resolve_sources(spec: SystemSpec, fmu_dir=DEFAULT_FMU_DIR, log=None, fmi_version=None):
    """Point every component at an existing FMU: its own source, or this project's FMU of that name."""
    from fmus.build import FMUS

    ours = {}
    for c in spec.components.values():
        p = Path(c.source)
        if not p.exists() and p.suffix == ".fmu" and p.stem in FMUS:
            ours[c.name] = p.stem
    if ours:
        paths = ensure_fmus(sorted(set(ours.values())), fmu_dir, log, fmi_version)
        for cname, fmu in ours.items():
            spec.components[cname].source = paths[fmu]


def resolve_fmu_argument(text: str, fmu_dir=DEFAULT_FMU_DIR, log=None, fmi_version=None) -> str:
    """``--replace`` target: a path to an ``.fmu``, or the name of one of this project's FMUs."""
    from fmus.build import FMUS

    if text in FMUS:
        return ensure_fmus([text], fmu_dir, log, fmi_version)[text]
    if not Path(text).exists():
        raise SystemSpecError([f"--replace: {text!r} is neither an FMU file nor one of {', '.join(FMUS)}"])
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
        The FMI version of this project's FMUs the system uses (``--fmi-version``), built into ``fmu_dir``
        when missing (:func:`ensure_fmus`); None: as they are there, FMI 2.0 when missing.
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
        resolve_sources(spec, fmu_dir, log, fmi_version)
        for r in replaces:
            if "=" not in r:
                problems.append(f"--replace {r!r}: expected COMPONENT=FMU")
                continue
            cname, fmu = (x.strip() for x in r.split("=", 1))
            try:
                path = resolve_fmu_argument(fmu, fmu_dir, log, fmi_version)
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
