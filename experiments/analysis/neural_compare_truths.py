"""How far the authors' 51^4 grid is from a converged answer, and so how high any correct V
can score against it.

    python -m experiments.analysis.neural_compare_truths [NAME=VALUE.pt ...] \
        [--results-dir experiments/results/neural_cartpole/truth_accuracy]

The issue measures the learned value against the authors' grid (``problem=cartpole``: 51^4,
uniform, velocities +-10). On that grid the target is thinner than a cell (0.2 wide in xdot
against a 0.4 spacing), and the refinement study (``experiments/results/refinement/``) found
it misses about a third of the set on the t = -1.6 s slice. A learned V that solved the
problem exactly would be scored against those errors. Here the authors' grid is compared
with ``cartpole_resolved`` (the same 51^4 nodes with the velocity axes packed around 0 over
xdot +-6, thetadot +-8; within 0.97 / 0.92 IoU of the finest grid of the study at -0.8 /
-1.6 s) over the box the two share. The IoU between them is about the best a learner that
found the true V could score against the authors' grid there.

Both grids are read from the cache (``experiments/solve_grid.py problem=cartpole`` and
``problem=cartpole_resolved``; their metadata records 59 and 34 min here), each found from
its problem config. Networks named on
the command line (their raw V, delta 0) are scored against both grids on the same points.

Points: ``N_STATES`` uniform states of the shared box (seed 0), and every node of the
authors' grid that lies in it. Output: Markdown on stdout; ``compare_truths.csv`` (every
metric per points, comparison and time) and ``compare_truths.png`` (IoU per time on the
nodes) in the results directory.
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import torch

from deepra.neural.metrics import mean_over_times, sample_states, set_metrics, value_map
from deepra.neural.value import NeuralValue
from experiments.analysis.common import (
    RESULTS,
    add_base_dir,
    add_dir,
    load_cached_grid,
    named_paths,
    parser,
)
from experiments.analysis.common import chunked_values as values

TIMES = (-0.8, -1.6, -2.4, -3.2)
N_STATES = 200_000


def shared_box(a, b) -> tuple[list[float], list[float]]:
    """The intersection of two grids' boxes (periodic axes: their full period)."""
    lo = [max(p.lo, q.lo) for p, q in zip(a.grid.axes, b.grid.axes, strict=True)]
    hi = [min(p.hi, q.hi) for p, q in zip(a.grid.axes, b.grid.axes, strict=True)]
    return lo, hi


def table(title: str, rows: list[tuple[str, list[dict[str, float]]]], counts: str) -> None:
    print(f"\n### {title}\n")
    print("| compared | " + " | ".join(f"IoU {t:g}" for t in TIMES) + " | IoU mean "
          "| false-safe % mean | false-unsafe % mean |")  # fmt: skip
    print("|---|" + "---|" * (len(TIMES) + 3))
    print(counts)
    for name, ms in rows:
        mean = mean_over_times(dict(zip(TIMES, ms, strict=True)))
        print(f"| {name} | " + " | ".join(f"{m['iou']:.3f}" for m in ms)
              + f" | {mean['iou']:.3f} | {100 * mean['false_safe']:.3f} "
              f"| {100 * mean['false_unsafe']:.3f} |")  # fmt: skip
    sys.stdout.flush()


