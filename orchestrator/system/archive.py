"""Opening untrusted zip archives (``.ssp``, ``.fmu``) safely: one extraction function for all of them.

Every archive this project opens is untrusted input: a 2.5 MB ``.ssp`` can declare gigabytes, a member
can be named ``../../.bashrc`` or be a symbolic link. :func:`extract` unpacks an archive only after
:func:`check` has vetted every member, and :func:`read_member` reads one member (``modelDescription.xml``)
into memory; all three refuse, with an :class:`ArchiveError` (a :class:`ValueError`) whose message names
the archive, the member, the limit, the value and the environment variable that raises the limit:

names
    empty names, NUL or other control characters, backslashes, absolute names (``/x``), drive letters
    and other colons (``C:x``; fmpy's rule), empty, ``.`` and ``..`` components, components longer than
    255 bytes, duplicate names (also names that differ only in case, which collide on Windows and
    macOS), and a file where another member needs a folder (``a`` and ``a/b``);
members
    symbolic links and every other special file (character and block devices, fifos, sockets: the unix
    file type in ``external_attr >> 16``; regular files, folders and members without a file type are
    fine), encrypted members and unknown compression methods;
sizes
    more members than :attr:`Limits.max_members`, a member larger than :attr:`Limits.max_member_bytes`,
    more than :attr:`Limits.max_unpacked_bytes` in total, and a compression ratio (uncompressed size /
    compressed size) above :attr:`Limits.max_ratio`, for each member larger than
    :attr:`Limits.ratio_min_bytes` (small files may compress well: a 20 kB XML file reaches 10) and for
    the whole archive (its total uncompressed size over the smaller of its compressed sizes and the
    archive file's own size, so that members sharing compressed data, the "overlapping" zip bomb, count
    once).

Every declared size is checked before anything is written. Headers can lie, so the bytes are also counted
while they are written, in chunks: a member that produces more bytes than its header declares is stopped
before the extra bytes reach the disk (and one that produces fewer is refused too). On any failure,
everything :func:`extract` wrote is removed.

Defaults and what they are based on
-----------------------------------
Measured on this project's archives (``rendezvous build``, ``rendezvous build --standalone``, the FMI 3.0
exports (then built by pythonfmu3) and ``rendezvous pack`` of two scenarios):

======================================  =======  ==============  ===================  =====================
archive                                 members  unpacked total  largest member       largest ratio
======================================  =======  ==============  ===================  =====================
FMU (default build), each of five       43       364-387 kB      105 kB (win64 dll)   8.8 (22 kB XML)
FMU (``--standalone``: CPython, numpy,  774      118.4 MB        25.4 MB (OpenBLAS)   7.5 (16 kB); 5.2 over
scipy), each of five                                                                  1 MiB; total 3.1
FMU (FMI 3.0 export), each of five      67       1.2 MB          427 kB               8.7 (30 kB source)
SSP of a scenario (4 components)        4        456 kB          148 kB               10.6 (14 kB SSD)
SSP of a scenario, standalone FMUs      4        115.3 MB        38.4 MB (an FMU)     1.0 over 1 MiB
======================================  =======  ==============  ===================  =====================

A synthetic 4.4 MB model description (20,000 variables) compresses 28:1, a zip bomb about 1000:1. The
defaults leave a wide margin above all of these:

=====================================  ===========  =================================================
limit (environment variable)           default      margin
=====================================  ===========  =================================================
``RENDEZVOUS_MAX_MEMBERS``             20000        26 x the standalone FMU's 774 members
``RENDEZVOUS_MAX_MEMBER_BYTES``        1G           42 x its 25.4 MB library, 28 x an SSP's 38 MB FMU
``RENDEZVOUS_MAX_UNPACKED_BYTES``      2G           18 x its 118 MB
``RENDEZVOUS_MAX_RATIO``               100          19 x 5.2 (members over 1 MiB), 3.6 x a huge XML file
``RENDEZVOUS_MAX_XML_BYTES``           128M         5,800 x our largest model description (22.9 kB)
=====================================  ===========  =================================================

The ratio applies to members larger than 1 MiB (:attr:`Limits.ratio_min_bytes`) and to archives
holding more than that in total. ``RENDEZVOUS_MAX_XML_BYTES`` caps a member read into memory to be
parsed (:func:`read_member`, and :mod:`.xmlsafe` for ``.ssd``, ``.ssv`` and ``modelDescription.xml``).
Sizes accept a number of bytes with an optional binary suffix, ``K``, ``M``, ``G`` or ``T`` (optionally
followed by ``B`` or ``iB``): ``2G``, ``500M``, ``1.5G``, ``1048576``. The environment is read at each
call (``limits=None``); pass a :class:`Limits` to decide in code.

Destination
-----------
:func:`extract` unpacks into a folder that does not exist yet (it is created, with its missing parents),
into an existing empty folder, or, with ``dest=None``, into a new temporary folder; the folder is created
only once the whole archive has passed :func:`check`. A non-empty folder is refused
(:class:`FileExistsError`), so that cleaning up after a failure never removes anything that was there
before: a folder the function created (and the parents it created) is removed, an existing empty one is
emptied. Files are written like fmpy's ``extract`` writes them (no modes restored, never a link; each
file created exclusively).
"""

