"""Shared test setup: torch threads to fit the CI box and this machine (two cores).

``make test`` runs the suite in two pytest-xdist workers, one core each, so each worker's
torch gets one thread (two would make four threads on two cores, which spin under load);
a plain ``pytest`` run in one process keeps two.
"""

import os

import pytest
import torch

torch.set_num_threads(1 if os.environ.get("PYTEST_XDIST_WORKER") else 2)


@pytest.fixture
def one_thread():
    """Torch on one thread for the test: tiny tensors (small networks, batches of ~100
    states) only pay sync cost for more, and under load the extra threads spin."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


# The longest file (two double-integrator trainings, about 4 minutes) first, so that under
# `make test`'s two workers (one file at a time each, in this order) it runs beside the rest
# of the suite instead of after it.
LONGEST_FIRST = ("tests/neural/test_train_value.py",)


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: not item.nodeid.startswith(LONGEST_FIRST))  # stable sort
