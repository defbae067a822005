"""Trained actors behind a safety filter, without learning (conf/evaluate_agent.yaml).

    python experiments/evaluate_agent.py evaluate.actor=<run dir>/actor.pt \\
        method=sac_racbf problem=cartpole_resolved filter.lookahead_dt=0.01
    # at scale: 5 actors x 2,000 episodes in lockstep, 200 rows per actor
    python experiments/evaluate_agent.py 'evaluate.actor=[a.pt,b.pt,c.pt,d.pt,e.pt]' \\
        evaluate.episodes=2000 evaluate.envs=200 method=sac_racbf ...

Writes ``episodes.csv`` (one row per episode: unsafe, final state in the target, the final
distance to the target per state, reward, filter interventions and fallbacks) and
``summary.json`` into the Hydra run dir, and prints the summary.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from deepra.agents.evaluate import evaluate, evaluate_batch, rate_bounds, summarize
from deepra.agents.run_settings import TOP
from deepra.config import check_keys, original_cwd, resolve_path, run_app

EVALUATE = {"actor", "episodes", "envs", "seed", "deterministic"}


def _shown(path: Path, base_dir: Path) -> str:
    try:
        return str(Path(path).resolve().relative_to(Path(base_dir).resolve()))
    except ValueError:
        return str(path)


def run(
    cfg: DictConfig | Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
) -> dict:
    """The app's logic: evaluate, write the CSV and the summary, return the summary."""
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    plain.pop("hydra", None)
    check_keys(plain, TOP | {"evaluate"}, "the evaluate_agent config")
    ecfg = plain.pop("evaluate")
    check_keys(ecfg, EVALUATE, "evaluate")
    if not ecfg.get("actor"):
        raise ValueError("evaluate.actor is required: the actor.pt of a train_agent run")
    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    given = ecfg["actor"]
    paths = [given] if isinstance(given, str | os.PathLike) else list(given)
    actors = [resolve_path(p, base_dir) for p in paths]
    envs = int(ecfg.get("envs") or 0)
    args = (int(ecfg["episodes"]), int(ecfg["seed"]), bool(ecfg["deterministic"]), base_dir)
    progress = bool(plain.get("progress", False))
    if envs > 0:
        rows = evaluate_batch(plain, actors, args[0], envs, *args[1:], progress=progress)
    elif len(actors) == 1:
        rows = evaluate(plain, actors[0], *args, progress=progress)
    else:
        raise ValueError("several actors need evaluate.envs > 0 (the lockstep evaluation)")
    shown = [_shown(a, base_dir) for a in actors]  # relative to the repo where inside it
    actor = shown[0] if len(shown) == 1 else shown
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    with (out / "episodes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary: dict[str, Any] = {"actor": actor}
    summary.update(method=plain["method"]["name"], **summarize(rows), **rate_bounds(rows))
    summary["problem"] = plain["problem"].get("name")
    summary["filter"] = plain["filter"]
    summary["dense_end"] = plain.get("dense_end")
    summary["value"] = plain.get("value")
    summary["disturbance"] = plain["env"].get("disturbance", "none")
    summary["evaluate"] = {k: ecfg.get(k) for k in ("episodes", "envs", "seed", "deterministic")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"[evaluate_agent] {summary['method']} on {summary['problem']}, {summary['episodes']} "
        f"episodes: {summary['pct_unsafe']:.1f} % unsafe (95 % bound "
        f"{summary['pct_unsafe_upper95']:.3f} %), {summary['pct_in_target']:.1f} % "
        f"in target, 10 s reward {summary['reward_first_10s']:.1f}, "
        f"{summary['fallbacks_per_episode']:.0f} fallbacks per episode"
    )
    return summary


@hydra.main(config_path="../conf", config_name="evaluate_agent", version_base=None)
def main(cfg: DictConfig) -> None:
    run_app(run, cfg)


if __name__ == "__main__":
    main()
