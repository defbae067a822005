"""IoU of a network's V >= 0 against the authors' 51^4 grid near the deadline, on uniform
states and on states around the target (where the early reach sets live).

    python experiments/results/neural_cartpole/short_runs/probe.py RUN_DIR/value.pt ...

The grid truth comes from the solver cache (`make solve-grid ARGS=problem=cartpole` solves
it once). 400,000 uniform states in the grid box and 200,000 in the target box grown to
7 times its size (the sampler's near_target_margin 3), both from seed 0.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from deepra.grid.io import solve_from_config
from deepra.neural.value import NeuralValue

ROOT = Path(__file__).resolve().parents[4]
TAUS = (0.4, 0.8, 1.2, 1.6)


def main(paths: list[str]) -> None:
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose("solve_grid", overrides=["problem=cartpole"])
    truth, _, _ = solve_from_config(OmegaConf.to_container(cfg, resolve=True), ROOT, False)
    gen = torch.Generator().manual_seed(0)
    lo = torch.tensor([-1.9, -torch.pi, -10.0, -10.0], dtype=torch.float64)
    hi = -lo
    uniform = lo + (hi - lo) * torch.rand(400_000, 4, generator=gen, dtype=torch.float64)
    centre = torch.tensor([-0.95, torch.pi, 0.0, 0.0], dtype=torch.float64)
    half = 7 * torch.tensor([0.15, 0.25, 0.1, 0.25], dtype=torch.float64)
    near = centre + half * (2 * torch.rand(200_000, 4, generator=gen, dtype=torch.float64) - 1)
    print("| run | states | " + " | ".join(f"IoU tau={t}" for t in TAUS) + " | max V, tau=1.6 |")
    print("|---|---|" + "---|" * (len(TAUS) + 1))
    for path in paths:
        learned = NeuralValue.load(path)
        for name, xs in (("uniform", uniform), ("near target", near)):
            ious = []
            for tau in TAUS:
                a, b = learned.value(xs, -tau) >= 0, truth.value(xs, -tau) >= 0
                ious.append(float((a & b).sum()) / max(1.0, float((a | b).sum())))
            vmax = float(learned.value(xs, -1.6).max())
            run = Path(path).parent.name
            print(
                f"| {run} | {name} | " + " | ".join(f"{v:.3f}" for v in ious) + f" | {vmax:.2f} |"
            )


if __name__ == "__main__":
    main(sys.argv[1:])
