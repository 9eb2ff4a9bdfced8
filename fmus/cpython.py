"""A portable CPython 3.11 for the standalone runtime: built from source with zig for glibc 2.28.

The standalone runtime (:mod:`fmus.standalone`) carries a libpython, the
standard library's extension modules and numpy and scipy. numpy's and
scipy's wheels are manylinux2014 (glibc 2.17); a libpython taken from the
build machine needs that machine's glibc (2.35 on Debian 12's pyenv build),
which excludes RHEL 8 and 9, Ubuntu 20.04 and Debian 11. This module builds
the interpreter the runtime carries instead: every ELF file it installs needs
at most ``GLIBC_2.28`` symbol versions and x86-64-v2 instructions.

Sources (fetched once over HTTP from Debian's archive, each pinned by sha256;
:data:`SOURCES`):

* ``python3.11`` 3.11.2-6+deb12u8: the upstream 3.11.2 tarball plus Debian's
  backported upstream bug and security fixes (the series from
  :data:`FIRST_UPSTREAM_PATCH` on; Debian's own layout patches are not applied);
* ``libffi`` 3.4.4 (static, PIC, linked into ``_ctypes``; scipy imports ctypes),
* ``zlib`` 1.2.13 (static, PIC, linked into ``zlib`` and ``binascii``),
* ``util-linux`` 2.38.1 for ``libuuid`` (static, PIC, linked into ``_uuid``;
  pythonfmu's slave calls ``uuid1()``).

So the built extension modules need no library outside glibc.

Compiler: ``zig cc -target x86_64-linux-gnu.2.28 -mcpu=x86_64_v2`` (the
``ziglang`` wheel the FMU binaries are compiled with). zig links against its
own glibc 2.28 stubs, so configure's link checks only find functions glibc
2.28 has, and every versioned symbol reference is at most 2.28; the result
runs on any newer glibc.

Cache: the result is installed into ``<cache>/cpython/<key>/prefix``, where
``<cache>`` is ``$RENDEZVOUS_FMU_CACHE`` or ``$XDG_CACHE_HOME/rendezvous-fmu``
(default ``~/.cache/rendezvous-fmu``) and the key is a digest of the source
files' sha256, the zig version, the flags and this file's code (any change to
the recipe's code rebuilds; its documentation does not). Building takes 2 to 3
minutes on two cores (measured: 146 s on a fresh machine, zig's cache empty),
once per machine; a cache hit takes a fraction of a second. The build runs in a
folder ``<cache>/cpython/build-*`` of its own (under a file lock, removed
afterwards) with its paths mapped by ``-ffile-prefix-map`` and replaced in the
installed text files, and a fixed ``SOURCE_DATE_EPOCH``: two builds give
byte-identical trees, wherever they ran.

Environment:

``RENDEZVOUS_CPYTHON_SOURCES``
    A folder that already holds the source files of :data:`SOURCES` (for a
    machine that cannot reach Debian's archive); they are checked by sha256.
``RENDEZVOUS_DEBIAN_MIRROR``
    The Debian archive to fetch from (default ``http://deb.debian.org/debian``;
    ``http://snapshot.debian.org/archive/debian/20250520T000000Z`` is tried next).

Command line: ``python -m fmus.cpython [--force] [--jobs N] [--check]`` builds
(or finds) the prefix and prints it on its last line. Needs ``make``,
``patch`` and a POSIX shell on ``PATH``.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import fcntl
import hashlib
import json
import os
import pprint
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
import urllib.request
from pathlib import Path

GLIBC = "2.28"
CPU = "x86_64_v2"
TARGET = f"x86_64-linux-gnu.{GLIBC}"
PYTHON_VERSION = "3.11.2"
#: The configured prefix: a neutral path, never used at run time (Python finds
#: its home from the executable or PYTHONHOME); the files are installed under
#: DESTDIR.
PREFIX = "/opt/rendezvous-python3.11"
#: All compile commands see the build folder as this path (-ffile-prefix-map).
MAPPED_BUILD = "/usr/src/rendezvous-python"
#: 2023-02-08 (CPython 3.11.2's release): the date every generated file gets.
SOURCE_DATE_EPOCH = "1675814400"
OPT = "-O3"  # optimisation of every C file (CPython's default OPT, without -g)

#: The source files, by Debian pool folder: {file: sha256}. Only the files the
#: build reads (the upstream tarballs, and Debian's python3.11 patches).
SOURCES = {
    "main/p/python3.11": {
        "python3.11_3.11.2.orig.tar.gz": "2411c74bda5bbcfcddaf4531f66d1adc73f247f529aee981b029513aefdbf849",
        "python3.11_3.11.2-6+deb12u8.debian.tar.xz": "ece2d63c70ac0b7a401fbe6b51b0103be997c294a01a3865549be1862794ba97",
    },
    "main/libf/libffi": {
        "libffi_3.4.4.orig.tar.gz": "d66c56ad259a82cf2a9dfc408b32bf5da52371500b84745f7fb8b645712df676",
    },
    "main/z/zlib": {
        "zlib_1.2.13.dfsg.orig.tar.bz2": "71feb7947e3c00ef125f83b79a4e529bde31171e5babe48b391f06758d1ab0a1",
    },
    "main/u/util-linux": {
        "util-linux_2.38.1.orig.tar.xz": "60492a19b44e6cf9a3ddff68325b333b8b52b6c59ce3ebd6a0ecaa4c5117e84f",
    },
}
MIRRORS = ("http://deb.debian.org/debian", "http://snapshot.debian.org/archive/debian/20250520T000000Z")

#: Debian's python3.11 patches applied: the upstream fixes, from this one to
#: the end of debian/patches/series (the earlier ones are Debian's layout:
#: multiarch names, dist-packages, install schemes...), without the ones below.
FIRST_UPSTREAM_PATCH = "shutdown-deadlock.diff"
SKIPPED_PATCHES = {
    # Debian builds against its patched system expat; we use CPython's bundled one.
    "skip-xml-tests-expat-CVE-2023-52425.patch",
}

#: Extension modules not built (configure's py_cv_module_<name>=n/a). Either
#: they need libraries outside glibc that we do not build (OpenSSL, libbz2,
#: liblzma, sqlite, ncurses, readline, Tk, gdbm, libnsl, libcrypt), or neither
#: the models nor the standard library modules they use import them (the
#: runtime carries only what its trace loads; building these would only cost
#: time). ``decimal``, ``statistics``, ``zoneinfo`` and ``asyncio`` have
#: pure-Python fallbacks or are unused.
NOT_BUILT = ("_ssl", "_hashlib", "_bz2", "_lzma", "_sqlite3", "_curses", "_curses_panel", "readline",
             "_tkinter", "_dbm", "_gdbm", "nis", "_crypt",
             "_asyncio", "_codecs_cn", "_codecs_hk", "_codecs_iso2022", "_codecs_jp", "_codecs_kr", "_codecs_tw",
             "_multibytecodec", "_decimal", "_lsprof", "_multiprocessing", "_posixshmem", "_queue", "_statistics",
             "_xxsubinterpreters", "_zoneinfo", "audioop", "cmath", "grp", "mmap", "ossaudiodev", "resource",
             "spwd", "syslog", "termios", "unicodedata", "xxlimited", "xxlimited_35", "_ctypes_test",
             "_testbuffer", "_testcapi", "_testinternalcapi", "_testimportmultiple", "_testmultiphase",
             "_xxtestfuzz")

#: Modules the standalone runtime needs (fmus.standalone: the trace's
#: lib-dynload modules + ALWAYS_EXTENSIONS); the build fails without them.
REQUIRED = ("_bisect", "_blake2", "_contextvars", "_csv", "_ctypes", "_datetime", "_elementtree", "_heapq",
            "_json", "_md5", "_opcode", "_pickle", "_posixsubprocess", "_random", "_sha1", "_sha256", "_sha3",
            "_sha512", "_socket", "_struct", "_typing", "_uuid", "array", "binascii", "fcntl", "math",
            "pyexpat", "select", "zlib")


class CPythonBuildError(RuntimeError):
    """The portable CPython could not be fetched or built (the message says what, and the fix)."""


def log(msg: str) -> None:
    """A progress line on stderr (the build takes minutes: say what it does)."""
    print(f"standalone runtime: {msg}", file=sys.stderr, flush=True)


def run(cmd, cwd=None, env=None, logfile: Path | None = None):
    """Run ``cmd`` (a list, or a string for the shell); output to ``logfile`` when given."""
    shell = isinstance(cmd, str)
    t0 = time.monotonic()
    if not shell and "/" not in str(cmd[0]) and shutil.which(str(cmd[0]), path=(env or os.environ).get("PATH")) is None:
        raise CPythonBuildError(f"'{cmd[0]}' is not on PATH; building the portable CPython needs make, patch and "
                                f"a POSIX shell (Debian: apt-get install make patch)")
    if logfile:
        with open(logfile, "ab") as f:
            f.write(f"\n$ {cmd if shell else ' '.join(map(str, cmd))}\n".encode())
            f.flush()
            r = subprocess.run(cmd, cwd=cwd, env=env, shell=shell, stdout=f, stderr=subprocess.STDOUT)
    else:
        r = subprocess.run(cmd, cwd=cwd, env=env, shell=shell)
    if r.returncode:
        tail = ""
        if logfile:
            tail = "\n".join(ln[:300] for ln in logfile.read_text(errors="replace").splitlines()[-25:])
        raise CPythonBuildError(f"command failed ({r.returncode}) in {cwd}: {cmd}\n{tail}")
    return time.monotonic() - t0


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------- sources

def _download(url: str, dest: Path, want: str) -> None:
    tmp = dest.with_name(dest.name + f".part{os.getpid()}")
    h = hashlib.sha256()
    try:
        with urllib.request.urlopen(url, timeout=60) as r, open(tmp, "wb") as f:
            for block in iter(lambda: r.read(1 << 20), b""):
                h.update(block)
                f.write(block)
        if h.hexdigest() != want:
            raise CPythonBuildError(f"{url}: sha256 {h.hexdigest()}, expected {want}")
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)


def fetch_sources(srcdir: Path) -> dict:
    """Make sure every file of :data:`SOURCES` is in ``srcdir`` with its sha256; returns ``{file: sha256}``.

    A file is taken from ``$RENDEZVOUS_CPYTHON_SOURCES`` when that folder holds
    it, else downloaded from ``$RENDEZVOUS_DEBIAN_MIRROR`` or :data:`MIRRORS`.
    Raises :class:`CPythonBuildError` naming the file, the addresses tried and
    the fix.
    """
    srcdir.mkdir(parents=True, exist_ok=True)
    given = os.environ.get("RENDEZVOUS_CPYTHON_SOURCES")
    mirrors = [m.rstrip("/") for m in (os.environ.get("RENDEZVOUS_DEBIAN_MIRROR"),) if m] + list(MIRRORS)
    digests = {}
    for pool, files in SOURCES.items():
        for name, want in files.items():
            dest = srcdir / name
            if not dest.is_file() and given and (Path(given) / name).is_file():
                shutil.copyfile(Path(given) / name, dest)
            if dest.is_file() and sha256(dest) != want:
                bad = sha256(dest)
                dest.unlink()
                if given and (Path(given) / name).is_file():
                    raise CPythonBuildError(f"{Path(given) / name}: sha256 {bad}, expected {want}")
            if not dest.is_file():
                errors = []
                for m in mirrors:
                    url = f"{m}/pool/{pool}/{name.replace('+', '%2B')}"
                    log(f"fetching {url}")
                    try:
                        _download(url, dest, want)
                        break
                    except (OSError, CPythonBuildError) as exc:
                        errors.append(f"{url}: {exc}")
                else:
                    raise CPythonBuildError(
                        f"could not fetch the CPython source file {name}: " + "; ".join(errors) +
                        ". Fixes: set RENDEZVOUS_DEBIAN_MIRROR to a Debian archive this machine reaches; or put the "
                        "file in a folder and set RENDEZVOUS_CPYTHON_SOURCES to it; or build the standalone runtime "
                        "from the build environment's own interpreter (RENDEZVOUS_STANDALONE_PYTHON=build-env: "
                        "the FMU then needs that machine's glibc)")
            digests[name] = want
    return digests


def extract(archive: Path, into: Path) -> Path:
    """Extract ``archive`` into ``into``; returns its single top-level folder."""
    with tarfile.open(archive) as tf:
        tops = {m.name.split("/")[0] for m in tf.getmembers()}
        tf.extractall(into, filter="tar") if hasattr(tarfile, "data_filter") else tf.extractall(into)
    (top,) = tops
    return into / top


# --------------------------------------------------------------------------- toolchain

def zig_exe() -> Path:
    import ziglang  # noqa: PLC0415
    exe = Path(ziglang.__file__).parent / "zig"
    if not exe.is_file():
        raise CPythonBuildError(f"no zig executable in {exe.parent}")
    return exe


def zig_version(zig: Path) -> str:
    return subprocess.run([str(zig), "version"], capture_output=True, text=True, check=True).stdout.strip()


def write_wrappers(bindir: Path, zig: Path, build: Path) -> dict:
    """Shell wrappers for zig cc / ar / ranlib (configure wants one word per tool)."""
    bindir.mkdir(parents=True, exist_ok=True)
    # zig cc emits DWARF unless told -g0 (a later -g in "$@" wins); it also
    # enables UBSan traps in unoptimised compiles: off (configure's tests).
    cflags = (f"-target {TARGET} -mcpu={CPU} -g0 -fno-sanitize=all "
              f"-ffile-prefix-map={build}={MAPPED_BUILD}")
    tools = {
        "zcc": f'exec "{zig}" cc {cflags} "$@"',
        "zar": f'exec "{zig}" ar "$@"',
        "zranlib": f'exec "{zig}" ranlib "$@"',
    }
    paths = {}
    for name, body in tools.items():
        p = bindir / name
        p.write_text(f"#!/bin/sh\n{body}\n")
        p.chmod(0o755)
        paths[name] = str(p)
    return paths


def base_env(build: Path, deps: Path, tools: dict) -> dict:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("PYTHON", "CFLAGS", "LDFLAGS", "CPPFLAGS", "PKG_CONFIG", "MAKEFLAGS", "CC", "CXX",
                                "LD_LIBRARY_PATH", "VIRTUAL_ENV"))}
    env.update({
        "LC_ALL": "C", "TZ": "UTC", "SOURCE_DATE_EPOCH": SOURCE_DATE_EPOCH, "PYTHONHASHSEED": "0",
        "CC": tools["zcc"], "AR": tools["zar"], "RANLIB": tools["zranlib"],
        # nothing here is C++; a C++ compiler would make configure's link checks
        # build zig's libc++ for the target (+90 s on a cold zig cache)
        "CXX": "false",
        # only our own .pc files: never the build machine's (they would add /usr/include)
        "PKG_CONFIG_LIBDIR": str(deps / "lib" / "pkgconfig"), "PKG_CONFIG_PATH": "",
        "PKG_CONFIG_SYSROOT_DIR": "",
    })
    # the venv's bin (python for ziglang) must not shadow anything; keep PATH otherwise
    return env


# --------------------------------------------------------------------------- dependencies

def build_zlib(src: Path, work: Path, deps: Path, env: dict, jobs: int, logs: Path) -> None:
    d = extract(src / "zlib_1.2.13.dfsg.orig.tar.bz2", work)
    e = dict(env, CFLAGS=f"{OPT} -fPIC")
    lf = logs / "zlib.log"
    run(["./configure", f"--prefix={deps}", "--static"], cwd=d, env=e, logfile=lf)
    run(["make", f"-j{jobs}", "libz.a"], cwd=d, env=e, logfile=lf)
    run(["make", "install"], cwd=d, env=e, logfile=lf)


def build_libffi(src: Path, work: Path, deps: Path, env: dict, jobs: int, logs: Path) -> None:
    d = extract(src / "libffi_3.4.4.orig.tar.gz", work)
    # libffi 3.4.4's src/tramp.c calls open_temp_exec_file() (closures.c)
    # without a prototype: gcc 12 warns, zig's clang errors (fixed in 3.4.5).
    # The implicit declaration (int f()) matches the definition.
    e = dict(env, CFLAGS=f"{OPT} -fPIC -Wno-error=implicit-function-declaration")
    lf = logs / "libffi.log"
    run(["./configure", f"--prefix={deps}", "--disable-shared", "--enable-static", "--with-pic",
         "--disable-docs", "--disable-multi-os-directory", "--disable-dependency-tracking"],
        cwd=d, env=e, logfile=lf)
    run(["make", f"-j{jobs}"], cwd=d, env=e, logfile=lf)
    run(["make", "install"], cwd=d, env=e, logfile=lf)


def build_libuuid(src: Path, work: Path, deps: Path, env: dict, jobs: int, logs: Path) -> None:
    d = extract(src / "util-linux_2.38.1.orig.tar.xz", work)
    e = dict(env, CFLAGS=f"{OPT} -fPIC")
    lf = logs / "libuuid.log"
    run(["./configure", f"--prefix={deps}", "--disable-all-programs", "--enable-libuuid", "--disable-shared",
         "--enable-static", "--with-pic", "--disable-nls", "--without-systemd", "--without-python",
         "--disable-asciidoc", "--disable-bash-completion", "--without-udev", "--without-selinux",
         "--without-audit", "--without-econf", "--disable-dependency-tracking"],
        cwd=d, env=e, logfile=lf)
    run(["make", f"-j{jobs}", "libuuid.la"], cwd=d, env=e, logfile=lf)
    (deps / "lib" / "pkgconfig").mkdir(parents=True, exist_ok=True)
    (deps / "include" / "uuid").mkdir(parents=True, exist_ok=True)
    shutil.copy2(d / ".libs" / "libuuid.a", deps / "lib" / "libuuid.a")
    shutil.copy2(d / "libuuid" / "src" / "uuid.h", deps / "include" / "uuid" / "uuid.h")
    (deps / "lib" / "pkgconfig" / "uuid.pc").write_text(
        f"prefix={deps}\nlibdir=${{prefix}}/lib\nincludedir=${{prefix}}/include\n\n"
        "Name: uuid\nDescription: Universally unique id library\nVersion: 2.38.1\n"
        "Cflags: -I${includedir}/uuid\nLibs: -L${libdir} -luuid\n")


# --------------------------------------------------------------------------- CPython

def prepare_cpython(src: Path, work: Path, logs: Path) -> Path:
    d = extract(src / "python3.11_3.11.2.orig.tar.gz", work)
    deb = work / "python3.11-debian"
    deb.mkdir()
    extract(src / "python3.11_3.11.2-6+deb12u8.debian.tar.xz", deb)
    series = [ln.split("#")[0].strip() for ln in (deb / "debian/patches/series").read_text().splitlines()]
    series = [s for s in series if s]
    patches = series[series.index(FIRST_UPSTREAM_PATCH):]
    applied = []
    for p in patches:
        if p in SKIPPED_PATCHES:
            continue
        run(["patch", "-p1", "--no-backup-if-mismatch", "-s", "-i", str(deb / "debian/patches" / p)], cwd=d,
            logfile=logs / "patches.log")
        applied.append(p)
    (logs / "patches-applied.txt").write_text("\n".join(applied) + "\n")

    # setup.py (which builds the extension modules configure does not) adds
    # /usr/local, /usr/include/<multiarch>, /usr/include and /usr/lib* to every
    # module's search paths: with zig that would mix the build machine's glibc
    # headers and libraries into the build. Only our -I/-L (CPPFLAGS/LDFLAGS).
    setup = d / "setup.py"
    text = setup.read_text()
    for old, new in [
        ("        if not CROSS_COMPILING:\n            add_dir_to_list(self.compiler.library_dirs, '/usr/local/lib')",
         "        if False:  # zig build: no system folders\n            add_dir_to_list(self.compiler.library_dirs, '/usr/local/lib')"),
        ("        self.add_multiarch_paths()\n        self.add_ldflags_cppflags()",
         "        self.add_ldflags_cppflags()"),
        ("        system_lib_dirs = ['/lib64', '/usr/lib64', '/lib', '/usr/lib']\n"
         "        system_include_dirs = ['/usr/include']",
         "        system_lib_dirs = []\n        system_include_dirs = []"),
    ]:
        if text.count(old) != 1:
            raise CPythonBuildError(f"setup.py: cannot patch {old!r}")
        text = text.replace(old, new)
    setup.write_text(text)

    # zig's linker (lld driven by zig) does not know ld's short -h SONAME.
    mk = d / "Makefile.pre.in"
    text = mk.read_text()
    # libpython3.so (the stable-ABI forwarder, linked from libpython3.11.so
    # alone) is not built: zig cc cannot link without an object or source
    # file ("version '.2.28' in target triple is invalid"), and the runtime
    # does not need it (extension modules do not link libpython on Linux).
    for old, new in [("-Wl,-h$(INSTSONAME)", "-Wl,-soname,$(INSTSONAME)"), ("-Wl,-h$@", "-Wl,-soname,$@"),
                     ("PY3LIBRARY=     @PY3LIBRARY@", "PY3LIBRARY="),
                     # bin/python3.11 finds its libpython relative to itself (RUNPATH
                     # $ORIGIN/../lib): the prefix runs from wherever it lies.
                     ("\t$(LINKCC) $(PY_CORE_LDFLAGS) $(LINKFORSHARED) -o $@ Programs/python.o",
                      "\t$(LINKCC) $(PY_CORE_LDFLAGS) $(LINKFORSHARED) '-Wl,-rpath,$$ORIGIN/../lib' -o $@ Programs/python.o")]:
        if text.count(old) != 1:
            raise CPythonBuildError(f"Makefile.pre.in: cannot patch {old!r}")
        text = text.replace(old, new)
    mk.write_text(text)

    # Debian's CVE-2026-4224 backport makes pyexpat.c include
    # pycore_ceval.h, which needs Py_BUILD_CORE_*: Debian links pyexpat into
    # the interpreter (Py_BUILD_CORE_BUILTIN); as a shared module it needs
    # Py_BUILD_CORE_MODULE, as later 3.11 releases define at its top.
    pyx = d / "Modules/pyexpat.c"
    text = pyx.read_text()
    if '#include "pycore_ceval.h"' in text and "Py_BUILD_CORE_MODULE" not in text:
        pyx.write_text("#ifndef Py_BUILD_CORE_BUILTIN\n#  define Py_BUILD_CORE_MODULE 1\n#endif\n\n" + text)

    # sys.version's build date: zig's clang rejects __DATE__/__TIME__
    # (-Werror=date-time, for reproducible builds); use SOURCE_DATE_EPOCH's.
    info = d / "Modules/getbuildinfo.c"
    stamp = time.gmtime(int(SOURCE_DATE_EPOCH))
    date = f"{time.strftime('%b', stamp)} {stamp.tm_mday:2d} {stamp.tm_year}"
    text = info.read_text()
    for old, new in [("#define DATE __DATE__", f'#define DATE "{date}"'),
                     ("#define TIME __TIME__", f'#define TIME "{time.strftime("%H:%M:%S", stamp)}"')]:
        if text.count(old) != 1:
            raise CPythonBuildError(f"getbuildinfo.c: cannot patch {old!r}")
        text = text.replace(old, new)
    info.write_text(text)
    return d


def configure_cpython(d: Path, deps: Path, env: dict, logs: Path) -> list:
    args = [
        f"--prefix={PREFIX}", "--enable-shared", "--without-ensurepip", "--with-system-ffi",
        "--without-static-libpython", "--disable-test-modules", "--with-computed-gotos",
        "--build=x86_64-pc-linux-gnu",
    ]
    cache_vars = [f"py_cv_module_{m}=n/a" for m in NOT_BUILT]
    vars_ = [
        f"OPT=-DNDEBUG -fwrapv {OPT} -Wall",
        f"CPPFLAGS=-I{deps}/include",
        # no DWARF in the linked files: zig's own glibc helpers (libc_nonshared's
        # stat64...) carry debug info naming the folder zig first built them in
        f"LDFLAGS=-L{deps}/lib -Wl,--strip-debug",
        *cache_vars,
    ]
    run(["./configure", *args, *vars_], cwd=d, env=env, logfile=logs / "cpython-configure.log")
    return args + vars_


def build_cpython(d: Path, stage: Path, env: dict, jobs: int, logs: Path) -> dict:
    t = {}
    t["make"] = run(["make", f"-j{jobs}"], cwd=d, env=env, logfile=logs / "cpython-make.log")
    t["install"] = run(["make", "install", f"DESTDIR={stage}"], cwd=d, env=env,
                       logfile=logs / "cpython-install.log")
    return t


def neutralise_paths(prefix: Path, build: Path) -> None:
    """Replace the build folder's path in the installed text files (the
    build configuration: _sysconfigdata, config-3.11/Makefile...) by
    MAPPED_BUILD, as -ffile-prefix-map does in the compiled ones; drop the
    bytecode of the rewritten sources (it would no longer match them)."""
    old, new = str(build).encode(), MAPPED_BUILD.encode()
    for p in sorted(prefix.rglob("*")):
        if not p.is_file() or p.is_symlink():
            continue
        data = p.read_bytes()
        if old not in data:
            continue
        if data[:4] == b"\x7fELF":
            raise CPythonBuildError(f"{p} contains the build path {build}")
        if p.suffix == ".pyc":
            p.unlink()
            continue
        if p.name.startswith("_sysconfigdata") and p.suffix == ".py":
            # written by pprint (80 columns): replace inside the values and write
            # it again as sysconfig does, so the line wrapping does not depend
            # on the length of the build path
            ns: dict = {}
            exec(compile(data, str(p), "exec"), ns)  # noqa: S102 (our own build's file)
            bvars = {k: v.replace(str(build), MAPPED_BUILD) if isinstance(v, str) else v
                     for k, v in ns["build_time_vars"].items()}
            p.write_text("# system configuration generated and used by the sysconfig module\n"
                         "build_time_vars = " + pprint.pformat(bvars) + "\n")
            continue
        p.write_bytes(data.replace(old, new))


# --------------------------------------------------------------------------- checks

def elf_files(root: Path):
    for p in sorted(root.rglob("*")):
        if p.is_file() and not p.is_symlink():
            with open(p, "rb") as f:
                if f.read(4) == b"\x7fELF":
                    yield p


def glibc_needs(path: Path) -> tuple[str, list]:
    """Highest ``GLIBC_`` version ``path`` needs (its version-needs table), and its NEEDED libraries."""
    from .standalone import _Elf, _glibc_key  # noqa: PLC0415 (standalone imports this module)
    elf = _Elf(path.read_bytes())
    versions = {v[6:] for vs in elf.version_needs().values() for v in vs if re.fullmatch(r"GLIBC_[0-9.]+", v)}
    return max(versions, key=_glibc_key, default=""), list(elf.needed)


#: Mnemonics beyond x86-64-v2: every VEX/EVEX one starts with "v" (AVX, AVX2,
#: FMA, F16C, AVX-512), BMI1/BMI2, LZCNT, MOVBE, AVX-512 mask moves; and the
#: ymm/zmm/mask registers. tzcnt is not counted: it is encoded as "rep bsf",
#: which pre-BMI CPUs execute as bsf (same result for a non-zero input:
#: clang emits it for __builtin_ctz at any -march).
_ABOVE_V2_MNEMONIC = re.compile(r"^(v[a-z0-9]+|andn|bextr|blsi|blsmsk|blsr|bzhi|mulx|pdep|pext|rorx|sarx|shlx|"
                                r"shrx|lzcnt|movbe|k[a-z]+[bwdq])$")
_ABOVE_V2_REG = re.compile(r"%([yz]mm[0-9]+|k[0-7])\b")
_PREFIXES = {"rep", "repz", "repnz", "repe", "repne", "lock", "notrack", "bnd", "data16", "addr32", "cs", "ds"}


def above_v2(path: Path) -> list:
    """Instructions in ``path`` that need more than x86-64-v2 (objdump -d)."""
    out = subprocess.run(["objdump", "-d", "-M", "att", "--no-show-raw-insn", str(path)], capture_output=True,
                         text=True).stdout
    hits = []
    for line in out.splitlines():
        parts = line.split("\t")
        if len(parts) < 2 or not parts[0].strip().endswith(":"):
            continue
        insn = parts[-1].split("#")[0].split("<")[0].strip()
        words = insn.split()
        while words and words[0] in _PREFIXES:
            words = words[1:]
        if not words:
            continue
        if _ABOVE_V2_MNEMONIC.match(words[0]) or _ABOVE_V2_REG.search(" ".join(words[1:])):
            hits.append(insn)
    return hits


def check_prefix(prefix: Path, instructions: bool = False) -> dict:
    """``{file: {"glibc", "needed"[, "above_v2"]}}`` for every ELF file under ``prefix``.

    ``instructions``: also count the instructions above x86-64-v2 (needs ``objdump``).
    """
    report = {}
    for p in elf_files(prefix):
        g, needed = glibc_needs(p)
        report[str(p.relative_to(prefix))] = {"glibc": g, "needed": needed}
        if instructions:
            report[str(p.relative_to(prefix))]["above_v2"] = len(above_v2(p))
    return report


# --------------------------------------------------------------------------- main

def cache_root() -> Path:
    """``$RENDEZVOUS_FMU_CACHE``, or ``$XDG_CACHE_HOME/rendezvous-fmu`` (default ``~/.cache/rendezvous-fmu``)."""
    if os.environ.get("RENDEZVOUS_FMU_CACHE"):
        return Path(os.environ["RENDEZVOUS_FMU_CACHE"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "rendezvous-fmu"


def _key_data() -> dict:
    digests = {name: want for files in SOURCES.values() for name, want in files.items()}
    return {
        "sources": digests, "zig": zig_version(zig_exe()), "target": TARGET, "cpu": CPU, "opt": OPT,
        "prefix": PREFIX, "source_date_epoch": SOURCE_DATE_EPOCH, "not_built": NOT_BUILT,
        "recipe": _recipe_digest(),
    }


def _recipe_digest(source: str | None = None) -> str:
    """A digest of this file's code (or of ``source``): its syntax tree without docstrings (comments are not
    in it), so that editing the documentation does not rebuild, and any change to what the build does does."""
    import ast  # noqa: PLC0415

    tree = ast.parse(Path(__file__).read_text() if source is None else source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr) and \
                isinstance(getattr(body[0], "value", None), ast.Constant) and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree).encode()).hexdigest()


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock on ``path`` (two test workers or two builds wait for each other)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log(f"waiting for another build of the portable CPython ({path})")
            fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def ensure(jobs: int | None = None, force: bool = False) -> Path:
    """The prefix of the portable CPython (``bin/python3.11``, ``lib/libpython3.11.so.1.0``, ``lib/python3.11/``).

    Built on first use (2 to 3 minutes on two cores, with progress lines on
    stderr), then taken from the cache.

    Parameters
    ----------
    jobs
        ``make -j`` (default: the number of processors).
    force
        Build again even when the cache holds this key.

    Raises
    ------
    CPythonBuildError
        A source could not be fetched, a step failed (with the end of its log),
        or the result needs more than ``GLIBC_2.28``.
    """
    root, out, key, key_data = _where()
    prefix = out / "prefix"
    if _complete(out) and not force:
        return prefix
    with _locked(root / ".lock"):
        if _complete(out) and not force:
            return prefix  # built by whoever held the lock
        _build(root, out, key, key_data, jobs or os.cpu_count() or 2)
    return prefix


def _where() -> tuple[Path, Path, str, dict]:
    """``(root, out, key, key_data)``: the cache's cpython folder, this recipe's folder in it, and its key."""
    if not sys.platform.startswith("linux"):
        raise CPythonBuildError("the portable CPython is built on Linux x86_64 only")
    key_data = _key_data()
    key = hashlib.sha256(json.dumps(key_data, sort_keys=True).encode()).hexdigest()[:20]
    root = cache_root() / "cpython"
    return root, root / key, key, key_data


def _complete(out: Path) -> bool:
    """BUILD.json is written last; a cache someone emptied by hand is built again."""
    prefix = out / "prefix"
    return (out / "BUILD.json").is_file() and all(
        (prefix / f).is_file() for f in ("bin/python3.11", "lib/libpython3.11.so.1.0", "lib/python3.11/os.py"))


def is_built() -> bool:
    """Whether the cache already holds the portable CPython of this recipe (:func:`ensure` would not build)."""
    return _complete(_where()[1])


def _build(root: Path, out: Path, key: str, key_data: dict, jobs: int) -> None:
    t_start = time.monotonic()
    log(f"building CPython {PYTHON_VERSION} for glibc {GLIBC} with zig, once per machine "
        f"(2 to 3 minutes on 2 cores), into {out}")
    fetch_sources(root / "src")
    src = root / "src"
    prefix = out / "prefix"
    # a folder of its own (the bytes do not depend on its path: -ffile-prefix-map, neutralise_paths); the
    # folders of earlier builds that were stopped go, as far as they can (a stopped build's make may still run)
    for old in root.glob("build*"):
        shutil.rmtree(old, ignore_errors=True)
    build = Path(tempfile.mkdtemp(prefix="build-", dir=root))
    work, deps, logs = build / "w", build / "deps", build / "logs"
    for p in (work, deps, logs):
        p.mkdir(parents=True)
    tools = write_wrappers(build / "bin", zig_exe(), build)
    env = base_env(build, deps, tools)

    timings = {}
    # the three libraries at once (their configure scripts run one test at a time): about 30 s less on 2 cores
    log("zlib, libffi and libuuid (static), side by side")

    def dep(name, step):
        t0 = time.monotonic()
        step(src, work, deps, env, 1, logs)
        timings[name] = time.monotonic() - t0

    with concurrent.futures.ThreadPoolExecutor(3) as pool:
        for f in [pool.submit(dep, n, s) for n, s in (("zlib", build_zlib), ("libffi", build_libffi),
                                                       ("libuuid", build_libuuid))]:
            f.result()  # the first failure, with its log's end

    t0 = time.monotonic()
    d = prepare_cpython(src, work, logs)
    timings["cpython-patch"] = time.monotonic() - t0
    t0 = time.monotonic()
    log("CPython: configure")
    config = configure_cpython(d, deps, env, logs)
    timings["cpython-configure"] = time.monotonic() - t0
    log(f"CPython: make -j{jobs}")
    stage = build / "stage"
    timings.update({f"cpython-{k}": v for k, v in build_cpython(d, stage, env, jobs, logs).items()})

    staged_prefix = stage / PREFIX.lstrip("/")
    dyn = staged_prefix / "lib/python3.11/lib-dynload"
    built = sorted(p.name.split(".")[0] for p in dyn.glob("*.so"))
    missing = [m for m in REQUIRED if m not in built]
    if missing:
        raise CPythonBuildError(f"required extension modules not built: {missing} (see {logs}/cpython-make.log)")

    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    shutil.move(str(staged_prefix), prefix)
    neutralise_paths(prefix, build)
    shutil.copytree(logs, out / "logs")
    elf = check_prefix(prefix)
    from .standalone import _glibc_key  # noqa: PLC0415
    worst = max((v["glibc"] for v in elf.values() if v["glibc"]), key=_glibc_key)
    if _glibc_key(worst) > _glibc_key(GLIBC):
        shutil.rmtree(out)
        raise CPythonBuildError(f"the built CPython needs GLIBC_{worst}, above the baseline {GLIBC}: "
                                + ", ".join(f for f, v in elf.items() if _glibc_key(v["glibc"] or "0") > _glibc_key(GLIBC)))
    timings["total"] = time.monotonic() - t_start
    info = {
        "key": key, "key_data": key_data, "configure": config, "timings_s": {k: round(v, 1) for k, v in timings.items()},
        "python": PYTHON_VERSION, "extensions": built, "max_glibc": worst, "elf": elf,
        "libpython_sha256": sha256(prefix / "lib/libpython3.11.so.1.0"),
    }
    manifest = "".join(f"{sha256(f)}  {f.relative_to(prefix)}\n" for f in sorted(prefix.rglob("*"))
                       if f.is_file() and not f.is_symlink())
    (out / "MANIFEST.sha256").write_text(manifest)
    info["manifest_sha256"] = hashlib.sha256(manifest.encode()).hexdigest()
    tmp = out / "BUILD.json.tmp"
    tmp.write_text(json.dumps(info, indent=1) + "\n")
    os.replace(tmp, out / "BUILD.json")  # last: its presence marks a complete build
    shutil.rmtree(build)
    log(f"built in {timings['total']:.0f} s ({', '.join(f'{k} {v:.0f} s' for k, v in timings.items() if k != 'total')}); "
        f"needs at most GLIBC_{worst}")


def main(argv=None) -> int:
    """``python -m fmus.cpython``: build (or find) the portable CPython and print its prefix."""
    ap = argparse.ArgumentParser(prog="python -m fmus.cpython", description=__doc__.split("\n\n")[0])
    ap.add_argument("--jobs", type=int, default=None, help="make -j (default: the number of processors)")
    ap.add_argument("--force", action="store_true", help="rebuild even if the cache has this key")
    ap.add_argument("--check", action="store_true",
                    help="print every ELF file's glibc version and its instructions above x86-64-v2 (objdump)")
    a = ap.parse_args(argv)
    try:
        prefix = ensure(a.jobs, a.force)
    except CPythonBuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if a.check:
        print(json.dumps(check_prefix(prefix, instructions=True), indent=1))
    print(prefix)
    return 0


if __name__ == "__main__":
    sys.exit(main())
