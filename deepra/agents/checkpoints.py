"""What a training run writes to resume from, and the trained actor it leaves behind.

``checkpoint.pt`` (:data:`CHECKPOINT_FORMAT`) holds the run's config, its counters, the
networks and optimisers, the replay buffer, every RNG state (torch, the seed steps' random
actions, the buffer's sampler inside the buffer's own state, the env's) and the env's
physical state, all as tensors and plain data. ``actor.pt`` (:data:`ACTOR_FORMAT`) holds the
actor's weights and the run's config; :func:`deepra.agents.evaluate.load_actor` reads it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deepra.agents.episodes import EpisodeStats
from deepra.agents.replay import ReplayBuffer
from deepra.agents.run_settings import ADDED_KEYS, REMOVED_KEYS, RESUMABLE
from deepra.agents.sac import SAC
from deepra.checkpoint import atomic_torch_save, read_payload
from deepra.envs.cartpole_env import CartpoleSwingupEnv

CHECKPOINT_FORMAT = "deepra.sac_checkpoint"
CHECKPOINT_VERSION = 1
# actor.pt: the trained actor's weights and the run's config (evaluate.load_actor reads it)
ACTOR_FORMAT = "deepra.sac_actor"
ACTOR_VERSION = 1


def checkpoint_state(
    *,
    cfg: Mapping[str, Any],
    step: int,
    episode: int,
    ep: EpisodeStats,
    obs: np.ndarray | None,
    wall_s: float,
    agent: SAC,
    buffer: ReplayBuffer,
    rng: np.random.Generator,
    env: CartpoleSwingupEnv,
) -> dict[str, Any]:
    """The contents of ``checkpoint.pt``: everything a resumed run continues from."""
    env_state = env.get_state()
    env_state["mujoco"] = torch.from_numpy(env_state["mujoco"])
    return {
        "format": CHECKPOINT_FORMAT,
        "format_version": CHECKPOINT_VERSION,
        "config": cfg,
        "step": step,
        "episode": episode,
        "episode_stats": asdict(ep),
        "obs": torch.from_numpy(np.array(obs, dtype=np.float32)),
        "wall_s": wall_s,
        "agent": agent.state_dict(),
        "buffer": buffer.state_dict(),
        "rng": {
            "torch": torch.get_rng_state(),
            "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
            "actions": rng.bit_generator.state,
        },
        "env": env_state,  # MuJoCo's full integration state and the episode counters
    }


def read_checkpoint(path: Path, cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The checkpoint at ``path``, refused unless its config is ``cfg`` up to the keys a
    resumed run may change (:data:`RESUMABLE`, :data:`ADDED_KEYS` at their defaults, and
    the :data:`REMOVED_KEYS` older runs wrote)."""
    state = read_payload(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "SAC checkpoint", ValueError)
    old = state["config"]
    diff = [
        d
        for d in _differences(old, cfg)
        if d not in RESUMABLE | REMOVED_KEYS and not _added_at_default(old, cfg, d)
    ]
    if diff:
        raise ValueError(
            f"cannot resume from {path}: the config differs in {', '.join(diff)}; "
            f"only {sorted(RESUMABLE)} may change"
        )
    return state


def restore_state(
    state: Mapping[str, Any],
    *,
    agent: SAC,
    buffer: ReplayBuffer,
    rng: np.random.Generator,
    env: CartpoleSwingupEnv,
    device: torch.device,
) -> ReplayBuffer:
    """Load a checkpoint's networks, buffer, RNG states and env state into the run's objects;
    returns the buffer (a new one when the checkpoint's has another capacity)."""
    agent.load_state_dict(state["agent"])
    if int(state["buffer"]["capacity"]) != buffer.capacity:  # total_steps was extended
        obs_dim, act_dim = buffer.obs.shape[1], buffer.action.shape[1]
        buffer = ReplayBuffer(obs_dim, act_dim, int(state["buffer"]["capacity"]), device=device)
    buffer.load_state_dict(state["buffer"])
    torch.set_rng_state(state["rng"]["torch"])
    if state["rng"]["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["rng"]["cuda"])
    rng.bit_generator.state = state["rng"]["actions"]

    es = dict(state["env"])
    es["mujoco"] = es["mujoco"].numpy()
    env.set_state(es)
    return buffer


def save_actor(path: Path, agent: SAC, cfg: Mapping[str, Any]) -> None:
    """Write ``actor.pt``: the trained actor's weights and the run's config."""
    atomic_torch_save(
        {
            "format": ACTOR_FORMAT,
            "format_version": ACTOR_VERSION,
            "actor": agent.actor.state_dict(),
            "config": cfg,
        },
        path,
    )


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            p = f"{prefix}.{k}" if prefix else str(k)
            out += (
                _differences(a[k], b[k], p) if k in a and k in b else [p]
            )  # a key only on one side
        return out
    return [] if a == b else [prefix]


def _added_at_default(old: Mapping, new: Mapping, key: str) -> bool:
    """Whether ``key`` is in :data:`ADDED_KEYS`, absent from ``old`` and at its default in ``new``."""
    if key not in ADDED_KEYS:
        return False
    *parents, leaf = key.split(".")
    for part in parents:
        old, new = old.get(part, {}), new.get(part, {})
    return leaf not in old and new.get(leaf) == ADDED_KEYS[key]
