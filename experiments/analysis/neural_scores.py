"""Learned values scored against a grid truth on the truth's own nodes (Air3D, the cartpole).

Each problem has its headline set. Air3D is scored as DeepReach scores it, by the backward
reachable tube, the *unsafe* set ``{V < 0}``: the safe set is most of its box, so that IoU is
near 1 for almost any answer. The cartpole's reach-avoid set ``{V >= 0}`` is the small one.
Both IoUs are given, per time and as a mean over the truth's stored slices (t = 0 excluded:
there every value is the exact terminal one):

* ``iou_brt``: Jaccard index of ``{V < 0}``; ``iou_safe``: Jaccard index of ``{V >= 0}``;
* ``false_safe``: share of the box with ``V_learned >= 0 > V_true``; ``false_safe_of_learned``:
  the same as a share of the learned safe set;
* ``false_unsafe``: share of the box with ``V_learned < 0 <= V_true``.

    python -m experiments.analysis.neural_scores NAME=value.pt [...] --out DIR [--problem P]

``--problem`` is ``air3d`` (the default; the 101^3 grid, times -0.25 ... -1 s) or
``cartpole_resolved`` (the resolved 51^4 grid, times -0.8 ... -3.2 s, every
``--slice-stride``-th stored slice in the horizon mean; ``--node-stride K`` scores every K-th
node along each axis, for quick comparisons). A ``NAME=PATH`` may also be a grid
artifact (a coarser solve, say): it is scored the same way, interpolated onto the nodes. With
``--plot`` the headline IoU per time and row goes to ``<out>/scores.png``. Each network's
rows are kept in ``<out>/scored/``: rerun with one more network, the others are read back
(while their file's contents, the times and the problem are the same).

Writes ``<out>/scores.json``, ``.csv`` and ``.md``, and ``<out>/summary.json`` for the first
network named (or the seeds ``--summary`` lists: mean and spread, and each seed's figures):
``reference``, ``iou`` (the headline set's, per time), ``iou_mean``, ``iou_full_horizon``
(mean over the stored slices), ``false_safe`` (mean over the four times), ``train_minutes``,
``threads`` and ``seeds`` (from the ``summary.json`` and the ``.hydra/config.yaml`` that
train_value wrote beside the network, or a ``config.yaml`` copied there). The grid comes from
the cache (``experiments/solve_grid.py problem=P`` first).
"""

from __future__ import annotations

import csv
import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import torch

from experiments.analysis.common import (
    REPO_ROOT,
    add_base_dir,
    chunked_values,
    load_cached_grid,
    load_value_file,
    named_paths,
    parser,
)


@dataclass(frozen=True)
class Scoring:
    """How one problem is scored: its truth, times, headline set and target line."""

    reference: str
    times: tuple[float, ...]
    headline: str  # iou_brt | iou_safe
    target: float  # the IoU target, drawn on the plot


SCORINGS = {
    "air3d": Scoring("air3d grid 101^3 (deepra's WENO5 solver), its nodes",
                     (-0.25, -0.5, -0.75, -1.0), "iou_brt", 0.95),
    "cartpole_resolved": Scoring("cartpole_resolved grid 51^4 (velocity axes stretched), its nodes",
                                 (-0.8, -1.6, -2.4, -3.2), "iou_safe", 0.80),
}  # fmt: skip


def scores(learned: torch.Tensor, truth: torch.Tensor) -> dict[str, float]:
    """The set scores of two value arrays on the same nodes."""
    ls, ts = learned >= 0, truth >= 0
    n = truth.numel()

    def iou(a: torch.Tensor, b: torch.Tensor) -> float:
        union = int((a | b).sum())
        return float((a & b).sum()) / union if union else 1.0

    fs = int((ls & ~ts).sum())
    return {
        "iou_brt": iou(~ls, ~ts),
        "iou_safe": iou(ls, ts),
        "false_safe": fs / n,
        "false_safe_of_learned": fs / max(int(ls.sum()), 1),
        "false_unsafe": int((~ls & ts).sum()) / n,
    }


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _mean_and_spread(values: list[float]) -> dict[str, float]:
    """Mean, and half the range (the spread over seeds; 0 for one run)."""
    return {"mean": sum(values) / len(values), "spread": (max(values) - min(values)) / 2}


