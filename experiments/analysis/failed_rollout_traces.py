"""Where the grid filter's failed and late adversarial rollouts go: replayed from a
filter_rollouts ``starts.csv`` with the same filter, policies and adversarial disturbance,
per policy the failures, how many of them left the grid's velocity box first, the fastest
spin, the angle and time of the first unsafe step and the lowest filtered value; then the
deadline misses: which of the target box's bounds each end state breaks and by how much, and
when the filtered value ``V - delta`` first went below 0.

    python -m experiments.analysis.failed_rollout_traces \\
        experiments/results/safety_at_scale/rollouts/run_adversarial_4x1000/starts.csv \\
        > experiments/results/safety_at_scale/rollouts/failed_traces.md

The filter is Table 1's reach-avoid filter (the overrides below, as in
``conf/experiment/reproduce_cpu_racbf.yaml``); extra Hydra overrides follow ``--``.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path

import numpy as np
import torch

from experiments.analysis.common import REPO_ROOT, parser

TABLE1_RACBF = [
    "method=sac_racbf",
    "problem=cartpole_resolved",
    "filter=lookahead",
    "filter.margin_band=0.01",
    "dense_end={span:0.5,n_times:101}",
    "value.delta=0.05",
]
STATE = ("x", "theta", "xdot", "thetadot")


def main(argv: list[str] | None = None) -> int:
    from deepra.config import app_config
    from deepra.envs.batch import EnvBatch
    from deepra.envs.cartpole_env import CartpoleSwingupEnv
    from deepra.filter.filter import filter_from_config
    from deepra.filter.rollouts import make_policy
    from deepra.problem import problem_from_config
    from deepra.sources import load_value

    p = parser(__doc__)
    p.add_argument("starts", type=Path, help="a filter_rollouts starts.csv")
    p.add_argument("--duration", type=float, default=10.0, help="seconds to the deadline")
    p.add_argument("overrides", nargs="*", help="Hydra overrides of the train_agent config")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    with args.starts.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    cfg = app_config("train_agent", [*TABLE1_RACBF, *args.overrides])
    problem = problem_from_config(cfg["problem"])
    value, _ = load_value(cfg, REPO_ROOT, problem)
    filt = filter_from_config(problem.dynamics, value, cfg["filter"])
    grid = cfg["problem"]["grid"]
    vmax = [float(grid["hi"][2]), float(grid["hi"][3])]
    steps = round(args.duration / 0.01)
    extra = f" plus {' '.join(args.overrides)}" if args.overrides else ""
    print(f"Replayed from {args.starts} with the filter of {' '.join(TABLE1_RACBF[2:])}{extra} "
          f"(problem {cfg['problem']['name']}, mode {problem.mode.value}), adversarial d at the "
          f"bound; grid box |xdot| <= {vmax[0]:g}, |thetadot| <= {vmax[1]:g}.\n")  # fmt: skip
    print("| policy | rollouts | failed | of them left the velocity box first | median fastest "
          "|thetadot| | theta at failure (min / median / max) | time of failure, s (min / "
          "median / max) | median lowest V - delta |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    misses = []
    for pol in dict.fromkeys(r["policy"] for r in rows):
        mine = [r for r in rows if r["policy"] == pol]
        starts = np.array([[float(r[k]) for k in STATE] for r in mine])
        env = CartpoleSwingupEnv(problem=problem, episode_steps=steps, disturbance="adversarial")
        batch = EnvBatch(env, len(starts), seed=0)
        batch.reset(states=starts)
        policy = make_policy(pol, problem, np.random.default_rng(0))
        z, n = batch.z, len(starts)
        fastest, lowest = np.abs(z[:, 3]), np.full(n, math.inf)
        first, at = np.full(n, -1), np.zeros((n, 4))
        below = np.full(n, -1)  # the first step with V - delta < 0
        left = np.zeros(n, dtype=bool)  # left the box before (or at) the first unsafe step
        for k in range(steps):
            tau = batch.time_to_go
            out = filt.filter_batch(torch.as_tensor(z), tau, torch.as_tensor(policy(z, k)))
            v = out.value.numpy()
            lowest = np.minimum(lowest, v)
            below[(below < 0) & (v < 0)] = k
            res = batch.step(out.action.numpy(), out.grad.numpy())
            z = res.z
            fastest = np.maximum(fastest, np.abs(z[:, 3]))
            outside = (np.abs(z[:, 2]) > vmax[0]) | (np.abs(z[:, 3]) > vmax[1])
            left |= outside & (first < 0)
            new = res.unsafe & (first < 0)
            first[new], at[new] = k, z[new]
        misses.append((pol, z[~res.in_target], below[~res.in_target]))
        f = first >= 0
        if not f.any():
            print(f"| {pol} | {n} | 0 | - | - | - | - | - |")
            continue
        q = lambda a: " / ".join(f"{v:.2f}" for v in np.percentile(a, [0, 50, 100]))  # noqa: E731
        print(f"| {pol} | {n} | {int(f.sum())} | {int((f & left).sum())} | "
              f"{np.median(fastest[f]):.2f} | {q(at[f, 1])} | {q((first[f] + 1) * 0.01)} | "
              f"{np.median(lowest[f]):.2f} |")  # fmt: skip
    print_misses(misses, problem.target)
    return 0


def print_misses(misses: list[tuple[str, np.ndarray, np.ndarray]], target) -> None:
    """The misses table: per policy, how many end states break each bound of a box target
    (periodic coordinates measured on the circle), the median and largest excess, and when ``V - delta``
    first went below 0 (s into the rollout; median over the misses)."""
    from deepra.sets import Box

    if not isinstance(target, Box):
        print(f"\nThe target is not a box ({type(target).__name__}): no per-bound misses.")
        return
    lo = np.array([-math.inf if v is None else v for v in target.lo])
    hi = np.array([math.inf if v is None else v for v in target.hi])
    print("\n| policy | missed | breaks " + " / ".join(STATE) + " | median excess, largest ("
          "per bound) | first V - delta < 0, s (median) |")  # fmt: skip
    print("|---|---|---|---|---|")
    for pol, ends, below in misses:
        if not len(ends):
            print(f"| {pol} | 0 | - | - | - |")
            continue
        z = ends.copy()
        for i in target.periodic:  # measured from the arc's centre, on the circle
            mid = (lo[i] + hi[i]) / 2
            z[:, i] = mid + (z[:, i] - mid + math.pi) % (2 * math.pi) - math.pi
        excess = np.maximum(lo - z, z - hi).clip(min=0)
        broke = excess > 0
        cells = [f"{np.median(e[b]):.3f}, {e[b].max():.3f}" if b.any() else "-"
                 for e, b in zip(excess.T, broke.T, strict=True)]  # fmt: skip
        t = np.median(below[below >= 0]) * 0.01 if (below >= 0).any() else math.nan
        print(f"| {pol} | {len(ends)} | {' / '.join(str(int(c)) for c in broke.sum(0))} | "
              f"{' / '.join(cells)} | {t:.2f} |")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
