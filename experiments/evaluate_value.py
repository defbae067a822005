"""Compare a trained neural value function with a truth: MSE, IoU, false-safe, false-unsafe.

    python experiments/evaluate_value.py problem=double_integrator value=outputs/.../value.pt

Config: conf/evaluate_value.yaml. Writes ``metrics.json`` (per time, on sampled states and on
the figure's slice) and ``zero_level_sets.png`` (learned vs truth) into the run dir, and
prints a table. Never prompts.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from deepra.neural.metrics import evaluator_from_config, load_truth, mean_over_times
from deepra.neural.value import NeuralValue
from deepra.problem import problem_from_config

TOP_LEVEL_KEYS = {
    "problem",
    "value",
    "delta",
    "device",
    "truth",
    "solver",
    "n_times",
    "cache_dir",
    "progress",
    "eval",
    "figure",
}


def original_cwd() -> Path:
    try:
        return Path(hydra.utils.get_original_cwd())
    except ValueError:  # not inside a Hydra app (a test calling run() directly)
        return Path.cwd()


def resolve_path(path: str | os.PathLike, base: str | os.PathLike) -> Path:
    p = Path(os.path.expanduser(str(path)))
    return p if p.is_absolute() else Path(base) / p


def run(
    cfg: DictConfig | Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
) -> dict[str, Any]:
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    plain.pop("hydra", None)
    unknown = set(plain) - TOP_LEVEL_KEYS
    if unknown:
        raise ValueError(
            f"unknown key(s) {sorted(unknown)} in the evaluate_value config; "
            f"known: {sorted(TOP_LEVEL_KEYS)}"
        )
    if plain["truth"].get("source") == "none":
        raise ValueError("evaluate_value needs a truth: truth.source=grid or file")
    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    problem_cfg = plain["problem"]
    problem = problem_from_config(problem_cfg)
    device = plain["device"]
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    path = resolve_path(plain["value"], base_dir)
    learned = NeuralValue.load(path, problem=problem_cfg, device=device, delta=plain["delta"])
    truth, truth_from = load_truth(
        plain["truth"],
        problem_cfg,
        plain["solver"],
        plain["n_times"],
        resolve_path(plain["cache_dir"], base_dir),
        bool(plain["progress"]),
    )
    evaluator = evaluator_from_config(truth, problem, problem_cfg, plain["eval"], plain["figure"])
    per_time = evaluator.per_time(learned)
    name = problem_cfg.get("name", type(problem.dynamics).__name__)
    png = output_dir / "zero_level_sets.png"
    evaluator.figure(learned, title=f"{name}: {path.name} (delta {learned.delta:g})").savefig(
        png, dpi=120
    )
    summary = {
        "problem": name,
        "value": str(path.resolve()),
        "delta": learned.delta,
        "truth": truth_from,
        "states": int(evaluator.states.shape[0]),
        "metrics": per_time,
        "metrics_mean": {k: mean_over_times(v) for k, v in per_time.items()},
        "figure": str(png.resolve()),
    }
    (output_dir / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"[evaluate_value] {learned!r} vs {truth_from}")
    for where, rows in per_time.items():
        print(f"[evaluate_value] on {where}:    t       IoU        MSE  false-safe  false-unsafe")
        for t, m in rows.items():
            print(
                f"    {float(t):8.3g}  {m['iou']:8.4f}  {m['mse']:9.3g}  {100 * m['false_safe']:9.3f} %"
                f"  {100 * m['false_unsafe']:9.3f} %"
            )
    print(f"[evaluate_value] figure {png}")
    sys.stdout.flush()
    return summary


@hydra.main(config_path="../conf", config_name="evaluate_value", version_base=None)
def main(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    run(cfg, HydraConfig.get().runtime.output_dir, original_cwd())


if __name__ == "__main__":
    main()
