"""Untrusted XML (issue 16): no DOCTYPE, so no entity expansion and no external entities; no XInclude;
a size cap. For SSD-, SSV- and modelDescription-like documents, as bytes, files and FMU members."""

import os
import stat
import tempfile
import time
import zipfile

import fmpy
import pytest
from lxml import etree

from orchestrator.scenarios import SCENARIOS, ssd_path
from orchestrator.system import xmlsafe
from orchestrator.system.archive import ENV_MAX_XML_BYTES, ArchiveError, Limits
from orchestrator.system.xmlsafe import UnsafeXMLError, check_bytes, parse, read_model_description, safe_parser

SECRET = "TOP-SECRET-4711"
SSP = "http://ssp-standard.org/SSP1/"

# the three kinds of document, with {text} in an attribute and in element content
DOCS = {
    "ssd": f'<ssd:SystemStructureDescription xmlns:ssd="{SSP}SystemStructureDescription" version="1.0" name="s">'
           '<ssd:System name="s" description="{text}"><ssd:Elements/></ssd:System>'
           '<ssd:Annotations>{text}</ssd:Annotations></ssd:SystemStructureDescription>',
    "ssv": f'<ssv:ParameterSet xmlns:ssv="{SSP}SystemStructureParameterValues" version="1.0" name="p">'
           '<ssv:Parameters><ssv:Parameter name="m"><ssv:String value="{text}"/></ssv:Parameter></ssv:Parameters>'
           '<ssv:Annotations>{text}</ssv:Annotations></ssv:ParameterSet>',
    "md": '<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{{x}}" description="{text}">'
          '<ModelVariables/><ModelStructure/><VendorAnnotations>{text}</VendorAnnotations></fmiModelDescription>',
}
ROOTS = {"ssd": "SystemStructureDescription", "ssv": "ParameterSet", "md": "fmiModelDescription"}


def _root(kind):
    return {"ssd": "ssd:SystemStructureDescription", "ssv": "ssv:ParameterSet", "md": "fmiModelDescription"}[kind]


def doc(kind, text="plain", doctype=""):
    return ('<?xml version="1.0" encoding="UTF-8"?>\n' + doctype + DOCS[kind].replace("{text}", text)
            .replace("{{x}}", "{x}")).encode()


def laughs(kind):
    ents = ['<!ENTITY lol "lol">'] + [f'<!ENTITY lol{i} "{("&lol%s;" % (i - 1 if i > 1 else "")) * 10}">'
                                      for i in range(1, 10)]
    return doc(kind, "&lol9;", f"<!DOCTYPE {_root(kind)} [\n" + "\n".join(ents) + "\n]>\n")


@pytest.fixture
def secret(tmp_path):
    p = tmp_path / "secret.txt"
    p.write_text(SECRET)
    return p


def hostile(kind, variant, secret):
    r = _root(kind)
    url = secret.as_uri()
    if variant == "billion laughs":
        return laughs(kind)
    if variant == "external entity":
        return doc(kind, "&x;", f'<!DOCTYPE {r} [<!ENTITY x SYSTEM "{url}">]>\n')
    if variant == "/etc/passwd":
        return doc(kind, "&x;", f'<!DOCTYPE {r} [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n')
    if variant == "external DTD":
        return doc(kind, "plain", f'<!DOCTYPE {r} SYSTEM "{url}">\n')
    if variant == "public DTD over the network":
        return doc(kind, "plain", f'<!DOCTYPE {r} PUBLIC "-//x//y" "http://127.0.0.1:9/x.dtd">\n')
    if variant == "parameter entity":
        return doc(kind, "plain", f'<!DOCTYPE {r} [<!ENTITY % p SYSTEM "{url}"> %p;]>\n')
    if variant == "internal entity":
        return doc(kind, "&x;", f'<!DOCTYPE {r} [<!ENTITY x "expanded">]>\n')
    if variant == "utf-16":
        return laughs(kind).decode().replace('encoding="UTF-8"', 'encoding="UTF-16"').encode("utf-16")
    raise AssertionError(variant)


VARIANTS = ["billion laughs", "external entity", "/etc/passwd", "external DTD", "public DTD over the network",
            "parameter entity", "internal entity", "utf-16"]


