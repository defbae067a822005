"""Collect the cartpole neural runs' summary.json files into table.md and table.csv.

    python -m experiments.analysis.neural_make_table [--results-dir experiments/results/neural_cartpole]

Each run directory under the results directory holds the summary.json of experiments/train_value.py (or, for a run
stopped by its wall-time limit, of experiments/evaluate_value.py on its checkpoint) and the
zero-level-set figure. The rows ``supervised/*`` are not recipes: the CPU recipe's network
fitted to the grid truth itself (``experiments/analysis/neural_fit_truth.py``), a bound on what it can represent.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from experiments.analysis.common import RESULTS, add_dir, parser

TIMES = ["-0.8", "-1.6", "-2.4", "-3.2"]


def main(here: Path) -> None:
    rows = []
    for path in sorted(here.glob("*/summary.json")) + sorted(
        here.glob("supervised/*/summary.json")
    ):
        d = json.loads(path.read_text())
        per = d["metrics"]["states"]
        mean = d["metrics_mean"]["states"]
        rows.append(
            {
                "run": path.parent.relative_to(here).as_posix(),
                "recipe": d.get("recipe", ""),
                "train_min": round(d["train_seconds"] / 60, 1) if "train_seconds" in d else "",
                "iterations": d.get("iterations", ""),
                "iou_mean": round(mean["iou"], 3),
                "false_safe_pct": round(100 * mean["false_safe"], 2),
                "false_unsafe_pct": round(100 * mean["false_unsafe"], 2),
                **{f"iou_{t}": round(per[t]["iou"], 3) for t in TIMES},
                "slice_iou_mean": round(d["metrics_mean"]["slice"]["iou"], 3),
            }
        )
    with (here / "table.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    cols = [c for c in rows[0] if c != "recipe"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows]
    lines += ["", "Recipes (`python experiments/train_value.py problem=cartpole ...`):", ""]
    lines += [f"- `{r['run']}`: {r['recipe']}" for r in rows]
    (here / "table.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    p = parser(__doc__)
    add_dir(p, "--results-dir", RESULTS / "neural_cartpole", "the runs; table.* are written here")
    main(p.parse_args().results_dir)
