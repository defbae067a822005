"""Train a DeepReach-style neural value function (SIREN, VI-residual loss) for a problem.

    python experiments/train_value.py problem=double_integrator neural=small   # ~1 min, CPU
    python experiments/train_value.py                                        # cartpole, deepreach_exact (GPU-sized)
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

import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from deepra.config import check_keys, original_cwd, resolve_path, run_app
from deepra.grid.io import GridSolve
from deepra.neural.metrics import truth_and_evaluator
from deepra.neural.runs import check_resume, finish_run, prepare_run
from deepra.neural.settings import NeuralConfig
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
    problem_cfg = plain["problem"]
    problem = problem_from_config(problem_cfg)
    neural = NeuralConfig.from_config(plain["neural"])  # every recipe error before any work
    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    checkpoint = check_resume(output_dir, resume)  # before the truth is solved

    name = problem_cfg.get("name", type(problem.dynamics).__name__)
    truth, truth_from, evaluator = truth_and_evaluator(
        plain, problem, resolve_path(plain["cache_dir"], base_dir), neural.train.progress
    )
    teacher = distill_teacher(plain, problem, neural, base_dir)
    trainer = prepare_run(problem_cfg, neural, output_dir, evaluator, resume, teacher)
    if trainer.iteration:
        print(f"[train_value] resuming {checkpoint} at iteration {trainer.iteration}")
    m = neural.model
    print(
        f"[train_value] problem {name}: {problem.dynamics!r}, mode {problem.mode.value}, "
        f"horizon {problem.horizon:g} s; SIREN {m.depth}x{m.width} (omega_0 {m.omega_0:g}, "
        f"input {m.input}, boundary {m.boundary}); {neural.train.iterations} iterations of "
        f"{neural.sampling.batch_size} points on {trainer.device}; truth: {truth_from}"
    )
    sys.stdout.flush()
    _, summary = finish_run(trainer, name, callback, extra={"truth": truth_from})
    if summary["interrupted"]:
        print(
            f"[train_value] stopped by {summary['signal']} at iteration {summary['iterations']}; "
            f"checkpoint {summary['checkpoint']} (rerun with resume=true to continue)"
        )
        return summary
    per_time = summary["metrics"]
    print(
        f"[train_value] {summary['iterations']} iterations, {summary['train_seconds']:.1f} s of "
        f"training ({summary['iterations_per_second']:.1f} it/s, "
        f"{summary['points_per_second']:.3g} points/s, {summary['threads']} CPU threads, "
        f"{summary['device']})"
    )
    for where, ms in summary["metrics_mean"].items():
        if ms:
            print(
                f"[train_value] {where}: IoU {ms['iou']:.4f}, MSE {ms['mse']:.3g}, "
                f"false-safe {100 * ms['false_safe']:.2f} %, "
                f"false-unsafe {100 * ms['false_unsafe']:.2f} % (mean over {len(per_time[where])} times)"
            )
    print(f"[train_value] value {summary['value']}")
    print(f"[train_value] figure {summary['figure']}")
    return summary


def distill_teacher(
    plain: Mapping[str, Any], problem: Any, neural: NeuralConfig, base_dir: Path
) -> Any:
    """The grid solve of ``curriculum.distill_grid`` (cached; None without a teacher, see
    ``NeuralConfig.uses_teacher``): the problem's grid box with that many nodes per axis, its
    solver and output times."""
    shape = neural.curriculum.distill_grid
    if not neural.uses_teacher:
        return None
    grid = dict(plain["problem"]["grid"])
    if len(shape) != len(grid["shape"]):
        raise ValueError(
            f"neural.curriculum.distill_grid needs {len(grid['shape'])} node counts (one per "
            f"axis of problem.grid), got {list(shape)}"
        )
    coarse = {**plain, "problem": {**plain["problem"], "grid": {**grid, "shape": list(shape)}}}
    value, path, cached = GridSolve.from_config(
        coarse, base_dir, neural.train.progress, problem
    ).run()
    how = "from the cache" if cached else "solved"
    print(f"[train_value] teacher: the grid solve on {list(shape)} nodes, {how}: {path}")
    return value


@hydra.main(config_path="../conf", config_name="train_value", version_base=None)
def main(cfg: DictConfig) -> None:
    summary = run_app(run, cfg)
    if summary["interrupted"]:
        sys.exit(130)


if __name__ == "__main__":
    main()
