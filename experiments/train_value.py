"""Train a DeepReach-style neural value function (SIREN, VI-residual loss) for a problem.

    python experiments/train_value.py problem=double_integrator neural=cpu   # ~1 min, CPU
    python experiments/train_value.py                                        # cartpole, GPU recipe
    python experiments/train_value.py hydra.run.dir=outputs/run1 resume=true # continue run1

Config: conf/train_value.yaml, conf/neural/*.yaml, conf/problem/*.yaml. Writes into the run
dir: ``checkpoint.pt`` (every ``neural.train.checkpoint_every`` iterations and on
SIGINT/SIGTERM), ``value.pt`` (the trained network, ``NeuralValue.load``), ``tensorboard/``
(loss terms, curriculum time, learning rate, eval metrics, level-set images),
``zero_level_sets.png`` (learned vs truth) and ``summary.json``. Never prompts. An
interrupted run exits with status 130 after saving; rerun with ``resume=true`` in the same
run dir to continue it exactly.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from deepra.config import check_keys, original_cwd, resolve_path, run_app
from deepra.neural.metrics import mean_over_times, truth_and_evaluator
from deepra.neural.train import CHECKPOINT, NeuralConfig, Trainer
from deepra.problem import problem_from_config

TOP_LEVEL_KEYS = {
    "problem",
    "neural",
    "resume",
    "truth",
    "solver",
    "n_times",
    "dense_end",
    "cache_dir",
    "eval",
    "figure",
}
RESUME = (False, True, "auto")


def run(
    cfg: DictConfig | Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
    callback: Any = None,
) -> dict[str, Any]:
    """The app: validate, load the truth, train (or resume), evaluate, write outputs.

    ``callback(trainer)`` runs after every iteration (tests use it to send a signal).
    """
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    plain.pop("hydra", None)
    check_keys(plain, TOP_LEVEL_KEYS, "the train_value config")
    resume = plain["resume"]
    if resume not in RESUME:
        raise ValueError(f"resume must be one of {RESUME}, got {resume!r}")
    problem_cfg = plain["problem"]
    problem = problem_from_config(problem_cfg)
    neural = NeuralConfig.from_config(plain["neural"])  # every recipe error before any work
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    checkpoint = output_dir / CHECKPOINT
    if resume is True and not checkpoint.is_file():
        raise ValueError(f"resume=true but there is no checkpoint at {checkpoint}")
    if resume is False and checkpoint.is_file():
        raise ValueError(
            f"{output_dir} already holds a checkpoint: pass resume=true to continue it, "
            "or choose another run dir"
        )

    name = problem_cfg.get("name", type(problem.dynamics).__name__)
    truth, truth_from, evaluator = truth_and_evaluator(
        plain, problem, resolve_path(plain["cache_dir"], base_dir), neural.train.progress
    )
    trainer = Trainer(problem_cfg, neural, output_dir, evaluator)
    if checkpoint.is_file():
        trainer.resume(checkpoint)
        print(f"[train_value] resuming {checkpoint} at iteration {trainer.iteration}")
    m = neural.model
    print(
        f"[train_value] problem {name}: {problem.dynamics!r}, mode {problem.mode.value}, "
        f"horizon {problem.horizon:g} s; SIREN {m.depth}x{m.width} (omega_0 {m.omega_0:g}, "
        f"input {m.input}, boundary {m.boundary}); {neural.train.iterations} iterations of "
        f"{neural.sampling.batch_size} points on {trainer.device}; truth: {truth_from}"
    )
    sys.stdout.flush()
    result = trainer.fit(callback=callback)
    summary: dict[str, Any] = {
        "problem": name,
        "truth": truth_from,
        **{k: v for k, v in result.items() if k != "metrics"},
    }
    if result["interrupted"]:
        print(
            f"[train_value] stopped by {result['signal']} at iteration {result['iterations']}; "
            f"checkpoint {result['checkpoint']} (rerun with resume=true to continue)"
        )
        (output_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        return summary

    value = trainer.value()
    per_time = evaluator.per_time(value)
    summary["metrics"] = per_time
    summary["metrics_mean"] = {k: mean_over_times(v) for k, v in per_time.items()}
    png = output_dir / "zero_level_sets.png"
    fig = evaluator.figure(value, title=f"{name}: learned vs truth")
    fig.savefig(png, dpi=120)
    summary["figure"] = str(png.resolve())
    (output_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"[train_value] {result['iterations']} iterations, {result['train_seconds']:.1f} s of "
        f"training ({result['iterations_per_second']:.1f} it/s, "
        f"{result['points_per_second']:.3g} points/s, {result['threads']} CPU threads)"
    )
    for where, ms in summary["metrics_mean"].items():
        if ms:
            print(
                f"[train_value] {where}: IoU {ms['iou']:.4f}, MSE {ms['mse']:.3g}, "
                f"false-safe {100 * ms['false_safe']:.2f} %, "
                f"false-unsafe {100 * ms['false_unsafe']:.2f} % (mean over {len(per_time[where])} times)"
            )
    print(f"[train_value] value {result['value']}")
    print(f"[train_value] figure {png}")
    return summary


@hydra.main(config_path="../conf", config_name="train_value", version_base=None)
def main(cfg: DictConfig) -> None:
    summary = run_app(run, cfg)
    if summary["interrupted"]:
        sys.exit(130)


if __name__ == "__main__":
    main()
