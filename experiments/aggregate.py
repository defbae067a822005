"""Table 1 and Figures 3-4 of the paper from a train_agent sweep's per-run ``episodes.csv``.

    python experiments/aggregate.py multirun/train_agent/<date>/<time>
    python experiments/aggregate.py RUN_OR_SWEEP_DIR [...] --out results/ --window 5

Every ``episodes.csv`` below the given directories is one run (a method and a seed). Writes
into ``--out`` (default: the first directory):

- ``table1.csv`` / ``table1.md``: % of unsafe episodes (any step in the failure set) per
  method, mean and sample std over seeds, with the paper's number beside it, the share of
  episodes that end in the target, the filter's intervention rate and fallbacks; under it,
  every departure of each method's filter from the paper's, read from the runs' configs;
- ``learned_vs_grid.csv`` / ``.md`` (when the sweep has both ``sac_racbf`` and
  ``sac_racbf_learned``): the filter on the neural value against the grid value;
- ``figure3.png`` / ``figure3.csv``: the reward over the first 10 s of each episode per
  method against env steps, mean and a one-std band over seeds;
- ``figure4.png`` / ``figure4.csv``: the final distance to the target box per state
  coordinate (0 inside), the same way.

Curves run over the episodes that every seed of a method has; ``--window`` smooths each
seed's curve with a trailing moving average before the statistics.
"""

from __future__ import annotations

import argparse
import csv
import functools
import math
import os
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

# The methods with an "as published" row too (``<method>_published``: the paper's filter,
# conf/method/sac_*_published.yaml), which goes beside the row with deepra's filter.
PUBLISHED = ("sac_cbf", "sac_racbf")
_BASE = ["sac", "sac_cbf", "sac_racbf", "sac_racbf_noreset", "sac_racbf_learned"]
ORDER = [n for m in _BASE for n in ([m, f"{m}_published"] if m in PUBLISHED else [m])]
LABELS = {
    "sac": "SAC",
    "sac_cbf": "SAC-CBF",
    "sac_racbf": "SAC-RACBF",
    "sac_racbf_noreset": "SAC-RACBF-noreset",
    "sac_racbf_learned": "SAC-RACBF (learned V)",
}
LABELS |= {f"{m}_published": f"{LABELS[m]} (as published)" for m in PUBLISHED}
# The learned-against-grid comparison: the same filter on the neural value and on the grid.
LEARNED, GRID = "sac_racbf_learned", "sac_racbf"
PAPER_PCT_UNSAFE = {"sac": 99.437, "sac_cbf": 0.563, "sac_racbf": 0.070, "sac_racbf_noreset": 0.0}
PAPER_PCT_UNSAFE |= {f"{m}_published": PAPER_PCT_UNSAFE[m] for m in PUBLISHED}
DIMS = ["x", "theta", "xdot", "thetadot"]


def find_runs(paths: list[str | os.PathLike]) -> dict[tuple[str, int], list[dict]]:
    """``{(method, seed): rows}`` from every ``episodes.csv`` below ``paths``."""
    runs: dict[tuple[str, int], list[dict]] = {}
    where: dict[tuple[str, int], Path] = {}
    for p in paths:
        p = Path(p)
        files = [p] if p.is_file() else sorted(p.rglob("episodes.csv"))
        for f in files:
            with f.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
            if not rows:
                continue
            key = (rows[0]["method"], int(rows[0]["seed"]))
            if key in runs:
                raise ValueError(
                    f"two runs of method {key[0]!r} with seed {key[1]}: {where[key]} and {f}; "
                    "aggregate one sweep at a time"
                )
            runs[key], where[key] = rows, f
    if not runs:
        raise ValueError(f"no episodes.csv with any episode below {[str(p) for p in paths]}")
    return runs


def methods_in_order(runs: dict) -> list[str]:
    found = {m for m, _ in runs}
    return [m for m in ORDER if m in found] + sorted(found - set(ORDER))


def _nanmean(x: np.ndarray) -> float:
    return float(np.nanmean(x)) if np.isfinite(x).any() else math.nan


def mean_std(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=np.float64)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return math.nan, math.nan
    # one seed has no sample spread: shown as "-", not as a spread of 0
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else math.nan


def _col(rows: list[dict], key: str) -> np.ndarray:
    return np.array([float(r[key]) if r.get(key) not in (None, "") else math.nan for r in rows])