def main(named: list[tuple[str, Path]], here: Path, base_dir: Path) -> None:
    # problem=cartpole and problem=cartpole_resolved, 10 s, 101 times
    authors = load_cached_grid("cartpole", base_dir)
    resolved = load_cached_grid("cartpole_resolved", base_dir)
    lo, hi = shared_box(authors, resolved)
    nodes = authors.grid.states().reshape(-1, authors.grid.ndim).to(torch.float64)
    inside = ((nodes >= torch.tensor(lo, dtype=nodes.dtype) - 1e-9)
              & (nodes <= torch.tensor(hi, dtype=nodes.dtype) + 1e-9)).all(dim=1)  # fmt: skip
    points = {
        f"{N_STATES:,} uniform states of the shared box": sample_states(lo, hi, N_STATES, 0),
        f"the {int(inside.sum()):,} nodes of the authors' grid in the shared box": nodes[inside],
    }
    print(f"Shared box: lo {[round(v, 3) for v in lo]}, hi {[round(v, 3) for v in hi]} "
          "(x, theta, xdot, thetadot).\n")  # fmt: skip
    # how much of the authors' safe set the shared box leaves out (it is cut in the velocities)
    safe = {t: authors.at_time(t).reshape(-1) >= 0 for t in TIMES}
    print("Authors'-grid safe nodes outside the shared box, per time: " + ", ".join(
        f"{t:g} s: {int((safe[t] & ~inside).sum())} of {int(safe[t].sum())}"
        for t in TIMES) + ".")  # fmt: skip
    networks = [(name, NeuralValue.load(path, delta=0.0)) for name, path in named]
    records: list[dict] = []
    tables: dict[str, list[tuple[str, list[dict[str, float]]]]] = {}
    for where, pts in points.items():
        ref_a = {t: values(authors, pts, t) for t in TIMES}
        ref_r = {t: values(resolved, pts, t) for t in TIMES}
        counts = (
            "| (safe under authors' / resolved) | "
            + " | ".join(
                f"{int((ref_a[t] >= 0).sum())} / {int((ref_r[t] >= 0).sum())}" for t in TIMES
            )
            + " | | | |"
        )
        rows = [("authors' grid, scored against the resolved grid",
                 [set_metrics(ref_a[t], ref_r[t]) for t in TIMES])]  # fmt: skip
        for name, net in networks:
            v = {t: values(net, pts, t) for t in TIMES}
            c = value_map(net)
            for label, ref in (("authors'", ref_a), ("resolved", ref_r)):
                rows.append((f"{name} against the {label} grid",
                             [set_metrics(v[t], ref[t], **c) for t in TIMES]))  # fmt: skip
        table(where, rows, counts)
        tables[where] = rows
        records += [
            {"points": where, "compared": name, "t": t, **m}
            for name, ms in rows
            for t, m in zip(TIMES, ms, strict=True)
        ]
    here.mkdir(parents=True, exist_ok=True)
    with (here / "compare_truths.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(records[0]))
        w.writeheader()
        w.writerows(records)
    where = list(points)[-1]  # the nodes
    plot(tables[where], where, here)


def plot(rows: list[tuple[str, list[dict[str, float]]]], where: str, here: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 4.2))
    colours = iter(plt.rcParams["axes.prop_cycle"].by_key()["color"])
    for k, (name, ms) in enumerate(rows):
        if k == 0:
            style = {"color": "k", "lw": 2.5}
        elif name.endswith("authors' grid"):  # each network: a colour, dashed against resolved
            style = {"marker": "o", "color": (colour := next(colours))}
        else:
            style = {"marker": "s", "ls": "--", "color": colour}
        ax.plot([-t for t in TIMES], [m["iou"] for m in ms], label=name, **style)
    ax.axhline(0.9, color="r", ls=":", label="issue's target (IoU 0.90)")
    ax.set(xlabel="time to go |t| (s)", ylabel="IoU of {V >= 0}", ylim=(0, 1),
           title=f"IoU per slice time, on {where}")  # fmt: skip
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1))
    fig.tight_layout()
    fig.savefig(here / "compare_truths.png", dpi=120)


if __name__ == "__main__":
    p = parser(__doc__)
    p.add_argument("networks", nargs="*", metavar="NAME=VALUE.pt", help="networks to score")
    add_dir(
        p,
        "--results-dir",
        RESULTS / "neural_cartpole" / "truth_accuracy",
        "where compare_truths.csv and compare_truths.png are written",
    )
    add_base_dir(p)
    a = p.parse_args()
    main(named_paths(a.networks), a.results_dir, a.base_dir)
