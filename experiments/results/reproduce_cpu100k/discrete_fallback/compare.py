"""The training table of this README: each reach-avoid run with the bang-bang fallback (the
previous sweep, ``../bang_bang_fallback/runs/``) against the discrete-time fallback (the
current sweep, ``../runs/``), from their episodes.csv and summary.json.

    python experiments/results/reproduce_cpu100k/discrete_fallback/compare.py

A second table describes the misses (episodes not in the target at the deadline): how many
fall in the last half of each run, the largest distance beyond the box in the worst
coordinate, and which coordinate is the worst, over each method's three seeds.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
SWEEPS = {
    "bang-bang": HERE.parent / "bang_bang_fallback" / "runs",
    "best of 21": HERE.parent / "runs",
}
METHODS = ("sac_racbf", "sac_racbf_noreset")
SEEDS = (13, 23, 33)
DIMS = ("x", "theta", "xdot", "thetadot")


def misses(root: Path, method: str) -> str | None:
    """One row of the misses table for ``method``'s runs under ``root``."""
    late, worst, where, n = 0, 0.0, dict.fromkeys(DIMS, 0), 0
    for seed in SEEDS:
        path = root / f"{method}_seed{seed}" / "episodes.csv"
        if not path.is_file():
            return None
        rows = list(csv.DictReader(path.open()))
        for i, r in enumerate(rows):
            if int(r["in_target_final"]):
                continue
            dist = {d: float(r[f"dist_{d}"]) for d in DIMS}
            dim = max(dist, key=dist.get)
            n, late = n + 1, late + (i >= len(rows) - len(rows) // 2)
            worst, where[dim] = max(worst, dist[dim]), where[dim] + 1
    coords = ", ".join(f"{d} {k}" for d, k in where.items() if k)
    return f"| {n} | {late} | {worst:.3f} | {coords} |"


def main() -> None:
    print("| method | seed | fallback | end in target | unsafe | 10 s reward, last 10 "
          "| fallbacks / episode | episodes with min V < 0 | wall |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for method in METHODS:
        for seed in SEEDS:
            for name, root in SWEEPS.items():
                run = root / f"{method}_seed{seed}"
                if not (run / "episodes.csv").is_file():
                    continue
                rows = list(csv.DictReader((run / "episodes.csv").open()))
                last10 = [float(r["reward_first_10s"]) for r in rows[-10:]]
                summary = run / "summary.json"
                wall = json.loads(summary.read_text())["wall_s"] / 60 if summary.is_file() else None
                print(
                    f"| {method} | {seed} | {name} "
                    f"| {sum(int(r['in_target_final']) for r in rows)} / {len(rows)} "
                    f"| {sum(int(r['unsafe']) for r in rows)} | {sum(last10) / len(last10):.0f} "
                    f"| {sum(int(r['fallbacks']) for r in rows) / len(rows):.0f} "
                    f"| {sum(float(r['min_value']) < 0 for r in rows)} "
                    f"| {'-' if wall is None else f'{wall:.1f} min'} |"
                )
    print()
    print("| method | fallback | misses | in the last half | largest miss | worst coordinate |")
    print("|---|---|---|---|---|---|")
    for method in METHODS:
        for name, root in SWEEPS.items():
            row = misses(root, method)
            if row is not None:
                print(f"| {method} | {name} {row}")


if __name__ == "__main__":
    main()
