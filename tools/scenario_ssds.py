"""The shipped SSD scenarios, written from their one definition (:mod:`orchestrator.scenarios`).

``python -m tools.generate`` rewrites ``orchestrator/scenarios/*.ssd`` with :func:`write`; a test checks the
committed files are what it writes.
"""

from __future__ import annotations

from pathlib import Path

from orchestrator.scenarios import CONNECTIONS, DIR, SCENARIOS, SYSTEM_PARAMETERS, fmu_settings
from orchestrator.system.ssd import write_ssd


def write(name: str, directory: Path = DIR) -> Path:
    """Write scenario ``name`` as ``directory/name.ssd``."""
    s = SCENARIOS[name]
    comps = [(c, f"resources/{fmu}.fmu", values, 1) for c, (fmu, values) in fmu_settings(s).items()]
    kinds = {}
    for a, b, c, d in CONNECTIONS:
        kinds[(a, b)] = ("output", "Real")
        kinds[(c, d)] = ("input", "Real")
    directory.mkdir(parents=True, exist_ok=True)
    params = [(n, t, v, u, d) for n, t, v, u, d, _ in SYSTEM_PARAMETERS]
    pconns = [(n, c, var) for n, *_, targets in SYSTEM_PARAMETERS for c, var in targets]
    for n, _t, _v, _u, _d, targets in SYSTEM_PARAMETERS:
        for c, var in targets:
            kinds[(c, var)] = ("parameter", "Real")
    return write_ssd(directory / f"{name}.ssd", name, comps, CONNECTIONS, s.description, 0.0, s.stop_time,
                     s.step, "gauss-seidel", kinds, params, pconns)


def generated() -> dict:
    """``{path: text}`` of every shipped SSD, as :func:`write` makes it."""
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory(prefix="rdv_ssd_") as d:
        for name in SCENARIOS:
            out[DIR / f"{name}.ssd"] = write(name, Path(d)).read_text(encoding="utf-8")
    return out
