"""The learned filter against the grid filter: one headline figure, its data, TensorBoard,
and the adversarial-rollout table of both filters.

    python -m experiments.analysis.learned_vs_grid \\
        --grid-runs experiments/results/reproduce_cpu100k/band_0.01/runs \\
        --learned-runs experiments/results/reproduce_cpu100k/learned_distilled/runs \\
        --grid-rollouts experiments/results/reproduce_cpu100k/band_0.01/rollouts/band_0.01_start0.05.csv \\
        --learned-rollouts experiments/results/reproduce_cpu100k/learned_distilled/rollouts/rollouts.csv \\
        --network weights/cartpole_distilled_value.pt [--grid GRID.pt] \\
        --out experiments/results/reproduce_cpu100k/learned_distilled

Reads the SAC-RACBF runs (``episodes.csv``) of both arms and the ``filter_rollouts`` CSVs of
both filters, and writes into ``--out``:

- ``headline.png`` and ``headline.csv``: the zero level sets of the learned value (and of
  ``--grid``, a grid artifact, when given) on the x-theta plane at rest; per training
  episode, mean and std over seeds, of the lowest ``V`` reached, the 10 s reward, the
  intervention rate and the share of seeds back at base (in the target) at the episode's
  deadline; and the rollout failures and misses per policy;
- ``rollouts.md`` / ``rollouts.csv``: failures, deadline misses, interventions, fallbacks,
  the lowest ``V`` and ``rate_error_p01`` (realised minus predicted dV/dt over a control
  step on the changed steps, 1 % quantile) per policy and filter;
- ``runs.md`` / ``runs.csv``: per arm and seed, the unsafe episodes (and when), episodes at
  base, reward, filter activity, lowest ``V`` and final distances (:func:`run_table`);
- ``tb/``: the same curves as TensorBoard scalars (``grid/*``, ``learned/*``) and the figure.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from experiments.aggregate import GRID, LEARNED, _band, curves, find_runs
from experiments.analysis.common import load_value_file, parser, write_csv

CURVES = [  # (episodes.csv column, label)
    ("min_value", "lowest V - level in each training episode"),
    ("reward_first_10s", "10 s reward"),
    ("intervention_rate", "intervention rate"),
    ("in_target_final", "share of seeds back at base at the deadline"),
]
SLICE_TIMES = (-0.8, -1.6, -3.2, -10.0)
ROLLOUT_KEYS = [
    "policy",
    "rollouts",
    "failures",
    "misses",
    "interventions",
    "fallbacks",
    "steps",
    "min_value",
    "rate_error_p01",
]


def run_table(runs: dict, arms: dict[str, str], last: int = 10, early: int = 35) -> list[dict]:
    """Per arm and seed, from ``episodes.csv``: unsafe episodes (all, within the first
    ``early``, with filtered random seed steps), episodes at base, the reward over the last
    ``last`` episodes, filter activity, the lowest ``V - level``, the mean final distance to
    the target over the last ``last`` episodes and the run's wall time."""
    out = []
    for (method, seed), rows in sorted(runs.items(), key=lambda kv: (arms[kv[0][0]], kv[0][1])):
        col = lambda k, rs=rows: np.array([float(r[k]) for r in rs])  # noqa: E731
        unsafe = [r for r in rows if r["unsafe"] == "1"]
        tail = rows[-last:]
        out.append({
            "arm": arms[method], "seed": seed, "episodes": len(rows), "unsafe": len(unsafe),
            f"unsafe_first_{early}": sum(int(r["episode"]) < early for r in unsafe),
            "unsafe_with_random_steps": sum(int(r["random_steps"]) > 0 for r in unsafe),
            "in_target": int(col("in_target_final").sum()),
            "reward_last": float(col("reward_first_10s", tail).mean()),
            "steps_changed": float(col("intervention_rate").mean()),
            "fallbacks_per_episode": float(col("fallbacks").mean()),
            "lowest_value": float(col("min_value").min()),
            **{f"final_{k}_last": float(col(k, tail).mean()) for k in ("dist_x", "dist_xdot", "dist_thetadot")},
            "wall_minutes": float(rows[-1]["wall_s"]) / 60,
        })  # fmt: skip
    return out


