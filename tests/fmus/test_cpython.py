"""The portable CPython's sources (fmus/cpython.py): what a user sees when they cannot be had.

The build itself, its glibc baseline and its results are tested through the standalone runtime
(tests/fmus/test_standalone_runtime.py) and the standalone FMUs (tests/fmus/test_no_python.py).
"""

import os
import shutil
import subprocess
import sys

import pytest

from fmus import cpython

FIRST = next(iter(next(iter(cpython.SOURCES.values()))))  # python3.11_3.11.2.orig.tar.gz


def test_unreachable_archive_names_the_file_the_address_and_the_fixes(tmp_path, monkeypatch):
    monkeypatch.setattr(cpython, "MIRRORS", ())
    monkeypatch.setenv("RENDEZVOUS_DEBIAN_MIRROR", "http://127.0.0.1:9")  # nothing listens on the discard port
    monkeypatch.delenv("RENDEZVOUS_CPYTHON_SOURCES", raising=False)
    with pytest.raises(cpython.CPythonBuildError) as e:
        cpython.fetch_sources(tmp_path / "src")
    msg = str(e.value)
    for text in (FIRST, "http://127.0.0.1:9/pool/main/p/python3.11/", "RENDEZVOUS_DEBIAN_MIRROR",
                 "RENDEZVOUS_CPYTHON_SOURCES", "RENDEZVOUS_STANDALONE_PYTHON=build-env"):
        assert text in msg, (text, msg)
    assert list((tmp_path / "src").iterdir()) == []  # nothing half-downloaded is left


def test_a_given_source_file_with_another_sha256_is_refused_by_name(tmp_path, monkeypatch):
    given = tmp_path / "given"
    given.mkdir()
    (given / FIRST).write_bytes(b"not the CPython tarball")
    monkeypatch.setenv("RENDEZVOUS_CPYTHON_SOURCES", str(given))
    with pytest.raises(cpython.CPythonBuildError) as e:
        cpython.fetch_sources(tmp_path / "src")
    assert str(given / FIRST) in str(e.value) and "sha256" in str(e.value)
    assert cpython.SOURCES["main/p/python3.11"][FIRST] in str(e.value)  # the expected digest, for the user


def test_given_source_files_are_used_without_the_network(tmp_path, monkeypatch):
    have = cpython.cache_root() / "cpython" / "src"
    names = [n for files in cpython.SOURCES.values() for n in files]
    if not all((have / n).is_file() for n in names):
        pytest.skip(f"the sources are not in {have} (the portable CPython was not built on this machine)")
    monkeypatch.setattr(cpython, "MIRRORS", ())
    monkeypatch.setenv("RENDEZVOUS_DEBIAN_MIRROR", "http://127.0.0.1:9")
    monkeypatch.setenv("RENDEZVOUS_CPYTHON_SOURCES", str(have))
    got = cpython.fetch_sources(tmp_path / "src")
    assert got == {n: w for files in cpython.SOURCES.values() for n, w in files.items()}
    assert sorted(p.name for p in (tmp_path / "src").iterdir()) == sorted(names)


def test_rendezvous_build_standalone_says_what_is_wrong_with_the_interpreter_choice(tmp_path):
    exe = shutil.which("rendezvous", path=os.path.dirname(sys.executable))
    cmd = [exe] if exe else [sys.executable, "-c", "from orchestrator.cli import main; main()"]
    r = subprocess.run(cmd + ["build", "--standalone", "--out", str(tmp_path), "RelativeMotionPlant"],
                       capture_output=True, text=True, timeout=300,
                       env={**os.environ, "RENDEZVOUS_STANDALONE_PYTHON": "pyenv"})
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "RENDEZVOUS_STANDALONE_PYTHON='pyenv': must be one of portable, build-env" in r.stderr
    assert not list(tmp_path.iterdir())


def test_the_cache_key_follows_the_recipes_code_not_its_documentation():
    source = open(cpython.__file__).read()
    assert cpython._recipe_digest() == cpython._recipe_digest(source)
    doc = source.replace('"""A portable CPython 3.11 for the standalone runtime', '"""Another first line', 1)
    comment = source.replace("# the three libraries at once", "# the three libraries together", 1)
    assert doc != source and comment != source
    assert cpython._recipe_digest(doc) == cpython._recipe_digest(source) == cpython._recipe_digest(comment)
    code = source.replace('OPT = "-O3"', 'OPT = "-O2"', 1)
    assert code != source and cpython._recipe_digest(code) != cpython._recipe_digest(source)
