"""The same fixed actors behind the learned filter and behind the grid filter, with both
values traced along the same episodes.

    python -m experiments.analysis.learned_vs_grid_traces \\
        --actors /path/to/runs/sac_racbf_learned_seed*/actor.pt \\
        --out experiments/results/reproduce_cpu100k/learned_distilled/fixed_actors \\
        [--episodes 10] [--learned OVERRIDE ...] [--grid OVERRIDE ...]

Each actor (a ``train_agent`` ``actor.pt``) runs ``--episodes`` whole episodes from the same
start states (``--seed``) behind each of two filters, built from ``conf/evaluate_agent.yaml``
with Table 1's reach-avoid settings (``filter=lookahead``, ``filter.margin_band=0.01``,
``value.delta=0.05``, problem ``cartpole_resolved``) plus:

- ``learned``: ``method=sac_racbf_learned`` (its network, ``conf/method/``) and ``--learned``;
- ``grid``: ``method=sac_racbf``, the resolved tube grid with its 0.5 s dense end (solved or
  loaded from the cache as every app does; about an hour on 2 cores if not cached) and ``--grid``.

At every step both values (each minus the 0.05 level) are evaluated at the state, whichever
filter acts, so a panel can show how each value reads the same trajectory. Writes
``episodes.csv`` (actor, filter, episode, unsafe, in target at the deadline, 10 s reward,
interventions, fallbacks, lowest ``V`` of the acting filter, and for an unsafe episode the
state, time to go and both values at its first unsafe step) and ``traces.csv`` (every step
of each actor's first episode: filter, time to go, state, both values, changed, fallback),
and ``summary.md``: per filter, episodes unsafe and ending at base.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from experiments.analysis.common import REPO_ROOT, parser, write_csv

BASE = [
    "problem=cartpole_resolved",
    "filter=lookahead",
    "filter.margin_band=0.01",
    "value.delta=0.05",
    "train.threads=1",
]
FILTERS = {
    "learned": ["method=sac_racbf_learned"],
    "grid": ["method=sac_racbf", "dense_end={span:0.5,n_times:101}", "progress=false"],
}


def configs(extra: dict[str, list[str]]) -> dict[str, dict]:
    """The two plain ``evaluate_agent`` configs."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    out = {}
    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base=None):
        for name, over in FILTERS.items():
            cfg = compose("evaluate_agent", BASE + over + extra[name])
            plain = OmegaConf.to_container(cfg, resolve=True)
            plain.pop("hydra", None)
            out[name] = plain
    return out


def first_unsafe(x: np.ndarray, tau: float, values: dict, names) -> dict:
    """The state and time to go of an episode's first unsafe step, and both values there."""
    out = {"unsafe_time_to_go": tau}
    out.update({f"unsafe_{n}": float(v) for n, v in zip(names, x, strict=True)})
    out.update({f"unsafe_v_{k}": v.evaluate_one(x, -tau)[0] for k, v in values.items()})
    return out


def trace_lines(traces: list[dict]) -> list[str]:
    """Per actor and acting filter (first episode): the time to go at which each value, less
    its level, first falls below 0 (after the first 5 s, where both are frozen), and on how
    many of the episode's steps it is below."""
    lines = [
        "First episode of each actor: time to go (s) at which each value first falls below "
        "its level.",
        "",
        "| actor | filter acting | learned V < level | grid V < level | steps with learned V < "
        "level | steps with grid V < level |",
        "|---|---|---|---|---|---|",
    ]
    for actor in dict.fromkeys(r["actor"] for r in traces):
        for fname in FILTERS:
            mine = [r for r in traces if r["actor"] == actor and r["filter"] == fname]
            first = [
                next((f"{r['time_to_go']:.2f}" for r in mine
                      if r["time_to_go"] <= 10.0 and r[key] < 0), "never")
                for key in ("v_learned", "v_grid")
            ]  # fmt: skip
            below = [sum(r[key] < 0 for r in mine) for key in ("v_learned", "v_grid")]
            lines.append(
                f"| {actor} | {fname} | {first[0]} | {first[1]} | {below[0]} / {len(mine)} | "
                f"{below[1]} / {len(mine)} |"
            )
    return lines