def table1(runs: dict, last: int = 10) -> list[dict]:
    """One row per method; ``last``: the episodes at the end of training whose 10 s reward
    is compared with plain SAC's (the issue's "within 10 %")."""
    out = []
    for m in methods_in_order(runs):
        seeds = sorted(s for mm, s in runs if mm == m)
        per = [runs[(m, s)] for s in seeds]
        unsafe = [100.0 * _col(r, "unsafe").mean() for r in per]
        in_target = [100.0 * _col(r, "in_target_final").mean() for r in per]
        interv = [float(np.nanmean(_col(r, "intervention_rate"))) for r in per]
        fallbacks = [float(np.nanmean(_col(r, "fallbacks"))) for r in per]
        r10 = [float(np.nanmean(_col(r, "reward_first_10s"))) for r in per]
        r10_last = [float(np.nanmean(_col(r[-last:], "reward_first_10s"))) for r in per]
        # plain SAC has no filter: an all-NaN column is NaN, not a warning
        qp = [_nanmean(_col(r, "qp_time_mean_s")) for r in per]
        wall = [float(np.nanmax(_col(r, "wall_s"))) / 60.0 for r in per]
        mu, sd = mean_std(unsafe)
        last_mu, last_sd = mean_std(r10_last)
        n_ep = [len(r) for r in per]
        out.append(
            {
                "method": m,
                "label": LABELS.get(m, m),
                "seeds": len(seeds),
                "episodes_per_seed": f"{min(n_ep)}"
                if min(n_ep) == max(n_ep)
                else f"{min(n_ep)}-{max(n_ep)}",
                "pct_unsafe_mean": mu,
                "pct_unsafe_std": sd,
                "paper_pct_unsafe": PAPER_PCT_UNSAFE.get(m, math.nan),
                "pct_in_target_final_mean": mean_std(in_target)[0],
                "reward_first_10s_mean": mean_std(r10)[0],
                "last_episodes": last,
                "reward_first_10s_last_mean": last_mu,
                "reward_first_10s_last_std": last_sd,
                "intervention_rate_mean": mean_std(interv)[0],
                "fallbacks_per_episode_mean": mean_std(fallbacks)[0],
                "qp_time_mean_us": 1e6 * mean_std(qp)[0],
                "wall_minutes_mean": mean_std(wall)[0],
            }
        )
    sac = next((r for r in out if r["method"] == "sac"), None)
    for r in out:
        ref = sac["reward_first_10s_last_mean"] if sac else math.nan
        r["reward_last_vs_sac"] = r["reward_first_10s_last_mean"] / ref if ref else math.nan
    return out


def _fmt(v: float, digits: int = 3) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}f}"


def plus_minus(mean: float, std: float, digits: int = 3) -> str:
    """``mean ± std``, or the mean alone where there is no spread (one seed)."""
    return _fmt(mean, digits) + (f" ± {_fmt(std, digits)}" if math.isfinite(std) else "")


# --- the caption: where each filter departs from the paper's -------------------------------
# The paper's filter (docs/reference.md, "The modified cartpole"): the authors' uniform 51^4
# grid over xdot and thetadot +-10 (problem=cartpole), frozen beyond the horizon; the QP
# argmin |u - u_nom|^2 s.t. V_t + min_d grad V . f >= -5 V, no margin, on V itself.
PAPER_PROBLEM = "cartpole"
PAPER_ALPHA = 5.0
_PAPER_CONF = Path(__file__).resolve().parents[1] / "conf" / "problem" / f"{PAPER_PROBLEM}.yaml"


def _grid_text(problem: Mapping[str, Any]) -> str:
    g = problem.get("grid") or {}
    parts = []
    for i, (lo, hi) in enumerate(zip(g.get("lo", []), g.get("hi", []), strict=False)):
        stretch = (g.get("stretch") or [0] * 4)[i]
        packed = f", sinh-packed ({stretch:g}) around 0" if stretch else ""
        if i >= 2:
            parts.append(f"{DIMS[i]} {lo}..{hi}{packed}")
    shape = "x".join(str(n) for n in g.get("shape", []))
    return f"{shape} nodes, " + ", ".join(parts)


