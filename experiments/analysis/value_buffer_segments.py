"""Where in the episode the filter acts and the reward is lost: two actors behind the
sweep's SAC-RACBF filter (V - 0.05), per time window, from four episodes (seed-0 starts,
sampled actions, as in training):

    python -m experiments.analysis.value_buffer_segments \
        > experiments/results/archive/reproduce_cpu100k/value_buffer/segments.md

- ``value_buffer/actors/sac_racbf_seed13.pt`` (under ``--results-dir``, the value_buffer
  study): the final actor trained behind this filter;
- ``discrete_fallback/actors/trained_bang_bang_seed13.pt`` (``--earlier-actor``): an earlier
  actor (trained with the bang-bang fallback and no buffer) that reaches 747 behind the same
  filter.

Columns per window: the share of steps whose action the filter changed, the share that fell
back (infeasible QP or failed one-step check), the env's reward per step, and the share of
steps with the cart beyond x = 1 m (the right-hand corner, see the README).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from experiments.analysis.common import ARCHIVE, add_base_dir, add_dir, parser

STUDY = ARCHIVE / "reproduce_cpu100k" / "value_buffer"
EARLIER = (
    ARCHIVE / "reproduce_cpu100k" / "discrete_fallback" / "actors" / "trained_bang_bang_seed13.pt"
)
OVERRIDES = [
    "method=sac_racbf",
    "problem=cartpole_resolved",
    "dense_end={span:0.5,n_times:101}",
    "filter.margin=0.2",
    "filter.lookahead_dt=0.01",
    "filter.fallback_candidates=21",
    "value.delta=0.05",
]
WINDOWS = [(0, 2), (2, 5), (5, 8), (8, 10), (10, 15)]


def main(here: Path, earlier: Path, base_dir: Path, episodes: int = 4) -> None:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from deepra.agents.evaluate import load_actor
    from deepra.agents.train import build_filter
    from deepra.config import CONF_DIR
    from deepra.envs.cartpole_env import CartpoleSwingupEnv
    from deepra.problem import problem_from_config

    actors = {
        "final, trained behind this filter (seed 13)": here / "actors" / "sac_racbf_seed13.pt",
        "earlier, reaches 747 behind it (bang-bang seed 13)": earlier,
    }
    with initialize_config_dir(config_dir=str(CONF_DIR.resolve()), version_base=None):
        cfg = OmegaConf.to_container(compose("train_agent", overrides=OVERRIDES), resolve=False)
    filt = build_filter(cfg, base_dir)[0]
    print(
        "| actor | window (s) | actions changed | fallbacks | reward / step | steps with x > 1 m |"
    )
    print("|---|---|---|---|---|---|")
    for name, path in actors.items():
        env = CartpoleSwingupEnv(dict(cfg["env"]), problem=problem_from_config(cfg["problem"]))
        sp = env.action_space
        actor = load_actor(path, env.observation_space.shape[0], sp.shape[0], sp.low, sp.high)
        torch.manual_seed(0)
        obs, _ = env.reset(seed=0)
        acc = {w: np.zeros(5) for w in WINDOWS}  # steps, changed, fallbacks, reward, x > 1
        for _ in range(episodes):
            done, k = False, 0
            while not done:
                with torch.no_grad():
                    o = torch.as_tensor(obs, dtype=torch.float32)[None]
                    u = actor.sample(o)[0][0].numpy().astype(np.float64)
                x = float(env.state[0])
                r = filt(env.state, env.time_to_go, u)
                obs, reward, terminated, truncated, _ = env.step(r.action)
                t, k = k * 0.01, k + 1
                for lo, hi in WINDOWS:
                    if lo <= t < hi:
                        acc[(lo, hi)] += [1, r.intervened, r.fallback, reward, x > 1.0]
                done = terminated or truncated
            obs, _ = env.reset()
        for (lo, hi), a in acc.items():
            n = a[0]
            print(
                f"| {name} | {lo}-{hi} | {a[1] / n:.2f} | {a[2] / n:.2f} | {a[3] / n:.3f} "
                f"| {a[4] / n:.2f} |"
            )


if __name__ == "__main__":
    p = parser(__doc__)
    p.add_argument("episodes", nargs="?", type=int, default=4, help="(default: %(default)s)")
    add_dir(p, "--results-dir", STUDY, "the value_buffer study (its actors/)")
    p.add_argument(
        "--earlier-actor",
        type=Path,
        default=EARLIER,
        help="the earlier actor (default: %(default)s)",
    )
    add_base_dir(p)
    a = p.parse_args()
    main(a.results_dir, a.earlier_actor, a.base_dir, a.episodes)
