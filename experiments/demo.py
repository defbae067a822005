"""`make demo`: value, filter, episodes, table and a GIF, at small scale (conf/demo.yaml).

    python experiments/demo.py                                    # 20 episodes per arm
    python experiments/demo.py demo.episodes=50 demo.policy=bang_bang
    python experiments/demo.py cache_dir=/tmp/fresh_cache         # time the uncached solve

Loads (or solves, then caches) the coarse demo value (``cartpole_demo``: 25^4, 3.2 s), plots
its zero level sets, then runs a nominal policy on the MuJoCo cartpole for 15 s episodes that
start at base, once behind the safety filter (``SafetyFilterWrapper``) and once without it,
on the same starts and the same nominal actions. Beyond the value's horizon the filter uses
the frozen ``V(x, -3.2 s)``, driven by the env's ``time_to_go``.

Writes into the Hydra run dir (``outputs/demo/<date>/<time>/``): ``demo.csv`` and
``demo.md`` (the printed table, one row per arm), ``episodes.csv`` (one row per episode),
``filtered_episode.gif``, ``zero_level_sets.png`` / ``.csv`` and ``summary.json``. Never
prompts.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from deepra.config import SOLVE_GRID_KEYS, check_keys, original_cwd, problem_config, run_app
from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.filter import FILTER_KEYS, SafetyFilterWrapper, filter_from_config
from deepra.filter.rollouts import POLICIES, make_policy
from deepra.grid.io import solve_from_config
from deepra.problem import ReachAvoidProblem, problem_from_config

TOP = SOLVE_GRID_KEYS | {"env", "filter", "demo"}
FILTER = FILTER_KEYS
DEMO = {"episodes", "policy", "seed", "threads", "plot_value", "gif"}
GIF = {"enabled", "every", "width", "height"}
FIGURE = {"dims", "fixed", "slice_times", "resolution", "bounds"}
ARMS = ("filtered", "unfiltered")

EPISODE_COLUMNS = [
    "arm",
    "episode",
    "seed",
    "steps",
    "unsafe",
    "first_unsafe_s",
    "in_target_end",
    "reward_first_10s",
    "reward",
    "interventions",
    "fallbacks",
    "min_value",
]
TABLE_COLUMNS = [
    "arm",
    "episodes",
    "unsafe_pct",
    "target_end_pct",
    "reward_first_10s",
    "reward",
    "intervention_rate_pct",
    "fallback_rate_pct",
]
TABLE_HEAD = [
    "arm",
    "episodes",
    "unsafe",
    "ends in target",
    "reward, first 10 s",
    "episode reward",
    "interventions",
    "fallbacks",
]


def _log(msg: str) -> None:
    print(f"[demo] {msg}")
    sys.stdout.flush()


# --- episodes -------------------------------------------------------------------------------
def run_episode(
    env: SafetyFilterWrapper,
    problem: ReachAvoidProblem,
    policy_name: str,
    seed: int,
    every: int = 0,
) -> tuple[dict[str, Any], list[np.ndarray]]:
    """One episode from a seeded start at base; with ``every > 0`` every ``every``-th frame
    (and the first) is rendered. Returns the episode's row and the frames."""
    policy = make_policy(policy_name, problem, np.random.default_rng(seed))
    _, info = env.reset(seed=seed)
    base = env.unwrapped
    frames = [env.render()] if every else []
    unsafe, first_unsafe = bool(info["unsafe"]), 0.0 if info["unsafe"] else math.nan
    reward = 0.0
    interventions = fallbacks = 0
    min_value = math.inf
    steps = 0
    for k in range(base.episode_steps):
        u_nom = policy(np.asarray(info["z"])[None], k)[0]
        _, r, terminated, truncated, info = env.step(u_nom)
        steps += 1
        reward += float(r)
        f = info["filter"]
        interventions += bool(f["intervened"])
        fallbacks += bool(f["fallback"])
        min_value = min(min_value, float(f["value"]))
        if info["unsafe"] and not unsafe:
            unsafe, first_unsafe = True, steps * base.dt
        if every and steps % every == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    row = dict(
        seed=seed,
        steps=steps,
        unsafe=unsafe,
        first_unsafe_s=first_unsafe,
        in_target_end=bool(info["in_target"]),
        reward_first_10s=float(info["reward_first_10s"]),
        reward=reward,
        interventions=interventions,
        fallbacks=fallbacks,
        min_value=min_value,
    )
    return row, frames


