"""Where the adversarial rollouts' failures start: the starts of ``starts_band_*.csv``
(written by ``experiments/filter_rollouts.py``), binned by speed and by the value at the start.

    python -m experiments.analysis.band_failed_starts \
        > experiments/results/reproduce_cpu100k/band_0.01/rollouts/failed_starts.md

(``--results-dir`` names the folder of the ``starts_band_*.csv``; ``--glob`` other starts
files, e.g. ``starts_learned.csv`` of the learned filter's rollouts.)

Each bin counts the rollouts (4 policies x the starts in it) and how many failed, so a cause
that lives at high speed, where the velocity-stretched grid is coarse, shows as a rising share.
Last, the width of the grid's thetadot cells in each speed bin.
"""

from __future__ import annotations

import csv
from pathlib import Path

from experiments.analysis.common import RESULTS, add_dir, parser

BINS = {
    "|xdot|": ("xdot", [0.0, 1.0, 2.0, 4.0, 6.0]),
    "|thetadot|": ("thetadot", [0.0, 2.0, 4.0, 6.0, 8.0]),
    "V at the start": ("value", [0.05, 0.075, 0.1, 0.125]),
}


def rows(path: Path) -> list[dict]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def cell_widths() -> None:
    """The widths of the ``cartpole_resolved`` grid's thetadot cells in each speed bin."""
    import numpy as np

    from deepra.config import app_config
    from deepra.grid.grid import Grid
    from deepra.problem import problem_from_config

    pcfg = app_config("solve_grid", ["problem=cartpole_resolved"])["problem"]
    grid = Grid.from_config(pcfg["grid"], problem_from_config(pcfg).dynamics.periodic_dims)
    nodes = np.asarray(grid.axes[3].nodes())
    width, mid = np.diff(nodes), np.abs(nodes[:-1] + nodes[1:]) / 2
    print("| |thetadot| | grid cell widths (rad/s) |\n|---|---|")
    edges = BINS["|thetadot|"][1]
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        w = width[(mid >= lo) & (mid < hi)]
        print(f"| {lo:g} to {hi:g} | {w.min():.2f} to {w.max():.2f} |")
    print()


def main(here: Path, pattern: str = "starts_band_*.csv") -> None:
    files = sorted(here.glob(pattern))
    if not files:
        raise SystemExit(f"no {pattern} in {here}: run filter_rollouts.py first (README)")
    for f in files:
        rs = rows(f)
        fails = [r for r in rs if r["failed"] == "True"]
        print(f"## {f.name}: {len(fails)} of {len(rs)} rollouts failed\n")
        for label, (key, edges) in BINS.items():
            print(f"| {label} | rollouts | failed | share |\n|---|---|---|---|")
            for lo, hi in zip(edges[:-1], edges[1:], strict=True):
                inside = [r for r in rs if lo <= abs(float(r[key])) < hi]
                bad = sum(r["failed"] == "True" for r in inside)
                share = f"{100 * bad / len(inside):.1f} %" if inside else "-"
                print(f"| {lo:g} to {hi:g} | {len(inside)} | {bad} | {share} |")
            print()
        starts = {r["start"] for r in fails}
        print(f"{len(starts)} distinct starts failed under at least one policy.\n")
    cell_widths()


if __name__ == "__main__":
    p = parser(__doc__)
    add_dir(
        p,
        "--results-dir",
        RESULTS / "reproduce_cpu100k" / "band_0.01" / "rollouts",
        "the rollouts' starts_band_*.csv",
    )
    p.add_argument("--glob", default="starts_band_*.csv", help="which starts files to read")
    args = p.parse_args()
    main(args.results_dir, args.glob)
