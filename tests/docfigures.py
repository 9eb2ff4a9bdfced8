"""Figures the docs give (an FMU's size, an archive's), checked against the artifacts that tests build anyway.

Each check reads the figure from the doc's text, so a doc that says something else, or a build that grew, fails
the test that holds the artifact, with the doc's sentence and the measured value.
"""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: how far a measured size may be from the doc's rounded figure
TOLERANCE = 0.15


def size_per_fmu(build: str) -> float:
    """The "size per FMU" [MB] of ``build`` (``default``, ``standalone``, ``FMI 3.0``, ``FMI 3.0 standalone``) in
    the table "Which build" of docs/export.md."""
    text = (DOCS / "export.md").read_text()
    m = re.search(r"^\| " + re.escape(build) + r" \| [^|]* \| ([0-9.]+) MB \|", text, re.MULTILINE)
    assert m, f"docs/export.md: no row {build!r} with a size per FMU in MB"
    return float(m.group(1))


def system_ssp_sizes() -> list[float]:
    """Every "about X MB" that docs/montecarlo.md gives for a campaign's ``system.ssp``."""
    text = (DOCS / "montecarlo.md").read_text()
    found = [float(x) for x in re.findall(r"system\.ssp`[^.]*?about ([0-9.]+) MB", text, re.DOTALL)]
    assert found, "docs/montecarlo.md: no size of system.ssp"
    return found


def check_size(measured_bytes: float, documented_mb: float, what: str):
    """``measured_bytes`` agrees with the doc's ``documented_mb`` (1 MB = 10^6 bytes) within :data:`TOLERANCE`."""
    measured = measured_bytes / 1e6
    assert abs(measured - documented_mb) <= TOLERANCE * documented_mb, (
        f"{what}: the docs say {documented_mb:g} MB, measured {measured:.2f} MB ({measured_bytes:.0f} bytes): "
        "update the doc")
