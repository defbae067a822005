"""The table in this README, from the two runs' episodes.csv.

python experiments/results/reproduce_cpu100k/dense_end_1s/compare.py
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
RUNS = {
    "dense_end={span:0.5,n_times:101} (../bang_bang_fallback/runs/)": HERE.parent
    / "bang_bang_fallback"
    / "runs"
    / "sac_racbf_seed13",
    "dense_end={span:1.0,n_times:201} (this run)": HERE / "runs" / "sac_racbf_seed13",
}


def main() -> None:
    print("| seed 13, SAC-RACBF | end in target | by halves | unsafe | 10 s reward, last 10 "
          "| mean fallbacks / episode | episodes with min V < 0 | wall |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for name, run in RUNS.items():
        rows = list(csv.DictReader((run / "episodes.csv").open()))
        hit = [int(r["in_target_final"]) for r in rows]
        half = len(rows) // 2
        last10 = [float(r["reward_first_10s"]) for r in rows[-10:]]
        wall = json.loads((run / "summary.json").read_text())["wall_s"] / 60
        print(
            f"| {name} | {sum(hit)} / {len(rows)} | {sum(hit[:half])} / {sum(hit[half:])} "
            f"| {sum(int(r['unsafe']) for r in rows)} | {sum(last10) / len(last10):.0f} "
            f"| {sum(int(r['fallbacks']) for r in rows) / len(rows):.0f} "
            f"| {sum(float(r['min_value']) < 0 for r in rows)} | {wall:.1f} min |"
        )


if __name__ == "__main__":
    main()
