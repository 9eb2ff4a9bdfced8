import os

# one BLAS thread, as the CLI uses (small matrices: threads only contend); before numpy is imported
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import pytest

from fmus.build import build_all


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
