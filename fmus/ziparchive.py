"""The one deterministic zip writer: the FMUs (:mod:`fmus.build`) and the SSP archives (``rendezvous pack``).

Fixed timestamps, a fixed order (one named member first, then the rest sorted) and fixed permissions: the same
members give the same bytes, wherever and whenever they are written.
"""

from __future__ import annotations

import os
import zipfile

#: The timestamp of every member (the earliest a zip archive can hold).
DATE = (1980, 1, 1, 0, 0, 0)


def write_zip(target, files: dict, first: str | None = None, executable=lambda arc: False):
    """Write ``files`` (``{arcname: bytes, or the path of a file to read}``) as a deflated zip archive into
    ``target`` (a path or a binary file object): ``first`` first (FMI: ``modelDescription.xml``; SSP:
    ``SystemStructure.ssd``), then the others sorted; mode 0755 where ``executable(arcname)``, else 0644."""
    order = ([first] if first in files else []) + sorted(k for k in files if k != first)
    with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
        for arc in order:
            info = zipfile.ZipInfo(arc, date_time=DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if executable(arc) else 0o644) << 16
            data = files[arc]
            if isinstance(data, (str, os.PathLike)):
                with open(data, "rb") as fh:
                    data = fh.read()
            z.writestr(info, data)
