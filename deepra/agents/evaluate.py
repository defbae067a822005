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
from collections.abc import Mapping, Sequence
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
from deepra.filter import SafetyFilter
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


def actor_label(path: str | os.PathLike) -> str:
    """The name an actor file goes by in episode rows: its run dir for ``<run>/actor.pt``,
    else the file's stem."""
    path = Path(path)
    return path.parent.name if path.name == "actor.pt" else path.stem


def evaluation_setup(
    cfg: Mapping[str, Any], actor_paths: Sequence[str | os.PathLike], base_dir: Path
) -> tuple[CartpoleSwingupEnv, list[Actor], SafetyFilter | None]:
    """The env, the actors and the filter (``None`` without one) a ``train_agent`` config
    names, on one problem: the env simulates the one whose value the filter uses. The actors
    load first, so a bad actor file fails before any grid solve; an adversarial disturbance
    is attached to the filter's value (an error without a filter)."""
    problem = problem_from_config(cfg["problem"])
    env = CartpoleSwingupEnv(dict(cfg["env"]), problem=problem)
    space, obs_dim = env.action_space, env.observation_space.shape[0]
    actors = [load_actor(p, obs_dim, space.shape[0], space.low, space.high) for p in actor_paths]
    filt = build_filter(cfg, base_dir, problem)[0] if bool(cfg["method"]["filter"]) else None
    attach_adversary(env, filt.value_fn if filt is not None else None)
    return env, actors, filt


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
    env, (actor,), filt = evaluation_setup(cfg, [actor_path], base_dir)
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


def _nanmin(values: list[float]) -> float:
    """The smallest finite value; NaN when there is none (no filter, so no V)."""
    finite = [v for v in values if math.isfinite(v)]
    return min(finite) if finite else math.nan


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
        "min_value": _nanmin([r["min_value"] for r in rows]),
    }


# --- many episodes in lockstep ----------------------------------------------------------------
BATCH_COLUMNS = ["actor", "chain", *EPISODE_COLUMNS]


def evaluate_batch(
    cfg: Mapping[str, Any],
    actor_paths: Sequence[str | os.PathLike],
    episodes: int,
    envs: int,
    seed: int = 0,
    deterministic: bool = False,
    base_dir: str | os.PathLike | None = None,
    progress: bool = False,
) -> list[dict[str, Any]]:
    """:func:`evaluate` for many episodes at once: each actor drives ``envs`` rows of an
    :class:`~deepra.envs.batch.EnvBatch` for ``episodes / envs`` consecutive episodes, all
    rows behind one ``filter_batch`` call per step.

    A row's consecutive episodes are a chain: with ``env.no_reset`` each starts where the last
    one ended (the hands-off setting of SAC-RACBF-noreset), otherwise from a fresh start in
    the env's start box. One dict per episode: :data:`BATCH_COLUMNS`, ``dist_<state>`` and
    the start state ``start_<state>`` (to replay an episode in the env)."""
    from tqdm.auto import tqdm

    from deepra.envs.batch import EnvBatch

    if not actor_paths:
        raise ValueError("evaluate_batch needs at least one actor file")
    episodes, envs = int(episodes), int(envs)
    if envs < 1 or episodes < envs or episodes % envs:
        raise ValueError(
            f"episodes ({episodes}) must be a positive multiple of envs per actor ({envs})"
        )
    base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    env, actors, filt = evaluation_setup(cfg, actor_paths, base_dir)
    problem, obs_dim = env.problem, env.observation_space.shape[0]
    batch = EnvBatch(env, len(actors) * envs, seed)
    target = problem.target if isinstance(problem.target, Box) else None
    names = problem.dynamics.state_names
    labels = [actor_label(p) for p in actor_paths]
    torch.manual_seed(int(seed))
    rows: list[dict[str, Any]] = []
    n_rounds = episodes // envs
    bar = tqdm(total=n_rounds * env.episode_steps, disable=not progress, desc="lockstep steps")
    for ep in range(n_rounds):
        kinds = batch.reset()
        n, starts = batch.n, batch.z
        unsafe_steps = np.zeros(n, dtype=np.int64)
        ret, interventions, fallbacks = np.zeros(n), np.zeros(n, np.int64), np.zeros(n, np.int64)
        min_value = np.full(n, math.inf)
        obs = batch.observation()
        for _ in range(env.episode_steps):
            with torch.no_grad():
                o = torch.as_tensor(obs).view(len(actors), envs, obs_dim)
                u = torch.cat([a.sample(o[i], deterministic)[0] for i, a in enumerate(actors)])
            u = u.to(torch.float64)
            z, tau, grad = torch.as_tensor(batch.z), batch.time_to_go, None
            if filt is not None:
                out = filt.filter_batch(z, tau, u)
                u = out.action
                interventions += out.intervened.numpy()
                fallbacks += out.fallback.numpy()
                min_value = np.minimum(min_value, out.value.numpy())
                if env.disturbance == "adversarial":  # the worst case against the filter's V
                    grad = out.grad.numpy()
            res = batch.step(u.numpy(), grad)
            ret += res.reward
            unsafe_steps += res.unsafe
            obs = batch.observation()
            bar.update()
        for i in range(n):
            row = {
                "actor": labels[i // envs],
                "chain": i,
                "episode": ep,
                "unsafe": int(unsafe_steps[i] > 0),
                "unsafe_steps": int(unsafe_steps[i]),
                "in_target_final": int(res.in_target[i]),
                "reward_first_10s": float(batch.reward_10s[i]),
                "return": float(ret[i]),
                "interventions": int(interventions[i]),
                "fallbacks": int(fallbacks[i]),
                "min_value": float(min_value[i]) if math.isfinite(min_value[i]) else math.nan,
                "start": kinds[i],
            }
            row.update(final_distances(target, names, res.z[i]))
            row.update({f"start_{k}": float(v) for k, v in zip(names, starts[i], strict=True)})
            rows.append(row)
    bar.close()
    return rows


def rate_bounds(rows: list[dict[str, Any]], confidence: float = 0.95) -> dict[str, float]:
    """Unsafe and missed (not in the target at the deadline) counts, rates and their
    one-sided Clopper-Pearson upper bounds (:mod:`deepra.stats`), in %."""
    from deepra.stats import clopper_pearson_upper

    n = len(rows)
    unsafe = sum(int(r["unsafe"]) for r in rows)
    missed = sum(1 - int(r["in_target_final"]) for r in rows)
    return {
        "unsafe_episodes": unsafe,
        "missed_episodes": missed,
        "pct_unsafe_upper95": 100.0 * clopper_pearson_upper(unsafe, n, confidence),
        "pct_missed": 100.0 * missed / n,
        "pct_missed_upper95": 100.0 * clopper_pearson_upper(missed, n, confidence),
    }
