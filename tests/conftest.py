import os

# one BLAS thread, as the CLI uses (small matrices: threads only contend); before numpy is imported
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import subprocess
import sys

import pytest

from fmus.build import build_all

_portable_build = None


def pytest_sessionstart(session):
    """On a machine that has not built the portable CPython of the standalone runtime yet (about 3 minutes,
    fmus/cpython.py), start building it now, beside the first tests: the tests that need it wait for it on the
    build's lock rather than build it then. Once, in the controlling process (not in each xdist worker)."""
    global _portable_build
    if hasattr(session.config, "workerinput") or not sys.platform.startswith("linux"):
        return
    from fmus import cpython

    try:
        cached = cpython.is_built()
    except cpython.CPythonBuildError:
        return
    if not cached:
        where = cpython.cache_root() / "cpython"
        where.mkdir(parents=True, exist_ok=True)
        log = open(where / "tests-build.log", "w")  # noqa: SIM115 (the build's, while it runs)
        _portable_build = subprocess.Popen([sys.executable, "-m", "fmus.cpython"], stdout=log, stderr=log,
                                           start_new_session=True)  # its make and zig are stopped with it


def pytest_sessionfinish(session):
    """A session that never needed the build does not wait for it: it is stopped (the next one starts again)."""
    if _portable_build is not None and _portable_build.poll() is None:
        import signal

        os.killpg(_portable_build.pid, signal.SIGTERM)
        try:
            _portable_build.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(_portable_build.pid, signal.SIGKILL)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Every FMU, built once per test session into a temporary folder."""
    d = tmp_path_factory.mktemp("fmus")
    build_all(d)
    return d


@pytest.fixture(scope="session")
def fmu3_dir(tmp_path_factory):
    """Every FMI 3.0 FMU, built once per test session into a temporary folder."""
    d = tmp_path_factory.mktemp("fmus3")
    build_all(d, fmi_version=3)
    return d