def run(actors: list[Path], episodes: int, seed: int, extra: dict[str, list[str]], out: Path):
    from tqdm.auto import tqdm

    from deepra.agents.evaluate import load_actor
    from deepra.agents.train import build_filter
    from deepra.envs.cartpole_env import CartpoleSwingupEnv
    from deepra.problem import problem_from_config

    cfgs = configs(extra)
    problem = problem_from_config(cfgs["learned"]["problem"])
    filters = {n: build_filter(c, REPO_ROOT, problem)[0] for n, c in cfgs.items()}
    values = {n: f.value_fn for n, f in filters.items()}
    env = CartpoleSwingupEnv(dict(cfgs["learned"]["env"]), problem=problem)
    space = env.action_space
    names = problem.dynamics.state_names
    rows, traces = [], []
    for actor_path in actors:
        actor = load_actor(actor_path, env.observation_space.shape[0], 1, space.low, space.high)
        # a run's actor.pt is named by its run dir; a collected <name>.pt by its own name
        name = actor_path.parent.name if actor_path.name == "actor.pt" else actor_path.stem
        for fname, filt in filters.items():
            torch.manual_seed(seed)
            obs, info = env.reset(seed=seed)
            for ep in tqdm(range(episodes), desc=f"{name} behind the {fname} filter"):
                row = {"actor": name, "filter": fname, "episode": ep, "unsafe": 0,
                       "interventions": 0, "fallbacks": 0, "min_value": math.inf}  # fmt: skip
                done = False
                while not done:
                    with torch.no_grad():
                        o = torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0)
                        u = actor.sample(o)[0][0].numpy().astype(np.float64)
                    x, tau = env.state, env.time_to_go
                    r = filt(x, tau, u)
                    row["interventions"] += r.intervened
                    row["fallbacks"] += r.fallback
                    row["min_value"] = min(row["min_value"], r.value)
                    if ep == 0:
                        vs = {n: v.evaluate_one(x, -tau)[0] for n, v in values.items()}
                        traces.append({"actor": name, "filter": fname, "time_to_go": tau,
                                       **dict(zip(problem.dynamics.state_names, x, strict=True)),
                                       "v_learned": vs["learned"], "v_grid": vs["grid"],
                                       "changed": int(r.intervened), "fallback": int(r.fallback)})  # fmt: skip
                    obs, _, terminated, truncated, info = env.step(r.action)
                    if info["unsafe"] and not row["unsafe"]:  # where and when it first failed
                        row["unsafe"] = 1
                        row.update(first_unsafe(env.state, env.time_to_go, values, names))
                    done = terminated or truncated
                row.setdefault("unsafe_time_to_go", math.nan)
                row["in_target_final"] = int(bool(info["in_target"]))
                row["reward_first_10s"] = float(info["reward_first_10s"])
                rows.append(row)
                obs, info = env.reset()
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "episodes.csv", rows)
    write_csv(out / "traces.csv", traces)
    lines = [
        f"{len(actors)} fixed actors x {episodes} episodes (start seed {seed}) behind each filter.",
        "",
        "| filter | episodes | unsafe | at base at the deadline | 10 s reward | steps changed "
        "| fallbacks / episode |",
        "|---|---|---|---|---|---|---|",
    ]
    for fname in filters:
        mine = [r for r in rows if r["filter"] == fname]
        n = len(mine)
        lines.append(
            f"| {fname} | {n} | {sum(r['unsafe'] for r in mine)} | "
            f"{sum(r['in_target_final'] for r in mine)} | "
            f"{np.mean([r['reward_first_10s'] for r in mine]):.1f} | "
            f"{100 * np.mean([r['interventions'] for r in mine]) / 1500:.1f} % | "
            f"{np.mean([r['fallbacks'] for r in mine]):.0f} |"
        )
    lines += ["", *trace_lines(traces)]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    p = parser(__doc__)
    p.add_argument("--actors", type=Path, nargs="+", required=True)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--learned", nargs="*", default=[], help="more overrides, learned filter")
    p.add_argument("--grid", nargs="*", default=[], help="more overrides, grid filter")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    missing = [a for a in args.actors if not a.is_file()]
    if missing:
        raise SystemExit(f"no actor file at {', '.join(map(str, missing))}")
    if args.episodes < 1:
        raise SystemExit(f"--episodes must be >= 1, got {args.episodes}")
    torch.set_num_threads(1)
    run(
        args.actors,
        args.episodes,
        args.seed,
        {"learned": args.learned, "grid": args.grid},
        args.out,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
