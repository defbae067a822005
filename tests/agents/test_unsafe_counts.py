"""Every unsafe step counts: an episode that enters the failure set and leaves it again is
flagged unsafe, in training's ``episodes.csv`` and in ``evaluate``'s rows alike.

The env's ``step`` is wrapped to report ``info["unsafe"]`` on chosen steps of each episode
(the real step runs underneath; only the flag is replaced), so each episode visits the
failure set in the middle and ends outside it.
"""

from __future__ import annotations

import csv

import pytest
import torch
from agent_helpers import tiny_config

from deepra.agents.checkpoints import ACTOR_FORMAT, ACTOR_VERSION
from deepra.agents.evaluate import evaluate
from deepra.agents.sac import SAC, SACConfig
from deepra.agents.train import Trainer
from deepra.envs.cartpole_env import CartpoleSwingupEnv

# env steps (1-based, as ``info["steps"]`` counts them) reported unsafe, per episode: the
# first visits the failure set once for 5 steps, the second twice; both end safe
UNSAFE_AT = [set(range(40, 45)), {10, 60}]
EPISODE_STEPS = 100


def _flag_unsafe_steps(monkeypatch):
    """Wrap ``CartpoleSwingupEnv.step``: ``info["unsafe"]`` is True exactly on the steps of
    :data:`UNSAFE_AT` (episode by episode; later episodes are safe throughout)."""
    real_step = CartpoleSwingupEnv.step
    episode = {"index": 0}

    def step(self, action):
        obs, reward, terminated, truncated, info = real_step(self, action)
        i = episode["index"]
        info["unsafe"] = i < len(UNSAFE_AT) and info["steps"] in UNSAFE_AT[i]
        if terminated or truncated:
            episode["index"] += 1
        return obs, reward, terminated, truncated, info

    monkeypatch.setattr(CartpoleSwingupEnv, "step", step)


def _config(grid_cache):
    # no filter (nothing to solve), all steps random (no SAC updates): two 100-step episodes
    return tiny_config(
        grid_cache,
        "train.total_steps=200",
        "train.seed_steps=200",
        f"env.episode_steps={EPISODE_STEPS}",
        method="sac",
    )


def test_training_counts_every_unsafe_step_of_an_episode(grid_cache, tmp_path, monkeypatch):
    _flag_unsafe_steps(monkeypatch)
    trainer = Trainer.from_config(_config(grid_cache), tmp_path / "run")
    summary = trainer.run()
    with (tmp_path / "run" / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["episode_steps"]) for r in rows] == [EPISODE_STEPS] * 2
    assert [int(r["unsafe_steps"]) for r in rows] == [len(s) for s in UNSAFE_AT]  # [5, 2]
    assert [int(r["unsafe"]) for r in rows] == [1, 1]  # left the failure set, still flagged
    assert summary["unsafe_episodes"] == 2 and summary["pct_unsafe"] == pytest.approx(100.0)


def test_evaluate_counts_every_unsafe_step_of_an_episode(grid_cache, tmp_path, monkeypatch):
    cfg = _config(grid_cache)
    actor = tmp_path / "actor.pt"
    agent = SAC(5, 1, SACConfig.from_config(cfg["agent"]))
    torch.save(
        {
            "format": ACTOR_FORMAT,
            "format_version": ACTOR_VERSION,
            "actor": agent.actor.state_dict(),
            "config": cfg,
        },
        actor,
    )
    _flag_unsafe_steps(monkeypatch)
    rows = evaluate(cfg, actor, episodes=3, seed=0)
    assert [r["unsafe_steps"] for r in rows] == [5, 2, 0]
    assert [r["unsafe"] for r in rows] == [1, 1, 0]
