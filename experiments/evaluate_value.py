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
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from deepra.config import check_keys, original_cwd, resolve_path, run_app
from deepra.neural.certify import certify
from deepra.neural.metrics import mean_over_times, truth_and_evaluator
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
    "dense_end",
    "cache_dir",
    "progress",
    "eval",
    "figure",
    "certify",
}
CERTIFY = {
    "enabled",
    "n_calibrate",
    "n_verify",
    "beta",
    "times",
    "dt",
    "disturbance",
    "seed",
    "n_volume",
    "save",
    "criterion",
}


def run(
    cfg: DictConfig | Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
) -> dict[str, Any]:
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    plain.pop("hydra", None)
    check_keys(plain, TOP_LEVEL_KEYS, "the evaluate_value config")
    ccfg = dict(plain.get("certify") or {"enabled": False})
    check_keys(ccfg, CERTIFY, "certify")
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
    truth, truth_from, evaluator = truth_and_evaluator(
        plain, problem, resolve_path(plain["cache_dir"], base_dir), bool(plain["progress"])
    )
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
    if ccfg.get("enabled"):
        try:
            summary["certificate"] = run_certification(
                learned, truth, problem, problem_cfg, ccfg, evaluator, output_dir
            )
        except RuntimeError as e:  # the certified set is (nearly) empty: say so, keep the rest
            summary["certification_failed"] = str(e)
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
    if "certification_failed" in summary:
        print(f"[evaluate_value] no certificate: {summary['certification_failed']}")
    if "certificate" in summary:
        c = summary["certificate"]
        print(
            f"[evaluate_value] rollout check from V >= 0: {c['calibration_failures']} failures, "
            f"{c['calibration_misses']} misses in {c['n_calibrate']} rollouts"
        )
        if c["note"]:
            print(
                f"[evaluate_value] delta {c['delta']:.4g} ({c['criterion']}) leaves no "
                f"certified set: {c['note']}"
            )
        else:
            print(
                f"[evaluate_value] certified delta {c['delta']:.4g} ({c['criterion']}): "
                f"{c['verify_violations']} violations in {c['n_verify']} fresh rollouts from "
                f"V >= delta, so the violation rate there is <= {100 * c['eps']:.3g} % with "
                f"confidence {1 - c['beta']:g}; V >= delta keeps "
                f"{100 * c['true_safe_kept']:.1f} % of the true safe set "
                f"(false-safe {100 * c['false_safe']:.3f} % of all states)"
            )
    sys.stdout.flush()
    return summary


def run_certification(
    learned: NeuralValue,
    truth: Any,
    problem: Any,
    problem_cfg: Mapping[str, Any],
    ccfg: Mapping[str, Any],
    evaluator: Any,
    output_dir: Path,
) -> dict[str, Any]:
    """The scenario-based level ``delta`` (deepra/neural/certify.py), the metrics of
    ``V - delta`` against the truth, and (``save``) the network with its ``delta``."""
    base = learned.with_delta(0.0)
    lo, hi = evaluator.lo, evaluator.hi
    t0 = time.perf_counter()
    cert = certify(
        base,
        problem,
        lo,
        hi,
        times=ccfg["times"],
        n_calibrate=int(ccfg["n_calibrate"]),
        n_verify=int(ccfg["n_verify"]),
        beta=float(ccfg["beta"]),
        dt=float(ccfg["dt"]),
        disturbance=ccfg["disturbance"],
        seed=int(ccfg["seed"]),
        truth=truth,
        n_volume=int(ccfg["n_volume"]),
        criterion=ccfg.get("criterion", "reach_avoid"),
    )
    out = cert.to_dict()
    out["seconds"] = time.perf_counter() - t0
    certified = base.with_delta(cert.delta)
    per_time = evaluator.per_time(certified)
    out["metrics"] = per_time
    out["metrics_mean"] = {k: mean_over_times(v) for k, v in per_time.items()}
    if ccfg["save"]:
        out["value"] = str(certified.save(output_dir / "value_certified.pt", problem_cfg).resolve())
    return out


@hydra.main(config_path="../conf", config_name="evaluate_value", version_base=None)
def main(cfg: DictConfig) -> None:
    run_app(run, cfg)


if __name__ == "__main__":
    main()
