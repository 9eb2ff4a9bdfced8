"""Parsing untrusted XML (``.ssd``, ``.ssv``, ``modelDescription.xml``) safely.

Every XML document this project reads comes from a file or an archive someone else may have written.
:func:`parse` and :func:`check_bytes` use lxml with explicit options (:func:`safe_parser`: no entity
substitution, no network, no DTD loading or validation, no default attributes from a DTD, libxml2's
limits for depth and text size kept, no recovery from errors) and refuse any document with a document
type declaration (``<!DOCTYPE ...>``), with an :class:`UnsafeXMLError` naming the file: FMI and SSP
documents never need one, and it is where entity expansion ("billion laughs") and external entities
(``SYSTEM "file:///etc/passwd"``) are declared. The declaration is detected by a first, tree-less pass
that stops at the declaration, before its internal subset is read, and checked again on the parsed tree.
XInclude elements are left as they are (nothing here calls ``xinclude()``).

A document larger than :attr:`~.archive.Limits.max_xml_bytes` (``RENDEZVOUS_MAX_XML_BYTES``, default
128 MiB) is refused before it is read.

:func:`read_model_description` reads an FMU's ``modelDescription.xml`` (an ``.fmu``, an extracted FMU's
folder or the XML file) this way, with the archive vetted by :func:`.archive.check`, and then has fmpy
build its model description from the checked bytes, handed over in memory: no temporary file, and fmpy
reads exactly the bytes that were checked.

Malformed XML raises lxml's :class:`~lxml.etree.XMLSyntaxError`, as ``etree.parse`` does; a file that
cannot be read raises :class:`OSError`.

lxml 5.0 changed ``resolve_entities``'s default to ``"internal"`` (expand internal entities only); the
options here are explicit, so they do not depend on the lxml version (:data:`LXML_VERSION`).
"""

from __future__ import annotations

import io
import os
import zipfile

from lxml import etree

from .archive import ENV_MAX_XML_BYTES, Limits, format_bytes, quoted, read_member
from ..errors import InputError

#: The installed lxml version and the libxml2 it is compiled against.
LXML_VERSION = etree.LXML_VERSION
LIBXML_VERSION = etree.LIBXML_VERSION

MODEL_DESCRIPTION = "modelDescription.xml"
BUILD_DESCRIPTION = "sources/buildDescription.xml"


class UnsafeXMLError(InputError, ValueError):
    """An XML document refused: it has a DOCTYPE, or it is too large.

    Attributes
    ----------
    display : str
        The document's name as given (a path, ``archive!member``).
    reason : str
        What is wrong with it.
    """

    def __init__(self, display, reason):
        super().__init__(f"{quoted(display)}: {reason}", file=str(display))
        self.display, self.reason = display, reason

    def __reduce__(self):  # picklable (across processes) although __init__ takes two arguments
        return type(self), (self.display, self.reason)


def safe_parser() -> etree.XMLParser:
    """A new lxml parser for untrusted XML (a parser is not shared: lxml parsers are not thread-safe)."""
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, dtd_validation=False,
                           attribute_defaults=False, huge_tree=False, recover=False)


class _Doctype(Exception):
    pass


class _DoctypeTarget:
    """A parser target that only stops at a DOCTYPE (lxml calls a target's methods only if it has them,
    so the elements cost nothing)."""

    def doctype(self, name, pubid, system):
        raise _Doctype(name, pubid, system)

    def close(self):
        return None


def _doctype_error(display, name=None, pubid=None, system=None):
    what = f"<!DOCTYPE {quoted(name, 40)} ...>" if name else "<!DOCTYPE ...>"
    ext = " with an external DTD" if (pubid or system) else ""
    return UnsafeXMLError(display, f"has a document type declaration ({what}{ext}); FMI and SSP documents "
                                   "never need one, and it can declare entities (entity expansion, external "
                                   "files), so it is refused")


def _cap(max_bytes):
    """``(cap, variable)``: ``max_bytes``, or the environment's limit and its variable's name."""
    if max_bytes is None:
        return Limits.from_env().max_xml_bytes, ENV_MAX_XML_BYTES
    return int(max_bytes), None


def _too_large(display, size, cap, var):
    hint = f"; if the document is trusted, raise the limit with the environment variable {var}" if var else ""
    return UnsafeXMLError(display, f"is {format_bytes(size)}, more than the limit of {format_bytes(cap)} for an "
                                   f"XML document{hint}")


