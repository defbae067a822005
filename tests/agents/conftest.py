import pytest
import torch


@pytest.fixture(autouse=True)
def one_thread():
    # Tiny networks and single-state filter calls: more threads only add sync cost.
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def grid_cache(tmp_path_factory):
    """One cache for the tiny grid values of all the agent tests."""
    return tmp_path_factory.mktemp("grid_cache")
