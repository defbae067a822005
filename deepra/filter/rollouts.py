"""Rollouts of the filtered cartpole in MuJoCo: the paper's guarantee, counted.

From states with ``V(x, -T) >= 0``, adversarial nominal policies drive the real simulator
through the filter until the deadline; a rollout *fails* if any step is in the failure set
and *misses* if it is not in the target at ``t = 0``. The same policies without the filter
show that the check can fail. All rollouts of a batch run in lockstep, so the filter is
called once per control step on the whole batch (:meth:`SafetyFilter.filter_batch`, the
same closed form as the per-step call).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from deepra.envs.batch import EnvBatch
from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.filter.filter import SafetyFilter
from deepra.problem import ReachAvoidProblem
from deepra.value import ValueFunction

Policy = Callable[[np.ndarray, int], np.ndarray]


# --- adversarial nominal policies ------------------------------------------------------------


def random_policy(rng: np.random.Generator) -> Policy:
    """Uniform in ``[-1, 1]`` at every step."""
    return lambda z, k: rng.uniform(-1.0, 1.0, (len(z), 1))


def bang_bang_policy(rng: np.random.Generator, switch_prob: float = 0.05) -> Policy:
    """Full force ``+-1``, switching sign at random (mean hold ``1 / switch_prob`` steps)."""
    sign: list[np.ndarray] = []

    def policy(z: np.ndarray, k: int) -> np.ndarray:
        if not sign:
            sign.append(rng.choice([-1.0, 1.0], (len(z), 1)))
        flip = rng.random((len(z), 1)) < switch_prob
        sign[0] = np.where(flip, -sign[0], sign[0])
        return sign[0].copy()

    return policy


def away_from_target_policy(problem: ReachAvoidProblem) -> Policy:
    """Full force away from the target's cart position: a policy that would miss the deadline."""
    lo, hi = problem.target.lo[0], problem.target.hi[0]
    centre = 0.5 * (lo + hi)
    return lambda z, k: np.where(z[:, :1] >= centre, 1.0, -1.0)


def toward_failure_policy(
    problem: ReachAvoidProblem, horizon_steps: int = 40, dt: float = 0.01, replan: int = 5
) -> Policy:
    """Greedy adversary: every ``replan`` steps, the constant action in ``{-1, 0, 1}`` whose
    model rollout over ``horizon_steps`` gets closest to (or deepest into) the failure set."""
    dyn = problem.dynamics
    cands = torch.tensor([-1.0, 0.0, 1.0], dtype=torch.float64)
    held: list[np.ndarray] = []

    def plan(z: np.ndarray) -> np.ndarray:
        n = len(z)
        x = torch.as_tensor(z, dtype=torch.float64).repeat_interleave(3, 0)
        u = cands.repeat(n).unsqueeze(-1)
        worst = problem.safety_function(x)
        for _ in range(horizon_steps):
            x = dyn.rk4_step(x, u, None, dt)
            worst = torch.minimum(worst, problem.safety_function(x))
        best = worst.reshape(n, 3).argmin(1)
        return cands[best].numpy()[:, None]

    def policy(z: np.ndarray, k: int) -> np.ndarray:
        if k % replan == 0 or not held:
            held[:] = [plan(z)]
        return held[0]

    return policy


def make_policy(name: str, problem: ReachAvoidProblem, rng: np.random.Generator) -> Policy:
    if name == "random":
        return random_policy(rng)
    if name == "bang_bang":
        return bang_bang_policy(rng)
    if name == "away_from_target":
        return away_from_target_policy(problem)
    if name == "toward_failure":
        return toward_failure_policy(problem)
    raise ValueError(f"unknown policy {name!r}; expected one of {sorted(POLICIES)}")


POLICIES = ("random", "bang_bang", "toward_failure", "away_from_target")


# --- start states and rollouts ---------------------------------------------------------------


def sample_safe_states(
    value_fn: ValueFunction,
    lo: np.ndarray,
    hi: np.ndarray,
    n: int,
    tau: float,
    rng: np.random.Generator,
    level: float = 0.0,
) -> np.ndarray:
    """``n`` states uniform in the box ``[lo, hi]`` with ``V(x, -tau) >= level`` (rejection)."""
    out: list[np.ndarray] = []
    got, tries = 0, 0
    while got < n:
        x = rng.uniform(lo, hi, (max(4 * n, 1024), len(lo)))
        v = value_fn.value(torch.as_tensor(x, dtype=torch.float64), -tau).numpy()
        keep = x[v >= level]
        out.append(keep)
        got += len(keep)
        tries += 1
        if tries > 200 and got == 0:
            raise ValueError(f"no state with V >= {level} at tau = {tau} found in the box")
    return np.concatenate(out)[:n]


