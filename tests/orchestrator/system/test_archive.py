"""Hostile archives (issue 16): one safe extraction for every .ssp and .fmu, with caps that real FMUs pass.

Every refusal is checked to write nothing anywhere (the whole temporary folder is compared before and
after), to leave no destination behind, and, where bytes are written before the failure, never more
than the limit.
"""

import io
import os
import stat
import struct
import tempfile
import warnings
import zipfile
import zlib

import pytest

from orchestrator.system import archive
from orchestrator.system.archive import (ENV_MAX_MEMBER_BYTES, ENV_MAX_MEMBERS, ENV_MAX_RATIO, ENV_MAX_UNPACKED_BYTES,
                                         ENV_MAX_XML_BYTES, GiB, KiB, MiB, ArchiveError, Limits, LimitsError, check,
                                         extract, parse_size, read_member)

ENV_VARS = (ENV_MAX_MEMBER_BYTES, ENV_MAX_MEMBERS, ENV_MAX_RATIO, ENV_MAX_UNPACKED_BYTES, ENV_MAX_XML_BYTES)


@pytest.fixture(autouse=True)
def clean_env(monkeypatch):
    """No limit set in the environment, unless a test sets one."""
    for var in ENV_VARS:
        monkeypatch.delenv(var, raising=False)


# ----------------------------------------------------------------------------
# Helpers: writing and forging archives, watching the disk
# ----------------------------------------------------------------------------
def make_zip(path, members, compression=zipfile.ZIP_DEFLATED):
    """Write ``members``: ``(name, data)`` or ``(name, data, external_attr)``; return ``path``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # duplicate names on purpose
        with zipfile.ZipFile(path, "w", compression) as z:
            for m in members:
                name, data = m[0], m[1]
                info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = compression
                info.external_attr = m[2] if len(m) > 2 else 0o644 << 16
                z.writestr(info, data)
    return path


def forge(path, name, file_size=None, compress_size=None, crc=None, flag_bits=None):
    """Rewrite the sizes (or CRC, flags) that member ``name``'s local and central headers declare."""
    data = bytearray(open(path, "rb").read())
    with zipfile.ZipFile(path) as z:
        offset = z.getinfo(name).header_offset
    # local header: flags at 6, crc at 14, compressed size at 18, uncompressed size at 22
    # central header: flags at 8, crc at 16, compressed size at 20, uncompressed size at 24, name at 46
    fields = [(offset, 6, 14, 18, 22)]
    i = data.find(b"PK\x01\x02")
    while i >= 0:
        n = struct.unpack_from("<H", data, i + 28)[0]
        if bytes(data[i + 46:i + 46 + n]) == name.encode():
            fields.append((i, 8, 16, 20, 24))
        i = data.find(b"PK\x01\x02", i + 4)
    assert len(fields) == 2
    for base, flags_at, crc_at, csize_at, size_at in fields:
        if flag_bits is not None:
            struct.pack_into("<H", data, base + flags_at, flag_bits)
        if crc is not None:
            struct.pack_into("<I", data, base + crc_at, crc)
        if compress_size is not None:
            struct.pack_into("<I", data, base + csize_at, compress_size)
        if file_size is not None:
            struct.pack_into("<I", data, base + size_at, file_size)
    open(path, "wb").write(bytes(data))
    return path


def snapshot(root):
    """``{relative path: size or 'dir'}`` of everything under ``root``."""
    out = {}
    for d, dirs, files in os.walk(root):
        for x in dirs:
            out[os.path.relpath(os.path.join(d, x), root)] = "dir"
        for x in files:
            p = os.path.join(d, x)
            out[os.path.relpath(p, root)] = os.lstat(p).st_size
    return out


@pytest.fixture
def area(tmp_path, monkeypatch):
    """A temporary folder (also the process's temporary folder) with a file that must stay untouched."""
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "keep.txt").write_text("keep")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp_path


@pytest.fixture
def written(monkeypatch):
    """The bytes under the destination when a failed extraction starts cleaning up (a list, one per failure)."""
    seen = []
    real = archive._cleanup

    def spy(dest, created):
        seen.append(sum(s for s in snapshot(dest).values() if s != "dir"))
        real(dest, created)

    monkeypatch.setattr(archive, "_cleanup", spy)
    return seen