from __future__ import annotations

import lzma
import math
import os
import re
import shutil
import stat
import struct
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field
from ..errors import InputError, shorten

KiB, MiB, GiB, TiB = 1 << 10, 1 << 20, 1 << 30, 1 << 40

ENV_MAX_UNPACKED_BYTES = "RENDEZVOUS_MAX_UNPACKED_BYTES"
ENV_MAX_MEMBER_BYTES = "RENDEZVOUS_MAX_MEMBER_BYTES"
ENV_MAX_RATIO = "RENDEZVOUS_MAX_RATIO"
ENV_MAX_MEMBERS = "RENDEZVOUS_MAX_MEMBERS"
ENV_MAX_XML_BYTES = "RENDEZVOUS_MAX_XML_BYTES"

#: Characters of a name (from an archive, or a path built from one) that a message quotes at most.
MAX_QUOTED = 200
#: Bytes read and written at a time.
CHUNK = 1 * MiB
_MAX_COMPONENT_BYTES = 255
_SPECIAL = {stat.S_IFLNK: "a symbolic link", stat.S_IFCHR: "a character device", stat.S_IFBLK: "a block device",
            stat.S_IFIFO: "a fifo", stat.S_IFSOCK: "a socket"}
_METHODS = {zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA}
#: What decompressing a corrupt member can raise (``OSError`` from bz2, ``EOFError`` from a truncated one).
_CORRUPT = (zipfile.BadZipFile, zlib.error, lzma.LZMAError, EOFError, NotImplementedError, RuntimeError,
            struct.error, ValueError, OSError)
_SIZE = re.compile(r"^\s*(\d+(?:\.\d*)?|\.\d+)\s*(?:([KMGT])(?:i?B)?|B)?\s*$", re.IGNORECASE)
_UNITS = {None: 1, "K": KiB, "M": MiB, "G": GiB, "T": TiB}


class ArchiveError(InputError, ValueError):
    """An archive refused: corrupt, an unsafe member, or a limit exceeded.

    Attributes
    ----------
    archive : str
        The archive's path.
    member : str or None
        The member's name (as in the archive, not shortened), when one member is at fault.
    limit : str or None
        The environment variable of the limit exceeded, when a limit was.
    value, maximum :
        The value found and the limit, when a limit was exceeded.
    """

    def __init__(self, message, archive=None, member=None, limit=None, value=None, maximum=None):
        super().__init__(str(message), file=archive)
        self.archive, self.member, self.limit, self.value, self.maximum = archive, member, limit, value, maximum

    def __reduce__(self):  # keep the attributes across processes (pickle)
        return type(self), (str(self), self.archive, self.member, self.limit, self.value, self.maximum)


