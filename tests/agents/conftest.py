import pytest


@pytest.fixture(autouse=True)
def _agents_on_one_thread(one_thread):
    """Every agent test runs on one torch thread (tests/conftest.py's ``one_thread``)."""


@pytest.fixture(scope="session")
def grid_cache(tmp_path_factory):
    """One cache for the tiny grid values of all the agent tests."""
    return tmp_path_factory.mktemp("grid_cache")