def _record(scored: dict, path: Path, headline: str) -> dict:
    """One network's headline figures, with what its run dir says of its training."""
    trained = {}
    for candidate in (path.parent / "summary.json", path.parent / "train_summary.json"):
        if candidate.is_file():
            trained = json.loads(candidate.read_text())
            break
    seed, warm = trained.get("seed"), None  # neural_fit_truth's summary has its seed
    for hydra_cfg in (path.parent / ".hydra" / "config.yaml", path.parent / "config.yaml"):
        if hydra_cfg.is_file():
            from omegaconf import OmegaConf

            train_cfg = OmegaConf.load(hydra_cfg).neural.train
            seed, warm = train_cfg.seed, train_cfg.get("init_from")
            break
    minutes = trained.get("train_seconds", float("nan")) / 60
    if warm:  # a warm start: its own training counts too
        start = Path(warm).parent / "summary.json"
        minutes += json.loads(start.read_text())["train_seconds"] / 60 if start.is_file() else 0
    per_time = scored["per_time"]
    return {
        "network": str(path),
        "reference": scored["reference"],
        "headline": headline,
        "iou": {t: m[headline] for t, m in per_time.items()},
        "iou_mean": sum(m[headline] for m in per_time.values()) / len(per_time),
        "iou_full_horizon": scored["mean_over_slices"][headline],
        "false_safe": sum(m["false_safe"] for m in per_time.values()) / len(per_time),
        "iou_safe_set_mean": scored["mean_over_slices"]["iou_safe"],
        "iou_brt_mean": scored["mean_over_slices"]["iou_brt"],
        "train_minutes": minutes,
        "warm_start": warm,
        "threads": trained.get("threads"),
        "seed": seed,
    }