class LimitsError(InputError, ValueError):
    """An environment variable of the limits does not hold a valid value."""


def quoted(text, limit=MAX_QUOTED) -> str:
    """``text`` (a name from an archive) as a message quotes it: its ``repr``, at most ``limit``
    characters of it, cut in the middle so that both ends show (:func:`orchestrator.errors.shorten`)."""
    return repr(shorten(text, limit, both_ends=True))


def format_bytes(n) -> str:
    """``n`` bytes for a message: ``2.0 GiB (2147483648 bytes)``."""
    n = int(n)
    for unit, size in (("TiB", TiB), ("GiB", GiB), ("MiB", MiB), ("KiB", KiB)):
        if n >= size:
            return f"{n / size:.1f} {unit} ({n} bytes)"
    return f"{n} bytes"


def _suggest_size(value) -> str:
    """A setting above ``value`` for a message: whole ``M`` or ``G``, twice the value (rounded up)."""
    v = max(int(value), 1) * 2
    if v >= GiB:
        return f"{math.ceil(v / GiB)}G"
    return f"{math.ceil(v / MiB)}M"


def parse_size(text, name="size") -> int:
    """A number of bytes from ``text``: ``1048576``, ``500M``, ``2G``, ``1.5GiB`` (binary units, 1K = 1024).

    Raises
    ------
    LimitsError
        ``text`` is not such a size, or not above 0; the message names ``name``.
    """
    m = _SIZE.match(str(text))
    if not m:
        raise LimitsError(f"{name}={quoted(text, 40)}: not a size; use a number of bytes with an optional "
                          "K, M, G or T suffix (powers of 1024), e.g. 500M or 2G")
    unit = m.group(2).upper() if m.group(2) else None
    n = int(float(m.group(1)) * _UNITS[unit])
    if n <= 0:
        raise LimitsError(f"{name}={quoted(text, 40)}: must be above 0")
    return n


def _parse_count(text, name) -> int:
    try:
        n = int(str(text).strip())
    except ValueError:
        raise LimitsError(f"{name}={quoted(text, 40)}: not a whole number, e.g. 50000") from None
    if n <= 0:
        raise LimitsError(f"{name}={quoted(text, 40)}: must be above 0")
    return n


def _parse_ratio(text, name) -> float:
    try:
        r = float(str(text).strip())
    except ValueError:
        raise LimitsError(f"{name}={quoted(text, 40)}: not a number, e.g. 500") from None
    if not (r > 0 and math.isfinite(r)):
        raise LimitsError(f"{name}={quoted(text, 40)}: must be a finite number above 0")
    return r


@dataclass(frozen=True)
class Limits:
    """What an archive may hold (see the module's documentation for the defaults' reasons)."""

    #: Total uncompressed size of all members (``RENDEZVOUS_MAX_UNPACKED_BYTES``).
    max_unpacked_bytes: int = 2 * GiB
    #: Uncompressed size of one member (``RENDEZVOUS_MAX_MEMBER_BYTES``).
    max_member_bytes: int = 1 * GiB
    #: Uncompressed over compressed size, of a member and of the archive (``RENDEZVOUS_MAX_RATIO``).
    max_ratio: float = 100.0
    #: Number of members, folders included (``RENDEZVOUS_MAX_MEMBERS``).
    max_members: int = 20_000
    #: Size of an XML document read into memory to be parsed (``RENDEZVOUS_MAX_XML_BYTES``).
    max_xml_bytes: int = 128 * MiB
    #: Members (and archives) up to this uncompressed size are exempt from the ratio limit.
    ratio_min_bytes: int = 1 * MiB

    @classmethod
    def from_env(cls, environ=None) -> "Limits":
        """The defaults, with each limit set in ``environ`` (default ``os.environ``) instead.

        Raises
        ------
        LimitsError
            A variable holds an invalid value (an empty one counts as unset).
        """
        env = os.environ if environ is None else environ
        kw = {}
        for var, field, parse in ((ENV_MAX_UNPACKED_BYTES, "max_unpacked_bytes", parse_size),
                                  (ENV_MAX_MEMBER_BYTES, "max_member_bytes", parse_size),
                                  (ENV_MAX_RATIO, "max_ratio", _parse_ratio),
                                  (ENV_MAX_MEMBERS, "max_members", _parse_count),
                                  (ENV_MAX_XML_BYTES, "max_xml_bytes", parse_size)):
            text = env.get(var)
            if text is not None and text.strip():
                kw[field] = parse(text, var)
        return cls(**kw)


