"""Shared test setup: keep torch to two threads (the CI box and this machine have two cores)."""

import pytest
import torch

torch.set_num_threads(2)


@pytest.fixture
def one_thread():
    """Torch on one thread for the test: tiny tensors (small networks, batches of ~100
    states) only pay sync cost for more, and under load the extra threads spin."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