def _set_text(spec: Mapping[str, Any]) -> str:
    """A box or the complement of a box from a problem config, in words."""
    if spec.get("type") == "complement":
        return "outside " + _set_text(spec.get("set") or {})
    if spec.get("type") != "box":
        return str(dict(spec))
    parts = []
    for i, (lo, hi) in enumerate(zip(spec.get("lo", []), spec.get("hi", []), strict=False)):
        name = DIMS[i] if i < len(DIMS) else f"x{i}"
        if lo is not None or hi is not None:
            parts.append(f"{name} {'' if lo is None else lo}..{'' if hi is None else hi}")
    return ", ".join(parts)


@functools.cache
def _paper_failure() -> dict:
    """The paper problem's failure set, as its config file writes it (read once)."""
    import yaml

    return yaml.safe_load(_PAPER_CONF.read_text())["problem"]["failure"]


def _failure_change(failure: Mapping[str, Any] | None) -> str | None:
    """How a run's failure set differs from the paper's problem's (None: the same, or not
    recorded), comparing the members of the two unions."""
    if not failure:
        return None
    paper = _paper_failure()

    def members(f: Mapping[str, Any]) -> list:
        return list(f.get("sets", [])) if f.get("type") == "union" else [f]

    ours, theirs = members(failure), members(paper)
    added = [m for m in ours if m not in theirs]
    dropped = [m for m in theirs if m not in ours]
    if not added and not dropped:
        return None
    text = " or ".join(_set_text(m) for m in added) or "nothing"
    was = " or ".join(_set_text(m) for m in dropped) or "nothing"
    return f"failure {text} in place of the paper's {was}"


def departures(config: Mapping[str, Any]) -> list[str]:
    """Every difference of this run's filter from the paper's, in words (empty: none, or no
    filter)."""
    if not config.get("method", {}).get("filter", False):
        return []
    out = []
    problem, filt = config.get("problem", {}), config.get("filter", {})
    value, end = config.get("value") or {}, config.get("dense_end")
    if value.get("source", "grid") == "neural":
        out.append(f"a neural value ({value.get('path')}) in place of the grid")
    elif problem.get("name") != PAPER_PROBLEM:
        out.append(
            f"grid `{problem.get('name')}` ({_grid_text(problem)}) in place of the authors' "
            "uniform 51^4 over xdot, thetadot +-10"
        )
    # the authors' code computes the tube ("by the deadline"; docs/reference.md), as the
    # as-published rows do; "set" is the paper's own eq. 4
    if problem.get("mode") == "set":
        out.append(
            "mode set: in the target at the deadline, as the paper's eq. 4 (the authors' code "
            "and the as-published rows: by the deadline)"
        )
    if problem.get("target_margin"):
        m = problem["target_margin"]
        out.append(f"aims at the target shrunk by {m:g} (l = s_T - {m:g}; scored on the target)")
    failure = _failure_change(problem.get("failure"))
    if failure:
        out.append(failure)
    if end:
        out.append(
            f"the last {end['span']:g} s of V from a second solve with {end['n_times']} slices"
        )
    if value.get("delta"):
        out.append(f"filters on V - {value['delta']:g} (paper: V)")
    if float(filt.get("alpha", PAPER_ALPHA)) != PAPER_ALPHA:
        out.append(f"alpha {filt['alpha']:g} (paper: 5)")
    if filt.get("margin"):
        band = filt.get("margin_band")
        fade = f", faded out over 0 <= V - delta <= {band:g}" if band else ""
        out.append(f"margin {filt['margin']:g} on the constraint{fade} (paper: 0)")
    if filt.get("lookahead_dt"):
        out.append(
            f"one-step lookahead: each action checked by an RK4 step of {filt['lookahead_dt']:g} s"
        )
    n = filt.get("fallback_candidates")
    out.append(
        f"an infeasible QP takes the best of {n} actions by one RK4 step"
        if n
        else "an infeasible QP takes the HJ optimal (bang-bang) control"
    )
    return out


def caption(configs: Mapping[str, Mapping[str, Any]], labels: Mapping[str, str]) -> str:
    """The Table 1 caption lines: per filtered method, its departures from the paper's filter
    (``configs``: one run config per method)."""
    lines = [
        "Departures of each method's filter from the paper's (read from the runs' configs; "
        "the paper's: the authors' grid, alpha 5, no margin, no lookahead, on V; an "
        "infeasible QP is not specified there). deepra solves the QP in closed form, the "
        "same minimiser as a QP solver's:"
    ]
    for method, cfg in configs.items():
        found = departures(cfg)
        if found:
            lines.append(f"- {labels.get(method, method)}: " + "; ".join(found) + ".")
    return "\n".join(lines) + "\n"


