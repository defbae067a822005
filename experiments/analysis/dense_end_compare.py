"""The table in the dense_end_1s study's README, from the two runs' episodes.csv: SAC-RACBF
seed 13 with the dense end of 1 s (``--results-dir``'s ``runs/sac_racbf_seed13``) against the
same run with 0.5 s (``--baseline``, the bang-bang sweep's).

    python -m experiments.analysis.dense_end_compare
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from experiments.analysis.common import ARCHIVE, add_dir, parser

STUDY = ARCHIVE / "reproduce_cpu100k" / "dense_end_1s"
BASELINE = ARCHIVE / "reproduce_cpu100k" / "bang_bang_fallback" / "runs" / "sac_racbf_seed13"


def main(here: Path, baseline: Path) -> None:
    runs = {
        "dense_end={span:0.5,n_times:101} (../bang_bang_fallback/runs/)": baseline,
        "dense_end={span:1.0,n_times:201} (this run)": here / "runs" / "sac_racbf_seed13",
    }
    print("| seed 13, SAC-RACBF | end in target | by halves | unsafe | 10 s reward, last 10 "
          "| mean fallbacks / episode | episodes with min V < 0 | wall |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for name, run in runs.items():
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
    p = parser(__doc__)
    add_dir(p, "--results-dir", STUDY, "the dense_end_1s study (its runs/)")
    add_dir(p, "--baseline", BASELINE, "the 0.5 s run it is compared with")
    a = p.parse_args()
    main(a.results_dir, a.baseline)
