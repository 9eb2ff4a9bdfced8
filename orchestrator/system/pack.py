"""``rendezvous pack``: a loaded system as a standard, self-contained SSP archive."""

from __future__ import annotations

import os
import tempfile

from fmus.ziparchive import write_zip

from ..errors import UsageError
from ..files import replacing
from .spec import base_type
from .loading import DEFAULT_FMU_DIR, load_system
from .ssd import write_ssd


def write_ssp(system, out_file) -> str:
    """Write ``system`` (a loaded :class:`~.loading.System`) as an SSP archive: ``SystemStructure.ssd``
    plus the FMUs under ``resources/``.

    The parameter values (bindings, system parameters and ``--set`` parameters, typed) are written inline
    into each component's bindings; the system's own parameters are kept, with their values, and their
    connections (in this project's master annotation, which other tools ignore: libcosim and Ecos cannot
    load the standard's form of them); the FMU sources
    become ``resources/<file>.fmu``; the connectors are declared with their kind and type from the FMUs'
    model descriptions. The archive is written beside ``out_file`` and moved into place when complete.
    """
    out_file = str(out_file)
    parent = os.path.dirname(os.path.abspath(out_file))
    if os.path.isdir(out_file):
        raise UsageError(f"--out {out_file}: is a folder; give the archive's file name (NAME.ssp)")
    for d in _parents(parent):
        if os.path.exists(d) and not os.path.isdir(d):
            raise UsageError(f"--out {out_file}: {d} exists and is not a folder")
    with tempfile.TemporaryDirectory(prefix="rdv_pack_") as d:
        ssd = os.path.join(d, "SystemStructure.ssd")
        files = write_system_ssd(system, ssd, "resources")
        os.makedirs(parent, exist_ok=True)
        with replacing(out_file) as tmp:
            write_zip(tmp, {"SystemStructure.ssd": ssd, **{f"resources/{f}": p for f, p in files.items()}},
                      first="SystemStructure.ssd")
    return out_file


def write_system_ssd(system, ssd_path, folder="resources") -> dict:
    """Write ``system`` (a loaded :class:`~.loading.System`) as run into the SSD file ``ssd_path``: every
    component's source ``folder/<file>.fmu``, its parameter values inline (see :func:`write_ssp`).

    Returns
    -------
    dict
        ``{file name: FMU path}``: what ``folder`` must hold for the SSD to load.
    """
    spec, mds = system.spec, system.model_descriptions
    comps, kinds, files = [], {}, {}
    for name, c in spec.components.items():
        fname = os.path.basename(c.source)
        if fname in files and files[fname] != c.source:
            fname = f"{name}_{fname}"
        files[fname] = c.source
        vs = {v.name: v for v in mds[name].modelVariables}
        params = {k: (pv.type, pv.value) for k, pv in system.values.get(name, {}).items()
                  if vs[k].causality == "parameter"}
        comps.append((name, f"{folder}/{fname}", params, c.step_multiple))
    for cn in spec.connections:
        for elem, conn, kind in ((cn.start_element, cn.start_connector, "output"),
                                 (cn.end_element, cn.end_connector, "input")):
            v = {x.name: x for x in mds[elem].modelVariables}[conn]
            kinds[(elem, conn)] = (kind, base_type(v.type))  # SSP types: FMI 3.0 Float64 is Real
    conns = [(c.start_element, c.start_connector, c.end_element, c.end_connector, c.factor, c.offset)
             for c in spec.connections]
    # the system's own parameters stay, with their values (a --set NAME=VALUE on the archive still changes
    # all their partners); their connections go into this project's annotation, as libcosim and Ecos refuse an
    # SSD with connections from the system's connectors; those tools take the same values from the
    # components' bindings, which hold them
    sysvals = getattr(system, "system_values", {})
    params = [(n, sp.type, sysvals[n].value if n in sysvals else None, sp.unit, sp.description)
              for n, sp in spec.parameters.items()]
    pconns = []
    for pc in spec.parameter_connections:
        pconns.append((pc.parameter, pc.component, pc.variable, pc.factor, pc.offset))
        v = {x.name: x for x in mds[pc.component].modelVariables}[pc.variable]
        kinds[(pc.component, pc.variable)] = ("parameter", base_type(v.type))
    write_ssd(ssd_path, spec.name, comps, conns, spec.description, spec.start_time, spec.stop_time, spec.step,
              spec.algorithm, kinds, params, pconns, parameter_connections_in="annotation")
    return files


def _parents(path):
    """``path`` and every folder above it."""
    out = []
    while True:
        out.append(path)
        up = os.path.dirname(path)
        if up == path:
            return out
        path = up


def pack(system, out_file, fmu_dir=DEFAULT_FMU_DIR, sets=(), replaces=(), log=None, allow_mismatch=False,
         fmi_version=None, sources=None) -> str:
    """Load ``system`` (a scenario name or a file) with ``--set``/``--replace`` and write it as an SSP archive
    (``fmi_version``: this project's FMUs as FMI 2.0 or 3.0; ``sources``: where the components' FMUs are,
    :func:`.loading.load_system`)."""
    with load_system(system, sets, replaces, fmu_dir, log, allow_mismatch=allow_mismatch,
                     fmi_version=fmi_version, sources=sources) as loaded:
        return write_ssp(loaded, out_file)
