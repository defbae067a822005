"""The reach-avoid runs of six sweeps side by side, from their episodes.csv and
summary.json: the bang-bang fallback (``bang_bang_fallback/runs/``), the discrete-time
fallback (``discrete_fallback/runs/``), the discrete-time fallback with the filter on
``V - 0.05`` (``value_buffer/runs/``), the same with the margin faded out over
``0 <= V - 0.05 <= 0.04`` (``runs/``), that with the episode's phase in the agent's
observation (``time_obs/runs/``), and the margin faded out over ``0 <= V - 0.05 <= 0.01``
instead (``band_0.01/runs/``, Table 1's reach-avoid rows). ``runs/`` and ``band_0.01/`` are
under ``--results-dir`` (experiments/results/reproduce_cpu100k), the superseded sweeps under
``--archive-dir`` (experiments/results/archive/reproduce_cpu100k).

    python -m experiments.analysis.sweep_compare > experiments/results/reproduce_cpu100k/compare.md

"episodes with min V < level" counts the episodes in which the filter's value, ``V - delta``,
went below 0 at some step: V < 0 in the first two sweeps, V < 0.05 in the last four.

A second table describes the misses (episodes not in the target at the deadline): how many
fall in the last half of each run, the largest distance beyond the box in the worst
coordinate, and which coordinate is the worst, over each method's runs in that sweep.

A third table gives, per run, when it left the low plateau (the first episode of three in a
row with a 10 s reward of at least 650; episodes count from 0, as in episodes.csv), how many
episodes dipped below V = 0 itself (``V - delta < -delta``, delta read from the run's
config.yaml), and the lowest V.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import yaml

from experiments.analysis.common import ESCAPE, METHODS, SEEDS, add_sweep_dirs, parser, sweeps

DIMS = ("x", "theta", "xdot", "thetadot")


def value_delta(run: Path) -> float:
    """The run's ``value.delta`` (0 when null), from its resolved config.yaml."""
    delta = yaml.safe_load((run / "config.yaml").read_text())["value"].get("delta")
    return float(delta or 0.0)


def each_run(sweep_dirs: dict[str, Path]) -> list[tuple[str, int, str, Path, list[dict]]]:
    """``(method, seed, sweep name, run dir, episode rows)`` for every run, by method and seed."""
    out = []
    for method in METHODS:
        for seed in SEEDS:
            for name, root in sweep_dirs.items():
                run = root / f"{method}_seed{seed}"
                if (run / "episodes.csv").is_file():
                    rows = list(csv.DictReader((run / "episodes.csv").open()))
                    out.append((method, seed, name, run, rows))
    return out


def misses(root: Path, method: str) -> str | None:
    """One row of the misses table for ``method``'s runs under ``root`` (None: no runs)."""
    late, worst, where, n, runs, episodes = 0, 0.0, dict.fromkeys(DIMS, 0), 0, 0, 0
    for seed in SEEDS:
        path = root / f"{method}_seed{seed}" / "episodes.csv"
        if not path.is_file():
            continue
        rows = list(csv.DictReader(path.open()))
        runs, episodes = runs + 1, episodes + len(rows)
        for i, r in enumerate(rows):
            if int(r["in_target_final"]):
                continue
            dist = {d: float(r[f"dist_{d}"]) for d in DIMS}
            dim = max(dist, key=dist.get)
            n, late = n + 1, late + (i >= len(rows) - len(rows) // 2)
            worst, where[dim] = max(worst, dist[dim]), where[dim] + 1
    if not runs:
        return None
    coords = ", ".join(f"{d} {k}" for d, k in where.items() if k) or "-"
    return f"| {runs} | {n} / {episodes} ({100 * n / episodes:.1f} %) | {late} | {worst:.3f} | {coords} |"


def main(sweep_dirs: dict[str, Path]) -> None:
    print("| method | seed | filter | end in target | unsafe | 10 s reward, last 10 "
          "| fallbacks / episode | episodes with min V < level | wall |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    runs = each_run(sweep_dirs)
    for method, seed, name, run, rows in runs:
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
    print("| method | filter | runs | misses | in the last half | largest miss "
          "| worst coordinate |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for method in METHODS:
        for name, root in sweep_dirs.items():
            row = misses(root, method)
            if row is not None:
                print(f"| {method} | {name} {row}")
    print()
    print(
        "| method | seed | filter | left the plateau at episode | episodes with V < 0 | lowest V |"
    )
    print("|---|---|---|---|---|---|")
    for method, seed, name, run, rows in runs:
        reward = [float(r["reward_first_10s"]) for r in rows]
        esc = next((i for i in range(len(reward) - 2) if min(reward[i : i + 3]) >= ESCAPE), None)
        delta = value_delta(run)
        v = [float(r["min_value"]) + delta for r in rows]
        print(
            f"| {method} | {seed} | {name} | {'never' if esc is None else esc} "
            f"| {sum(x < 0 for x in v)} | {min(v):.3f} |"
        )


if __name__ == "__main__":
    p = parser(__doc__)
    add_sweep_dirs(p)
    a = p.parse_args()
    main(sweeps(a.results_dir, a.archive_dir))