@dataclass(frozen=True)
class Summary:
    """What :func:`check` found in an archive that passed."""

    members: int
    unpacked_bytes: int
    compressed_bytes: int
    largest_member: str
    largest_bytes: int
    #: The largest ratio of one member (all members, whatever their size) and of the whole archive.
    max_member_ratio: float
    ratio: float
    #: The members' ``zipfile.ZipInfo`` s, in the archive's order.
    infos: tuple = field(default=(), repr=False)


# ----------------------------------------------------------------------------
# Checking
# ----------------------------------------------------------------------------
def _fail(what, archive, problem, member=None, limit=None, value=None, maximum=None, hint=None):
    where = f"{what} {quoted(os.fspath(archive))}"
    if member is not None:
        where += f": member {quoted(member)}"
    msg = f"{where}: {problem}"
    if limit:
        msg += (f"; if the archive is trusted, raise the limit with the environment variable {limit}"
                + (f" (e.g. {limit}={hint})" if hint else ""))
    raise ArchiveError(msg, os.fspath(archive), member, limit, value, maximum)


def _name_problem(info) -> str | None:
    """Why the name of ``info`` is unsafe, or None."""
    for name in (info.orig_filename, info.filename):
        if not name:
            return "has an empty name"
        if "\x00" in name:
            return "has a NUL character in its name"
        if any(ord(c) < 32 or ord(c) == 127 for c in name):
            return "has a control character in its name"
        if "\\" in name:
            return "has a backslash in its name (zip names use forward slashes)"
        if name.startswith("/"):
            return "has an absolute name"
        if ":" in name:
            return "has a colon in its name (a drive letter or device, e.g. C:)"
    name = info.filename
    path = name[:-1] if name.endswith("/") else name
    parts = path.split("/")
    if any(p == "" for p in parts):
        return "has an empty path component (//)"
    if any(p in (".", "..") for p in parts):
        return "has a '.' or '..' path component"
    if any(len(p.encode("utf-8", "surrogatepass")) > _MAX_COMPONENT_BYTES for p in parts):
        return f"has a path component longer than {_MAX_COMPONENT_BYTES} bytes"
    return None


def _ratio(size, compressed) -> float:
    if size <= 0:
        return 0.0
    return math.inf if compressed <= 0 else size / compressed


