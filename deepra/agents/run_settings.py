"""The keys a ``train_agent`` config may hold, and the checks a run makes before it starts.

:func:`check_config` is what :class:`~deepra.agents.train.Trainer` runs first: unknown keys
in any node, the agent node (built as :class:`~deepra.agents.sac.SACConfig`), then the values
of the ``train`` node, each a ``ValueError`` that names the key.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from deepra.agents.sac import SACConfig
from deepra.config import SOLVE_GRID_KEYS, check_keys
from deepra.filter import FILTER_KEYS

TOP = SOLVE_GRID_KEYS | {"env", "method", "value", "filter", "agent", "train", "resume"}
METHOD = {"name", "filter"}
VALUE = {"source", "path", "delta"}
FILTER = FILTER_KEYS
TRAIN = {
    "seed",
    "total_steps",
    "seed_steps",
    "updates_per_step",
    "buffer_size",
    "buffer_action",
    "intervention_penalty",
    "checkpoint_every",
    "log_every",
    "device",
    "threads",
}
# config keys a resumed run may change (they do not change what is computed)
RESUMABLE = {
    "resume",
    "progress",
    "train.total_steps",
    "train.checkpoint_every",
    "train.log_every",
    "train.threads",
}
# keys added after checkpoints were written, with the value that reproduces the older runs:
# a checkpoint without one resumes when the run leaves it at that value
ADDED_KEYS = {"train.intervention_penalty": 0.0}
BUFFER_ACTIONS = ("executed", "nominal", "both")


def check_config(cfg: Mapping[str, Any]) -> SACConfig:
    """Check a ``train_agent`` config (``hydra`` already dropped); returns its agent node."""
    check_keys(cfg, TOP, "the train_agent config")
    for node, known in (("method", METHOD), ("value", VALUE), ("filter", FILTER)):
        check_keys(cfg[node], known, node)
    check_keys(cfg["train"], TRAIN, "train")
    tcfg = cfg["train"]
    agent = SACConfig.from_config(cfg["agent"])
    if tcfg["buffer_action"] not in BUFFER_ACTIONS:
        raise ValueError(
            f"train.buffer_action must be one of {BUFFER_ACTIONS}, got {tcfg['buffer_action']!r}"
        )
    penalty = tcfg.get("intervention_penalty", 0.0)
    if isinstance(penalty, bool) or not isinstance(penalty, (int, float)) or penalty < 0:
        raise ValueError(f"train.intervention_penalty must be a number >= 0, got {penalty!r}")
    for key in ("total_steps", "checkpoint_every", "log_every", "updates_per_step"):
        if int(tcfg[key]) < (0 if key == "updates_per_step" else 1):
            raise ValueError(f"train.{key} must be positive, got {tcfg[key]}")
    if int(tcfg["seed_steps"]) < 0:
        raise ValueError(f"train.seed_steps must be >= 0, got {tcfg['seed_steps']}")
    return agent
