"""`make demo`: value, filter, episodes, table and a GIF, at small scale (conf/demo.yaml).

    python experiments/demo.py                                    # 20 episodes per arm
    python experiments/demo.py demo.episodes=50 demo.policy=bang_bang
    python experiments/demo.py cache_dir=/tmp/fresh_cache         # time the uncached solve

Loads (or solves, then caches) the demo value (conf/demo.yaml's grid on ``cartpole_demo``),
plots its zero level sets, then runs a nominal policy on the MuJoCo cartpole for 15 s
episodes that start at base, once behind the safety filter (``SafetyFilterWrapper``) and once
without it, on the same starts. The default policy is a small trained SAC actor
(``demo.actor``, ``weights/demo_actor.pt``; ``demo.policy=actor``) that learned to swing the
pole up behind a reach-avoid filter and leans on it to come back to base before the deadline;
the scripted policies of ``deepra/filter/rollouts.py`` are there too. Beyond the value's
horizon the filter uses the frozen ``V(x, -horizon)``, driven by the env's ``time_to_go``.

Writes into the Hydra run dir (``outputs/demo/<date>/<time>/``): ``demo.csv`` and
``demo.md`` (the printed table, one row per arm), ``episodes.csv`` (one row per episode),
``filtered_episode.gif``, ``zero_level_sets.png`` / ``.csv`` and ``summary.json``. Never
prompts.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from deepra.agents.evaluate import load_actor
from deepra.agents.sac import Actor
from deepra.config import (
    SOLVE_GRID_KEYS,
    check_keys,
    original_cwd,
    resolve_path,
    run_app,
)
from deepra.envs.cartpole_env import CartpoleSwingupEnv, EnvSettings
from deepra.filter import FilterSettings, SafetyFilter, SafetyFilterWrapper
from deepra.filter.rollouts import POLICIES, make_policy
from deepra.grid.io import solve_from_config
from deepra.problem import ReachAvoidProblem, problem_from_config

TOP = SOLVE_GRID_KEYS | {"env", "filter", "demo"}
DEMO = {
    "episodes",
    "policy",
    "actor",
    "deterministic",
    "upright",
    "seed",
    "threads",
    "plot_value",
    "gif",
}
ACTOR = "actor"  # demo.policy: the trained actor at demo.actor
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
    "swung_up",
    "first_upright_s",
    "max_height",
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
    "swung_up_pct",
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
    "swings up",
    "back at base",
    "reward, first 10 s",
    "episode reward",
    "interventions",
    "fallbacks",
]


def _log(msg: str) -> None:
    print(f"[demo] {msg}")
    sys.stdout.flush()


# --- episodes -------------------------------------------------------------------------------
Policy = Callable[[np.ndarray, dict[str, Any], int], np.ndarray]


def episode_policy(
    name: str, problem: ReachAvoidProblem, seed: int, actor: Actor | None, deterministic: bool
) -> Policy:
    """The nominal policy of one episode, ``policy(obs, info, k) -> u``: the trained actor on
    the env's observation (its sampling seeded with ``seed``), or a scripted policy of
    ``deepra/filter/rollouts.py`` on the state ``info["z"]`` (seeded the same way)."""
    if name == ACTOR:
        if actor is None:
            raise ValueError("demo.policy=actor needs an actor (demo.actor)")
        gen = torch.Generator().manual_seed(int(seed))

        def act(obs: np.ndarray, info: dict[str, Any], k: int) -> np.ndarray:
            with torch.no_grad():
                o = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)
                if deterministic:
                    u = actor.sample(o, deterministic=True)[0]
                else:  # the actor's own sampling, on this episode's generator
                    mu, log_std = actor(o)
                    z = mu + log_std.exp() * torch.randn(mu.shape, generator=gen)
                    u = actor.scale * torch.tanh(z) + actor.bias
            return u[0].numpy().astype(np.float64)

        return act
    scripted = make_policy(name, problem, np.random.default_rng(seed))
    return lambda obs, info, k: scripted(np.asarray(info["z"])[None], k)[0]


def run_episode(
    env: SafetyFilterWrapper,
    policy: Policy,
    seed: int,
    upright: float,
    every: int = 0,
) -> tuple[dict[str, Any], list[np.ndarray]]:
    """One episode from a seeded start at base; with ``every > 0`` every ``every``-th frame
    (and the first) is rendered. The pole counts as swung up once ``cos(theta) >= upright``
    (theta = 0 upright). Returns the episode's row and the frames."""
    obs, info = env.reset(seed=seed)
    base = env.unwrapped
    frames = [env.render()] if every else []
    unsafe, first_unsafe = bool(info["unsafe"]), 0.0 if info["unsafe"] else math.nan
    height = math.cos(float(base.state[1]))
    first_upright = 0.0 if height >= upright else math.nan
    reward = 0.0
    interventions = fallbacks = 0
    min_value = math.inf
    steps = 0
    for k in range(base.episode_steps):
        u_nom = policy(obs, info, k)
        obs, r, terminated, truncated, info = env.step(u_nom)
        steps += 1
        reward += float(r)
        f = info["filter"]
        interventions += bool(f["intervened"])
        fallbacks += bool(f["fallback"])
        min_value = min(min_value, float(f["value"]))
        if info["unsafe"] and not unsafe:
            unsafe, first_unsafe = True, steps * base.dt
        h = math.cos(float(base.state[1]))
        height = max(height, h)
        if h >= upright and math.isnan(first_upright):
            first_upright = steps * base.dt
        if every and steps % every == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    row = dict(
        seed=seed,
        steps=steps,
        unsafe=unsafe,
        first_unsafe_s=first_unsafe,
        swung_up=not math.isnan(first_upright),
        first_upright_s=first_upright,
        max_height=height,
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
        swung_up_pct=100.0 * sum(r["swung_up"] for r in rows) / n,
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
            f"{t['swung_up_pct']:.0f} %",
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
    settings = FilterSettings.from_config(fcfg)  # every filter error before the solve
    check_keys(dcfg, DEMO, "demo")
    gcfg = dict(dcfg["gif"])
    check_keys(gcfg, GIF, "demo.gif")
    check_keys(plain["figure"], FIGURE, "figure")
    policy_name = dcfg["policy"]
    if policy_name != ACTOR and policy_name not in POLICIES:
        raise ValueError(f"demo.policy: unknown {policy_name!r}; known: {[ACTOR, *POLICIES]}")
    upright = float(dcfg["upright"])
    if not -1.0 <= upright <= 1.0:
        raise ValueError(f"demo.upright is a cos(theta) level in [-1, 1], got {upright}")
    n = int(dcfg["episodes"])
    if n < 1:
        raise ValueError(f"demo.episodes must be >= 1, got {n}")
    every = int(gcfg["every"])
    if gcfg["enabled"] and every < 1:
        raise ValueError(f"demo.gif.every must be >= 1, got {every}")
    progress = bool(plain["progress"])

    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    actor_path = resolve_path(dcfg["actor"], base_dir) if policy_name == ACTOR else None
    if actor_path is not None and not actor_path.is_file():  # before the solve, not after
        raise FileNotFoundError(f"demo.actor: no actor file at {actor_path}")
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    pcfg = plain["problem"]
    name = pcfg.get("name", "problem")
    problem = problem_from_config(pcfg)

    # 1. The value: the cached grid solution, as every app gets it.
    t0 = time.perf_counter()
    value, path, cached = solve_from_config(plain, base_dir, problem=problem)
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
    # one problem: the env simulates the one whose value the filter uses
    env_cfg = EnvSettings.from_config(plain["env"])
    filt = SafetyFilter.from_settings(settings, problem.dynamics, value)
    plain_qp = dataclasses.replace(settings, lookahead_dt=None, fallback_candidates=None)
    report = SafetyFilter.from_settings(plain_qp, problem.dynamics, value)
    probe = CartpoleSwingupEnv(env_cfg, problem=problem)
    horizon_s, episode_s = value.horizon, probe.episode_steps * probe.dt
    actor, policy_desc = None, repr(policy_name)
    if actor_path is not None:
        space = probe.action_space
        actor = load_actor(
            actor_path, probe.observation_space.shape[0], space.shape[0], space.low, space.high
        )
        how_act = "mean action" if dcfg["deterministic"] else "sampled actions"
        policy_desc = f"the trained actor {dcfg['actor']} ({how_act})"
    probe.close()

    def policy_of(seed: int) -> Policy:
        return episode_policy(policy_name, problem, seed, actor, bool(dcfg["deterministic"]))

    _log(
        f"{n} episodes per arm of {episode_s:g} s from base ({env_cfg.start}), nominal "
        f"policy {policy_desc}; filter alpha {fcfg['alpha']:g}, margin {fcfg['margin']:g}"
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
        # unfiltered, the wrapper only reports V: no need for the lookahead's extra work
        env = SafetyFilterWrapper(
            CartpoleSwingupEnv(env_cfg, problem=problem),
            filt if arm == "filtered" else report,
            enabled=arm == "filtered",
        )
        rows = []
        for i in tqdm(range(n), desc=arm, disable=not progress, leave=False):
            row, _ = run_episode(env, policy_of(seed0 + i), seed0 + i, upright)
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
        "unsafe: episodes that entered the failure set at any step; swings up: the pole got "
        f"to cos(theta) >= {upright:g} (theta = 0 upright); back at base: in the target at "
        "the deadline; interventions: steps where the filter changed the action; "
        "fallbacks: steps where its QP was infeasible and it fell back (filter.fallback_candidates: "
        "the best one-step action of N; null: the value's optimal control)"
    )
    _log(f"episodes took {arm_s['filtered']:.1f} s (filtered), {arm_s['unfiltered']:.1f} s")

    # 4. A GIF of one filtered episode, replayed (the same seed gives the same episode): the
    #    first that swings up and is back at base at the deadline, if any.
    gif, gif_episode, gif_note, render_s = None, None, "disabled", None
    if gcfg["enabled"]:
        filtered = [r for r in episodes if r["arm"] == "filtered"]
        picks = [
            (
                [r for r in filtered if r["swung_up"] and r["in_target_end"]],
                "swings up, back at base",
            ),
            ([r for r in filtered if r["in_target_end"]], "back at base, never swung up"),
            ([r for r in filtered if r["swung_up"]], "swings up, misses base"),
            (filtered, "neither swings up nor ends at base"),
        ]
        hits, gif_note = next((rows, note) for rows, note in picks if rows)
        pick = hits[0]
        if gif_note != picks[0][1]:
            _log(
                f"no filtered episode swings up and ends at base; the GIF shows one that {gif_note}"
            )
        t0 = time.perf_counter()
        try:
            genv = CartpoleSwingupEnv(
                env_cfg,
                problem=problem,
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

            replay, frames = run_episode(
                wrapped, policy_of(pick["seed"]), pick["seed"], upright, every
            )
            wrapped.close()
            if any(replay[k] != pick[k] for k in ("in_target_end", "swung_up", "unsafe")):
                _log("warning: the replayed episode differs from the counted one")
            gif = write_video(frames, out / "filtered_episode.gif", fps=1.0 / (genv.dt * every))
            gif_episode = pick["episode"]
            render_s = time.perf_counter() - t0
            _log(
                f"GIF of filtered episode {gif_episode} ({gif_note}), {len(frames)} frames, "
                f"{gif.stat().st_size / 1e6:.1f} MB, {render_s:.0f} s: {gif}"
            )

    summary = {
        "problem": name,
        "value": str(path),
        "cached": cached,
        "solve_wall_s": solve_s,
        "policy": policy_name,
        "actor": str(actor_path) if actor_path else None,
        "deterministic": bool(dcfg["deterministic"]) if actor_path else None,
        "episodes_per_arm": n,
        "episode_s": episode_s,
        "value_horizon_s": horizon_s,
        "filter": fcfg,
        "table": table,
        "episodes_wall_s": arm_s,
        "gif": str(gif) if gif else None,
        "gif_episode": gif_episode,
        "gif_note": gif_note,
        "render_wall_s": render_s,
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
