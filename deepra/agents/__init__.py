"""Soft actor-critic for the safety-filtered cartpole (:mod:`deepra.agents.train` runs it)."""

from deepra.agents.replay import ReplayBuffer
from deepra.agents.sac import SAC, Actor, Batch, Critic, SACConfig, squashed_gaussian_log_prob

__all__ = [
    "SAC",
    "Actor",
    "Batch",
    "Critic",
    "ReplayBuffer",
    "SACConfig",
    "squashed_gaussian_log_prob",
]