@pytest.mark.parametrize("kind", sorted(DOCS))
@pytest.mark.parametrize("variant", VARIANTS)
def test_a_doctype_is_refused(kind, variant, secret, tmp_path):
    data = hostile(kind, variant, secret)
    path = tmp_path / f"doc.{kind}"
    path.write_bytes(data)
    t = time.perf_counter()
    for call in (lambda: parse(data, f"bytes.{kind}"), lambda: check_bytes(data, f"bytes.{kind}"),
                 lambda: parse(path), lambda: parse(str(path), f"shown.{kind}")):
        with pytest.raises(UnsafeXMLError, match="document type declaration") as exc:
            call()
        msg = str(exc.value)
        assert SECRET not in msg and "root:" not in msg and "lol" not in msg
        assert any(n in msg for n in (f"bytes.{kind}", str(path), f"shown.{kind}"))
        assert isinstance(exc.value, ValueError)
    assert time.perf_counter() - t < 1.0


@pytest.mark.parametrize("kind", sorted(DOCS))
def test_xinclude_is_not_processed(kind, secret):
    inc = (f'<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" href="{secret.as_uri()}" parse="text"/>'
           '<xi:include xmlns:xi="http://www.w3.org/2001/XInclude" href="file:///etc/passwd" parse="text"/>')
    tree = parse(doc(kind, "plain").replace(b"plain</", inc.encode() + b"</"), f"x.{kind}")
    out = etree.tostring(tree)
    assert SECRET.encode() not in out and b"root:" not in out
    assert len(tree.getroot().findall(".//{http://www.w3.org/2001/XInclude}include")) == 2  # left as they are


@pytest.mark.parametrize("kind", sorted(DOCS))
def test_plain_documents_parse(kind, tmp_path):
    tree = parse(doc(kind, "a &amp; b &#65;"), "x")
    assert tree.getroot().tag.endswith(ROOTS[kind])
    assert "a & b A" in etree.tostring(tree, encoding="unicode", method="text")
    # a DOCTYPE in a comment or CDATA is text, not a declaration
    p = tmp_path / "c.xml"
    p.write_bytes(doc(kind).replace(b"plain</", b"<!-- <!DOCTYPE x [<!ENTITY y 'z'>]> --><![CDATA[<!DOCTYPE x>]]></"))
    assert parse(p).docinfo.URL == str(p)


def test_the_shipped_scenarios_parse_and_stay_valid():
    schema = etree.XMLSchema(file=os.path.join(os.path.dirname(fmpy.__file__), "ssp", "schema",
                                               "SystemStructureDescription.xsd"))
    for name in SCENARIOS:
        tree = parse(ssd_path(name))
        assert schema.validate(tree), (name, schema.error_log)
        assert tree.getroot().sourceline is not None  # line numbers kept for the schema's messages


def test_the_parser_alone_expands_nothing(secret):
    """Even without the DOCTYPE refusal, the parser's options substitute no entity and read no file."""
    data = f'<!DOCTYPE r [<!ENTITY x SYSTEM "{secret.as_uri()}">]><r>&x;</r>'.encode()
    assert SECRET not in etree.tostring(etree.fromstring(data, safe_parser()), encoding="unicode")
    assert SECRET in etree.tostring(etree.fromstring(data, etree.XMLParser(resolve_entities=True)),
                                    encoding="unicode")  # what the options prevent
    data = hostile("ssv", "internal entity", secret)
    assert "expanded" not in etree.tostring(etree.fromstring(data, safe_parser()), encoding="unicode")
    assert xmlsafe.LXML_VERSION == etree.LXML_VERSION and len(xmlsafe.LIBXML_VERSION) == 3


def test_the_error_survives_pickling():
    import pickle

    with pytest.raises(UnsafeXMLError) as exc:
        parse(laughs("ssv"), "x.ssv")
    e = pickle.loads(pickle.dumps(exc.value))
    assert str(e) == str(exc.value) and e.display == "x.ssv"


def test_malformed_xml_is_a_syntax_error():
    with pytest.raises(etree.XMLSyntaxError):
        parse(b"<a><b></a>", "m")
    with pytest.raises(etree.XMLSyntaxError):
        parse(b"<a>&undeclared;</a>", "m")
    with pytest.raises(etree.XMLSyntaxError):
        check_bytes(b"", "m")


def test_the_size_cap(tmp_path, monkeypatch):
    data = doc("ssd", "x" * 5000)
    with pytest.raises(UnsafeXMLError, match="more than the limit of 1.0 KiB") as exc:
        parse(data, "big.ssd", max_bytes=1024)
    assert ENV_MAX_XML_BYTES not in str(exc.value)
    monkeypatch.setenv(ENV_MAX_XML_BYTES, "2K")
    p = tmp_path / "big.ssd"
    p.write_bytes(data)
    for call in (lambda: parse(p), lambda: parse(data, "big.ssd"), lambda: check_bytes(data, "big.ssd")):
        with pytest.raises(UnsafeXMLError, match=ENV_MAX_XML_BYTES):
            call()
    monkeypatch.setenv(ENV_MAX_XML_BYTES, "1M")
    assert parse(p).getroot() is not None


