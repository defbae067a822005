"""Disturbances in the simulator: the model's ``D(x) d`` applied at every control step.

The value functions are robust to any ``d`` in the problem's disturbance box; these make the
simulator apply one, so that the robustness is tested, not only claimed.

- ``none``: no disturbance (the paper's training; MuJoCo's own RK4 step).
- ``uniform``: ``d`` uniform in the box, drawn anew each control step.
- ``bang_bang``: each component at a random end of its interval, drawn anew each step.
- ``adversarial``: the worst case for a value's gradient, the Hamiltonian's
  ``d* = argmin_d grad V . D(x) d``; the env needs a ``grad_fn(x, time_to_go)`` for it
  (:meth:`deepra.envs.cartpole_env.CartpoleSwingupEnv.set_adversary`).

``d`` is held over the step (zero-order hold), as the model's ``rk4_step`` holds it:
:func:`disturbed_step` integrates ``[qvel, qacc] + D(x) d`` with RK4 over MuJoCo's own forward
dynamics (its accelerations, joint limits included), so it matches ``rk4_step`` of the
analytic model with the same ``d``, and MuJoCo's ``mj_step`` when ``d = 0``.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import numpy as np
import torch

from deepra.dynamics import ControlAffineDynamics
from deepra.value import ValueFunction

DISTURBANCES = ("none", "uniform", "bang_bang", "adversarial")
GradFn = Callable[[np.ndarray, float], np.ndarray]


def draw_disturbance(
    kind: str,
    dynamics: ControlAffineDynamics,
    x: np.ndarray,
    rng: np.random.Generator,
    grad: np.ndarray | None = None,
) -> np.ndarray:
    """One ``d`` of the given kind at state ``x`` (``grad``: ``grad V`` there, for
    ``adversarial``), inside the dynamics' disturbance box."""
    lo = dynamics.d_lo.numpy().astype(np.float64)
    hi = dynamics.d_hi.numpy().astype(np.float64)
    if kind == "none":
        return np.zeros_like(lo)
    if kind == "uniform":
        return rng.uniform(lo, hi)
    if kind == "bang_bang":
        return np.where(rng.random(lo.shape) < 0.5, lo, hi)
    if kind == "adversarial":
        if grad is None:
            raise ValueError("an adversarial disturbance needs grad V at the state")
        xt, pt = (torch.as_tensor(np.asarray(a, dtype=np.float64)) for a in (x, grad))
        return dynamics.optimal_disturbance(xt, pt).numpy()
    raise ValueError(f"disturbance must be one of {DISTURBANCES}, got {kind!r}")


def disturbed_step(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    dynamics: ControlAffineDynamics,
    d: np.ndarray,
) -> None:
    """One RK4 step of ``model.opt.timestep`` of ``[qvel, qacc(q, qvel, ctrl)] + D(x) d`` with
    ``ctrl`` and ``d`` held, written into ``data`` (time advanced); ``x = [qpos, qvel]``."""
    nq = model.nq
    h = model.opt.timestep
    q0, v0 = data.qpos.copy(), data.qvel.copy()

    def deriv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        data.qpos[:], data.qvel[:] = q, v
        mujoco.mj_forward(model, data)
        w = dynamics.affine_terms(np.concatenate([q, v]))[2] @ d
        return np.concatenate([v, data.qacc]) + w

    s0 = np.concatenate([q0, v0])
    k1 = deriv(q0, v0)
    s = s0 + 0.5 * h * k1
    k2 = deriv(s[:nq], s[nq:])
    s = s0 + 0.5 * h * k2
    k3 = deriv(s[:nq], s[nq:])
    s = s0 + h * k3
    k4 = deriv(s[:nq], s[nq:])
    s1 = s0 + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    data.qpos[:], data.qvel[:] = s1[:nq], s1[nq:]
    mujoco.mj_forward(model, data)  # the state's derived quantities, as after mj_step
    data.time += h


def control_step(
    kind: str,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    dynamics: ControlAffineDynamics,
    rng: np.random.Generator,
    grad: np.ndarray | None = None,
) -> np.ndarray:
    """One control step of the simulator under a disturbance of ``kind``; the ``d`` applied
    (zeros for ``none``, which is MuJoCo's own ``mj_step``)."""
    if kind == "none":
        mujoco.mj_step(model, data)
        return np.zeros(dynamics.disturbance_dim)
    x = np.concatenate([data.qpos, data.qvel])
    d = draw_disturbance(kind, dynamics, x, rng, grad)
    disturbed_step(model, data, dynamics, d)
    return d


def adversary_of(value_fn: ValueFunction) -> GradFn:
    """The ``grad_fn`` whose worst case ``adversarial`` applies: ``grad V`` of ``value_fn``
    at the state and time to go (frozen beyond its horizon, as the filter reads it)."""

    def grad(x: np.ndarray, tau: float) -> np.ndarray:
        t = -min(tau, value_fn.horizon)
        return value_fn.evaluate_one(np.asarray(x, dtype=np.float64), t)[2]

    return grad


def attach_adversary(env, value_fn: ValueFunction | None) -> None:
    """Give an env with ``disturbance: adversarial`` the value it attacks (a filter's); an
    error names the problem when there is none."""
    if getattr(env, "disturbance", "none") != "adversarial":
        return
    if value_fn is None:
        raise ValueError(
            "env.disturbance=adversarial is the worst case for a filter's value: this method "
            "has no filter (use uniform or bang_bang)"
        )
    env.set_adversary(adversary_of(value_fn))
