"""SAC training speed: deepra's loop against Stable-Baselines3's SAC, same env, same run.

Both train on ``deepra/CartpoleSwingup-v0`` with 2x256 networks, batch 256, one update per
env step, lr 1e-4, tau 0.005, target update every 2 updates, a learned temperature from
0.1, on ``--threads`` torch threads (default 2). Each first takes ``--warmup`` uniformly
random steps (no updates; the buffer fills) and is then timed over ``--steps`` learning
steps. Each runs without and with the safety filter (the cached grid value of
``cartpole_demo``, closed form, alpha 5, margin 0.5; SB3 gets it through
``SafetyFilterWrapper``), so the filter's share of a step is printed. Prints env steps
per second, the ratios deepra / SB3, and the filter's share.

    .venv/bin/python benchmarks/sac_speed.py [--steps 3000] [--warmup 1000] [--threads 2]

Needs ``stable-baselines3`` (``pip install stable-baselines3``); the grid value is solved
(about a minute) if it is not cached.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MUJOCO_GL", "egl")


class TimedFilter:
    """The filter, with the wall time of its calls in the learning phase added up."""

    def __init__(self, filt, warmup: int) -> None:
        self.filt, self.warmup, self.trainer = filt, warmup, None
        self.seconds, self.calls = 0.0, 0

    def __call__(self, x, tau, u_nom):
        t0 = time.perf_counter()
        r = self.filt(x, tau, u_nom)
        if self.trainer.step >= self.warmup:
            self.seconds += time.perf_counter() - t0
            self.calls += 1
        return r


def deepra_rate(cfg: dict, warmup: int, steps: int) -> tuple[float, float, float | None]:
    """(random-phase, learning-phase) env steps per second of deepra's training loop, and the
    mean in-loop time of one filter call in the learning phase (None without a filter)."""
    from deepra.agents.train import Trainer

    marks: dict[int, float] = {}

    def clock(trainer: Trainer) -> None:
        if trainer.step in (1, warmup, warmup + steps):
            marks[trainer.step] = time.perf_counter()

    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer.from_config(cfg, out, base_dir=ROOT)
        timed = None
        if trainer.filter is not None:
            trainer.filter = timed = TimedFilter(trainer.filter, warmup)
            timed.trainer = trainer
        trainer.run(callback=clock)
    per_call = timed.seconds / timed.calls if timed is not None else None
    rnd = (warmup - 1) / (marks[warmup] - marks[1])
    return rnd, steps / (marks[warmup + steps] - marks[warmup]), per_call


def sb3_rate(filt, warmup: int, steps: int, seed: int = 0) -> tuple[float, float]:
    from stable_baselines3 import SAC

    from deepra.envs.cartpole_env import CartpoleSwingupEnv
    from deepra.filter import SafetyFilterWrapper

    env = CartpoleSwingupEnv()
    if filt is not None:
        env = SafetyFilterWrapper(env, filt)
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=1e-4,
        buffer_size=warmup + steps,
        learning_starts=warmup,
        batch_size=256,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        ent_coef="auto_0.1",
        target_update_interval=2,
        policy_kwargs={"net_arch": [256, 256]},
        seed=seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(warmup)  # uniform random actions, no updates (learning_starts)
    t1 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    t2 = time.perf_counter()
    return warmup / (t1 - t0), steps / (t2 - t1), None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000, help="timed learning steps per run")
    ap.add_argument("--warmup", type=int, default=1000, help="random steps before learning")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()

    import torch

    try:
        import stable_baselines3
    except ImportError:
        sys.exit("benchmarks/sac_speed.py needs stable-baselines3: pip install stable-baselines3")
    from deepra.agents.train import build_filter
    from deepra.config import app_config

    torch.set_num_threads(args.threads)
    base = [
        "progress=false",
        f"train.threads={args.threads}",
        f"train.seed_steps={args.warmup}",
        f"train.total_steps={args.warmup + args.steps}",
        f"train.checkpoint_every={10 * (args.warmup + args.steps)}",
        "agent=small",  # 2x256, batch 256
    ]
    cfg_off = app_config("train_agent", ["method=sac", *base])
    cfg_on = app_config("train_agent", ["method=sac_racbf", "problem=cartpole_demo", *base])
    cfg_on["cache_dir"] = str(ROOT / cfg_on["cache_dir"])
    filt, where = build_filter(cfg_on, ROOT)
    print(
        f"torch {torch.__version__}, SB3 {stable_baselines3.__version__}, {args.threads} threads; "
        f"{args.warmup} random + {args.steps} learning steps per run; filter: {where}"
    )

    results = {}
    for name, fn in (
        ("deepra", lambda: deepra_rate(cfg_off, args.warmup, args.steps)),
        ("SB3", lambda: sb3_rate(None, args.warmup, args.steps)),
        ("deepra + filter", lambda: deepra_rate(cfg_on, args.warmup, args.steps)),
        ("SB3 + filter", lambda: sb3_rate(filt, args.warmup, args.steps)),
    ):
        results[name] = fn()
        torch.set_num_threads(args.threads)  # a run may have changed it
        rnd, learn, _ = results[name]
        print(f"{name:16s} learning {learn:7.1f} steps/s   (random phase {rnd:8.0f} steps/s)")
        sys.stdout.flush()

    print()
    for suffix in ("", " + filter"):
        d, s = results["deepra" + suffix][1], results["SB3" + suffix][1]
        print(f"ratio deepra{suffix} / SB3{suffix}: {d / s:.2f}")
    per_call = results["deepra + filter"][2]
    on = results["deepra + filter"][1]
    print(
        f"filter calls timed inside deepra's learning loop: {1e6 * per_call:.0f} us per step, "
        f"{100 * per_call * on:.1f} % of a learning step"
    )
    for who in ("deepra", "SB3"):
        off, on = results[who][1], results[who + " + filter"][1]
        share = 1 - on / off  # (t_on - t_off) / t_on
        print(
            f"filter share of a {who} learning step, from the rates: {100 * share:.1f} % "
            f"({1e6 * (1 / on - 1 / off):.0f} us of {1e6 / on:.0f} us; noisy under load)"
        )
        roff, ron = results[who][0], results[who + " + filter"][0]
        print(
            f"filter share of a {who} random step (no update): {100 * (1 - ron / roff):.1f} % "
            f"({1e6 * (1 / ron - 1 / roff):.0f} us of {1e6 / ron:.0f} us)"
        )


if __name__ == "__main__":
    main()