def method_configs(paths: list[str | os.PathLike]) -> dict[str, dict[str, Any]]:
    """One run config per method (the ``config.yaml`` or ``.json`` beside each ``episodes.csv``), checked
    to name the same filter for every seed of a method."""
    import yaml

    out: dict[str, dict[str, Any]] = {}
    for p in paths:
        p = Path(p)
        for f in [p] if p.is_file() else sorted(p.rglob("episodes.csv")):
            found = [
                f.parent / n for n in ("config.yaml", "config.json") if (f.parent / n).is_file()
            ]
            if not found:
                continue
            path = found[0]
            cfg = yaml.safe_load(path.read_text())  # JSON is YAML
            method = cfg.get("method", {}).get("name")
            if method in out and departures(out[method]) != departures(cfg):
                raise ValueError(f"the {method} runs differ in their filter settings ({path})")
            out.setdefault(method, cfg)
    return out


def write_table1(rows: list[dict], out: Path, notes: str = "") -> None:
    with (out / "table1.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    head = [
        "method",
        "seeds",
        "episodes / seed",
        "% unsafe (mean ± std)",
        "paper",
        "% ending in target",
        "reward first 10 s (all)",
        f"reward first 10 s (last {rows[0]['last_episodes']})",
        "vs SAC",
        "intervention rate",
        "fallbacks / episode",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append(
            f"| {r['label']} | {r['seeds']} | {r['episodes_per_seed']} | "
            f"{plus_minus(r['pct_unsafe_mean'], r['pct_unsafe_std'])} | "
            f"{_fmt(r['paper_pct_unsafe'])} | {_fmt(r['pct_in_target_final_mean'], 1)} | "
            f"{_fmt(r['reward_first_10s_mean'], 1)} | "
            f"{plus_minus(r['reward_first_10s_last_mean'], r['reward_first_10s_last_std'], 1)} | "
            f"{_fmt(r['reward_last_vs_sac'], 2)} | {_fmt(r['intervention_rate_mean'], 3)} | "
            f"{_fmt(r['fallbacks_per_episode_mean'], 1)} |"
        )
    (out / "table1.md").write_text(
        "Table 1: % of unsafe training episodes (any step in the failure set), mean ± sample "
        "std over seeds.\n\n" + "\n".join(lines) + "\n" + (f"\n{notes}" if notes else "")
    )


def write_learned_vs_grid(rows: list[dict], out: Path) -> bool:
    """The learned-value arm beside the grid-value arm; ``False`` if the sweep lacks one."""
    by = {r["method"]: r for r in rows}
    if LEARNED not in by or GRID not in by:
        return False
    keys = [
        ("seeds", "seeds", 0),
        ("pct_unsafe_mean", "% unsafe", 3),
        ("pct_unsafe_std", "% unsafe (std)", 3),
        ("pct_in_target_final_mean", "% ending in target", 1),
        ("reward_first_10s_last_mean", "reward first 10 s (last episodes)", 1),
        ("intervention_rate_mean", "intervention rate", 3),
        ("fallbacks_per_episode_mean", "fallbacks / episode", 1),
        ("qp_time_mean_us", "QP solve time / step (us, value lookup excluded)", 1),
        ("wall_minutes_mean", "wall minutes / run", 1),
    ]
    with (out / "learned_vs_grid.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["quantity", "grid", "learned"])
        for k, _, _ in keys:
            w.writerow([k, by[GRID][k], by[LEARNED][k]])
    lines = ["| quantity | grid value | learned value |", "|---|---|---|"]
    for k, name, d in keys:
        lines.append(
            f"| {name} | {_fmt(float(by[GRID][k]), d)} | {_fmt(float(by[LEARNED][k]), d)} |"
        )
    (out / "learned_vs_grid.md").write_text(
        "SAC-RACBF with the filter on the grid value against the same filter on the neural "
        "value (both at their level: V - delta).\n\n" + "\n".join(lines) + "\n"
    )
    return True


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    if window <= 1:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    out = np.empty_like(y)
    for i in range(len(y)):
        lo = max(0, i - window + 1)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out


def curves(runs: dict, key: str, window: int) -> dict[str, dict[str, np.ndarray]]:
    """Per method: ``step``, ``mean`` and ``std`` over seeds of ``key`` per episode."""
    out = {}
    for m in methods_in_order(runs):
        per = [runs[k] for k in sorted(runs) if k[0] == m]
        n = min(len(r) for r in per)
        ys = np.stack([_smooth(_col(r[:n], key), window) for r in per])
        steps = np.stack([_col(r[:n], "step") for r in per]).mean(0)
        std = ys.std(0, ddof=1) if len(per) > 1 else np.zeros(n)
        out[m] = {"step": steps, "mean": ys.mean(0), "std": std, "seeds": len(per)}
    return out


def _write_curves(data: dict[str, dict[str, dict]], path: Path) -> None:
    """``data[quantity][method]`` -> one CSV row per quantity, method and episode."""
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["quantity", "method", "episode", "step", "mean", "std", "seeds"])
        for q, per in data.items():
            for m, c in per.items():
                for i in range(len(c["step"])):
                    w.writerow([q, m, i, int(c["step"][i]), c["mean"][i], c["std"][i], c["seeds"]])


def _band(ax, c: dict, label: str) -> None:
    (line,) = ax.plot(
        c["step"], c["mean"], label=f"{label} ({c['seeds']} seed{'s' * (c['seeds'] != 1)})"
    )
    lo, hi = c["mean"] - c["std"], c["mean"] + c["std"]
    ax.fill_between(c["step"], lo, hi, alpha=0.25, color=line.get_color(), linewidth=0)


def figure3(runs: dict, out: Path, window: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = curves(runs, "reward_first_10s", window)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for m, cm in c.items():
        _band(ax, cm, LABELS.get(m, m))
    ax.set_xlabel("environment steps")
    ax.set_ylabel("reward over the first 10 s")
    ax.set_title("Reward over the first 10 s of each episode (mean ± std over seeds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "figure3.png", dpi=150)
    plt.close(fig)
    _write_curves({"reward_first_10s": c}, out / "figure3.csv")


def figure4(runs: dict, out: Path, window: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    first = next(iter(runs.values()))[0]
    dims = [k[len("dist_") :] for k in first if k.startswith("dist_")] or DIMS
    data = {f"dist_{d}": curves(runs, f"dist_{d}", window) for d in dims}
    fig, axes = plt.subplots(1, len(dims), figsize=(3.6 * len(dims), 3.4), squeeze=False)
    for ax, d in zip(axes[0], dims, strict=True):
        for m, cm in data[f"dist_{d}"].items():
            _band(ax, cm, LABELS.get(m, m))
        ax.set_title(f"final distance to target: {d}")
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("distance outside the target box (0 inside)")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "figure4.png", dpi=150)
    plt.close(fig)
    _write_curves(data, out / "figure4.csv")


def aggregate(
    paths: list[str | os.PathLike], out_dir: str | os.PathLike, window: int = 1, last: int = 10
) -> dict:
    if last < 1:
        raise ValueError(f"--last must be at least 1 episode, got {last}")
    runs = find_runs(paths)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = table1(runs, last)
    configs = method_configs(paths)
    write_table1(
        rows, out, caption({m: configs[m] for m in methods_in_order(runs) if m in configs}, LABELS)
    )
    write_learned_vs_grid(rows, out)
    figure3(runs, out, window)
    figure4(runs, out, window)
    return {"runs": sorted(runs), "table1": rows, "out": str(out)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("paths", nargs="+", help="sweep or run directories (searched for episodes.csv)")
    ap.add_argument("--out", default=None, help="output directory (default: the first path)")
    ap.add_argument("--window", type=int, default=1, help="moving-average window, in episodes")
    ap.add_argument(
        "--last", type=int, default=10, help="episodes at the end whose 10 s reward is compared"
    )
    args = ap.parse_args(argv)
    out = args.out or (args.paths[0] if Path(args.paths[0]).is_dir() else ".")
    try:
        res = aggregate(args.paths, out, args.window, args.last)
    except ValueError as e:
        print(f"aggregate: {e}", file=sys.stderr)
        return 2
    print(f"[aggregate] {len(res['runs'])} runs -> {out}")
    print((Path(out) / "table1.md").read_text())
    if (Path(out) / "learned_vs_grid.md").is_file():
        print((Path(out) / "learned_vs_grid.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
