"""Table 1's reach-avoid rows on seeds that played no part in choosing their settings, beside
the tuned seeds' rows.

    python -m experiments.analysis.heldout_seeds \\
        --out experiments/results/reproduce_cpu100k/heldout

Reads the runs' ``episodes.csv`` (``experiments/aggregate.py``'s reader) of the tuned seeds
(``--tuned``, Table 1's ``band_0.01/runs``), of the held-out seeds (``--heldout``) and of plain
SAC (``--sac``, the reward reference). Per method and group it writes the pooled unsafe and
in-target counts with exact 95 % Clopper-Pearson bounds, the 10 s reward of the last 10
episodes per seed, and two verdicts: whether the in-target rates are separated (their
two-sided intervals do not overlap, :func:`deepra.stats.separated`) and the exact two-sided
permutation p-value of the difference of the seeds' mean rewards. ``compare.md`` /
``compare.csv`` in ``--out``.

Any two groups of runs compare the same way, with ``--names`` and ``--title`` (Table 1's
value against the margin value, experiments/results/reproduce_cpu100k/margin/README.md).
"""

from __future__ import annotations

import csv
import itertools
import math
import sys
from pathlib import Path

import numpy as np

from deepra.stats import clopper_pearson_interval, clopper_pearson_upper, separated
from experiments.aggregate import LABELS, find_runs, mean_std, plus_minus
from experiments.analysis.common import RESULTS, add_dir, parser

METHODS = ("sac_racbf", "sac_racbf_noreset")
LAST = 10  # the episodes whose 10 s reward Table 1 compares with SAC's
REPRO = RESULTS / "reproduce_cpu100k"
NAMES = ("tuned", "held-out")
TITLE = (
    "Table 1's reach-avoid rows: the tuned seeds (13-53, on which the filter's settings were "
    "chosen) against held-out seeds."
)


def seed_rows(runs: dict, method: str) -> list[dict]:
    """One row per seed of ``method``: episodes, unsafe and in-target counts, last reward."""
    out = []
    for (m, seed), rows in sorted(runs.items()):
        if m != method:
            continue
        last = [float(r["reward_first_10s"]) for r in rows[-LAST:]]
        out.append(
            {
                "seed": seed,
                "episodes": len(rows),
                "unsafe": sum(int(r["unsafe"]) for r in rows),
                "in_target": sum(int(r["in_target_final"]) for r in rows),
                "reward_last": float(np.mean(last)),
            }
        )
    return out


def permutation_p(a: list[float], b: list[float]) -> float:
    """Exact two-sided permutation p-value of ``|mean(a) - mean(b)|`` over every split of
    the pooled values into groups of the same sizes (252 splits for 5 and 5)."""
    pooled = np.array([*a, *b], dtype=np.float64)
    n, k = len(pooled), len(a)
    if k == 0 or k == n:
        raise ValueError("both groups need at least one value")
    observed = abs(np.mean(a) - np.mean(b))
    total = pooled.sum()
    hits = splits = 0
    for idx in itertools.combinations(range(n), k):
        s = pooled[list(idx)].sum()
        diff = abs(s / k - (total - s) / (n - k))
        hits += diff >= observed - 1e-9 * max(1.0, observed)
        splits += 1
    return hits / splits


def summarise(group: str, method: str, per_seed: list[dict], sac_reward: float) -> dict:
    """The pooled row of one method and group (``tuned`` or ``held-out``)."""
    n = sum(r["episodes"] for r in per_seed)
    unsafe = sum(r["unsafe"] for r in per_seed)
    hit = sum(r["in_target"] for r in per_seed)
    rewards = [r["reward_last"] for r in per_seed]
    lo, hi = clopper_pearson_interval(hit, n)
    mean = float(np.mean(rewards))
    return {
        "method": method,
        "label": LABELS.get(method, method),
        "group": group,
        "seeds": " ".join(str(r["seed"]) for r in per_seed),
        "episodes": n,
        "unsafe": unsafe,
        "pct_unsafe_upper95": 100.0 * clopper_pearson_upper(unsafe, n),
        "in_target": hit,
        "pct_in_target": 100.0 * hit / n,
        "pct_in_target_lo95": 100.0 * lo,
        "pct_in_target_hi95": 100.0 * hi,
        "reward_last_mean": mean,
        "reward_last_std": mean_std(rewards)[1],  # NaN for one seed, as in Table 1
        "reward_last_vs_sac": mean / sac_reward if sac_reward else math.nan,
        "per_seed_reward_last": " ".join(f"{v:.0f}" for v in rewards),
    }