def _ablation(summary: dict, paths: dict[str, Path], sc: Scoring, out: Path) -> None:
    """One row per network (``ablation.md``, ``ablation.csv``): its minutes of training,
    the headline IoU per time, over the four times and over the horizon, and the shares."""
    table = []
    for name, scored in summary.items():
        rec = _record(scored, paths[name], sc.headline)
        per_time = scored["per_time"].values()
        row = {"row": name, "train_minutes": rec["train_minutes"]}
        row.update({f"iou_{t}": v for t, v in rec["iou"].items()})
        row.update({"iou_mean": rec["iou_mean"], "iou_full_horizon": rec["iou_full_horizon"]})
        for k in ("false_safe", "false_safe_of_learned", "false_unsafe"):
            row[k] = sum(m[k] for m in per_time) / len(per_time)
        table.append(row)
    with (out / "ablation.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    keys = list(table[0])[1:]
    lines = ["| " + " | ".join(["row", *keys]) + " |", "|" + "---|" * (len(keys) + 1)]
    for row in table:
        cells = [
            f"{row[k]:.1f}" if k == "train_minutes" else
            f"{100 * row[k]:.3f} %" if k.startswith("false") else f"{row[k]:.3f}"
            for k in keys
        ]  # fmt: skip
        lines.append("| " + " | ".join([row["row"], *cells]) + " |")
    (out / "ablation.md").write_text("\n".join(lines) + "\n")


def _plot(rows: list[dict], path: Path, problem: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = SCORINGS[problem]
    names = list(dict.fromkeys(r["network"] for r in rows))
    fig, ax = plt.subplots(figsize=(7, 3.6))
    width = 0.8 / len(names)
    for i, name in enumerate(names):
        mine = [r for r in rows if r["network"] == name and r["t"] in sc.times]
        xs = [sc.times.index(r["t"]) + i * width for r in mine]
        ax.bar(xs, [r[sc.headline] for r in mine], width, label=name)
    ax.axhline(sc.target, color="k", ls="--", lw=0.8, label=f"target {sc.target:g}")
    ticks = [k + 0.4 - width / 2 for k in range(len(sc.times))]
    ax.set_xticks(ticks, [f"t = {t:g} s" for t in sc.times])
    ax.set_ylabel("IoU of the BRT {V < 0}" if sc.headline == "iou_brt" else "IoU of {V >= 0}")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title(f"{problem}: learned values against its grid truth")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    p = parser(__doc__)
    p.add_argument("networks", nargs="+", metavar="NAME=PATH")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--plot", action="store_true", help="also write <out>/scores.png")
    p.add_argument(
        "--summary",
        metavar="NAME,NAME",
        help="the networks (seeds of one recipe) summary.json gives, mean and spread; "
        "default: the first one named",
    )
    p.add_argument("--problem", choices=sorted(SCORINGS), default="air3d")
    p.add_argument(
        "--slice-stride", type=int, default=1, metavar="K",
        help="the horizon mean over every K-th stored slice (default: all)",
    )  # fmt: skip
    p.add_argument(
        "--node-stride", type=int, default=1, metavar="K",
        help="score on every K-th node along each axis (default: all; 2 is 1/16 of a 4-D grid)",
    )  # fmt: skip
    add_base_dir(p)
    args = p.parse_args(argv)
    if args.slice_stride < 1 or args.node_stride < 1:
        raise SystemExit("--slice-stride and --node-stride must be >= 1")
    sc = SCORINGS[args.problem]
    sys.path.insert(0, str(REPO_ROOT / "experiments"))  # the user's module with Air3D
    truth = load_cached_grid(args.problem, args.base_dir)
    sub = (slice(None, None, args.node_stride),) * truth.grid.ndim
    nodes = truth.grid.states(torch.float64)[sub].reshape(-1, truth.grid.ndim)
    stored = [float(t) for t in truth.times.tolist() if t < 0]
    slices = stored[:: -args.slice_stride][::-1]  # every K-th, counted from the deadline
    rows = []
    times = sorted(set(slices) | set(sc.times))
    args.out.mkdir(parents=True, exist_ok=True)
    for name, path in named_paths(args.networks):
        # a row already scored (same file, same times, same truth) is read back, not redone
        key = {"sha256": _sha256(path), "times": times, "problem": args.problem}
        if args.node_stride > 1:  # rows scored on all nodes keep their old key
            key["node_stride"] = args.node_stride
        cached = args.out / "scored" / f"{name.replace('/', '__')}.json"
        if cached.is_file() and json.loads(cached.read_text())["key"] == key:
            rows += json.loads(cached.read_text())["rows"]
            continue
        net, mine = load_value_file(path), []
        for t in times:
            v_true = truth.at_time(t)[sub].reshape(-1).to(torch.float64)  # the truth's nodes
            v_net = chunked_values(net, nodes.to(torch.float32), t).to(torch.float64)
            mine.append({"network": name, "t": t, **scores(v_net, v_true)})
        cached.parent.mkdir(exist_ok=True)
        cached.write_text(json.dumps({"key": key, "rows": mine}) + "\n")
        rows += mine
    keys = [k for k in rows[0] if k not in ("network", "t")]
    summary = {}
    for name, _ in named_paths(args.networks):
        mine = [r for r in rows if r["network"] == name]
        summary[name] = {
            "reference": sc.reference,
            "per_time": {
                f"{r['t']:g}": {k: r[k] for k in keys} for r in mine if r["t"] in sc.times
            },
            "mean_over_slices": {
                k: sum(r[k] for r in mine if r["t"] in slices) / len(slices) for k in keys
            },
        }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scores.json").write_text(json.dumps(summary, indent=2) + "\n")
    paths = dict(named_paths(args.networks))
    picked = args.summary.split(",") if args.summary else [next(iter(paths))]
    unknown = [n for n in picked if n not in paths]
    if unknown:
        raise SystemExit(f"--summary names {unknown}, not among the networks")
    runs = [_record(summary[n], paths[n], sc.headline) for n in picked]
    out = {
        "networks": [r["network"] for r in runs],
        "reference": runs[0]["reference"],
        "headline": sc.headline,
        "slices_in_horizon_mean": len(slices),
        **{
            k: _mean_and_spread([r[k] for r in runs])
            for k in (
                "iou_mean",
                "iou_full_horizon",
                "false_safe",
                "iou_safe_set_mean",
                "train_minutes",
            )
        },
        "iou": {t: _mean_and_spread([r["iou"][t] for r in runs]) for t in runs[0]["iou"]},
        "threads": runs[0]["threads"],
        "seeds": [r["seed"] for r in runs],
        "per_seed": runs,
    }
    (args.out / "summary.json").write_text(json.dumps(out, indent=2) + "\n")
    _ablation(summary, paths, sc, args.out)
    with (args.out / "scores.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["network", "t", *keys])
        w.writeheader()
        w.writerows(rows)
    head = "| network | t | " + " | ".join(keys) + " |"
    lines = [head, "|" + "---|" * (len(keys) + 2)]
    for r in rows:
        if r["t"] in sc.times:
            vals = " | ".join(
                f"{100 * r[k]:.2f} %" if "false" in k else f"{r[k]:.4f}" for k in keys
            )
            lines.append(f"| {r['network']} | {r['t']:g} | {vals} |")
    for name, s in summary.items():
        m = s["mean_over_slices"]
        vals = " | ".join(f"{100 * m[k]:.2f} %" if "false" in k else f"{m[k]:.4f}" for k in keys)
        lines.append(f"| {name} | mean over slices | {vals} |")
    (args.out / "scores.md").write_text("\n".join(lines) + "\n")
    if args.plot:
        _plot(rows, args.out / "scores.png", args.problem)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