def refused(area, path, match=None, limits=None, what="FMU"):
    """Extract ``path`` into ``area/a/b/dest``: expect an ArchiveError, nothing written anywhere; return it."""
    before = snapshot(area)
    dest = area / "a" / "b" / "dest"
    with pytest.raises(ArchiveError, match=match) as exc:
        extract(path, dest, what=what, limits=limits)
    assert snapshot(area) == before  # nothing outside dest, dest (and its parents) removed
    assert not dest.exists()
    return exc.value


# ----------------------------------------------------------------------------
# Our own archives pass
# ----------------------------------------------------------------------------
def test_our_fmus_pass_with_the_default_limits(fmu_dir, tmp_path, monkeypatch):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    fmus = sorted(fmu_dir.glob("*.fmu"))
    assert len(fmus) == 5
    for fmu in fmus:
        s = check(fmu)
        assert s.members > 10 and s.unpacked_bytes < 5 * MiB
        dest = extract(fmu, tmp_path / fmu.stem)
        with zipfile.ZipFile(fmu) as z:
            expected = {i.filename: i.file_size for i in z.infolist()}
            assert snapshot(dest) == {**expected, **{d: "dir" for n in expected
                                                     for d in _parents(n)}}
            assert read_member(fmu, "modelDescription.xml") == z.read("modelDescription.xml")
        d = extract(fmu)  # into a new temporary folder
        assert os.path.dirname(d) == str(tmp) and snapshot(d) == snapshot(dest)


def _parents(name):
    parts = name.split("/")[:-1]
    return ["/".join(parts[:i]) for i in range(1, len(parts) + 1)]


def test_a_packed_ssp_passes(fmu_dir, tmp_path):
    from orchestrator.system import pack

    ssp = pack("paper-position", tmp_path / "system.ssp", fmu_dir=str(fmu_dir), log=lambda m: None)
    s = check(ssp, "SSP archive")
    assert s.members == 4 and s.largest_member.startswith("resources/")
    dest = extract(ssp, tmp_path / "ssp", what="SSP archive")
    assert (tmp_path / "ssp" / "SystemStructure.ssd").is_file() and dest == str(tmp_path / "ssp")
    for fmu in (tmp_path / "ssp" / "resources").glob("*.fmu"):
        extract(fmu, tmp_path / "inner" / fmu.stem)


def test_the_defaults_keep_a_wide_margin_over_the_measured_archives():
    """The figures measured on the standalone FMUs and SSPs (see the module's documentation)."""
    d = Limits()
    assert d.max_members >= 20 * 774
    assert d.max_member_bytes >= 25 * 38_425_776  # an SSP's standalone FMU; its largest library is 25.4 MB
    assert d.max_unpacked_bytes >= 15 * 118_445_774
    assert d.max_ratio >= 10 * 10.6 * 0.9 and d.max_ratio >= 3 * 28
    assert Limits.from_env() == d


# ----------------------------------------------------------------------------
# Bombs: declared sizes, ratio, member count
# ----------------------------------------------------------------------------
def test_a_small_archive_declaring_2_gib_is_refused_before_anything_is_written(area):
    path = make_zip(area / "bomb.fmu", [("modelDescription.xml", b"<x/>"), ("resources/big.bin", bytes(MiB))])
    forge(path, "resources/big.bin", file_size=2 * GiB)
    assert os.path.getsize(path) < 10 * KiB
    e = refused(area, path, "2.0 GiB")
    assert e.limit == ENV_MAX_MEMBER_BYTES and e.member == "resources/big.bin" and e.value == 2 * GiB
    msg = str(e)
    assert "bomb.fmu" in msg and "'resources/big.bin'" in msg and ENV_MAX_MEMBER_BYTES in msg
    assert f"{ENV_MAX_MEMBER_BYTES}=4G" in msg
    with pytest.raises(ArchiveError):
        check(path)


def test_a_real_zeros_bomb_is_refused_by_its_ratio(area):
    path = make_zip(area / "zeros.ssp", [("SystemStructure.ssd", b"<x/>"), ("resources/zeros", bytes(64 * MiB))])
    assert os.path.getsize(path) < 100 * KiB
    e = refused(area, path, "compression ratio", what="SSP archive")
    assert e.limit == ENV_MAX_RATIO and e.value > 500 and str(e).startswith("SSP archive ")
    # with the ratio allowed, the member cap still holds
    e = refused(area, path, "per member", limits=Limits(max_ratio=1e6, max_member_bytes=16 * MiB))
    assert e.limit == ENV_MAX_MEMBER_BYTES


