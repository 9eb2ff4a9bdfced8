import pytest

from fmus.build import build_all


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Every FMU, built once per test session into a temporary folder."""
    d = tmp_path_factory.mktemp("fmus")
    build_all(d)
    return d
