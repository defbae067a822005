"""Train SAC on the modified cartpole, optionally behind the safety filter (conf/train_agent.yaml).

    python experiments/train_agent.py                                   # SAC-RACBF, agent=small
    python experiments/train_agent.py method=sac_cbf train.seed=23
    python experiments/train_agent.py -m method=sac,sac_cbf,sac_racbf,sac_racbf_noreset \\
        train.seed=13,23,33,43,53                                       # the paper's sweep
    python experiments/train_agent.py agent=paper problem=cartpole      # the paper's setting
    python experiments/train_agent.py hydra.run.dir=<run dir> resume=true

Writes into the Hydra run dir: ``episodes.csv`` (one row per episode), ``losses.csv``,
TensorBoard events in ``tb/``, ``checkpoint.pt`` (every ``train.checkpoint_every`` steps, at
the end, and on SIGINT/SIGTERM), ``actor.pt`` (the final policy), ``config.yaml`` and
``summary.json``. ``experiments/aggregate.py`` turns a sweep into Table 1 and Figs. 3-4.
Never prompts.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from deepra.agents.train import Trainer, train
from deepra.config import original_cwd, run_app


def run(
    cfg: DictConfig | Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
    callback: Callable[[Trainer], None] | None = None,
) -> dict:
    """The app's logic: one training run; returns its summary (also in ``summary.json``)."""
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    plain.pop("hydra", None)
    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    return train(plain, output_dir, base_dir, callback=callback)


@hydra.main(config_path="../conf", config_name="train_agent", version_base=None)
def main(cfg: DictConfig) -> None:
    run_app(run, cfg)


if __name__ == "__main__":
    main()
