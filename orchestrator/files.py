"""Files the orchestrator writes: an output folder checked once, and whole-or-nothing writes."""

from __future__ import annotations

import os
import secrets
from contextlib import contextmanager

from .errors import UsageError


def output_folder(path, option: str = "--out", make: bool = True) -> str:
    """Make the output folder ``path`` (and its parents) and return it (``make=False``: only check it).

    Raises
    ------
    UsageError
        If ``path``, or one of its parents, exists and is not a folder, or it cannot be made; the
        message names ``option``, the path and the reason.
    """
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise UsageError(f"{option} {path}: exists and is not a folder")
    if not make:
        return path
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:  # a parent is a file, no permission, a read-only file system
        raise UsageError(f"{option} {path}: cannot make the folder: {exc.strerror or exc}") from None
    return path


@contextmanager
def replacing(path, keep_extension: bool = False):
    """A temporary path beside ``path`` to write to; moved onto ``path`` when the block ends.

    Readers of ``path`` see the old file or the new one, whole, never a part. When the block raises,
    the temporary file is removed and ``path`` is left as it was. The temporary name is hidden and
    unique (``.NAME.<pid>.<random>.tmp``), so concurrent writers of the same file do not mix;
    ``keep_extension``: ``.STEM.<pid>.<random>.tmp.EXT``, for a writer or reader that goes by the extension
    (an ``.ssp`` archive).

    Examples
    --------
    >>> with replacing("summary.json") as tmp:  # doctest: +SKIP
    ...     with open(tmp, "w") as fh:
    ...         json.dump(doc, fh)
    """
    path = os.fspath(path)
    folder, name = os.path.split(path)
    stem, ext = os.path.splitext(name) if keep_extension else (name, "")
    tmp = os.path.join(folder, f".{stem}.{os.getpid()}.{secrets.token_hex(4)}.tmp{ext}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.lexists(tmp):
            os.remove(tmp)


def write_replacing(path, data, fsync: bool = False) -> str:
    """Write ``data`` (``str``: UTF-8 text; ``bytes``) to ``path`` whole or not at all (:func:`replacing`).

    ``fsync``: flush it to the disk before it replaces ``path`` (a file that must survive a power cut).
    """
    binary = isinstance(data, (bytes, bytearray, memoryview))
    with replacing(path) as tmp:
        with open(tmp, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})) as fh:
            fh.write(data)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
    return os.fspath(path)