def write_run_table(rows: list[dict], out: Path) -> None:
    write_csv(out / "runs.csv", rows)
    head = list(rows[0])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [f"{v:.3f}" if isinstance(v, float) else str(v) for v in r.values()]
        lines.append("| " + " | ".join(cells) + " |")
    (out / "runs.md").write_text(
        "Per run, from its episodes.csv (final distances and reward: the last 10 episodes).\n\n"
        + "\n".join(lines)
        + "\n"
    )


def read_rollouts(path: Path) -> list[dict]:
    """The filtered rows of a ``filter_rollouts`` CSV (one per policy)."""
    with path.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r.get("filtered") in ("True", "true", "1")]
    if not rows:
        raise SystemExit(f"{path}: no filtered rows (a filter_rollouts.py rollouts.csv?)")
    missing = set(ROLLOUT_KEYS) - set(rows[0])
    if missing:
        raise SystemExit(f"{path}: missing column(s) {sorted(missing)}")
    return [{k: r[k] for k in ROLLOUT_KEYS} for r in rows]


def rollout_table(grid: list[dict], learned: list[dict]) -> list[dict]:
    """One row per filter and policy, then a total per filter."""
    out = []
    for name, rows in (("grid", grid), ("learned", learned)):
        for r in rows:
            steps = float(r["steps"])
            out.append(
                {
                    "filter": name,
                    "policy": r["policy"],
                    "rollouts": int(r["rollouts"]),
                    "failures": int(r["failures"]),
                    "misses": int(r["misses"]),
                    "changed_share": float(r["interventions"]) / steps,
                    "fallback_share": float(r["fallbacks"]) / steps,
                    "min_value": float(r["min_value"]),
                    "rate_error_p01": float(r["rate_error_p01"]),
                }
            )
        mine = [o for o in out if o["filter"] == name]
        out.append(
            {
                "filter": name,
                "policy": "all",
                "rollouts": sum(o["rollouts"] for o in mine),
                "failures": sum(o["failures"] for o in mine),
                "misses": sum(o["misses"] for o in mine),
                "changed_share": float(np.mean([o["changed_share"] for o in mine])),
                "fallback_share": float(np.mean([o["fallback_share"] for o in mine])),
                "min_value": min(o["min_value"] for o in mine),
                "rate_error_p01": min(o["rate_error_p01"] for o in mine),
            }
        )
    return out


