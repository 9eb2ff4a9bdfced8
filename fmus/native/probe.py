"""Asked by the FMU binary, in a host that is not Python: can this Python run the FMU, and how is it loaded?

Every FMU carries this script as ``resources/probe_python.py``. The binary runs a
candidate interpreter on it (``python3 probe_python.py``) before loading that
interpreter's library into the host, and reads ``key=value`` lines from its
standard output:

* ``ok=1``, ``libpython=`` (the shared library to load), ``home=`` (the
  ``PYTHONHOME`` it needs), ``path=`` (one line per ``sys.path`` entry, the
  virtual environment's site-packages among them), ``version=``, ``numpy=``,
  ``scipy=``; or
* ``refused=`` the reason, in a few words that name what is missing.

The models need the versions below (the same as ``pyproject.toml``'s
dependencies; a test keeps the two equal). This script must run on any
Python 3, so it uses nothing newer than 3.0 before the version check.
"""

import os
import sys
import sysconfig

MIN_PYTHON = (3, 11)
MIN_NUMPY = (1, 26)
MIN_SCIPY = (1, 11)


def _version(text):
    parts = []
    for p in text.split(".")[:2]:
        digits = ""
        for ch in p:
            if not ch.isdigit():
                break
            digits += ch
        parts.append(int(digits or 0))
    return tuple(parts)


def _write(text):
    # UTF-8, as the binary reads it: on Windows a pipe's encoding is the ANSI code page, which
    # mangles or cannot encode paths of other scripts (surrogateescape: Linux's undecodable bytes)
    sys.stdout.flush()
    sys.stdout.buffer.write(text.encode("utf-8", "surrogateescape"))
    sys.stdout.flush()


def _refuse(reason):
    _write("refused=%s\n" % reason)
    sys.exit(0)


def _libpython():
    if os.name == "nt":
        name = "python%d%d.dll" % sys.version_info[:2]
        for folder in (sys.base_prefix, os.path.dirname(sys._base_executable)):
            p = os.path.join(folder, name)
            if os.path.isfile(p):
                return p
        return None
    if not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for key in ("INSTSONAME", "LDLIBRARY"):
        name = sysconfig.get_config_var(key) or ""
        p = os.path.join(libdir, name)
        if name and os.path.isfile(p):
            return p
    return None


def refusal(need_libpython=True):
    """Why this interpreter cannot run the models, in a few words, or None when it can.

    The FMU binary also calls it inside a Python host (``need_libpython`` false:
    the host's interpreter is already loaded), to decide whether the models run
    in the host's process or in a model process of their own.
    """
    return _check(need_libpython)[0]


def _check(need_libpython):
    here = "Python %d.%d.%d" % sys.version_info[:3]
    if sys.implementation.name != "cpython":
        return "%s is %s, not CPython" % (here, sys.implementation.name), None, None
    if sys.version_info[:2] < MIN_PYTHON:
        return "%s is older than the %d.%d the models need" % ((here,) + MIN_PYTHON), None, None
    lib = _libpython()
    if lib is None and need_libpython:
        return ("%s has no shared libpython (it was built without --enable-shared), so a host that is not "
                "Python cannot load it" % here), None, None
    found = {}
    # the model process (fmus/native/remote.c) asks for the installed versions only: it imports numpy and scipy
    # itself right after, and the import would cost a second time (0.4 s at each start)
    versions_only = os.environ.get("RENDEZVOUS_FMU_PROBE") == "versions"
    for name, least in (("numpy", MIN_NUMPY), ("scipy", MIN_SCIPY)):
        try:
            if versions_only:
                import importlib.metadata
                version = importlib.metadata.version(name)
            else:
                mod = __import__(name)
                if name == "scipy":
                    __import__("scipy.linalg")
                version = getattr(mod, "__version__", "0")
        except Exception as exc:  # ImportError, or a broken installation
            if versions_only:
                return "%s has no %s installed" % (here, name), None, None
            return "%s cannot import %s (%s: %s)" % (here, name, type(exc).__name__, str(exc)[:200]), None, None
        if _version(version) < least:
            return ("%s has %s %s, older than the %d.%d the models need" % ((here, name, version) + least),
                    None, None)
        found[name] = version
    return None, lib, found


def main():
    why, lib, found = _check(True)
    if why:
        _refuse(why)
    out = ["ok=1", "libpython=" + lib, "home=" + sys.base_prefix,
           "version=%d.%d" % sys.version_info[:2], "numpy=" + found["numpy"], "scipy=" + found["scipy"]]
    for p in sys.path:
        if p and os.path.isdir(p) and os.path.abspath(p) != os.path.abspath(os.path.dirname(__file__)):
            out.append("path=" + os.path.abspath(p))
    _write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
