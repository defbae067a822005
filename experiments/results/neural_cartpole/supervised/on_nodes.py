"""The set metrics on every node of the authors' 51^4 grid, for networks of the cartpole problem.

    python experiments/results/neural_cartpole/supervised/on_nodes.py NAME=VALUE.pt ... > on_nodes.md

Training and ``fit_truth.py`` measure IoU on 20,000 uniform states. At t = -0.8 s the truth's
safe set is 0.06 % of the box, about a dozen of those states, so that IoU is mostly sampling
noise. Here each network (its raw V: a certified file is read with delta 0) is compared with
the truth on all 6,765,201 nodes at the four slice times (about 4,000 safe nodes at -0.8 s),
with ``deepra.neural.metrics.set_metrics``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from deepra.grid.io import load
from deepra.neural.metrics import mean_over_times, set_metrics, value_map
from deepra.neural.value import NeuralValue

TRUTH = Path(__file__).resolve().parents[4] / ".cache" / "deepra" / "grid-b62fc8a750d7d490.pt"
TIMES = (-0.8, -1.6, -2.4, -3.2)
CHUNK = 200_000


def main(named: list[tuple[str, Path]]) -> None:
    if not TRUTH.is_file():
        raise SystemExit(f"{TRUTH} is missing: run experiments/solve_grid.py problem=cartpole")
    truth = load(TRUTH)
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
        ms = []
        for t in TIMES:
            with torch.no_grad():
                v = torch.cat([value.value(nodes[i : i + CHUNK], t) for i in
                               range(0, nodes.shape[0], CHUNK)])  # fmt: skip
            ms.append(set_metrics(v.cpu(), ref[t], **c))
        mean = mean_over_times(dict(zip(TIMES, ms, strict=True)))
        print(f"| {name} | " + " | ".join(f"{m['iou']:.3f}" for m in ms)
              + f" | {mean['iou']:.3f} | {100 * mean['false_safe']:.3f} "
              f"| {100 * mean['false_unsafe']:.3f} |")  # fmt: skip
        sys.stdout.flush()


if __name__ == "__main__":
    if len(sys.argv) < 2 or not all("=" in a for a in sys.argv[1:]):
        raise SystemExit(__doc__)
    main([(a.split("=", 1)[0], Path(a.split("=", 1)[1])) for a in sys.argv[1:]])