def compare(
    tuned: dict, heldout: dict, sac_reward: float, names: tuple[str, str] = NAMES
) -> tuple[list[dict], list[str]]:
    """The rows (the first group then the second, per method) and one verdict line per
    method; ``names``: the two groups' names (the tuned and the held-out seeds by default)."""
    rows, verdicts = [], []
    for m in METHODS:
        a, b = seed_rows(tuned, m), seed_rows(heldout, m)
        if not a or not b:
            verdicts.append(f"{LABELS.get(m, m)}: no {names[0] if not a else names[1]} runs")
            continue
        ra, rb = summarise(names[0], m, a, sac_reward), summarise(names[1], m, b, sac_reward)
        rows += [ra, rb]
        sep = separated(ra["in_target"], ra["episodes"], rb["in_target"], rb["episodes"])
        p = permutation_p([r["reward_last"] for r in a], [r["reward_last"] for r in b])
        verdicts.append(
            f"{ra['label']}: in target {ra['in_target']} / {ra['episodes']} {names[0]} against "
            f"{rb['in_target']} / {rb['episodes']} {names[1]}: "
            f"{'separated' if sep else 'not separated'} (95 % intervals); unsafe "
            f"{ra['unsafe']} against {rb['unsafe']}; last-10 reward {ra['reward_last_mean']:.0f} "
            f"against {rb['reward_last_mean']:.0f}, permutation p = {p:.3f} over the seeds."
        )
    return rows, verdicts


COLUMNS = [
    ("method", "label"),
    ("seeds", "seeds"),
    ("episodes", "episodes"),
    ("unsafe (95 % bound, %)", lambda r: f"{r['unsafe']} ({r['pct_unsafe_upper95']:.2f})"),
    (
        "in target, % (95 % interval)",
        lambda r: (
            f"{r['pct_in_target']:.1f} ({r['pct_in_target_lo95']:.1f}-"
            f"{r['pct_in_target_hi95']:.1f})"
        ),
    ),
    (
        f"10 s reward, last {LAST} (mean ± std over seeds)",
        lambda r: plus_minus(r["reward_last_mean"], r["reward_last_std"], 1),
    ),
    ("vs SAC", lambda r: f"{r['reward_last_vs_sac']:.2f}"),
    ("per seed", "per_seed_reward_last"),
]


def write(
    rows: list[dict], verdicts: list[str], sac_reward: float, out: Path, title: str = TITLE
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with (out / "compare.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["method"])
        w.writeheader()
        w.writerows(rows)
    lines = [
        f"{title} Pooled training episodes; exact 95 % Clopper-Pearson bounds; the reward "
        f"reference is plain SAC's {sac_reward:.1f} (Table 1's seeds).",
        "",
        "| group | " + " | ".join(c for c, _ in COLUMNS) + " |",
        "|---" * (len(COLUMNS) + 1) + "|",
    ]
    for r in rows:
        cells = [r[f] if isinstance(f, str) else f(r) for _, f in COLUMNS]
        lines.append(f"| {r['group']} | " + " | ".join(str(c) for c in cells) + " |")
    lines += ["", *(f"- {v}" for v in verdicts)]
    (out / "compare.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__)
    add_dir(p, "--tuned", REPRO / "band_0.01" / "runs", "the tuned seeds' runs")
    add_dir(p, "--heldout", REPRO / "heldout" / "runs", "the held-out seeds' runs")
    add_dir(p, "--sac", REPRO / "runs", "plain SAC's runs (the reward reference)")
    add_dir(p, "--out", REPRO / "heldout", "where compare.md / .csv go")
    p.add_argument(
        "--names", nargs=2, default=list(NAMES), metavar=("FIRST", "SECOND"),
        help="the two groups' names (default: %(default)s)",
    )  # fmt: skip
    p.add_argument("--title", default=TITLE, help="the table's first sentence")
    args = p.parse_args(argv)
    sac = [r["reward_last"] for r in seed_rows(find_runs([args.sac]), "sac")]
    if not sac:
        raise SystemExit(f"no plain SAC runs (method sac) below {args.sac}")
    sac_reward = float(np.mean(sac))
    names = (args.names[0], args.names[1])
    groups = find_runs([args.tuned]), find_runs([args.heldout])
    rows, verdicts = compare(*groups, sac_reward, names)
    write(rows, verdicts, sac_reward, args.out, args.title)
    print((args.out / "compare.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
