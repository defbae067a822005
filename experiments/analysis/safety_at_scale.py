"""Safety at scale: unsafe and missed rates of lockstep ``evaluate_agent`` runs, with exact
95 % bounds, against the paper's rates.

    python -m experiments.analysis.safety_at_scale experiments/results/safety_at_scale/runs/* \\
        --out experiments/results/safety_at_scale

Reads each run dir's ``summary.json`` and ``episodes.csv`` (or ``.csv.gz``; ``evaluate.envs > 0``) and
writes ``table.md`` / ``table.csv`` (one row per run: method, how episodes start,
disturbance, actors, episodes, unsafe count, rate and one-sided 95 % Clopper-Pearson upper
bound, the paper's rate and whether the bound is below it, missed count and bound,
interventions and fallbacks per episode, the median of the filter's lowest ``V - delta`` per
episode, forced resets; the CSV adds that lowest level's highest value over the missed
episodes and its lowest over those in the target) and ``bounds.png`` (the bounds on a
log axis beside the paper's rates). Below the table: for each disturbance, whether SAC-CBF
and SAC-RACBF are separated by their two-sided 95 % intervals.
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import statistics
import sys
from pathlib import Path

from deepra.agents.evaluate import rate_bounds
from deepra.stats import separated
from experiments.aggregate import PAPER_PCT_UNSAFE
from experiments.analysis.common import parser, write_csv

LABELS = {
    "sac": "no filter (the same actors)",
    "sac_cbf": "SAC-CBF",
    "sac_racbf": "SAC-RACBF",
    "sac_racbf_noreset": "SAC-RACBF-noreset",
    "sac_racbf_learned": "SAC-RACBF (learned V)",
}
ORDER = list(LABELS)


def run_row(run_dir: Path) -> dict:
    """One table row from an evaluate_agent run dir."""
    summary_path = run_dir / "summary.json"
    found = [run_dir / n for n in ("episodes.csv", "episodes.csv.gz") if (run_dir / n).is_file()]
    if not summary_path.is_file() or not found:
        what = "summary.json" if not summary_path.is_file() else "episodes.csv(.gz)"
        raise SystemExit(f"{run_dir}: no {what} (not an evaluate_agent run dir)")
    s = json.loads(summary_path.read_text())
    opener = gzip.open if found[0].suffix == ".gz" else open
    with opener(found[0], "rt", newline="") as fh:
        eps = list(csv.DictReader(fh))
    if len(eps) != s["episodes"]:
        raise SystemExit(
            f"{run_dir}: {len(eps)} episodes in the CSV, {s['episodes']} in the summary"
        )
    n = len(eps)
    bounds = rate_bounds(eps)  # the counts and bounds evaluate_agent's summary holds
    unsafe, missed = bounds["unsafe_episodes"], bounds["missed_episodes"]
    starts = {k: sum(r["start"] == k for r in eps) for k in ("fresh", "continued", "forced")}
    method = s["method"]
    paper = PAPER_PCT_UNSAFE.get(method)
    upper = bounds["pct_unsafe_upper95"]
    actors = s["actor"] if isinstance(s["actor"], list) else [s["actor"]]
    low = _lowest_levels(eps)
    return {
        "run": run_dir.name,
        "method": method,
        "starts": "hands-off chains" if starts["continued"] else "from base",
        "chain_episodes": n // max(1, len({r["chain"] for r in eps})) if "chain" in eps[0] else 1,
        "disturbance": s.get("disturbance", "none"),
        "actors": len(actors),
        "episodes": n,
        "unsafe": unsafe,
        "pct_unsafe": 100 * unsafe / n,
        "pct_unsafe_upper95": upper,
        "paper_pct_unsafe": paper,
        "bound_below_paper": None if paper is None else upper < paper,
        "missed": missed,
        "pct_missed": 100 * missed / n,
        "pct_missed_upper95": bounds["pct_missed_upper95"],
        "interventions_per_episode": s["interventions_per_episode"],
        "fallbacks_per_episode": s["fallbacks_per_episode"],
        "forced_resets": starts["forced"],
        "reward_first_10s": s["reward_first_10s"],
        **low,
    }


def _lowest_levels(eps: list[dict]) -> dict:
    """The filter's lowest ``V - delta`` per episode (``min_value``): its median over the
    episodes, the highest among the missed ones and the lowest among those in the target."""

    def level(r: dict) -> float:
        v = r.get("min_value", "")
        return float(v) if v not in ("", None) else math.nan

    def finite(rows: list[dict]) -> list[float]:
        return [x for x in map(level, rows) if math.isfinite(x)]

    every = finite(eps)
    missed = finite([r for r in eps if r["in_target_final"] == "0"])
    hit = finite([r for r in eps if r["in_target_final"] != "0"])
    return {
        "lowest_level_median": statistics.median(every) if every else math.nan,
        "lowest_level_missed_max": max(missed) if missed else math.nan,
        "lowest_level_in_target_min": min(hit) if hit else math.nan,
    }


def separation_lines(rows: list[dict]) -> list[str]:
    """For each disturbance with both arms from base: are SAC-CBF and SAC-RACBF separated?"""
    out = []
    for dist in dict.fromkeys(r["disturbance"] for r in rows):
        arms = {
            r["method"]: r for r in rows if r["disturbance"] == dist and r["starts"] == "from base"
        }
        if not {"sac_cbf", "sac_racbf"} <= set(arms):
            out.append(f"- {dist}: SAC-CBF and SAC-RACBF not both run; nothing to compare.")
            continue
        c, r = arms["sac_cbf"], arms["sac_racbf"]
        sep = separated(c["unsafe"], c["episodes"], r["unsafe"], r["episodes"])
        verdict = (
            "separated (their two-sided 95 % intervals do not overlap)"
            if sep
            else "not separated: the data cannot tell their unsafe rates apart"
        )
        out.append(
            f"- {dist}: SAC-CBF {c['unsafe']} of {c['episodes']}, SAC-RACBF {r['unsafe']} of "
            f"{r['episodes']}: {verdict}."
        )
    return out


def _signed(v: float) -> str:
    return "-" if math.isnan(v) else f"{v:+.4f}"


def table(rows: list[dict]) -> str:
    head = (
        "| method | episodes start | disturbance | actors | episodes | unsafe | % unsafe "
        "| 95 % upper bound | paper | bound < paper | missed | % missed (95 % bound) "
        "| interventions / ep | fallbacks / ep | lowest V - delta, median | forced resets |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        paper = "-" if r["paper_pct_unsafe"] is None else f"{r['paper_pct_unsafe']:.3f}"
        below = (
            "-" if r["bound_below_paper"] is None else ("yes" if r["bound_below_paper"] else "no")
        )
        lines.append(
            f"| {LABELS.get(r['method'], r['method'])} | {r['starts']} | {r['disturbance']} "
            f"| {r['actors']} | {r['episodes']:,} | {r['unsafe']} | {r['pct_unsafe']:.3f} "
            f"| {r['pct_unsafe_upper95']:.3f} | {paper} | {below} | {r['missed']} "
            f"| {r['pct_missed']:.2f} ({r['pct_missed_upper95']:.2f}) "
            f"| {r['interventions_per_episode']:.0f} | {r['fallbacks_per_episode']:.0f} "
            f"| {_signed(r['lowest_level_median'])} | {r['forced_resets']} |"
        )
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 0.5 * len(rows) + 1.5))
    names = [
        f"{LABELS.get(r['method'], r['method'])}, {r['starts']}, d={r['disturbance']}" for r in rows
    ]
    ys = range(len(rows))
    floor = 1e-3
    ax.barh(ys, [max(r["pct_unsafe_upper95"], floor) for r in rows], color="#9ecae1",
            label="95 % upper bound on % unsafe")  # fmt: skip
    ax.scatter([max(r["pct_unsafe"], floor) for r in rows], ys, color="k", zorder=3,
               label=f"measured % unsafe (at {floor:g} when 0)")  # fmt: skip
    for rate, style, what in (
        (0.070, "--", "paper SAC-RACBF 0.070 %"),
        (0.563, ":", "paper SAC-CBF 0.563 %"),
    ):
        ax.axvline(rate, color="r", ls=style, label=what)
    ax.set_xscale("log")
    ax.set_yticks(list(ys), names)
    ax.invert_yaxis()
    ax.set_xlabel("% of episodes unsafe")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__)
    p.add_argument("runs", nargs="+", type=Path, help="evaluate_agent run dirs")
    p.add_argument("--out", type=Path, required=True, help="where table.md/.csv and bounds.png go")
    args = p.parse_args(argv)
    rows = [run_row(d) for d in args.runs]
    rows.sort(key=lambda r: (ORDER.index(r["method"]) if r["method"] in ORDER else 99,
                             r["starts"], r["disturbance"] != "none"))  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / "table.csv", rows)
    text = table(rows) + "\n" + "\n".join(separation_lines(rows)) + "\n"
    (args.out / "table.md").write_text(text)
    plot(rows, args.out / "bounds.png")
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
