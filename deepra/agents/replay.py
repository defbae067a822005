"""A replay buffer on preallocated numpy arrays.

``terminated`` and ``truncated`` are stored apart: a time-limit end (truncation) must
bootstrap, a true termination must not. The SAC target reads only ``terminated``.

Sampling draws indices from the buffer's own ``numpy.random.Generator``, so a run's
minibatches depend only on its seed; :meth:`ReplayBuffer.state_dict` saves the filled
part of the arrays with that generator's state, for exact resumption.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from deepra.agents.sac import Batch

FIELDS = ("obs", "action", "reward", "next_obs", "terminated", "truncated")


class ReplayBuffer:
    """A ring buffer of ``capacity`` transitions (the oldest are overwritten when full)."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        capacity: int,
        seed: int | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        if capacity < 1:
            raise ValueError(f"replay buffer capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self.device = torch.device(device)
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.action = np.zeros((capacity, act_dim), dtype=np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.truncated = np.zeros(capacity, dtype=np.float32)
        self.pos = 0  # where the next transition goes
        self.size = 0  # how many are stored
        self.rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: float,
        next_obs: np.ndarray,
        terminated: bool,
        truncated: bool,
    ) -> None:
        i = self.pos
        self.obs[i] = obs
        self.action[i] = action
        self.reward[i] = reward
        self.next_obs[i] = next_obs
        self.terminated[i] = terminated
        self.truncated[i] = truncated
        self.pos = (i + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size: int) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement, as tensors on ``device``."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = self.rng.integers(0, self.size, size=batch_size)
        dev = self.device
        return Batch(*(torch.from_numpy(getattr(self, f)[idx]).to(dev) for f in FIELDS))

    # --- checkpoints ----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """The stored transitions (only the filled rows) and the sampling generator's state."""
        n = self.size
        out: dict[str, Any] = {f: torch.from_numpy(getattr(self, f)[:n].copy()) for f in FIELDS}
        out.update(pos=self.pos, size=n, capacity=self.capacity, rng=self.rng.bit_generator.state)
        return out

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if int(state["capacity"]) != self.capacity:
            raise ValueError(
                f"the saved buffer has capacity {state['capacity']}, this one {self.capacity}"
            )
        n = int(state["size"])
        for f in FIELDS:
            arr = getattr(self, f)
            saved = state[f].numpy()
            if saved.shape[1:] != arr.shape[1:]:
                raise ValueError(
                    f"the saved buffer's {f} has rows of shape {saved.shape[1:]}, "
                    f"this one {arr.shape[1:]}"
                )
            arr[:n] = saved
            arr[n:] = 0
        self.size, self.pos = n, int(state["pos"])
        self.rng.bit_generator.state = state["rng"]
