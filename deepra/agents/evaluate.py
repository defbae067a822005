"""A trained actor behind a (possibly different) safety filter, without learning.

``evaluate(cfg, actor_path, episodes, seed, ...)`` rebuilds the env and the filter from a
``train_agent`` config, as :class:`~deepra.agents.train.Trainer` does, loads the actor that
``train_agent`` wrote (``actor.pt``; its network size comes from the file), and runs whole
episodes: the actor's action, the filter at the env's state and time-to-go, the env step.
One row per episode with the columns of training's ``episodes.csv`` that do not concern
learning. This is how a filter setting is compared on fixed policies: the same actor, the
same start states (``seed``), only the filter changes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deepra.agents.checkpoints import ACTOR_FORMAT, ACTOR_VERSION
from deepra.agents.episodes import final_distances
from deepra.agents.sac import Actor, SACConfig
from deepra.agents.train import build_filter
from deepra.checkpoint import check_version, load_data
from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.envs.disturbance import attach_adversary
from deepra.problem import problem_from_config
from deepra.sets import Box

EPISODE_COLUMNS = [
    "episode",
    "unsafe",
    "unsafe_steps",
    "in_target_final",
    "reward_first_10s",
    "return",
    "interventions",
    "fallbacks",
    "min_value",
    "start",
]
# actor.pt as train_agent wrote it before the format tag (the committed reproduce runs)
LEGACY_ACTOR_KEYS = {"actor", "config"}


def load_actor(
    path: str | os.PathLike,
    obs_dim: int,
    act_dim: int,
    action_low: float | np.ndarray = -1.0,
    action_high: float | np.ndarray = 1.0,
) -> Actor:
    """The policy in a ``train_agent`` ``actor.pt`` (its size from the run's own config).

    Data only (``weights_only``): a file holding anything else is refused, not run. Files
    from before the format tag (just ``actor`` and ``config``) still load."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no actor file at {path} (train_agent writes <run dir>/actor.pt)")
    state = load_data(path, "actor file", ValueError)
    tagged = isinstance(state, Mapping) and state.get("format") == ACTOR_FORMAT
    legacy = isinstance(state, Mapping) and set(state) == LEGACY_ACTOR_KEYS
    if not (tagged or legacy) or not {"actor", "config"} <= set(state):
        raise ValueError(f"{path} is not a train_agent actor file (no 'actor' and 'config')")
    if tagged:
        check_version(state, path, ACTOR_VERSION, ValueError)
    agent = SACConfig.from_config(state["config"]["agent"])
    actor = Actor(
        obs_dim,
        act_dim,
        agent.hidden,
        agent.log_std_bounds,
        torch.as_tensor(action_low, dtype=torch.float32).expand(act_dim),
        torch.as_tensor(action_high, dtype=torch.float32).expand(act_dim),
    )
    try:
        actor.load_state_dict(state["actor"])
    except RuntimeError as err:
        raise ValueError(f"{path}: the actor does not fit this env's spaces: {err}") from err
    return actor.eval()


def evaluate(
    cfg: Mapping[str, Any],
    actor_path: str | os.PathLike,
    episodes: int,
    seed: int = 0,
    deterministic: bool = False,
    base_dir: str | os.PathLike | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """``episodes`` episodes of the actor behind ``cfg``'s filter (none if the method has
    none); one dict per episode (:data:`EPISODE_COLUMNS` plus ``dist_<state>``)."""
    from tqdm.auto import tqdm

    if int(episodes) < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    # one problem: the env simulates the one whose value the filter uses
    problem = problem_from_config(cfg["problem"])
    env = CartpoleSwingupEnv(dict(cfg["env"]), problem=problem)
    space = env.action_space
    actor = load_actor(  # before the filter: a bad actor file fails before any grid solve
        actor_path, env.observation_space.shape[0], space.shape[0], space.low, space.high
    )
    filt = build_filter(cfg, base_dir, problem)[0] if bool(cfg["method"]["filter"]) else None
    attach_adversary(env, filt.value_fn if filt is not None else None)
    target = env.problem.target if isinstance(env.problem.target, Box) else None
    names = env.problem.dynamics.state_names
    torch.manual_seed(int(seed))
    obs, info = env.reset(seed=int(seed))
    rows = []
    for ep in tqdm(range(int(episodes)), disable=not progress, desc="episodes"):
        row = dict.fromkeys(EPISODE_COLUMNS, 0)
        row.update(episode=ep, start=info["reset_kind"], min_value=math.inf)
        done = False
        while not done:
            with torch.no_grad():
                o = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)
                u = actor.sample(o, deterministic=deterministic)[0][0].numpy().astype(np.float64)
            if filt is not None:
                r = filt(env.state, env.time_to_go, u)
                u = r.action
                row["interventions"] += r.intervened
                row["fallbacks"] += r.fallback
                row["min_value"] = min(row["min_value"], r.value)
            obs, reward, terminated, truncated, info = env.step(u)
            row["return"] += reward
            row["unsafe_steps"] += bool(info["unsafe"])
            done = terminated or truncated
        row["unsafe"] = int(row["unsafe_steps"] > 0)
        row["in_target_final"] = int(bool(info["in_target"]))
        row["reward_first_10s"] = float(info["reward_first_10s"])
        if not math.isfinite(row["min_value"]):
            row["min_value"] = math.nan
        row.update(final_distances(target, names, info["z"]))
        rows.append(row)
        obs, info = env.reset()
    return rows


def summarize(rows: list[dict[str, Any]]) -> dict[str, float]:
    """Shares of unsafe and in-target episodes, mean rewards and filter activity."""
    n = len(rows)
    mean = lambda k: float(np.mean([r[k] for r in rows]))  # noqa: E731
    return {
        "episodes": n,
        "pct_unsafe": 100.0 * mean("unsafe"),
        "pct_in_target": 100.0 * mean("in_target_final"),
        "reward_first_10s": mean("reward_first_10s"),
        "interventions_per_episode": mean("interventions"),
        "fallbacks_per_episode": mean("fallbacks"),
        "min_value": float(np.nanmin([r["min_value"] for r in rows])),
    }