def _check(zf, archive, what, limits, archive_size=None) -> Summary:
    infos = zf.infolist()
    if len(infos) > limits.max_members:
        _fail(what, archive, f"has {len(infos)} members, more than the limit of {limits.max_members}",
              limit=ENV_MAX_MEMBERS, value=len(infos), maximum=limits.max_members, hint=str(2 * len(infos)))
    seen, files, dirs = set(), {}, {}
    total = compressed = 0
    largest, max_member_ratio = None, 0.0
    for info in infos:
        name = info.filename
        problem = _name_problem(info)
        if problem:
            _fail(what, archive, problem, member=info.orig_filename)
        is_dir = name.endswith("/")
        key = (name[:-1] if is_dir else name).casefold()
        if key in seen:
            _fail(what, archive, "is in the archive twice (names that differ only in case count as the same, "
                                 "they collide on Windows and macOS)", member=name)
        seen.add(key)
        parts = key.split("/")
        for i in range(1, len(parts)):
            dirs.setdefault("/".join(parts[:i]), name)
        mode = info.external_attr >> 16
        ftype = stat.S_IFMT(mode)
        if ftype in _SPECIAL:
            _fail(what, archive, f"is {_SPECIAL[ftype]} (unix mode {oct(mode)}); only files and folders "
                                 "are allowed", member=name)
        if ftype == stat.S_IFDIR and not is_dir:
            _fail(what, archive, "is marked a folder but its name does not end with '/'", member=name)
        if is_dir:
            dirs.setdefault(key, name)
        else:
            files[key] = name
        if info.flag_bits & 0x1:
            _fail(what, archive, "is encrypted", member=name)
        if info.compress_type not in _METHODS:
            _fail(what, archive, f"uses an unsupported compression method ({info.compress_type})", member=name)
        size = info.file_size
        if size > limits.max_member_bytes:
            _fail(what, archive, f"declares {format_bytes(size)} unpacked, more than the limit of "
                                 f"{format_bytes(limits.max_member_bytes)} per member", member=name,
                  limit=ENV_MAX_MEMBER_BYTES, value=size, maximum=limits.max_member_bytes,
                  hint=_suggest_size(size))
        r = _ratio(size, info.compress_size)
        if size > limits.ratio_min_bytes and r > limits.max_ratio:
            _fail(what, archive, f"declares {format_bytes(size)} unpacked from {format_bytes(info.compress_size)}"
                                 f", a compression ratio of {r:.0f}, more than the limit of {limits.max_ratio:g}",
                  member=name, limit=ENV_MAX_RATIO, value=r, maximum=limits.max_ratio,
                  hint=str(math.ceil(2 * r)) if math.isfinite(r) else None)
        max_member_ratio = max(max_member_ratio, r)
        total += size
        compressed += info.compress_size
        if largest is None or size > largest.file_size:
            largest = info
    for key, name in files.items():
        if key in dirs:
            _fail(what, archive, f"is a file, but member {quoted(dirs[key])} needs a folder of that name",
                  member=name)
    if total > limits.max_unpacked_bytes:
        _fail(what, archive, f"declares {format_bytes(total)} unpacked in total, more than the limit of "
                             f"{format_bytes(limits.max_unpacked_bytes)}", limit=ENV_MAX_UNPACKED_BYTES,
              value=total, maximum=limits.max_unpacked_bytes, hint=_suggest_size(total))
    packed = compressed if archive_size is None else min(compressed, archive_size)
    ratio = _ratio(total, packed)
    if total > limits.ratio_min_bytes and ratio > limits.max_ratio:
        _fail(what, archive, f"declares {format_bytes(total)} unpacked in total from {format_bytes(packed)} of "
                             f"compressed data, a compression ratio of {ratio:.0f}, more than the limit of "
                             f"{limits.max_ratio:g}", limit=ENV_MAX_RATIO, value=ratio, maximum=limits.max_ratio,
              hint=str(math.ceil(2 * ratio)) if math.isfinite(ratio) else None)
    return Summary(len(infos), total, compressed, largest.filename if largest else "",
                   largest.file_size if largest else 0, max_member_ratio, ratio, tuple(infos))


class _Open:
    """``zipfile.ZipFile(archive)``, with a corrupt or non-zip file as an :class:`ArchiveError`."""

    def __init__(self, archive, what):
        self.archive, self.what = archive, what

    def __enter__(self):
        try:
            self.zf = zipfile.ZipFile(self.archive)
        except OSError:
            raise
        except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, struct.error, EOFError,
                NotImplementedError, OverflowError) as exc:
            _fail(self.what, self.archive, f"is not a valid zip archive (corrupt, or not a zip file): "
                                           f"{quoted(exc)}")
        return self.zf

    def __exit__(self, *exc):
        self.zf.close()


