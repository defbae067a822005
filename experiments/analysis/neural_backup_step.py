"""How much of the true reach-avoid set one backup step keeps, applied to the grid truth.

    python -m experiments.analysis.neural_backup_step > experiments/results/archive/neural_cartpole/short_runs/backup_step.md

3,000 states drawn uniformly from the authors' grid's `V >= 0` at tau = 0.8 and 1.6 s; for
each step length and number of constant controls (evenly spaced in [-1, 1]),
`min{g, max{l, max_u V(x', tau - h)}}` with `x'` one RK4 step of length h, no disturbance.
The grid truth is the solver cache's (`make solve-grid ARGS=problem=cartpole` solves it once;
this script solves it itself if it is missing). Markdown on stdout.
"""

from __future__ import annotations

from pathlib import Path

import torch

from deepra.config import app_config
from deepra.grid.io import solve_from_config
from deepra.problem import problem_from_config
from experiments.analysis.common import add_base_dir, parser


def main(base_dir: Path) -> None:
    cfg = app_config("solve_grid", ["problem=cartpole"])
    truth, _, _ = solve_from_config(cfg, base_dir, False)
    prob = problem_from_config(cfg["problem"])
    gen = torch.Generator().manual_seed(0)
    lo = torch.tensor([-1.9, -torch.pi, -10.0, -10.0], dtype=torch.float64)
    print("| tau | h | controls | share of the true set kept |\n|---|---|---|---|")
    for tau in (0.8, 1.6):
        kept = []
        while sum(len(k) for k in kept) < 3000:
            x = lo + (-2 * lo) * torch.rand(200_000, 4, generator=gen, dtype=torch.float64)
            kept.append(x[truth.value(x, -tau) >= 0])
        x = torch.cat(kept)[:3000]
        for h in (0.1, 0.05, 0.02, 0.01):
            for n_u in (3, 11):
                best = None
                for u in torch.linspace(-1, 1, n_u, dtype=torch.float64):
                    xn = prob.dynamics.rk4_step(x, u.expand(len(x), 1), None, h)
                    v = truth.value(xn, -(tau - h))
                    best = v if best is None else torch.maximum(best, v)
                best = torch.minimum(
                    torch.maximum(best, prob.target_function(x)), prob.safety_function(x)
                )
                print(f"| {tau} | {h} | {n_u} | {float((best >= 0).double().mean()):.3f} |")


if __name__ == "__main__":
    p = parser(__doc__)
    add_base_dir(p)
    main(p.parse_args().base_dir)
