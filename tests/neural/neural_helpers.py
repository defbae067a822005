"""Shared pieces of the neural tests: composed configs and tiny networks."""

from __future__ import annotations

from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from deepra.neural.settings import NeuralConfig
from deepra.neural.value import build_network

CONF = Path(__file__).resolve().parents[2] / "conf"

# A network and run small enough for many iterations per second on one core.
TINY = [
    "neural=small",
    "neural.model.width=16",
    "neural.model.depth=2",
    "neural.sampling.batch_size=64",
    "neural.train.iterations=30",
    "neural.curriculum.pretrain_iterations=5",
    "neural.train.progress=false",
    "neural.train.tensorboard=false",
    "neural.train.checkpoint_every=0",
    "neural.train.eval_every=0",
    "neural.train.image_every=0",
    "neural.train.log_every=1",
    "truth.source=none",
]


def compose_app(config_name: str, overrides: list[str]) -> dict:
    """A whole app config as plain data (Hydra's composition, without running the app)."""
    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        cfg = compose(config_name, overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


def train_config(problem: str = "double_integrator", overrides: list[str] = ()) -> dict:
    return compose_app("train_value", [f"problem={problem}", *TINY, *overrides])


def neural_config(problem: str = "double_integrator", overrides: list[str] = ()) -> NeuralConfig:
    return NeuralConfig.from_config(train_config(problem, overrides)["neural"])


def network(problem: str = "double_integrator", overrides: list[str] = (), dtype=None, seed=0):
    """``(problem config, freshly initialised ValueNetwork)``, the same weights every call (a
    test's untrained network must not depend on which tests ran before it in its process)."""
    cfg = train_config(problem, overrides)
    torch.manual_seed(seed)
    model = build_network(cfg["problem"], cfg["neural"]["model"])
    if dtype is not None:
        model = model.to(dtype)
    return cfg["problem"], model