def check(archive, what="FMU", limits=None) -> Summary:
    """Vet every member of the zip ``archive`` without writing or decompressing anything.

    Parameters
    ----------
    what : str
        What the archive is, for messages: ``"FMU"``, ``"SSP archive"``.
    limits : Limits, optional
        Default: :meth:`Limits.from_env`.

    Raises
    ------
    ArchiveError
        Not a zip file, an unsafe member, or a limit exceeded (see the module's documentation).
    OSError
        The file cannot be read.
    """
    limits = Limits.from_env() if limits is None else limits
    with _Open(archive, what) as zf:
        return _check(zf, archive, what, limits, _size_of(zf))


def _size_of(zf):
    """The size of the archive file itself (None if unknown)."""
    try:
        return os.fstat(zf.fp.fileno()).st_size
    except (AttributeError, OSError, ValueError):
        return None


def _stream(zf, info, archive, what, cap, sink):
    """Decompress ``info`` in chunks into ``sink`` (a callable), refusing any byte beyond ``cap`` (before it
    reaches ``sink``) and a member that ends short of its declared size; return the number of bytes.

    Only the archive's errors become :class:`ArchiveError`; ``sink``'s (a full disk) pass through."""
    try:
        src = zf.open(info)
    except _CORRUPT as exc:
        _fail(what, archive, f"is corrupt: {quoted(exc)}", member=info.filename)
    n = 0
    with src:
        while True:
            try:
                chunk = src.read(CHUNK)
            except _CORRUPT as exc:
                _fail(what, archive, f"is corrupt: {quoted(exc)}", member=info.filename)
            if not chunk:
                break
            if n + len(chunk) > cap:
                _fail(what, archive, f"produces more than the {format_bytes(info.file_size)} its header "
                                     "declares (a forged header)", member=info.filename)
            sink(chunk)
            n += len(chunk)
    if n != info.file_size:
        _fail(what, archive, f"produces {format_bytes(n)}, but its header declares "
                             f"{format_bytes(info.file_size)} (a corrupt or forged archive)", member=info.filename)
    return n


# ----------------------------------------------------------------------------
# Extracting
# ----------------------------------------------------------------------------
def _check_dest(dest):
    """``dest`` as an absolute path, after checking that it does not exist or is an empty folder."""
    if dest is None:
        return None
    dest = os.path.abspath(os.fspath(dest))
    if os.path.lexists(dest):
        if not os.path.isdir(dest) or os.path.islink(dest):
            raise FileExistsError(f"{dest}: the destination of an extraction must be a folder")
        if os.listdir(dest):
            raise FileExistsError(f"{dest}: the destination of an extraction must be empty or not exist")
    return dest


def _create_dest(dest):
    """Create ``dest`` (a new temporary folder if None) unless it exists; return ``(dest, created)``, the
    folders created, deepest first."""
    if dest is None:
        d = tempfile.mkdtemp(prefix="rdv_unzip_")
        return d, [d]
    created, d = [], dest
    while not os.path.lexists(d):
        created.append(d)
        parent = os.path.dirname(d)
        if parent == d:
            break
        d = parent
    os.makedirs(dest, exist_ok=True)
    return dest, created


def _cleanup(dest, created):
    from ..interrupts import deferred

    with deferred():  # whole, even if the user interrupts meanwhile
        _remove_written(dest, created)


def _remove_written(dest, created):
    if created:
        shutil.rmtree(created[0], ignore_errors=True)
        for d in created[1:]:
            try:
                os.rmdir(d)
            except OSError:
                break
        return
    for entry in os.listdir(dest):
        p = os.path.join(dest, entry)
        if os.path.isdir(p) and not os.path.islink(p):
            shutil.rmtree(p, ignore_errors=True)
        else:
            try:
                os.unlink(p)
            except OSError:
                pass