@dataclass(frozen=True)
class RolloutStats:
    """Counts over one batch of rollouts (one policy, filtered or not)."""

    policy: str
    filtered: bool
    disturbance: str
    rollouts: int
    failures: int  # rollouts with any step in the failure set
    misses: int  # rollouts not in the target at t = 0 (whether or not they failed)
    steps: int
    interventions: int  # steps where the filter changed the action
    fallbacks: int  # steps where the QP was infeasible (optimal control applied)
    min_value: float  # lowest V along all trajectories (V at the time of each step)
    # Realised minus predicted dV/dt over a control step, on the steps the filter changed
    # the action: its 1 % quantile says how much slack the linearised constraint needs.
    rate_error_p01: float
    wall_s: float
    # Per rollout, in the order of ``starts``: to see where the failures and misses begin.
    failed: tuple[bool, ...] = ()
    missed: tuple[bool, ...] = ()

    def row(self) -> dict[str, Any]:
        return asdict(self)


def run_rollouts(
    problem: ReachAvoidProblem,
    safety_filter: SafetyFilter,
    starts: np.ndarray,
    duration: float,
    policy_name: str,
    seed: int = 0,
    filtered: bool = True,
    env_config: Mapping[str, Any] | str = "cartpole_swingup",
    progress: bool = True,
    disturbance: str = "none",
) -> RolloutStats:
    """Roll every start out for ``duration`` seconds (the time-to-go at the start).

    ``disturbance`` (deepra/envs/disturbance.py) acts in every rollout, drawn from one
    generator seeded by ``seed``; ``adversarial`` is the worst case for the filter's own
    value. The rollouts step in lockstep in an :class:`~deepra.envs.batch.EnvBatch`."""
    import time

    start_time = time.perf_counter()
    rng = np.random.default_rng(seed)
    policy = make_policy(policy_name, problem, rng)
    env0 = CartpoleSwingupEnv(env_config, problem=problem, episode_steps=1)
    steps = int(round(duration / env0.dt))
    if abs(steps * env0.dt - duration) > 1e-9:
        raise ValueError(f"duration {duration} is not a whole number of {env0.dt} s steps")
    env = CartpoleSwingupEnv(
        env_config, problem=problem, episode_steps=steps, disturbance=disturbance
    )
    batch = EnvBatch(env, len(starts), seed=int(seed))  # all rollouts in lockstep
    batch.reset(states=np.asarray(starts, dtype=np.float64))
    n = batch.n
    failed = np.zeros(n, dtype=bool)
    interventions = fallbacks = 0
    min_value = math.inf
    z = batch.z
    prev: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None  # (V, rate, changed)
    errors: list[np.ndarray] = []
    dt = env.dt
    bar = tqdm(
        range(steps),
        desc=f"{policy_name}{'' if filtered else ' (unfiltered)'}",
        disable=not progress,
        leave=False,
    )
    for k in bar:
        tau = batch.time_to_go
        u_nom = policy(z, k)
        out = safety_filter.filter_batch(torch.as_tensor(z), tau, torch.as_tensor(u_nom))
        min_value = min(min_value, float(out.value.min()))
        if prev is not None and bool(prev[2].any()):
            realised = (out.value - prev[0]) / dt
            errors.append((realised - prev[1])[prev[2]].numpy())
        prev = (out.value, out.rate, out.intervened & filtered)
        if filtered:
            u = out.action.numpy()
            interventions += int(out.intervened.sum())
            fallbacks += int(out.fallback.sum())
        else:
            u = np.asarray(u_nom, dtype=np.float64)
        # the worst case against the filter's value, at the gradient the filter just read
        grad = out.grad.numpy() if disturbance == "adversarial" else None
        res = batch.step(u.reshape(n, -1), grad)
        failed |= res.unsafe
        z = res.z
    missed = ~res.in_target
    return RolloutStats(
        policy=policy_name,
        filtered=filtered,
        disturbance=disturbance,
        rollouts=n,
        failures=int(failed.sum()),
        misses=int(missed.sum()),
        steps=n * steps,
        interventions=interventions,
        fallbacks=fallbacks,
        min_value=min_value,
        rate_error_p01=float(np.quantile(np.concatenate(errors), 0.01)) if errors else math.nan,
        wall_s=time.perf_counter() - start_time,
        failed=tuple(bool(f) for f in failed),
        missed=tuple(bool(m) for m in missed),
    )
