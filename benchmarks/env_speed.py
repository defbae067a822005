"""Env speed: deepra's cartpole swing-up against dm_control's own, in the same run.

Steps each env with the same pre-drawn uniform random actions (so action sampling is not
timed), resetting at episode ends, interleaving the two in several rounds and keeping
each one's best round (the least disturbed by other load). Prints steps per second and
the ratio deepra / dm_control; the target is >= 0.9 (the safety bookkeeping in ``info``
must be nearly free).

    .venv/bin/python benchmarks/env_speed.py [--steps 20000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

# dm_control picks a GL backend at import; no rendering here, so keep it from probing GLFW.
os.environ.setdefault("MUJOCO_GL", "egl")


def time_deepra(env, actions: np.ndarray) -> float:
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return time.perf_counter() - t0


def time_dm_control(env, actions: np.ndarray) -> float:
    env.reset()
    t0 = time.perf_counter()
    for a in actions:
        if env.step(a).last():
            env.reset()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()

    import gymnasium as gym
    import torch
    from dm_control import suite

    import deepra.envs

    torch.set_num_threads(1)  # the env does not use torch per step; keep the box quiet
    actions = np.random.default_rng(0).uniform(-1, 1, (args.steps, 1)).astype(np.float32)
    envs = {
        "deepra (gym.make)": (gym.make(deepra.envs.ENV_ID), time_deepra),
        "deepra (unwrapped)": (gym.make(deepra.envs.ENV_ID).unwrapped, time_deepra),
        "dm_control swingup": (
            suite.load("cartpole", "swingup", task_kwargs={"random": 0}),
            time_dm_control,
        ),
    }
    best = {k: float("inf") for k in envs}
    for _ in range(args.rounds):
        for name, (env, fn) in envs.items():
            best[name] = min(best[name], fn(env, actions))
    rate = {k: args.steps / v for k, v in best.items()}
    for name, r in rate.items():
        print(f"{name:22s} {r:10.0f} steps/s  ({1e6 / r:6.1f} us/step)")
    ref = rate["dm_control swingup"]
    for name in ("deepra (gym.make)", "deepra (unwrapped)"):
        print(f"ratio {name} / dm_control: {rate[name] / ref:.2f}  (target >= 0.9)")


if __name__ == "__main__":
    main()