def extract(archive, dest=None, what="FMU", limits=None) -> str:
    """Unpack the zip ``archive`` into ``dest`` after :func:`check`; return ``dest``.

    Parameters
    ----------
    archive : str or PathLike
        An ``.fmu``, an ``.ssp`` or any zip file.
    dest : str or PathLike, optional
        A folder that does not exist (it is created) or is empty; default: a new temporary folder.
    what : str
        What the archive is, for messages: ``"FMU"``, ``"SSP archive"``.
    limits : Limits, optional
        Default: :meth:`Limits.from_env`, read now.

    Raises
    ------
    ArchiveError
        Not a zip file, an unsafe or corrupt member, a limit exceeded. Everything is checked before
        ``dest`` is created and the first byte written; what was written before a failure while writing
        (a corrupt member, a header that lies) is removed, ``dest`` too if this function created it.
    FileExistsError
        ``dest`` exists and is not an empty folder (nothing is touched).
    OSError
        The archive cannot be read, or a file cannot be written (everything written is removed).
    """
    limits = Limits.from_env() if limits is None else limits
    dest = _check_dest(dest)
    with _Open(archive, what) as zf:
        summary = _check(zf, archive, what, limits, _size_of(zf))  # before anything is written
        dest, created = _create_dest(dest)
        try:
            root = os.path.realpath(dest)
            for info in summary.infos:
                name = info.filename
                is_dir = name.endswith("/")
                parts = (name[:-1] if is_dir else name).split("/")
                target = os.path.join(root, *parts)
                if os.path.commonpath([root, os.path.realpath(target)]) != root:  # cannot happen after _check
                    _fail(what, archive, "would be written outside the destination", member=name)
                if is_dir:
                    os.makedirs(target, exist_ok=True)
                    continue
                os.makedirs(os.path.dirname(target), exist_ok=True)
                with open(target, "xb") as out:
                    _stream(zf, info, archive, what, info.file_size, out.write)
        except BaseException:
            _cleanup(dest, created)
            raise
    return dest


def read_member(archive, name, max_bytes=None, what="FMU", limits=None, check_all=True, missing_ok=False):
    """The bytes of the member ``name`` of the zip ``archive``, read into memory with a size cap.

    Parameters
    ----------
    name : str
        The member's exact name, e.g. ``"modelDescription.xml"``.
    max_bytes : int, optional
        The cap; default :attr:`Limits.max_xml_bytes` (``RENDEZVOUS_MAX_XML_BYTES``).
    check_all : bool
        Vet the whole archive first (:func:`check`), not only this member's size.
    missing_ok : bool
        Return None, rather than raise, when the archive has no such member.

    Raises
    ------
    ArchiveError
        As :func:`check`; no such member; a folder; the member is larger than the cap.
    """
    limits = Limits.from_env() if limits is None else limits
    with _Open(archive, what) as zf:
        if check_all:
            _check(zf, archive, what, limits, _size_of(zf))
        try:
            info = zf.getinfo(name)
        except KeyError:
            if missing_ok:
                return None
            _fail(what, archive, f"has no member {quoted(name)}")
        if info.is_dir():
            _fail(what, archive, "is a folder, not a file", member=name)
        if not check_all:
            problem = _name_problem(info)
            if problem:
                _fail(what, archive, problem, member=info.orig_filename)
        if max_bytes is None:
            cap, var = limits.max_xml_bytes, ENV_MAX_XML_BYTES
        else:
            cap, var = int(max_bytes), None
        if info.file_size > cap:
            _fail(what, archive, f"declares {format_bytes(info.file_size)}, more than the limit of "
                                 f"{format_bytes(cap)} for a member read into memory", member=name, limit=var,
                  value=info.file_size, maximum=cap, hint=_suggest_size(info.file_size) if var else None)
        chunks = []
        _stream(zf, info, archive, what, info.file_size, chunks.append)
        return b"".join(chunks)
