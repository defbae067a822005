"""Put a :class:`SafetyFilter` in front of any gymnasium environment.

The agent calls ``step(u_nom)`` as usual; the wrapper filters ``u_nom`` at the
environment's current state and time-to-go and steps the environment with the result.
The agent's own bookkeeping is untouched, so an off-the-shelf RL library (Stable-Baselines3,
CleanRL) stores **the unfiltered action it chose** in its replay buffer. The executed
(filtered) action is in ``info["filter"]["action"]``; a library that should learn from
what was executed (deepra's SAC does by default) reads it from there.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

from deepra.filter.filter import FilterResult, SafetyFilter


def _state_and_time(env: gym.Env) -> tuple[np.ndarray, float]:
    base = env.unwrapped
    try:
        return np.asarray(base.state, dtype=np.float64), float(base.time_to_go)
    except AttributeError:
        raise TypeError(
            f"{type(base).__name__} has no `state` and `time_to_go`; pass state_fn to "
            "SafetyFilterWrapper to say how to read them"
        ) from None


class SafetyFilterWrapper(gym.ActionWrapper):
    """Filter every action through ``safety_filter`` before the environment sees it.

    ``state_fn(env) -> (state, time_to_go)`` reads the filter's inputs; the default uses the
    unwrapped environment's ``state`` and ``time_to_go`` (deepra's cartpole has both).
    ``info["filter"]`` holds the :class:`FilterResult` fields of the step: ``action`` (the
    executed one), ``nominal``, ``intervened``, ``value``, ``margin``, ``fallback``,
    ``reason`` and ``solve_time_s``. ``enabled=False`` passes actions through but still
    reports ``V`` (a like-for-like unfiltered baseline).
    """

    def __init__(
        self,
        env: gym.Env,
        safety_filter: SafetyFilter,
        state_fn: Callable[[gym.Env], tuple[np.ndarray, float]] = _state_and_time,
        enabled: bool = True,
    ) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Box) or space.shape != (
            safety_filter.dynamics.control_dim,
        ):
            raise ValueError(
                f"the filter's control has dimension {safety_filter.dynamics.control_dim}, "
                f"the environment's action space is {space}"
            )
        self.safety_filter = safety_filter
        self.state_fn = state_fn
        self.enabled = enabled
        self.last: FilterResult | None = None
        self._nominal: np.ndarray | None = None

    def action(self, action: Any) -> np.ndarray:
        u_nom = np.asarray(action, dtype=np.float64).reshape(self.action_space.shape)
        x, tau = self.state_fn(self.env)
        result = self.safety_filter(x, tau, u_nom)
        self.last, self._nominal = result, u_nom
        out = result.action if self.enabled else u_nom
        return out.astype(self.action_space.dtype)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        r = self.last
        info = dict(info)
        info["filter"] = {
            "action": r.action if self.enabled else self._nominal,
            "nominal": self._nominal,
            "intervened": r.intervened and self.enabled,
            "value": r.value,
            "margin": r.margin,
            "fallback": r.fallback and self.enabled,
            "reason": r.reason,
            "solve_time_s": r.solve_time_s,
        }
        return obs, reward, terminated, truncated, info
