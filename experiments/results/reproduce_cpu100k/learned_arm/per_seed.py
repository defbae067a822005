"""The learned arm's per-seed table (README): from each run's ``episodes.csv``.

    python experiments/results/reproduce_cpu100k/learned_arm/per_seed.py

Rows for the recertified level (``../runs/sac_racbf_learned_seed*``) and the first one
(``delta0541/runs/``): unsafe and in-target episodes, the 10 s reward over the last 10
episodes, and over all episodes the share of steps the filter changed, the fallbacks per
episode and the lowest ``V - delta``.
"""

from __future__ import annotations

import csv
import statistics
from pathlib import Path

HERE = Path(__file__).resolve().parent
SWEEPS = {"0.635": HERE.parent / "runs", "0.541 (`delta0541/`)": HERE / "delta0541" / "runs"}


def main() -> None:
    print(
        "| level | seed | unsafe | end in target | 10 s reward, last 10 | steps changed "
        "| fallbacks / episode | lowest V - delta |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for level, root in SWEEPS.items():
        for d in sorted(root.glob("sac_racbf_learned_seed*")):
            with (d / "episodes.csv").open(newline="") as fh:
                rows = list(csv.DictReader(fh))
            n = len(rows)
            unsafe = sum(int(r["unsafe"]) for r in rows)
            home = sum(int(r["in_target_final"]) for r in rows)
            reward = statistics.mean(float(r["reward_first_10s"]) for r in rows[-10:])
            changed = statistics.mean(float(r["intervention_rate"]) for r in rows)
            fallbacks = statistics.mean(float(r["fallbacks"]) for r in rows)
            low = min(float(r["min_value"]) for r in rows)
            print(
                f"| {level} | {rows[0]['seed']} | {unsafe} / {n} | {home} / {n} | {reward:.0f} "
                f"| {100 * changed:.0f} % | {fallbacks:.0f} | {low:.2f} |"
            )


if __name__ == "__main__":
    main()