def write_rollouts(rows: list[dict], out: Path) -> None:
    write_csv(out / "rollouts.csv", rows)
    lines = [
        "| filter | policy | rollouts | failures | deadline misses | steps changed | "
        "fallback steps | lowest V - level | rate_error_p01 (V/s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        bold = "**" if r["policy"] == "all" else ""
        lines.append(
            f"| {r['filter']} | {r['policy']} | {r['rollouts']} | {bold}{r['failures']}{bold} | "
            f"{bold}{r['misses']}{bold} | {100 * r['changed_share']:.1f} % | "
            f"{100 * r['fallback_share']:.1f} % | {r['min_value']:.3f} | {r['rate_error_p01']:.2f} |"
        )
    note = (
        "Adversarial filter rollouts, the grid filter beside the learned one: 4 nominal "
        "policies, each from its own starts drawn uniform in the filter's set "
        "(`rollouts.start_level`), run to the deadline. The 'all' row sums failures and "
        "misses, averages the shares and takes the lowest V and rate error.\n\n"
    )
    (out / "rollouts.md").write_text(note + "\n".join(lines) + "\n")


def level_sets(network: Path, grid: Path | None) -> list[tuple[str, object]]:
    """``(label, SliceData)`` of the learned value and, if given, the grid's."""
    from deepra.plotting import slice_values

    out = []
    for label, path in (("learned", network), ("grid", grid)):
        if path is None:
            continue
        value = load_value_file(path, raw=True)
        times = [t for t in SLICE_TIMES if t >= -value.horizon]
        problem = getattr(value, "problem", None)
        out.append(
            (
                label,
                slice_values(
                    value,
                    times,
                    dims=("x", "theta"),
                    fixed={"xdot": 0.0, "thetadot": 0.0},
                    bounds=((-1.9, 1.9), (-math.pi, math.pi)),
                    resolution=121,
                    problem=problem,
                ),
            )
        )
    return out


def _level_panel(ax, slices: list, level: float) -> None:
    import matplotlib.pyplot as plt

    styles = {"learned": "-", "grid": "--"}
    colours = plt.cm.viridis(np.linspace(0, 0.9, len(SLICE_TIMES)))
    for label, s in slices:
        a0, a1 = s.axis0.numpy(), s.axis1.numpy()
        for i, t in enumerate(s.times):
            colour = colours[SLICE_TIMES.index(t)]
            v = s.values[i].numpy().T
            if v.min() < level < v.max():
                ax.contour(a0, a1, v, levels=[level], colors=[colour], linestyles=styles[label])
            if label == "learned":
                ax.plot([], [], color=colour, label=f"t = {t:g} s")
    ax.legend(fontsize=7, loc="upper right")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("theta [rad]")
    both = ": learned solid, grid dashed" if len(slices) > 1 else ", the learned value"
    ax.set_title(f"{{V >= {level:g}}} at xdot = thetadot = 0{both}", fontsize=9)


def _trace_panel(ax, traces: list[dict]) -> None:
    """Both values along the first fixed actor's first episode behind each filter."""
    actor = traces[0]["actor"]
    for fname, colour in (("grid", "C0"), ("learned", "C1")):
        rows = [r for r in traces if r["actor"] == actor and r["filter"] == fname]
        if not rows:
            continue
        tau = np.array([float(r["time_to_go"]) for r in rows])
        for key, style in (("v_learned", "-"), ("v_grid", ":")):
            ax.plot(-tau, [float(r[key]) for r in rows], style, color=colour, lw=1,
                    label=f"{key[2:]} V - level, {fname} filter acting")  # fmt: skip
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_ylim(-0.3, 0.12)  # the last second's plunge is off the panel; the CSV has it
    ax.set_xlabel("t [s] (0: the deadline)")
    ax.set_title(f"V along the same episode (actor {actor}, same start; clipped)", fontsize=9)
    ax.legend(fontsize=7)


def _rollout_panel(ax, table: list[dict]) -> None:
    pols = [r["policy"] for r in table if r["filter"] == "grid" and r["policy"] != "all"]
    x = np.arange(len(pols))
    for j, arm in enumerate(("grid", "learned")):
        rows = {r["policy"]: r for r in table if r["filter"] == arm}
        n = np.array([rows[p]["rollouts"] for p in pols], dtype=float)
        for k, (key, alpha) in enumerate((("failures", 1.0), ("misses", 0.5))):
            share = np.array([rows[p][key] for p in pols]) / n * 100
            ax.bar(x + 0.4 * j - 0.3 + 0.2 * k, share, 0.2, alpha=alpha, color=f"C{j}",
                   label=f"{arm}: {'failures' if k == 0 else 'deadline misses'}")  # fmt: skip
    ax.set_xticks(x, [p.replace("_", " ") for p in pols], fontsize=7)
    ax.set_ylabel("% of rollouts")
    ax.set_title("adversarial filter rollouts", fontsize=9)
    ax.legend(fontsize=7)


def headline(data: dict, slices: list, table: list[dict], traces: list[dict] | None,
             out: Path, level: float) -> Path:  # fmt: skip
    """The figure: level sets, V along one episode, the training curves, the rollouts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 4, figsize=(20, 9))
    _level_panel(axes[0, 0], slices, level)
    if traces:
        _trace_panel(axes[0, 1], traces)
    else:
        axes[0, 1].set_axis_off()
    for ax, (key, label) in zip(axes.flat[2:6], CURVES, strict=True):
        for arm in ("grid", "learned"):
            if arm in data[key]:
                _band(ax, data[key][arm], f"{arm} value")
        ax.set_xlabel("environment step (SAC training)")
        ax.set_title(label, fontsize=9)
        if key == "min_value":
            ax.axhline(0.0, color="k", lw=0.6)
        ax.legend(fontsize=7)
    _rollout_panel(axes[1, 2], table)
    axes[1, 3].set_axis_off()
    axes[1, 3].text(0, 1, _caption(data, table), va="top", fontsize=9, family="monospace")
    fig.suptitle("SAC-RACBF: the filter on the learned value against the filter on the grid value")
    fig.tight_layout()
    path = out / "headline.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _caption(data: dict, table: list[dict]) -> str:
    """The panel of numbers: the curves' last episode and the rollout totals."""
    lines = []
    for arm in ("grid", "learned"):
        last = {k: data[k][arm]["mean"][-1] for k, _ in CURVES if arm in data[k]}
        tot = next(r for r in table if r["filter"] == arm and r["policy"] == "all")
        seeds = data["reward_first_10s"][arm]["seeds"]
        lines += [
            f"{arm} value ({seeds} seeds), last episodes:",
            f"  10 s reward        {last['reward_first_10s']:7.1f}",
            f"  back at base       {100 * last['in_target_final']:6.0f} %",
            f"  steps changed      {100 * last['intervention_rate']:6.0f} %",
            f"  rollouts failed    {tot['failures']:4d} / {tot['rollouts']}",
            f"  rollouts missed    {tot['misses']:4d} / {tot['rollouts']}",
            "",
        ]
    return "\n".join(lines)


def write_tensorboard(data: dict, png: Path, tb: Path) -> None:
    """The curves as scalars per arm (step = environment step) and the figure as an image."""
    import matplotlib.image as mpimg
    from torch.utils.tensorboard import SummaryWriter

    with SummaryWriter(str(tb)) as w:
        for key, _ in CURVES:
            for arm, c in data[key].items():
                for step, v in zip(c["step"], c["mean"], strict=True):
                    w.add_scalar(f"{arm}/{key}", float(v), int(step))
        img = mpimg.imread(png)[..., :3]
        w.add_image("headline", img, dataformats="HWC")


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__)
    p.add_argument("--grid-runs", type=Path, required=True)
    p.add_argument("--learned-runs", type=Path, required=True)
    p.add_argument("--grid-rollouts", type=Path, required=True)
    p.add_argument("--learned-rollouts", type=Path, required=True)
    p.add_argument("--network", type=Path, required=True, help="the learned arm's network")
    p.add_argument("--grid", type=Path, default=None, help="a grid artifact to draw beside it")
    p.add_argument("--level", type=float, default=0.05, help="the level both filters keep")
    p.add_argument("--window", type=int, default=5, help="moving average over episodes")
    p.add_argument("--traces", type=Path, default=None, help="learned_vs_grid_traces' traces.csv")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    for f in (args.grid_runs, args.learned_runs, args.grid_rollouts, args.learned_rollouts):
        if not f.exists():
            raise SystemExit(f"not found: {f}")
    runs = {**find_runs([args.grid_runs]), **find_runs([args.learned_runs])}
    arms = {GRID: "grid", LEARNED: "learned"}
    runs = {k: v for k, v in runs.items() if k[0] in arms}
    if {m for m, _ in runs} != set(arms):
        raise SystemExit(f"need runs of both {GRID} and {LEARNED}, found {sorted(runs)}")
    data = {
        key: {arms[m]: c for m, c in curves(runs, key, args.window).items()} for key, _ in CURVES
    }
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "headline.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["quantity", "value", "episode", "step", "mean", "std", "seeds"])
        for key, per in data.items():
            for arm, c in per.items():
                for i in range(len(c["step"])):
                    w.writerow(
                        [key, arm, i, int(c["step"][i]), c["mean"][i], c["std"][i], c["seeds"]]
                    )
    write_run_table(run_table(runs, arms), args.out)
    table = rollout_table(read_rollouts(args.grid_rollouts), read_rollouts(args.learned_rollouts))
    write_rollouts(table, args.out)
    slices = level_sets(args.network, args.grid)
    traces = None
    if args.traces is not None:
        with args.traces.open(newline="") as fh:
            traces = list(csv.DictReader(fh))
    png = headline(data, slices, table, traces, args.out, args.level)
    write_tensorboard(data, png, args.out / "tb")
    print((args.out / "rollouts.md").read_text())
    print(f"wrote {png}, headline.csv, runs.md/csv, rollouts.md/csv and tb/ in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
