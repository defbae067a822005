"""How firm the reward ratios of the 5-seed sweeps are: per sweep and method, the 10 s reward
over the last 10 episodes against plain SAC's (``runs/sac_seed*``), with a bootstrap interval
over seeds, and how many runs ended on the upper plateau (last-10 mean >= 650). The sweeps are
sweep_compare's (``--results-dir``, ``--archive-dir`` as there); those with fewer than 5 seeds
per method are left out.

    python -m experiments.analysis.sweep_reward_spread \
        > experiments/results/reproduce_cpu100k/reward_spread.md

The interval resamples the 5 seeds of each arm (the method's and SAC's) with replacement,
20,000 times (numpy seed 0), and takes the 2.5 and 97.5 % quantiles of the ratio of means.
With 5 seeds per arm it is a rough interval, not a test. The last table pools the three
sweeps that ran both reach-avoid methods and compares the share of runs that ended on the
upper plateau with Fisher's exact test (two-sided).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from scipy.stats import fisher_exact

from experiments.analysis.common import ESCAPE as UPPER  # the upper plateau's 10 s reward
from experiments.analysis.common import METHODS, SEEDS, add_sweep_dirs, parser, sweeps

DRAWS = 20_000


def last10(run: Path) -> float:
    """Mean 10 s reward over the run's last 10 episodes."""
    rows = list(csv.DictReader((run / "episodes.csv").open()))
    return float(np.mean([float(r["reward_first_10s"]) for r in rows[-10:]]))


def seeds_of(root: Path, method: str) -> list[float] | None:
    """Last-10 rewards of ``method``'s 5 seeds under ``root`` (None unless all 5 ran)."""
    runs = [root / f"{method}_seed{s}" for s in SEEDS]
    if not all((r / "episodes.csv").is_file() for r in runs):
        return None
    return [last10(r) for r in runs]


def ratio_interval(a: list[float], b: list[float], rng: np.random.Generator) -> tuple[float, float]:
    """Bootstrap 95 % interval of ``mean(a) / mean(b)``, resampling each arm's seeds."""
    a_, b_ = np.asarray(a), np.asarray(b)
    ma = a_[rng.integers(0, len(a_), (DRAWS, len(a_)))].mean(1)
    mb = b_[rng.integers(0, len(b_), (DRAWS, len(b_)))].mean(1)
    lo, hi = np.quantile(ma / mb, [0.025, 0.975])
    return float(lo), float(hi)


def main(results_dir: Path, sweep_dirs: dict[str, Path]) -> None:
    rng = np.random.default_rng(0)
    sac = seeds_of(results_dir / "runs", "sac")
    if sac is None:
        raise SystemExit("runs/sac_seed{13..53}/episodes.csv are missing")
    print(f"Plain SAC, last 10 per seed: {', '.join(f'{v:.0f}' for v in sac)}; "
          f"mean {np.mean(sac):.1f}\n")  # fmt: skip
    print("| sweep | method | last 10 per seed | mean | ratio to SAC | 95 % interval "
          "| runs on the upper plateau |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    upper: dict[str, list[int]] = {m: [0, 0] for m in METHODS}
    for name, root in sweep_dirs.items():
        per_method = {m: seeds_of(root, m) for m in METHODS}  # each episodes.csv read once
        both = all(v is not None for v in per_method.values())
        for method, vals in per_method.items():
            if vals is None:
                continue
            lo, hi = ratio_interval(vals, sac, rng)
            n_up = sum(v >= UPPER for v in vals)
            if both:
                upper[method][0] += n_up
                upper[method][1] += len(vals)
            print(
                f"| {name} | {method} | {', '.join(f'{v:.0f}' for v in vals)} "
                f"| {np.mean(vals):.1f} | {np.mean(vals) / np.mean(sac):.3f} "
                f"| {lo:.3f} to {hi:.3f} | {n_up} of {len(vals)} |"
            )
    (a_up, a_n), (b_up, b_n) = upper["sac_racbf"], upper["sac_racbf_noreset"]
    _, p = fisher_exact([[a_up, a_n - a_up], [b_up, b_n - b_up]])
    print()
    print("| pooled over the sweeps with both methods | runs on the upper plateau |")
    print("|---|---|")
    print(f"| sac_racbf | {a_up} of {a_n} |")
    print(f"| sac_racbf_noreset | {b_up} of {b_n} |")
    print(f"| Fisher's exact test, two-sided | p = {p:.2f} |")


if __name__ == "__main__":
    p = parser(__doc__)
    add_sweep_dirs(p)
    a = p.parse_args()
    main(a.results_dir, sweeps(a.results_dir, a.archive_dir))
