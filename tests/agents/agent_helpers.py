"""Tiny train_agent configs: an 11^4 grid value (under a second to solve), 32x32 networks,
100-step episodes, a few hundred steps in all."""

from __future__ import annotations

from pathlib import Path

from deepra.config import app_config

TINY = [
    "problem.grid.shape=[11,11,11,11]",
    "problem.horizon=1.0",
    "n_times=5",
    "solver.compile=false",
    "solver.device=cpu",
    "progress=false",
    "agent.hidden=[32,32]",
    "agent.batch_size=32",
    "train.total_steps=300",
    "train.seed_steps=100",
    "train.checkpoint_every=100",
    "train.log_every=20",
    "train.threads=1",
    "env.episode_steps=100",
    "env.reward_steps=50",
]


def tiny_config(cache_dir: Path, *overrides: str, method: str = "sac_cbf") -> dict:
    """The resolved train_agent config with the tiny settings (sac_cbf: the avoid-only value,
    which on this grid is positive on about half the nodes, so the filter both passes and
    changes actions)."""
    return app_config(
        "train_agent", [f"method={method}", *TINY, f"cache_dir={cache_dir}", *overrides]
    )


def random_filter(trainer, seed: int = 0):
    """Swap the trainer's filter for one over a random grid value (the tiny grid's value is
    safe all around the start, so it never intervenes there); this one changes a good share
    of the actions, by the QP and by falling back."""
    import numpy as np
    import torch

    from deepra.filter import SafetyFilter
    from deepra.grid import Grid, GridValue

    grid = Grid.from_bounds([-1.9, -np.pi, -6, -8], [1.9, np.pi, 6, 8], [5, 6, 5, 5], (1,))
    rng = np.random.default_rng(seed)
    times = torch.tensor([-20.0, 0.0], dtype=torch.float64)
    gv = GridValue(grid, times, torch.tensor(rng.standard_normal((2, *grid.shape)) + 0.3))
    trainer.filter = SafetyFilter(trainer.env.problem.dynamics, gv, alpha=5.0, margin=0.5)
    return trainer.filter
