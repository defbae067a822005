"""One Markdown table from several ``evaluate_agent`` run dirs (their ``summary.json``).

    python experiments/tabulate_evaluations.py outputs/eval_base/* > fixed_actors.md

One row per run: the actor's run, the filter's value (problem, dense end), lookahead, the
fallback (bang-bang, or the discrete-time choice of N actions), margin, the value's shift
(``value.delta``; "-" in summaries written before it was recorded), the env's disturbance,
episodes, % unsafe,
% ending in the target, reward over the first 10 s and fallbacks per episode; sorted by
actor, then problem, dense end, lookahead, fallback and shift.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HEADER = (
    "| actor | filter's value: problem | dense end | lookahead | fallback | margin | shift "
    "| disturbance | episodes "
    "| % unsafe | % ending in target | reward first 10 s | fallbacks / episode |"
)


def _shift(value: dict | None) -> str:
    if value is None:
        return "-"
    if value.get("delta") is None:
        return "file" if value.get("source") == "neural" else "0"
    return f"{float(value['delta']):g}"


def _actor_label(actor: str | list[str]) -> str:
    if isinstance(actor, list):  # a lockstep evaluation of several actors
        return f"{len(actor)} actors"
    return Path(actor).parent.name


def row(summary: dict, label: str | None = None) -> tuple:
    f, end = summary["filter"], summary.get("dense_end")
    return (
        label or _actor_label(summary["actor"]),
        str(summary["problem"]),
        f"{end['span']:g} s x {end['n_times']}" if end else "-",
        str(f.get("lookahead_dt") or "off"),
        f"best of {f['fallback_candidates']}" if f.get("fallback_candidates") else "bang-bang",
        f"{f['margin']:g}",
        _shift(summary.get("value")),
        str(summary.get("disturbance", "none")),  # none before the env had disturbances
        str(summary["episodes"]),
        f"{summary['pct_unsafe']:.1f}",
        f"{summary['pct_in_target']:.1f}",
        f"{summary['reward_first_10s']:.1f}",
        f"{summary['fallbacks_per_episode']:.0f}",
    )


def table(run_dirs: list[str], by_dir: bool = False) -> str:
    """The Markdown table; ``by_dir``: label rows by the evaluation directory's name, not
    the actor's run (for actors of different sweeps with the same run name)."""
    rows = []
    for d in run_dirs:
        path = Path(d) / "summary.json"
        if not path.is_file():
            raise FileNotFoundError(f"no summary.json in {d} (an evaluate_agent run dir?)")
        rows.append(row(json.loads(path.read_text()), Path(d).name if by_dir else None))
    rows.sort(key=lambda r: (r[0], r[1], r[2], r[3], r[4], r[6]))
    header = HEADER.replace("| actor |", "| evaluation |", 1) if by_dir else HEADER
    lines = [header, "|" + "---|" * 13] + ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="evaluate_agent run directories")
    ap.add_argument(
        "--by-dir", action="store_true", help="label rows by evaluation directory, not actor"
    )
    args = ap.parse_args(argv)
    try:
        sys.stdout.write(table(args.runs, args.by_dir))
    except (FileNotFoundError, KeyError, json.JSONDecodeError) as e:
        print(f"tabulate_evaluations: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
