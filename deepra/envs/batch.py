"""Many episodes of one cartpole env configuration, stepped in lockstep on arrays.

:class:`EnvBatch` is :class:`~deepra.envs.cartpole_env.CartpoleSwingupEnv` for ``n`` rows at
once: the same MuJoCo model and step (``mj_step``; under a disturbance the RK4 of
:func:`~deepra.envs.disturbance.disturbed_step`), the same reward, target and failure tests,
start box and no-reset rule. Every row is at the same step of its episode, so one time to go
serves a whole batch and a filter reads it with one ``filter_batch`` call. What it drops is
the per-step Python of a gymnasium env (info dicts, per-row sets), which is most of an env
step's cost; the simulation itself is the env's, row for row (tested against the env).

One ``MjData`` serves all rows (one per row would cost 13 MB each): MuJoCo's step depends
only on the state, the control and the constraint solver's warm start (which matters at the
rail's end stops), and each row keeps its own copy of all three.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from deepra.envs.cartpole_env import _BAD, MAX_START_SPEED, TWO_PI, CartpoleSwingupEnv
from deepra.envs.disturbance import DISTURBANCES
from deepra.envs.rewards import swingup_reward_batch


def wrap_angles(th: np.ndarray) -> np.ndarray:
    """``theta`` on ``[-pi, pi)``, as :func:`~deepra.envs.cartpole_env.wrap_angle`."""
    return np.remainder(th + math.pi, TWO_PI) - math.pi


@dataclass(frozen=True)
class BatchStep:
    """One lockstep step: per row the state after it (theta wrapped), the reward, the
    failure and target tests, and the disturbance applied (``(n, 4)``, zeros for none)."""

    z: np.ndarray
    reward: np.ndarray
    unsafe: np.ndarray
    in_target: np.ndarray
    disturbance: np.ndarray
    truncated: bool


class EnvBatch:
    """``n`` rows of ``env``'s configuration (its settings, problem and model) in lockstep.

    ``reset()`` starts every row (fresh starts from the env's start box, or where each row's
    last episode ended when the env is ``no_reset``); ``step(u, grad)`` advances them all.
    ``grad`` is ``grad V`` per row for ``disturbance: adversarial`` (the Hamiltonian's worst
    case against that value)."""

    def __init__(self, env: CartpoleSwingupEnv, n: int, seed: int = 0) -> None:
        if int(n) < 1:
            raise ValueError(f"a batch needs at least one row, got {n}")
        if env.disturbance not in DISTURBANCES:
            raise ValueError(f"disturbance must be one of {DISTURBANCES}, got {env.disturbance!r}")
        self.env, self.n = env, int(n)
        self.model, self.data = env.model, mujoco.MjData(env.model)
        self.dynamics = env.problem.dynamics
        self.problem = env.problem
        self.dt = env.dt
        self.rng = np.random.default_rng(seed)
        self.q = np.zeros((self.n, self.model.nq))  # MuJoCo's own qpos (theta not wrapped)
        self.v = np.zeros((self.n, self.model.nv))
        self.warm = np.zeros((self.n, self.model.nv))  # qacc_warmstart, zero after a reset
        self.steps = 0
        self.reward_10s = np.zeros(self.n)
        self.forced_resets = np.zeros(self.n, dtype=np.int64)
        self.started = False
        self._d_lo = self.dynamics.d_lo.numpy().astype(np.float64)
        self._d_hi = self.dynamics.d_hi.numpy().astype(np.float64)

    # --- state ----------------------------------------------------------------------------
    @property
    def z(self) -> np.ndarray:
        """``(n, 4)`` states ``[x, theta, xdot, thetadot]`` with theta wrapped."""
        return np.column_stack([self.q[:, 0], wrap_angles(self.q[:, 1]), self.v])

    @property
    def time_to_go(self) -> float:
        """Seconds left until every row's deadline."""
        return (self.env.episode_steps - self.steps) * self.dt

    def observation(self) -> np.ndarray:
        """``(n, obs_dim)`` float32 observations, as the env's ``_obs``."""
        z = self.z
        cols = [z[:, 0], np.cos(z[:, 1]), np.sin(z[:, 1]), z[:, 2], z[:, 3]]
        if self.env.observe_time:
            phase = TWO_PI * self.steps / self.env.episode_steps
            cols += [np.full(self.n, math.cos(phase)), np.full(self.n, math.sin(phase))]
        return np.column_stack(cols).astype(np.float32)

    # --- episodes -------------------------------------------------------------------------
    def _fresh(self, k: int) -> np.ndarray:
        env = self.env
        if env.start == "hanging":  # the env's dm_control start, drawn for k rows
            z = 0.01 * self.rng.standard_normal((k, 4))
            z[:, 1] += math.pi
        else:
            lo, hi = env._target_box
            z = self.rng.uniform(lo, hi, (k, 4))
        z[:, 1] = wrap_angles(z[:, 1])
        return z

    def reset(self, states: np.ndarray | None = None) -> np.ndarray:
        """Start an episode in every row; the kind per row (``given``, ``fresh``,
        ``continued`` or ``forced``, as the env's ``info["reset_kind"]``)."""
        kinds = np.full(self.n, "fresh", dtype=object)
        if states is not None:
            z = np.asarray(states, dtype=np.float64)
            if z.shape != (self.n, 4):
                raise ValueError(f"states must have shape ({self.n}, 4), got {z.shape}")
            for row in z:  # the env's own checks and error messages
                self.env.check_state(row)
            if np.abs(z[:, 2:]).max() > MAX_START_SPEED:
                raise ValueError(f"a start speed is beyond the bound +-{MAX_START_SPEED:g}")
            z = z.copy()
            z[:, 1] = wrap_angles(z[:, 1])
            kinds[:] = "given"
        elif self.env.no_reset and self.started:
            z = self.z
            ok = np.isfinite(z).all(1) & (np.abs(z[:, 0]) <= self.env.params.slider_range)
            kinds[:] = np.where(ok, "continued", "forced")
            if not ok.all():
                z[~ok] = self._fresh(int((~ok).sum()))
                self.forced_resets += ~ok
        else:
            z = self._fresh(self.n)
        self.q, self.v = z[:, :2].copy(), z[:, 2:].copy()
        self.warm = np.zeros_like(self.v)  # as mj_resetData leaves it
        self.steps, self.started = 0, True
        self.reward_10s = np.zeros(self.n)
        return kinds

    # --- the simulator step ---------------------------------------------------------------
    def _disturbance(self, grad: np.ndarray | None) -> np.ndarray:
        kind, shape = self.env.disturbance, (self.n, len(self._d_lo))
        if kind == "none":
            return np.zeros(shape)
        if kind == "uniform":
            return self.rng.uniform(self._d_lo, self._d_hi, shape)
        if kind == "bang_bang":
            return np.where(self.rng.random(shape) < 0.5, self._d_lo, self._d_hi)
        if grad is None:
            raise ValueError("disturbance 'adversarial' needs grad V of the value it attacks")
        g = torch.as_tensor(np.asarray(grad, dtype=np.float64))
        return self.dynamics.optimal_disturbance(torch.as_tensor(self.z), g).numpy()

    def _qacc(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        m, d = self.model, self.data
        out = np.empty_like(v)
        for i in range(self.n):  # mj_forward leaves the warm start as it finds it
            d.qpos[:], d.qvel[:], d.qacc_warmstart[:], d.ctrl[0] = q[i], v[i], self.warm[i], u[i]
            mujoco.mj_forward(m, d)
            out[i] = d.qacc
        return out

    def _rk4(self, u: np.ndarray, dist: np.ndarray) -> None:
        """:func:`~deepra.envs.disturbance.disturbed_step` for every row, stage by stage."""
        h, nq = self.model.opt.timestep, self.model.nq

        def deriv(s: np.ndarray) -> np.ndarray:
            w = (self.dynamics.D(torch.as_tensor(s)) @ torch.as_tensor(dist).unsqueeze(-1)).squeeze(
                -1
            )
            acc = self._qacc(s[:, :nq], s[:, nq:], u)
            return np.concatenate([s[:, nq:], acc], axis=1) + w.numpy()

        s0 = np.concatenate([self.q, self.v], axis=1)
        k1 = deriv(s0)
        k2 = deriv(s0 + 0.5 * h * k1)
        k3 = deriv(s0 + 0.5 * h * k2)
        k4 = deriv(s0 + h * k3)
        s1 = s0 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.q, self.v = s1[:, :nq], s1[:, nq:]

    def step(self, u: np.ndarray, grad: np.ndarray | None = None) -> BatchStep:
        """Apply ``u`` (``(n, 1)``, clipped to ``[-1, 1]`` as the env clips) to every row."""
        if not self.started:
            raise RuntimeError("call reset() before step()")
        if self.steps >= self.env.episode_steps:
            raise RuntimeError(
                f"the episodes were truncated at their deadline ({self.env.episode_steps} "
                "steps); call reset() before step()"
            )
        u = np.asarray(u, dtype=np.float64)
        if u.shape != (self.n, 1):
            raise ValueError(f"actions must have shape ({self.n}, 1), got {u.shape}")
        if not np.isfinite(u).all():
            raise ValueError("actions must be finite")
        u = np.clip(u[:, 0], -1.0, 1.0)
        dist = self._disturbance(grad)
        m, d = self.model, self.data
        bad = sum(d.warning[w].number for w in _BAD)
        if self.env.disturbance == "none":
            q, v, warm = self.q, self.v, self.warm
            for i in range(self.n):  # MuJoCo's own step, as the env takes it
                d.qpos[:], d.qvel[:], d.qacc_warmstart[:], d.ctrl[0] = q[i], v[i], warm[i], u[i]
                mujoco.mj_step(m, d)
                q[i], v[i], warm[i] = d.qpos, d.qvel, d.qacc_warmstart
        else:
            self._rk4(u, dist)
        if sum(d.warning[w].number for w in _BAD) != bad:
            raise RuntimeError(f"MuJoCo reported an unstable state after {self.steps} steps")
        z = self.z
        reward = swingup_reward_batch(z[:, 0], np.cos(self.q[:, 1]), z[:, 3], u)
        if self.steps < self.env.reward_steps:
            self.reward_10s += reward
        self.steps += 1
        x = torch.as_tensor(z)
        unsafe = (self.problem.safety_function(x) < 0).numpy()
        in_target = self.problem.in_target(x).numpy()
        return BatchStep(z, reward, unsafe, in_target, dist, self.steps >= self.env.episode_steps)
