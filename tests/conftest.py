"""Shared test setup: keep torch to two threads (the CI box and this machine have two cores)."""

import torch

torch.set_num_threads(2)
