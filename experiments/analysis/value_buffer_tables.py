"""The value_buffer study's README tables that ``experiments/tabulate_evaluations.py`` and
``sweep_compare`` do not print, from the committed CSVs and summaries (``--results-dir``: the
study, experiments/results/archive/reproduce_cpu100k/value_buffer; ``--sac-runs``: plain
SAC's runs, experiments/results/reproduce_cpu100k/runs):

    python -m experiments.analysis.value_buffer_tables \
        > experiments/results/archive/reproduce_cpu100k/value_buffer/tables.md

1. the final actors with and without the filter (interventions included);
2. SAC-RACBF's and SAC's 10-episode mean rewards from episode 37 on (the plateau);
3. the probes, against the sweep's runs of the same seeds (runs stopped early show fewer
   episodes; episodes 35-44 compare them at the same point);
4. the 200k-step probe.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from experiments.analysis.common import ARCHIVE, RESULTS, SEEDS, add_dir, parser


def episodes(run: Path) -> list[dict]:
    with (run / "episodes.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def mean(rows: list[dict], key: str) -> float:
    return sum(float(r[key]) for r in rows) / len(rows)


def count(rows: list[dict], key: str) -> int:
    return sum(int(r[key]) for r in rows)


def final_actors(here: Path, sac_runs: Path) -> None:
    print("| seed | filtered: % in target | filtered: 10 s reward | interventions / episode "
          "| fallbacks / episode | unfiltered: % unsafe | unfiltered: 10 s reward |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for seed in SEEDS:
        f, u = (
            json.loads((here / "final_actors" / f"sac_racbf_seed{seed}__{k}" / "summary.json").read_text())
            for k in ("filtered", "unfiltered")
        )  # fmt: skip
        print(
            f"| {seed} | {f['pct_in_target']:.1f} | {f['reward_first_10s']:.1f} "
            f"| {f['interventions_per_episode']:,.0f} | {f['fallbacks_per_episode']:.0f} "
            f"| {u['pct_unsafe']:.1f} | {u['reward_first_10s']:.1f} |"
        )


def plateau(here: Path, sac_runs: Path) -> None:
    print("| run | 10-episode mean 10 s reward, episodes 37-46, 47-56, 57-66 |")
    print("|---|---|")
    for method in ("sac_racbf", "sac"):
        for seed in SEEDS:
            rows = episodes(
                (here / "runs" if method != "sac" else sac_runs) / f"{method}_seed{seed}"
            )
            blocks = [mean(rows[i : i + 10], "reward_first_10s") for i in (36, 46, 56)]
            print(f"| {method}_seed{seed} | {', '.join(f'{b:.0f}' for b in blocks)} |")


def probes(here: Path, sac_runs: Path) -> None:
    print("| run | episodes | end in target | unsafe | 10 s reward, last 10 "
          "| 10 s reward, episodes 35-44 | intervention rate, last 10 "
          "| fallbacks / episode, last 10 | wall |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    runs = [here / "runs" / f"sac_racbf_seed{s}" for s in (13, 23)]  # value_buffer/runs
    runs += sorted(p for p in (here / "probes").iterdir() if not p.name.endswith("_200k"))
    for run in runs:
        rows, last = episodes(run), episodes(run)[-10:]
        mid = f"{mean(rows[34:44], 'reward_first_10s'):.0f}" if len(rows) >= 44 else "-"
        wall = json.loads((run / "summary.json").read_text())["wall_s"] / 60
        print(
            f"| {run.relative_to(here.parent)} | {len(rows)} "
            f"| {count(rows, 'in_target_final')} / {len(rows)} "
            f"| {count(rows, 'unsafe')} | {mean(last, 'reward_first_10s'):.0f} | {mid} "
            f"| {mean(last, 'intervention_rate'):.2f} | {mean(last, 'fallbacks'):.0f} "
            f"| {wall:.1f} min |"
        )


def longer(here: Path, sac_runs: Path) -> None:
    print("| run | 10 s reward, last 10 at 100k | at 200k | episodes 67-133: in target / unsafe "
          "| intervention rate, last 10 | wall |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for run in sorted((here / "probes").glob("*_200k")):
        rows = episodes(run)
        late = rows[66:]
        wall = json.loads((run / "summary.json").read_text())["wall_s"] / 60
        print(
            f"| {run.name} | {mean(rows[56:66], 'reward_first_10s'):.0f} "
            f"| {mean(rows[-10:], 'reward_first_10s'):.0f} "
            f"| {count(late, 'in_target_final')} / {count(late, 'unsafe')} of {len(late)} "
            f"| {mean(rows[-10:], 'intervention_rate'):.2f} | {wall:.1f} min |"
        )


if __name__ == "__main__":
    p = parser(__doc__)
    add_dir(p, "--results-dir", ARCHIVE / "reproduce_cpu100k" / "value_buffer", "the study")
    add_dir(p, "--sac-runs", RESULTS / "reproduce_cpu100k" / "runs", "plain SAC's runs")
    a = p.parse_args()
    for table in (final_actors, plateau, probes, longer):
        table(a.results_dir, a.sac_runs)
        print()
