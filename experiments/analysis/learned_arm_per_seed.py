"""The learned arm's per-seed table (``learned_arm/README.md``): from each run's ``episodes.csv``.

    python -m experiments.analysis.learned_arm_per_seed

Rows for the recertified level (``runs/sac_racbf_learned_seed*`` under ``--results-dir``,
experiments/results/reproduce_cpu100k) and the first one (``learned_arm/delta0541/runs/``): unsafe and in-target episodes, the 10 s reward over the last 10
episodes, and over all episodes the share of steps the filter changed, the fallbacks per
episode and the lowest ``V - delta``.
"""

from __future__ import annotations

import csv
import statistics
from pathlib import Path

from experiments.analysis.common import RESULTS, add_dir, parser


def main(results_dir: Path) -> None:
    sweeps = {
        "0.635": results_dir / "runs",
        "0.541 (`delta0541/`)": results_dir / "learned_arm" / "delta0541" / "runs",
    }
    print(
        "| level | seed | unsafe | end in target | 10 s reward, last 10 | steps changed "
        "| fallbacks / episode | lowest V - delta |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for level, root in sweeps.items():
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
    p = parser(__doc__)
    add_dir(p, "--results-dir", RESULTS / "reproduce_cpu100k", "the sweep (runs/, learned_arm/)")
    main(p.parse_args().results_dir)