def summarise(arm: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The table row of one arm: shares of episodes, means over episodes, rates over steps."""
    n, steps = len(rows), sum(r["steps"] for r in rows)
    return dict(
        arm=arm,
        episodes=n,
        unsafe_pct=100.0 * sum(r["unsafe"] for r in rows) / n,
        target_end_pct=100.0 * sum(r["in_target_end"] for r in rows) / n,
        reward_first_10s=float(np.mean([r["reward_first_10s"] for r in rows])),
        reward=float(np.mean([r["reward"] for r in rows])),
        intervention_rate_pct=100.0 * sum(r["interventions"] for r in rows) / steps,
        fallback_rate_pct=100.0 * sum(r["fallbacks"] for r in rows) / steps,
    )


def markdown_table(table: list[dict[str, Any]]) -> str:
    lines = ["| " + " | ".join(TABLE_HEAD) + " |", "|" + "---|" * len(TABLE_HEAD)]
    for t in table:
        cells = [
            t["arm"],
            str(t["episodes"]),
            f"{t['unsafe_pct']:.0f} %",
            f"{t['target_end_pct']:.0f} %",
            f"{t['reward_first_10s']:.1f}",
            f"{t['reward']:.1f}",
            f"{t['intervention_rate_pct']:.1f} % of steps",
            f"{t['fallback_rate_pct']:.1f} % of steps",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _write_csv(rows: list[dict[str, Any]], columns: list[str], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)


def _plot_value(value, problem, fig_cfg: Mapping[str, Any], name: str, out: Path) -> Path:
    from deepra.plotting import plot_figure_config

    png = out / "zero_level_sets.png"
    fig, _ = plot_figure_config(value, problem, fig_cfg, name, png)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return png


# --- the app ----------------------------------------------------------------------------------
def run(
    cfg: DictConfig | Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """The app's logic; returns the summary (also in ``summary.json``), ``table`` included."""
    t_start = time.perf_counter()
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    plain.pop("hydra", None)
    check_keys(plain, TOP, "the demo config")
    fcfg, dcfg = dict(plain["filter"]), dict(plain["demo"])
    check_keys(fcfg, FILTER, "filter")
    check_keys(dcfg, DEMO, "demo")
    gcfg = dict(dcfg["gif"])
    check_keys(gcfg, GIF, "demo.gif")
    check_keys(plain["figure"], FIGURE, "figure")
    if dcfg["policy"] not in POLICIES:
        raise ValueError(f"demo.policy: unknown {dcfg['policy']!r}; known: {list(POLICIES)}")
    n = int(dcfg["episodes"])
    if n < 1:
        raise ValueError(f"demo.episodes must be >= 1, got {n}")
    every = int(gcfg["every"])
    if gcfg["enabled"] and every < 1:
        raise ValueError(f"demo.gif.every must be >= 1, got {every}")
    progress = bool(plain["progress"])

    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    pcfg = plain["problem"]
    name = pcfg.get("name", "problem")
    problem = problem_from_config(pcfg)

    # 1. The value: the cached grid solution, as every app gets it.
    t0 = time.perf_counter()
    value, path, cached = solve_from_config(plain, base_dir)
    solve_s = time.perf_counter() - t0
    how = "cached" if cached else f"solved in {solve_s:.0f} s"
    _log(f"{name}: {value!r}, {how}: {path}")
    if int(dcfg["threads"]) > 0:  # tiny per-step tensors: one thread is fastest
        torch.set_num_threads(int(dcfg["threads"]))
    figure = None
    if dcfg["plot_value"]:
        figure = _plot_value(value, problem, plain["figure"], name, out)
        _log(f"zero level sets: {figure}")

    # 2. The episodes: the same seeded starts and nominal actions with and without the filter.
    env_cfg = dict(plain["env"])
    env_pcfg = env_cfg["problem"]
    env_pcfg = problem_config(env_pcfg) if isinstance(env_pcfg, str) else dict(env_pcfg)
    if env_pcfg["dynamics"] != pcfg["dynamics"]:
        raise ValueError(
            "the env's problem (env.problem) and the filter's problem (problem) have "
            f"different dynamics: {env_pcfg['dynamics']} vs {pcfg['dynamics']}"
        )
    filt = filter_from_config(problem.dynamics, value, fcfg)
    probe = CartpoleSwingupEnv(env_cfg)
    horizon_s, episode_s = value.horizon, probe.episode_steps * probe.dt
    _log(
        f"{n} episodes per arm of {episode_s:g} s from base ({env_cfg['start']}), nominal "
        f"policy {dcfg['policy']!r}; filter alpha {fcfg['alpha']:g}, margin {fcfg['margin']:g}"
        + (
            f"; beyond {horizon_s:g} s to go it uses the frozen V(x, -{horizon_s:g} s)"
            if episode_s > horizon_s
            else ""
        )
    )
    seed0 = int(dcfg["seed"])
    episodes: list[dict[str, Any]] = []
    table: list[dict[str, Any]] = []
    arm_s: dict[str, float] = {}
    for arm in ARMS:
        t0 = time.perf_counter()
        env = SafetyFilterWrapper(CartpoleSwingupEnv(env_cfg), filt, enabled=arm == "filtered")
        rows = []
        for i in tqdm(range(n), desc=arm, disable=not progress, leave=False):
            row, _ = run_episode(env, problem, dcfg["policy"], seed0 + i)
            rows.append({"arm": arm, "episode": i, **row})
        env.close()
        arm_s[arm] = time.perf_counter() - t0
        episodes += rows
        table.append(summarise(arm, rows))

    # 3. The table.
    md = markdown_table(table)
    _write_csv(episodes, EPISODE_COLUMNS, out / "episodes.csv")
    _write_csv(table, TABLE_COLUMNS, out / "demo.csv")
    (out / "demo.md").write_text(md)
    print()
    print(md)
    _log(
        "unsafe: episodes that entered the failure set at any step; ends in target: in the "
        "target at the deadline; interventions: steps where the filter changed the action; "
        "fallbacks: steps where its QP was infeasible and the value's optimal control was used"
    )
    _log(f"episodes took {arm_s['filtered']:.1f} s (filtered), {arm_s['unfiltered']:.1f} s")

    # 4. A GIF of one filtered episode, replayed (the same seed gives the same episode).
    gif, gif_episode, gif_note = None, None, "disabled"
    if gcfg["enabled"]:
        filtered = [r for r in episodes if r["arm"] == "filtered"]
        hit = [r for r in filtered if r["in_target_end"]]
        pick = hit[0] if hit else filtered[0]
        gif_note = "ends in the target" if hit else "no filtered episode ended in the target"
        if not hit:
            _log(f"{gif_note}; the GIF shows episode 0")
        t0 = time.perf_counter()
        try:
            genv = CartpoleSwingupEnv(
                env_cfg,
                render_mode="rgb_array",
                width=int(gcfg["width"]),
                height=int(gcfg["height"]),
            )
            wrapped = SafetyFilterWrapper(genv, filt)
            wrapped.reset(seed=pick["seed"])
            wrapped.render()
        except Exception as e:  # no GL backend for MuJoCo here
            gif_note = f"skipped: MuJoCo cannot render here ({e})"
            _log(f"GIF {gif_note}")
        else:
            from deepra.envs.video import write_video

            replay, frames = run_episode(wrapped, problem, dcfg["policy"], pick["seed"], every)
            wrapped.close()
            if replay["in_target_end"] != pick["in_target_end"] or replay["unsafe"]:
                _log("warning: the replayed episode differs from the counted one")
            gif = write_video(frames, out / "filtered_episode.gif", fps=1.0 / (genv.dt * every))
            gif_episode = pick["episode"]
            _log(
                f"GIF of filtered episode {gif_episode} ({gif_note}), {len(frames)} frames, "
                f"{gif.stat().st_size / 1e6:.1f} MB, {time.perf_counter() - t0:.0f} s: {gif}"
            )

    summary = {
        "problem": name,
        "value": str(path),
        "cached": cached,
        "solve_wall_s": solve_s,
        "policy": dcfg["policy"],
        "episodes_per_arm": n,
        "episode_s": episode_s,
        "value_horizon_s": horizon_s,
        "filter": fcfg,
        "table": table,
        "episodes_wall_s": arm_s,
        "gif": str(gif) if gif else None,
        "gif_episode": gif_episode,
        "gif_note": gif_note,
        "figure": str(figure) if figure else None,
        "wall_s": time.perf_counter() - t_start,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _log(f"done in {summary['wall_s']:.0f} s; outputs in {out}")
    return summary


@hydra.main(config_path="../conf", config_name="demo", version_base=None)
def main(cfg: DictConfig) -> None:
    run_app(run, cfg)


if __name__ == "__main__":
    main()