def check_bytes(data, display, max_bytes=None) -> None:
    """Check the XML document ``data`` (bytes): not larger than the cap, no DOCTYPE, well-formed up to
    where a DOCTYPE would be.

    Parameters
    ----------
    display : str
        The document's name for messages.
    max_bytes : int, optional
        Default :attr:`~.archive.Limits.max_xml_bytes` (``RENDEZVOUS_MAX_XML_BYTES``).

    Raises
    ------
    UnsafeXMLError
        A DOCTYPE, or too large.
    lxml.etree.XMLSyntaxError
        Malformed XML.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"check_bytes: expected bytes, got {type(data).__name__}")
    data = bytes(data)
    _check_bytes(data, display, *_cap(max_bytes))


def _check_bytes(data, display, cap, var):
    if len(data) > cap:
        raise _too_large(display, len(data), cap, var)
    parser = etree.XMLParser(target=_DoctypeTarget(), resolve_entities=False, no_network=True, load_dtd=False,
                             dtd_validation=False, attribute_defaults=False, huge_tree=False, recover=False)
    try:
        etree.fromstring(data, parser)
    except _Doctype as exc:
        raise _doctype_error(display, *exc.args) from None


def _read(path, display, cap, var):
    """The bytes of the file ``path``, refused before reading if larger than ``cap`` (or if it grows)."""
    with open(path, "rb") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size > cap:
            raise _too_large(display, size, cap, var)
        data = fh.read(min(cap, size) + 1)  # not cap + 1: read(n) allocates n bytes first
    if len(data) > cap:
        raise _too_large(display, len(data), cap, var)
    return data


def parse(source, display=None, max_bytes=None) -> etree._ElementTree:
    """Parse the untrusted XML document ``source`` (a path, or the document as bytes); return its tree.

    Parameters
    ----------
    display : str, optional
        The document's name for messages (default: the path, or ``"<bytes>"``).
    max_bytes : int, optional
        Default :attr:`~.archive.Limits.max_xml_bytes` (``RENDEZVOUS_MAX_XML_BYTES``).

    Raises
    ------
    UnsafeXMLError
        A DOCTYPE, or too large.
    lxml.etree.XMLSyntaxError
        Malformed XML.
    OSError
        The file cannot be read.
    """
    cap, var = _cap(max_bytes)
    if isinstance(source, (bytes, bytearray, memoryview)):
        data, base_url = bytes(source), None
        display = "<bytes>" if display is None else display
    else:
        path = os.fspath(source)
        display = path if display is None else display
        data, base_url = _read(path, display, cap, var), path
    _check_bytes(data, display, cap, var)
    tree = etree.parse(io.BytesIO(data), safe_parser(), base_url=base_url)
    info = tree.docinfo
    if info.doctype or info.internalDTD is not None or info.externalDTD is not None:  # the first pass saw none
        raise _doctype_error(display)
    return tree


def read_model_description(fmu, limits=None, **options):
    """fmpy's model description of ``fmu``, with its XML read and checked as untrusted input first.

    Parameters
    ----------
    fmu : str or PathLike
        An ``.fmu`` archive, an extracted FMU's folder, or a ``modelDescription.xml`` file (as fmpy).
    limits : Limits, optional
        For the archive and the XML size; default :meth:`~.archive.Limits.from_env`.
    **options
        Passed to :func:`fmpy.read_model_description` (``validate``, ``validate_variable_names``, ...).

    The archive is vetted as a whole (:func:`.archive.check`), ``modelDescription.xml`` (and an FMI 3.0
    FMU's ``sources/buildDescription.xml``, which fmpy reads too) is read with the size cap and checked
    (:func:`check_bytes`), and fmpy is given these bytes, in a zip built in memory.

    Raises
    ------
    ArchiveError
        The archive is refused (see :mod:`.archive`), or has no ``modelDescription.xml``.
    UnsafeXMLError
        A DOCTYPE, or a document too large.
    lxml.etree.XMLSyntaxError
        Malformed XML.
    OSError
        No such file (or ``modelDescription.xml`` missing from a folder), or it cannot be read.
    Exception
        Whatever fmpy raises for a model description it does not accept.
    """
    from fmpy import read_model_description as fmpy_read_model_description

    limits = Limits.from_env() if limits is None else limits
    cap, var = limits.max_xml_bytes, ENV_MAX_XML_BYTES
    path = os.fspath(fmu)
    files = {}  # name in the FMU: (bytes, display)
    if os.path.isdir(path):
        for name in (MODEL_DESCRIPTION, BUILD_DESCRIPTION):
            f = os.path.join(path, *name.split("/"))
            if name == MODEL_DESCRIPTION or os.path.isfile(f):
                files[name] = (_read(f, f, cap, var), f)
    elif path.lower().endswith(".xml") and os.path.isfile(path):
        files[MODEL_DESCRIPTION] = (_read(path, path, cap, var), path)
    else:
        md = read_member(path, MODEL_DESCRIPTION, None, "FMU", limits)  # vets the whole archive first
        files[MODEL_DESCRIPTION] = (md, f"{path}!{MODEL_DESCRIPTION}")
        bd = read_member(path, BUILD_DESCRIPTION, None, "FMU", limits, check_all=False, missing_ok=True)
        if bd is not None:
            files[BUILD_DESCRIPTION] = (bd, f"{path}!{BUILD_DESCRIPTION}")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, (data, display) in files.items():
            _check_bytes(data, display, cap, var)
            z.writestr(name, data)
    buf.seek(0)
    md = fmpy_read_model_description(buf, **options)
    for v in md.modelVariables:  # a variable without a unit has its declared type's (FMI 2.0 and 3.0)
        if not v.unit and v.declaredType is not None and getattr(v.declaredType, "unit", None):
            v.unit = v.declaredType.unit
    return md