def test_the_total_is_capped(area):
    data = os.urandom(MiB)  # incompressible: no ratio at stake
    path = make_zip(area / "many.fmu", [(f"r/{i}", data) for i in range(6)])
    e = refused(area, path, "in total", limits=Limits(max_unpacked_bytes=5 * MiB))
    assert e.limit == ENV_MAX_UNPACKED_BYTES and e.value == 6 * MiB and e.maximum == 5 * MiB
    assert extract(path, area / "ok", limits=Limits(max_unpacked_bytes=6 * MiB))


def test_small_files_may_compress_well_but_the_archive_as_a_whole_may_not(area, tmp_path):
    # one 900 kB run of zeros: a ratio near 1000, but below the 1 MiB threshold
    path = make_zip(area / "small.fmu", [("modelDescription.xml", b"<x/>" + bytes(900 * KiB))])
    assert check(path).max_member_ratio > 500
    extract(path, tmp_path / "ok")
    # twenty of them: each exempt, together 18 MB from 20 kB
    path = make_zip(area / "small_many.fmu", [(f"r/{i}", bytes(900 * KiB)) for i in range(20)])
    e = refused(area, path, "in total from")
    assert e.limit == ENV_MAX_RATIO and e.member is None


def overlapping(path, copies):
    """A zip whose ``copies`` + 1 central directory entries all point at one member's data (the
    "overlapping files" zip bomb: each entry's compressed size is honest, the archive holds the data once)."""
    make_zip(path, [("a", os.urandom(900 * KiB))], compression=zipfile.ZIP_STORED)
    raw = open(path, "rb").read()
    eocd = raw.rfind(b"PK\x05\x06")
    cd_size, cd_offset = struct.unpack_from("<II", raw, eocd + 12)
    entry = raw[cd_offset:cd_offset + cd_size]
    fixed, name_len = entry[:46], struct.unpack_from("<H", entry, 28)[0]
    assert name_len == 1 and len(entry) == 47
    cd = entry + b"".join(fixed[:28] + struct.pack("<H", 5) + fixed[30:] + f"b{i:04d}".encode()
                          for i in range(copies))
    n = copies + 1
    end = b"PK\x05\x06" + struct.pack("<HHHHIIH", 0, 0, n, n, len(cd), cd_offset, 0)
    path.write_bytes(raw[:cd_offset] + cd + end)
    return path


def test_members_sharing_their_data_count_against_the_archive_size(area):
    path = overlapping(area / "overlap.fmu", 199)  # 200 x 900 kB declared from one 900 kB copy
    s_size = os.path.getsize(path)
    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
        assert len(infos) == 200 and sum(i.compress_size for i in infos) > 150 * s_size  # ratio 1 each
    e = refused(area, path, "in total from")
    assert e.limit == ENV_MAX_RATIO and e.value > 150


def test_a_member_with_no_compressed_bytes_has_an_infinite_ratio(area):
    path = make_zip(area / "zero.fmu", [("r/x", bytes(2 * MiB))])
    forge(path, "r/x", compress_size=0)
    e = refused(area, path, "compression ratio of inf")
    assert e.limit == ENV_MAX_RATIO


def test_too_many_members(area, monkeypatch):
    path = make_zip(area / "count.fmu", [(f"r/{i}.txt", b"x") for i in range(30)])
    e = refused(area, path, "30 members", limits=Limits(max_members=10))
    assert e.limit == ENV_MAX_MEMBERS and f"{ENV_MAX_MEMBERS}=60" in str(e)
    monkeypatch.setenv(ENV_MAX_MEMBERS, "29")
    refused(area, path, "more than the limit of 29")
    monkeypatch.setenv(ENV_MAX_MEMBERS, "30")
    assert len(snapshot(extract(path, area / "ok"))) == 31  # 30 files and r/


def test_the_environment_raises_or_lowers_a_limit(area, monkeypatch):
    path = make_zip(area / "env.fmu", [("r/x", os.urandom(2 * MiB))])
    monkeypatch.setenv(ENV_MAX_MEMBER_BYTES, "1M")
    e = refused(area, path, ENV_MAX_MEMBER_BYTES)
    assert e.maximum == MiB and f"{ENV_MAX_MEMBER_BYTES}=4M" in str(e)
    monkeypatch.setenv(ENV_MAX_MEMBER_BYTES, "2M")
    extract(path, area / "ok")
    monkeypatch.setenv(ENV_MAX_MEMBER_BYTES, "lots")
    with pytest.raises(LimitsError, match=ENV_MAX_MEMBER_BYTES):
        extract(path, area / "never")
    assert not (area / "never").exists()