def test_a_missing_file_is_an_os_error(tmp_path):
    with pytest.raises(OSError):
        parse(tmp_path / "nope.ssd")
    with pytest.raises(TypeError):
        check_bytes("text", "x")


# ----------------------------------------------------------------------------
# modelDescription.xml of an FMU
# ----------------------------------------------------------------------------
@pytest.fixture
def tmp_root(tmp_path, monkeypatch):
    """An empty folder as the process's temporary folder: nothing may be left in it."""
    d = tmp_path / "tmp"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


def _same(a, b):
    return ((a.fmiVersion, a.modelName, a.guid, [v.name for v in a.modelVariables],
             [v.start for v in a.modelVariables], len(a.outputs))
            == (b.fmiVersion, b.modelName, b.guid, [v.name for v in b.modelVariables],
                [v.start for v in b.modelVariables], len(b.outputs)))


def test_our_fmus_read_as_fmpy_reads_them(fmu_dir, tmp_path, tmp_root):
    from orchestrator.system.archive import extract

    fmus = sorted(fmu_dir.glob("*.fmu"))
    assert len(fmus) == 5
    for fmu in fmus:
        ref = fmpy.read_model_description(str(fmu))
        assert _same(read_model_description(fmu), ref)
        assert _same(read_model_description(str(fmu), validate=False), ref)
        d = extract(fmu, tmp_path / fmu.stem)
        assert _same(read_model_description(d), ref)  # an extracted FMU's folder
        assert _same(read_model_description(os.path.join(d, "modelDescription.xml")), ref)  # the XML file
    assert not os.listdir(tmp_root)  # no temporary file


def _fmu(path, md, extra=()):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", md)
        for m in extra:
            info = zipfile.ZipInfo(m[0])
            info.external_attr = m[2] if len(m) > 2 else 0o644 << 16
            z.writestr(info, m[1])
    return path


@pytest.mark.parametrize("variant", ["billion laughs", "external entity", "/etc/passwd", "external DTD",
                                     "utf-16"])
def test_a_hostile_model_description_is_refused(variant, secret, tmp_path, tmp_root):
    fmu = _fmu(tmp_path / "evil.fmu", hostile("md", variant, secret))
    with pytest.raises(UnsafeXMLError, match="document type declaration") as exc:
        read_model_description(fmu)
    assert f"{fmu}!modelDescription.xml" in str(exc.value) and SECRET not in str(exc.value)
    d = tmp_path / "extracted"
    d.mkdir()
    (d / "modelDescription.xml").write_bytes(hostile("md", variant, secret))
    for src in (d, d / "modelDescription.xml"):
        with pytest.raises(UnsafeXMLError, match="document type declaration"):
            read_model_description(src)
    assert not os.listdir(tmp_root)


def test_a_hostile_build_description_is_refused(fmu_dir, tmp_path, secret):
    with zipfile.ZipFile(sorted(fmu_dir.glob("*.fmu"))[0]) as z:
        md = z.read("modelDescription.xml")
    fmu = _fmu(tmp_path / "bd.fmu", md, [("sources/buildDescription.xml", hostile("md", "external entity", secret))])
    with pytest.raises(UnsafeXMLError, match="buildDescription.xml"):
        read_model_description(fmu)


def test_the_fmu_archive_is_vetted_first(fmu_dir, tmp_path):
    with zipfile.ZipFile(sorted(fmu_dir.glob("*.fmu"))[0]) as z:
        md = z.read("modelDescription.xml")
    fmu = _fmu(tmp_path / "link.fmu", md, [("resources/x", b"/etc/passwd", (stat.S_IFLNK | 0o777) << 16)])
    with pytest.raises(ArchiveError, match="symbolic link"):
        read_model_description(fmu)
    fmu = _fmu(tmp_path / "ok.fmu", md)
    with pytest.raises(ArchiveError, match=ENV_MAX_XML_BYTES):
        read_model_description(fmu, limits=Limits(max_xml_bytes=1000))
    with zipfile.ZipFile(tmp_path / "none.fmu", "w") as z:
        z.writestr("other.xml", b"<x/>")
    with pytest.raises(ArchiveError, match="has no member 'modelDescription.xml'"):
        read_model_description(tmp_path / "none.fmu")
    (tmp_path / "text.fmu").write_text("not a zip")
    with pytest.raises(ArchiveError, match="not a valid zip archive"):
        read_model_description(tmp_path / "text.fmu")
