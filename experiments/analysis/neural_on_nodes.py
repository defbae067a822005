"""The set metrics on every node of the authors' 51^4 grid, for networks of the cartpole problem.

    python -m experiments.analysis.neural_on_nodes NAME=VALUE.pt ... \
        > experiments/results/neural_cartpole/supervised/on_nodes.md

Training and ``neural_fit_truth`` measure IoU on 20,000 uniform states. At t = -0.8 s the
truth's safe set is 0.06 % of the box, about a dozen of those states, so that IoU is mostly
sampling noise. Here each network (its raw V: a certified file is read with delta 0) is
compared with the truth on all 6,765,201 nodes at the four slice times (about 4,000 safe nodes
at -0.8 s), with ``deepra.neural.metrics.set_metrics``. The truth is the solver cache's entry
for ``problem=cartpole`` (``experiments/solve_grid.py problem=cartpole``), found from the
config. Markdown on stdout.
"""

from __future__ import annotations

import sys
from pathlib import Path

from deepra.neural.metrics import mean_over_times, set_metrics, value_map
from deepra.neural.value import NeuralValue
from experiments.analysis.common import (
    add_base_dir,
    chunked_values,
    load_cached_grid,
    named_paths,
    parser,
)

TIMES = (-0.8, -1.6, -2.4, -3.2)


def main(named: list[tuple[str, Path]], base_dir: Path) -> None:
    truth = load_cached_grid("cartpole", base_dir)
    nodes = truth.grid.states().reshape(-1, truth.grid.ndim)
    ref = {t: truth.at_time(t).reshape(-1) for t in TIMES}
    print("| network | " + " | ".join(f"IoU {t:g}" for t in TIMES) + " | IoU mean "
          "| false-safe % mean | false-unsafe % mean |")  # fmt: skip
    print("|---|" + "---|" * (len(TIMES) + 3))
    print("| (truth-safe nodes) | " + " | ".join(f"{int((ref[t] >= 0).sum())}" for t in TIMES)
          + " | | | |")  # fmt: skip
    for name, path in named:
        value = NeuralValue.load(path, delta=0.0)  # the raw V, also for a certified file
        c = value_map(value)
        ms = [set_metrics(chunked_values(value, nodes, t), ref[t], **c) for t in TIMES]
        mean = mean_over_times(dict(zip(TIMES, ms, strict=True)))
        print(f"| {name} | " + " | ".join(f"{m['iou']:.3f}" for m in ms)
              + f" | {mean['iou']:.3f} | {100 * mean['false_safe']:.3f} "
              f"| {100 * mean['false_unsafe']:.3f} |")  # fmt: skip
        sys.stdout.flush()


if __name__ == "__main__":
    p = parser(__doc__)
    p.add_argument("networks", nargs="+", metavar="NAME=VALUE.pt", help="networks to score")
    add_base_dir(p)
    a = p.parse_args()
    main(named_paths(a.networks), a.base_dir)