@pytest.mark.parametrize("text, value", [("2G", 2 * GiB), ("500M", 500 * MiB), ("500m", 500 * MiB),
                                         ("1048576", MiB), ("1.5G", 3 * GiB // 2), ("64KiB", 64 * KiB),
                                         ("10MB", 10 * MiB), (" 3 T ", 3 << 40), ("7B", 7)])
def test_sizes(text, value):
    assert parse_size(text) == value


@pytest.mark.parametrize("var, text", [(ENV_MAX_UNPACKED_BYTES, "abc"), (ENV_MAX_UNPACKED_BYTES, "-1G"),
                                       (ENV_MAX_MEMBER_BYTES, "0"), (ENV_MAX_MEMBER_BYTES, "2X"),
                                       (ENV_MAX_XML_BYTES, "1e9"), (ENV_MAX_RATIO, "many"), (ENV_MAX_RATIO, "0"),
                                       (ENV_MAX_RATIO, "inf"), (ENV_MAX_MEMBERS, "1.5"), (ENV_MAX_MEMBERS, "-3")])
def test_a_bad_environment_value_is_a_clear_error(var, text):
    with pytest.raises(LimitsError, match=var) as exc:
        Limits.from_env({var: text})
    assert repr(text) in str(exc.value)


def test_limits_from_the_environment():
    env = {ENV_MAX_UNPACKED_BYTES: "8G", ENV_MAX_MEMBER_BYTES: "3G", ENV_MAX_RATIO: "250", ENV_MAX_MEMBERS: "50000",
           ENV_MAX_XML_BYTES: "1G", "UNRELATED": "x"}
    assert Limits.from_env(env) == Limits(8 * GiB, 3 * GiB, 250.0, 50000, GiB)
    assert Limits.from_env({ENV_MAX_RATIO: "  "}) == Limits()  # empty: unset


# ----------------------------------------------------------------------------
# Headers that lie
# ----------------------------------------------------------------------------
def test_a_header_declaring_less_than_the_data_never_gets_more_written(area, written):
    data = bytes(3 * MiB)
    path = make_zip(area / "lie.fmu", [("a.txt", b"ok"), ("r/x", data)])
    forge(path, "r/x", file_size=1000)  # the CRC is the full data's: zipfile stops at 1000 bytes, CRC fails
    refused(area, path, "corrupt")
    assert written and written[-1] <= 2 + 1000
    # a CRC forged to match the first 1000 bytes: exactly the declared bytes are written, never the rest
    forge(path, "r/x", crc=zlib.crc32(data[:1000]))
    dest = extract(path, area / "ok")
    assert os.path.getsize(os.path.join(dest, "r", "x")) == 1000


def test_a_header_declaring_more_than_the_data_is_refused(area, written):
    path = make_zip(area / "short.fmu", [("r/x", os.urandom(MiB))])
    with zipfile.ZipFile(path) as z:
        csize = z.getinfo("r/x").compress_size
    forge(path, "r/x", file_size=MiB + 5000, compress_size=csize)
    refused(area, path, "produces 1.0 MiB")
    assert written == [MiB]


def test_a_member_producing_more_than_declared_is_stopped_before_the_extra_bytes_are_written(area, written,
                                                                                           monkeypatch):
    """zipfile itself stops at the declared size; the count while writing does not rely on it."""
    path = make_zip(area / "more.fmu", [("r/x", os.urandom(3 * MiB))])
    real_open = zipfile.ZipFile.open
    monkeypatch.setattr(zipfile.ZipFile, "open", lambda self, info, *a, **k: io.BytesIO(bytes(10 * MiB))
                        if getattr(info, "filename", info) == "r/x" else real_open(self, info, *a, **k))
    refused(area, path, r"more than the 3.0 MiB \(3145728 bytes\) its header declares")
    assert written == [3 * MiB]
    with pytest.raises(ArchiveError, match="forged header"):
        read_member(path, "r/x", max_bytes=4 * MiB)


def test_corrupt_data_is_refused_and_cleaned_up(area, written):
    data = os.urandom(2 * MiB)
    path = make_zip(area / "corrupt.fmu", [("a.txt", b"first"), ("r/x", data)])
    raw = bytearray(open(path, "rb").read())
    i = raw.find(b"r/x") + 3 + MiB  # inside r/x's compressed data
    raw[i:i + 64] = bytes(64)
    open(path, "wb").write(bytes(raw))
    refused(area, path, "corrupt")
    assert written and written[-1] <= 5 + 2 * MiB


@pytest.mark.parametrize("content, match", [(b"not a zip at all", "not a valid zip archive"),
                                            (b"", "not a valid zip archive")])
def test_not_a_zip(area, content, match):
    p = area / "x.fmu"
    p.write_bytes(content)
    e = refused(area, p, match)
    assert "x.fmu" in str(e)
    with pytest.raises(ArchiveError, match=match):
        read_member(p, "modelDescription.xml")


def test_a_truncated_zip(area):
    path = make_zip(area / "t.fmu", [("r/x", os.urandom(100 * KiB))])
    raw = open(path, "rb").read()
    path.write_bytes(raw[: len(raw) // 2])
    refused(area, path, "not a valid zip archive")


# ----------------------------------------------------------------------------
# Names and member types
# ----------------------------------------------------------------------------
@pytest.mark.parametrize("name, match", [
    ("../evil.txt", r"'\.' or '\.\.'"),
    ("a/../../evil.txt", r"'\.' or '\.\.'"),
    ("a/./b.txt", r"'\.' or '\.\.'"),
    ("a//b.txt", "empty path component"),
    ("ABSOLUTE", "absolute"),
    ("..\\evil.txt", "backslash"),
    ("a\\b.txt", "backslash"),
    ("C:/evil.txt", "drive letter"),
    ("C:evil.txt", "drive letter"),
    ("a/b:stream", "colon"),
    ("a\nb.txt", "control character"),
    ("x" * 300, "longer than 255 bytes"),
])
def test_unsafe_names(area, name, match):
    if name == "ABSOLUTE":
        name = str(area / "outside" / "evil.txt")
    path = make_zip(area / "names.fmu", [("modelDescription.xml", b"<x/>"), (name, b"evil")])
    e = refused(area, path, match)
    assert e.member == name
    assert not (area / "evil.txt").exists() and not (area / "a" / "evil.txt").exists()
    with pytest.raises(ArchiveError, match=match):
        read_member(path, "modelDescription.xml")


def test_nul_and_empty_names(area):
    path = make_zip(area / "nul.fmu", [("aXb.txt", b"x")])
    raw = open(path, "rb").read().replace(b"aXb.txt", b"a\x00b.txt")
    path.write_bytes(raw)
    refused(area, path, "NUL")
    path = make_zip(area / "empty.fmu", [("", b"x")])
    refused(area, path, "empty name")


@pytest.mark.parametrize("names, match", [
    (["r/x.txt", "r/x.txt"], "twice"),
    (["r/X.txt", "r/x.txt"], "twice"),
    (["r/", "r/"], "twice"),
    (["r", "r/x.txt"], "needs a folder"),
    (["r/x.txt", "R"], "needs a folder"),
])
def test_duplicates_and_clashes(area, names, match):
    path = make_zip(area / "dup.fmu", [(n, b"" if n.endswith("/") else n.encode()) for n in names])
    refused(area, path, match)


@pytest.mark.parametrize("kind, what", [(stat.S_IFLNK, "symbolic link"), (stat.S_IFCHR, "character device"),
                                        (stat.S_IFBLK, "block device"), (stat.S_IFIFO, "fifo"),
                                        (stat.S_IFSOCK, "socket")])
def test_special_members_are_refused(area, kind, what):
    path = make_zip(area / "special.fmu", [("modelDescription.xml", b"<x/>"),
                                           ("resources/link", b"/etc/passwd", (kind | 0o777) << 16)])
    e = refused(area, path, what)
    assert e.member == "resources/link"


def test_folders_and_modes_are_fine(tmp_path):
    path = make_zip(tmp_path / "ok.fmu", [("resources/", b"", (stat.S_IFDIR | 0o755) << 16),
                                          ("resources/a.txt", b"a", (stat.S_IFREG | 0o644) << 16),
                                          ("binaries/x.so", b"b", 0o755 << 16), ("plain.txt", b"c", 0)])
    dest = extract(path, tmp_path / "d")
    assert snapshot(dest) == {"resources": "dir", "resources/a.txt": 1, "binaries": "dir", "binaries/x.so": 1,
                              "plain.txt": 1}
    assert not any(os.path.islink(os.path.join(d, f)) for d, _, fs in os.walk(dest) for f in fs)


def test_a_folder_mode_on_a_file_name_is_refused(area):
    path = make_zip(area / "dirmode.fmu", [("resources", b"x", (stat.S_IFDIR | 0o755) << 16)])
    refused(area, path, "marked a folder")


def test_encrypted_members_are_refused(area):
    path = make_zip(area / "enc.fmu", [("r/x", b"secret")], compression=zipfile.ZIP_STORED)
    forge(path, "r/x", flag_bits=1)
    refused(area, path, "encrypted")


def test_messages_quote_at_most_200_characters_of_a_name(area):
    long = "/".join(["d" * 200] * 30) + "/link"
    path = make_zip(area / ("p" * 150 + ".fmu"), [(long, b"x", (stat.S_IFLNK | 0o777) << 16)])
    e = refused(area, path, "symbolic link")
    msg = str(e)
    assert "…" in msg and len(msg) < 700 and e.member == long
    assert "link'" in msg  # both ends of the name show


# ----------------------------------------------------------------------------
# Destination
# ----------------------------------------------------------------------------
def test_a_non_empty_destination_is_refused_and_untouched(tmp_path):
    path = make_zip(tmp_path / "ok.fmu", [("a.txt", b"a")])
    (tmp_path / "dest").mkdir()
    (tmp_path / "dest" / "mine.txt").write_text("mine")
    with pytest.raises(FileExistsError):
        extract(path, tmp_path / "dest")
    assert snapshot(tmp_path / "dest") == {"mine.txt": 4}
    (tmp_path / "file").write_text("x")
    with pytest.raises(FileExistsError):
        extract(path, tmp_path / "file")


def test_an_existing_empty_destination_is_kept_and_emptied_on_failure(area, written):
    path = make_zip(area / "corrupt.fmu", [("a/b.txt", b"first"), ("r/x", os.urandom(MiB))])
    forge(path, "r/x", crc=1)
    dest = area / "dest"
    dest.mkdir()
    with pytest.raises(ArchiveError, match="corrupt"):
        extract(path, dest)
    assert dest.is_dir() and not os.listdir(dest) and written


def test_a_temporary_destination_is_removed_on_failure(area):
    path = make_zip(area / "corrupt.fmu", [("r/x", os.urandom(MiB))])
    forge(path, "r/x", crc=1)
    with pytest.raises(ArchiveError):
        extract(path)
    assert not os.listdir(area / "tmp")
    ok = make_zip(area / "ok.fmu", [("r/x", b"x")])
    d = extract(ok)
    assert os.path.dirname(d) == str(area / "tmp") and os.path.isfile(os.path.join(d, "r", "x"))


# ----------------------------------------------------------------------------
# Reading one member
# ----------------------------------------------------------------------------
def test_errors_survive_pickling(tmp_path):
    import pickle

    path = make_zip(tmp_path / "count.fmu", [(f"r/{i}", b"x") for i in range(3)])
    with pytest.raises(ArchiveError) as exc:
        check(path, limits=Limits(max_members=2))
    e = pickle.loads(pickle.dumps(exc.value))
    assert str(e) == str(exc.value) and (e.archive, e.limit, e.value, e.maximum) == (str(path), ENV_MAX_MEMBERS, 3, 2)


def test_read_member(tmp_path, monkeypatch):
    path = make_zip(tmp_path / "m.fmu", [("modelDescription.xml", b"<fmiModelDescription/>"),
                                         ("big.xml", os.urandom(2 * MiB))])
    assert read_member(path, "modelDescription.xml") == b"<fmiModelDescription/>"
    with pytest.raises(ArchiveError, match="for a member read into memory") as exc:
        read_member(path, "big.xml", max_bytes=MiB)
    assert exc.value.limit is None
    monkeypatch.setenv(ENV_MAX_XML_BYTES, "1M")
    with pytest.raises(ArchiveError, match=ENV_MAX_XML_BYTES):
        read_member(path, "big.xml")
    with pytest.raises(ArchiveError, match="has no member 'nope.xml'"):
        read_member(path, "nope.xml")
    assert read_member(path, "nope.xml", missing_ok=True) is None


def test_read_member_vets_the_whole_archive(tmp_path):
    path = make_zip(tmp_path / "m.fmu", [("modelDescription.xml", b"<x/>"),
                                         ("resources/link", b"/etc", (stat.S_IFLNK | 0o777) << 16)])
    with pytest.raises(ArchiveError, match="symbolic link"):
        read_member(path, "modelDescription.xml")
    assert read_member(path, "modelDescription.xml", check_all=False) == b"<x/>"
