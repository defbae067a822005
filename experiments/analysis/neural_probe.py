"""IoU of a network's V >= 0 against the authors' 51^4 grid near the deadline, on uniform
states and on states around the target (where the early reach sets live).

    python -m experiments.analysis.neural_probe RUN_DIR/value.pt ...

The runs it was written for are in ``experiments/results/archive/neural_cartpole/short_runs/``
(their README). The grid truth comes from the solver cache (`make solve-grid
ARGS=problem=cartpole` solves it once; this script solves it itself if it is missing).
400,000 uniform states in the grid box and 200,000 in the target box grown to 7 times its
size (the sampler's near_target_margin 3), both from seed 0. Markdown on stdout.
"""

from __future__ import annotations

from pathlib import Path

import torch

from deepra.config import app_config
from deepra.grid.io import solve_from_config
from deepra.neural.value import NeuralValue
from experiments.analysis.common import add_base_dir, parser

TAUS = (0.4, 0.8, 1.2, 1.6)


def main(paths: list[Path], base_dir: Path) -> None:
    truth, _, _ = solve_from_config(app_config("solve_grid", ["problem=cartpole"]), base_dir, False)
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
    p = parser(__doc__)
    p.add_argument("values", nargs="+", type=Path, metavar="VALUE.pt", help="networks to probe")
    add_base_dir(p)
    a = p.parse_args()
    main(a.values, a.base_dir)
