"""Adding a system, end to end: a user's own dynamics through every part of deepra.

    python experiments/add_a_system.py                      # ~2 min on one free core
    python experiments/add_a_system.py --iterations 500     # a quick look (a poor network)

The system is ``DampedCart`` in ``experiments/my_systems.py``, a module deepra has never heard
of. The script builds the problem in Python, then:

1. solves it on a grid (WENO5, Lax-Friedrichs, TVD-RK3) and saves the artifact;
2. learns ``V`` with ``deepra.neural.train`` (the trainer of ``make train-value``), scored
   against the grid value;
3. certifies the learned value: the level ``delta`` above which its own optimal control was
   seen to keep every rollout safe, with a Clopper-Pearson bound on the rest;
4. filters a reckless nominal policy with both values and rolls it out in the model;
5. reloads both saved files in a fresh process, with nothing registered.

It writes ``walkthrough.json`` (every number it prints) into ``--out``. The same system is
reachable from Hydra as ``problem=damped_cart`` (``conf/problem/damped_cart.yaml``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

# my_systems lives beside this script: on the path of every script run from experiments/
from my_systems import DampedCart

from deepra.filter import SafetyFilter
from deepra.grid import Grid, SolverSettings, solve
from deepra.grid.io import save
from deepra.neural import train
from deepra.neural.certify import certify
from deepra.problem import ReachAvoidProblem
from deepra.sets import Box
from deepra.value import ShiftedValue, ValueFunction

HERE = Path(__file__).resolve().parent


def build_problem() -> tuple[ReachAvoidProblem, Grid]:
    """The problem and the grid, in Python: no config file, no registry."""
    problem = ReachAvoidProblem(
        dynamics=DampedCart(drag=0.5, u_max=1.0, d_max=0.05),
        target=Box(lo=(-0.25, -0.25), hi=(0.25, 0.25)),  # at rest near the middle
        failure=~Box(lo=(-1.0, None), hi=(1.0, None)),  # off the rail: |x| > 1
        horizon=2.0,
        mode="tube",
        failure_closed=True,  # |x| = 1 exactly counts as a failure too
    )
    grid = Grid.from_bounds(lo=(-1.5, -2.0), hi=(1.5, 2.0), shape=(101, 101))
    return problem, grid


def rollout(
    problem: ReachAvoidProblem, value: ValueFunction | None, x0: list[float], dt: float = 0.01
) -> dict[str, float]:
    """From ``x0`` with the full horizon to go: a nominal policy that pushes right as hard as
    it can (it drives the cart off the rail unless stopped), filtered by ``value`` (none:
    unfiltered). Outcome: failed, at base at the deadline (``l >= 0``), steps changed."""
    dyn = problem.dynamics
    filt = SafetyFilter(dyn, value, alpha=5.0) if value is not None else None
    x = torch.tensor(x0, dtype=torch.float64)
    steps, failed, interventions = round(problem.horizon / dt), False, 0
    for k in range(steps):
        u = [1.0]
        if filt is not None:
            r = filt(x.numpy(), problem.horizon - k * dt, u)
            u, interventions = list(r.action), interventions + int(r.intervened)
        x = dyn.rk4_step(x, torch.tensor(u, dtype=torch.float64), None, dt)
        failed |= bool(problem.safety_function(x) < 0)
    final_l = float(problem.target.signed_distance(x))  # >= 0: at base at the deadline
    return {
        "failed": failed,
        "at_base": final_l >= 0,
        "final_l": final_l,
        "interventions": interventions,
    }


RELOAD = """
import sys, torch
from deepra.grid.io import load
from deepra.neural.value import NeuralValue
x = torch.tensor([[0.5, 0.0]], dtype=torch.float64)
g, n = load(sys.argv[1]), NeuralValue.load(sys.argv[2])
print(type(g.problem.dynamics).__module__, float(g.value(x, -2.0)), float(n.value(x, -2.0)))
"""


def main(out: Path, iterations: int, n_certify: int, seed: int) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    problem, grid = build_problem()
    report: dict = {"problem": problem.to_config()}

    # 1. The grid value: ground truth for everything below.
    t0 = time.perf_counter()
    times = torch.linspace(-problem.horizon, 0.0, 41).tolist()
    truth = solve(problem, grid, times, SolverSettings(compile=False), progress=False)
    grid_file = save(truth, out / "grid_value.pt")
    safe_share = float((truth.at_time(-2.0) >= 0).double().mean())
    report["grid"] = {"seconds": time.perf_counter() - t0, "safe_share_t-2": safe_share}
    print(f"[1 grid]   {grid.describe()}: {safe_share:.0%} of the grid is back at base in 2 s")

    # 2. The learned value, scored against the grid on the way (TensorBoard in its run dir).
    t0 = time.perf_counter()
    learned = train(
        problem,
        recipe="small",
        grid=grid,
        truth=truth,
        output_dir=out / "train_value",
        name="damped_cart",
        train={"iterations": iterations, "seed": seed, "progress": False, "threads": 1},
        curriculum={"pretrain_iterations": iterations // 12, "widen_iterations": iterations // 3},
    )
    summary = learned.metadata["summary"]
    iou = summary["metrics_mean"]["states"]["iou"]
    fs = summary["metrics_mean"]["states"]["false_safe"]
    report["neural"] = {"seconds": time.perf_counter() - t0, "iou": iou, "false_safe": fs}
    print(
        f"[2 neural] {iterations} iterations: IoU {iou:.3f} against the grid, false-safe {fs:.2%}"
    )

    # 3. Certify it: the level delta whose superlevel set is empirically safe.
    cert = certify(
        learned, problem, grid.lo, grid.hi, times=[-2.0, -1.5, -1.0, -0.5], n_calibrate=n_certify,
        n_verify=n_certify, dt=0.02, seed=seed, truth=truth, criterion="safety",
    )  # fmt: skip
    report["certificate"] = cert.to_dict()
    print(
        f"[3 cert]   delta {cert.delta:.4f}: {cert.verify_violations} of {cert.n_verify} "
        f"rollouts unsafe, eps <= {cert.eps:.2%} at confidence {1 - cert.beta:.1%}; keeps "
        f"{cert.true_safe_kept:.0%} of the true safe set"
    )

    # 4. Filter a reckless policy with either value; the filter never asks which it got.
    start = [-0.5, 1.0]  # left of base, already moving right at 1 m/s
    rows = {
        "unfiltered": rollout(problem, None, start),
        "grid filter": rollout(problem, truth, start),
        "learned filter (V - delta)": rollout(problem, ShiftedValue(learned, cert.delta), start),
    }
    report["filter"] = rows
    for name, r in rows.items():
        print(
            f"[4 filter] {name:27s} failed {r['failed']!s:5s} at base at the deadline "
            f"{r['at_base']!s:5s} (l = {r['final_l']:+.3f}) "
            f"interventions {r['interventions']}"
        )

    # 5. A fresh process reloads both files from their import paths alone.
    net_file = learned.metadata["path"]
    res = subprocess.run(
        [sys.executable, "-c", RELOAD, str(grid_file), net_file],
        capture_output=True, text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(HERE)},
    )  # fmt: skip
    if res.returncode != 0:
        raise RuntimeError(f"reloading the saved files failed:\n{res.stderr}")
    module, v_grid, v_net = res.stdout.split()
    report["reload"] = {"module": module, "grid": float(v_grid), "neural": float(v_net)}
    print(f"[5 reload] fresh process: {module}.DampedCart, V_grid {v_grid}, V_net {v_net}")

    (out / "walkthrough.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, default=Path("outputs/add_a_system"), help="output dir")
    p.add_argument("--iterations", type=int, default=6000, help="training iterations")
    p.add_argument("--certify", type=int, default=500, help="certification rollouts per stage")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    main(a.out, a.iterations, a.certify, a.seed)
