"""Why actors behind the filter miss the deadline under attack: an at-scale
``evaluate_agent`` job's missed episodes replayed from their start states, each with its own
actor, behind the same filter and disturbance, beside as many of the same actors' in-target
episodes. Along each replay it records the filtered value ``V - delta``, the fallbacks and
the end state, and it reports how long before the deadline ``V - delta`` and ``V`` were last
at or above 0.

The actors act as in the job: with sampled actions (the at-scale jobs) a replay is a fresh
draw from the same start, so the share that misses again says how much the start decides a
miss.

    python -m experiments.analysis.missed_episode_traces \\
        experiments/results/safety_at_scale/runs_margin_actors/sac_racbf_adversarial \\
        --out experiments/results/safety_at_scale/missed_traces

Writes ``table.md``, ``episodes.csv`` (one row per replay), ``traces.csv`` and
``traces.png`` (``V - delta`` and the fallback share over the last seconds, per group).
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import sys
from pathlib import Path

import numpy as np
import torch

from experiments.analysis.common import REPO_ROOT, parser

GROUPS = ("missed", "in target")  # what the job's episode did
LAST_S = 3.0  # seconds before the deadline that traces.csv and the plot show


def read_job(run: Path) -> tuple[dict, list[dict[str, str]]]:
    """The job's ``summary.json`` and episode rows (``episodes.csv``, or gzipped as the
    committed jobs are)."""
    episodes = [run / n for n in ("episodes.csv.gz", "episodes.csv") if (run / n).is_file()]
    if not (run / "summary.json").is_file() or not episodes:
        raise SystemExit(
            f"{run} needs summary.json and episodes.csv[.gz] (an evaluate_agent at-scale job dir)"
        )
    summary = json.loads((run / "summary.json").read_text())
    opener = gzip.open if episodes[0].suffix == ".gz" else open
    with opener(episodes[0], "rt", newline="") as fh:
        return summary, list(csv.DictReader(fh))


def job_config(summary: dict, changes: list[str] = ()) -> dict:
    """The job's ``evaluate_agent`` config: its problem, method and disturbance, then its
    filter, dense end and value exactly as the summary records them, then ``changes``
    (``key=value``, e.g. ``value.delta=0.02``)."""
    from omegaconf import OmegaConf

    from deepra.config import app_config

    cfg = app_config(
        "evaluate_agent",
        [f"problem={summary['problem']}", f"method={summary['method']}",
         f"env.disturbance={summary['disturbance']}"],
    )  # fmt: skip
    for key in ("filter", "dense_end", "value"):
        cfg[key] = summary[key]
    if changes:
        merged = OmegaConf.merge(OmegaConf.create(cfg), OmegaConf.from_dotlist(list(changes)))
        cfg = OmegaConf.to_container(merged, resolve=True)
    return cfg


def pick(rows: list[dict[str, str]], per_actor: int, rng: np.random.Generator) -> list[dict]:
    """Per actor, up to ``per_actor`` missed episodes and as many in-target ones, at random,
    among those whose start the env accepts (speeds within its start bound)."""
    from deepra.envs.cartpole_env import MAX_START_SPEED

    out = []
    for actor in dict.fromkeys(r["actor"] for r in rows):
        ok = [r for r in rows if r["actor"] == actor
              and max(abs(float(r["start_xdot"])), abs(float(r["start_thetadot"])))
              <= MAX_START_SPEED]  # fmt: skip
        missed = [r for r in ok if r["in_target_final"] == "0"]
        hit = [r for r in ok if r["in_target_final"] == "1"]
        k = min(per_actor, len(missed), len(hit))
        for group, pool in zip(GROUPS, (missed, hit), strict=True):
            for i in rng.choice(len(pool), k, replace=False):
                out.append({**pool[i], "group": group})
    return out


def replay(
    cfg: dict, actor_paths: list[str], chosen: list[dict], seed: int, deterministic: bool
) -> dict:
    """Every chosen episode at once in an :class:`~deepra.envs.batch.EnvBatch`: per step
    ``V - delta`` and the fallback flag ``(steps, n)``, the end states and target test."""
    from deepra.agents.evaluate import actor_label, evaluation_setup
    from deepra.envs.batch import EnvBatch

    env, actors, filt = evaluation_setup(cfg, actor_paths, REPO_ROOT)
    if filt is None:
        raise SystemExit("the job ran without a filter: nothing to trace")
    labels = [actor_label(p) for p in actor_paths]
    which = np.array([labels.index(r["actor"]) for r in chosen])
    names = env.problem.dynamics.state_names
    batch = EnvBatch(env, len(chosen), seed)
    batch.reset(states=np.array([[float(r[f"start_{k}"]) for k in names] for r in chosen]))
    torch.manual_seed(seed)
    steps = env.episode_steps
    value = np.zeros((steps, batch.n))
    fallback = np.zeros((steps, batch.n), dtype=bool)
    unsafe = np.zeros(batch.n, dtype=bool)
    for k in range(steps):
        obs = torch.as_tensor(batch.observation())
        u = torch.zeros(batch.n, 1, dtype=torch.float64)
        with torch.no_grad():
            for a in np.unique(which):
                rows = torch.as_tensor(np.flatnonzero(which == a))
                u[rows] = actors[a].sample(obs[rows], deterministic)[0].to(torch.float64)
        out = filt.filter_batch(torch.as_tensor(batch.z), batch.time_to_go, u)
        value[k], fallback[k] = out.value.numpy(), out.fallback.numpy()
        grad = out.grad.numpy() if env.disturbance == "adversarial" else None
        res = batch.step(out.action.numpy(), grad)
        unsafe |= res.unsafe
    return {"value": value, "fallback": fallback, "z": res.z, "in_target": res.in_target,
            "unsafe": unsafe,
            "dt": env.dt, "target": env.problem.target, "names": names}  # fmt: skip


def last_tau_at_or_above(v: np.ndarray, level: float, dt: float) -> np.ndarray:
    """Per column, the time to go (s) at the last step with ``v >= level``; NaN if none.
    Row k of ``v`` is the filter call with ``(steps - k) * dt`` to go."""
    steps = len(v)
    above = v >= level
    last = steps - 1 - np.argmax(above[::-1], axis=0)
    return np.where(above.any(0), (steps - last) * dt, math.nan)


def per_episode(chosen: list[dict], rep: dict, delta: float) -> list[dict]:
    """One row per replay: the job's outcome and the replay's, the end excess per state,
    the time to go at the last ``V - delta >= 0`` and ``V >= 0``, and the last second's
    fallback share and lowest ``V - delta``."""
    from deepra.agents.episodes import target_distance

    v, fb, dt, names = rep["value"], rep["fallback"], rep["dt"], rep["names"]
    last = round(1.0 / dt)
    tau_shifted = last_tau_at_or_above(v, 0.0, dt)
    tau_raw = last_tau_at_or_above(v, -delta, dt)
    out = []
    for i, r in enumerate(chosen):
        excess = target_distance(rep["target"], rep["z"][i])
        row = {"actor": r["actor"], "chain": r["chain"], "episode": r["episode"],
               "group": r["group"], "replay_in_target": int(rep["in_target"][i]),
               "replay_unsafe": int(rep["unsafe"][i]),
               "tau_last_shifted_ge0": tau_shifted[i], "tau_last_value_ge0": tau_raw[i],
               "fallback_share_last_1s": float(fb[-last:, i].mean()),
               "lowest_shifted_last_1s": float(v[-last:, i].min()),
               "shifted_at_last_call": float(v[-1, i])}  # fmt: skip
        row.update({f"end_{k}": float(z) for k, z in zip(names, rep["z"][i], strict=True)})
        row.update({f"end_excess_{k}": float(e) for k, e in zip(names, excess, strict=True)})
        out.append(row)
    return out


def table(rows: list[dict], summary: dict, delta: float, changes: list[str] = ()) -> str:
    """The markdown summary: per job outcome and replay outcome, medians of the columns."""
    med = lambda k, rs: float(np.nanmedian([r[k] for r in rs]))  # noqa: E731
    lines = [
        f"Missed episodes of `{summary['method']}` with disturbance `{summary['disturbance']}` "
        f"on `{summary['problem']}` (filter on V - {delta:g}), replayed from their start "
        "states with their own actors (sampled actions), beside as many in-target episodes of "
        "the same actors. Medians over the replays; times are seconds to go at the deadline."
        + (f" Changed for the replays: {', '.join(changes)}." if changes else ""),
        "",
        "| job's episode | replay | replays | last V - delta >= 0, s to go | last V >= 0, s to go "
        "| fallback share, last 1 s | lowest V - delta, last 1 s | V - delta at the last call "
        "| x excess at the end, m (median, max) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for group in GROUPS:
        for hit, name in ((0, "missed"), (1, "in target")):
            rs = [r for r in rows if r["group"] == group and r["replay_in_target"] == hit]
            if not rs:
                lines.append(f"| {group} | {name} | 0 | - | - | - | - | - | - |")
                continue
            ex = [r["end_excess_x"] for r in rs]
            lines.append(
                f"| {group} | {name} | {len(rs)} | {med('tau_last_shifted_ge0', rs):.2f} | "
                f"{med('tau_last_value_ge0', rs):.2f} | {med('fallback_share_last_1s', rs):.2f} | "
                f"{med('lowest_shifted_last_1s', rs):+.4f} | {med('shifted_at_last_call', rs):+.4f} | "
                f"{np.median(ex):.4f}, {np.max(ex):.4f} |"
            )  # fmt: skip
    for group in GROUPS:
        rs = [r for r in rows if r["group"] == group]
        again = sum(r["replay_in_target"] == 0 for r in rs)
        bad = sum(r["replay_unsafe"] for r in rs)
        lines.append(
            f"\n- The job's {group} episodes: {again} of {len(rs)} replays miss, {bad} unsafe."
        )
    return "\n".join(lines) + "\n"


def traces(chosen: list[dict], rep: dict, out: Path) -> None:
    """``traces.csv`` and ``traces.png``: per group (job's outcome), the 10/50/90 %
    quantiles of ``V - delta`` and the fallback share over the last :data:`LAST_S` s."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v, fb, dt = rep["value"], rep["fallback"], rep["dt"]
    n = min(round(LAST_S / dt), len(v))
    tau = (np.arange(n, 0, -1)) * dt
    group = np.array([r["group"] for r in chosen])
    fig, (ax_v, ax_f) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    with (out / "traces.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["group", "time_to_go", "shifted_p10", "shifted_p50", "shifted_p90",
                    "fallback_share"])  # fmt: skip
        for g, colour in zip(GROUPS, ("tab:red", "tab:blue"), strict=True):
            cols = group == g
            q = np.percentile(v[-n:, cols], [10, 50, 90], axis=1)
            share = fb[-n:, cols].mean(1)
            for k in range(n):
                w.writerow([g, f"{tau[k]:.2f}", *(f"{x:.5f}" for x in q[:, k]), f"{share[k]:.4f}"])
            ax_v.fill_between(tau, q[0], q[2], color=colour, alpha=0.2)
            ax_v.plot(tau, q[1], color=colour, label=f"job's {g} ({int(cols.sum())})")
            ax_f.plot(tau, share, color=colour)
    ax_v.axhline(0, color="k", lw=0.5)
    ax_v.set_ylabel("V - delta (10/50/90 %)")
    ax_v.legend()
    ax_f.set_ylabel("fallback share")
    ax_f.set_xlabel("time to go, s")
    ax_f.invert_xaxis()
    fig.tight_layout()
    fig.savefig(out / "traces.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__)
    p.add_argument("run", type=Path, help="an evaluate_agent at-scale job dir")
    p.add_argument("--out", type=Path, required=True, help="directory for the outputs")
    p.add_argument("--per-actor", type=int, default=20,
                   help="missed (and as many in-target) episodes replayed per actor")  # fmt: skip
    p.add_argument("--seed", type=int, default=0, help="which episodes, and the action noise")
    p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                   help="config changes for the replays, e.g. value.delta=0.02")  # fmt: skip
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    summary, rows = read_job(args.run)
    chosen = pick(rows, args.per_actor, np.random.default_rng(args.seed))
    if not chosen:
        raise SystemExit(f"{args.run}: no actor has both a missed and an in-target episode")
    cfg = job_config(summary, args.set)
    delta = float(cfg["value"]["delta"] or 0.0)
    deterministic = bool(summary.get("evaluate", {}).get("deterministic", False))
    actors = summary["actor"] if isinstance(summary["actor"], list) else [summary["actor"]]
    actors = [str(REPO_ROOT / a) for a in actors]  # as the job named them: from the root
    rep = replay(cfg, actors, chosen, args.seed, deterministic)
    out_rows = per_episode(chosen, rep, delta)
    args.out.mkdir(parents=True, exist_ok=True)
    with (args.out / "episodes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(out_rows[0]))
        w.writeheader()
        w.writerows(out_rows)
    traces(chosen, rep, args.out)
    text = table(out_rows, summary, delta, args.set)
    (args.out / "table.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
