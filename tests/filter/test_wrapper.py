"""SafetyFilterWrapper: the executed action is the filtered one, the agent's is reported."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import deepra.envs
from deepra.filter import SafetyFilter, SafetyFilterWrapper
from deepra.grid import Grid, GridValue


def cartpole_filter(env) -> SafetyFilter:
    """A filter over a random grid value: it intervenes on a good share of steps."""
    dyn = env.unwrapped.problem.dynamics
    grid = Grid.from_bounds([-1.9, -np.pi, -6, -8], [1.9, np.pi, 6, 8], [5, 6, 5, 5], (1,))
    rng = np.random.default_rng(0)
    times = torch.tensor([-20.0, 0.0], dtype=torch.float64)
    gv = GridValue(grid, times, torch.tensor(rng.standard_normal((2, *grid.shape))))
    return SafetyFilter(dyn, gv, alpha=5.0)


def test_wrapper_executes_the_filtered_action_and_reports_both():
    env = gym.make(deepra.envs.ENV_ID)
    filt = cartpole_filter(env)
    wrapped = SafetyFilterWrapper(env, filt)
    wrapped.reset(seed=1)
    rng = np.random.default_rng(2)
    changed = 0
    for _ in range(200):
        x, tau = env.unwrapped.state, env.unwrapped.time_to_go
        u_nom = rng.uniform(-1, 1, 1).astype(np.float32)
        expect = filt(x, tau, u_nom)
        _, _, _, _, info = wrapped.step(u_nom)
        fi = info["filter"]
        np.testing.assert_array_equal(fi["nominal"], u_nom.astype(np.float64))
        np.testing.assert_allclose(fi["action"], expect.action)
        # what MuJoCo applied is the filtered action (float32 of the action space)
        assert env.unwrapped.data.ctrl[0] == pytest.approx(float(expect.action[0]), abs=1e-6)
        assert fi["intervened"] == expect.intervened and fi["value"] == expect.value
        changed += fi["intervened"]
    assert 0 < changed < 200


def test_disabled_wrapper_passes_actions_through_and_still_reports_v():
    env = gym.make(deepra.envs.ENV_ID)
    wrapped = SafetyFilterWrapper(env, cartpole_filter(env), enabled=False)
    wrapped.reset(seed=1)
    u = np.array([0.37], dtype=np.float32)
    _, _, _, _, info = wrapped.step(u)
    assert env.unwrapped.data.ctrl[0] == pytest.approx(0.37, abs=1e-6)
    assert not info["filter"]["intervened"] and np.isfinite(info["filter"]["value"])
    np.testing.assert_array_equal(info["filter"]["action"], info["filter"]["nominal"])


def test_wrapper_checks_the_action_space_and_the_state_source():
    env = gym.make(deepra.envs.ENV_ID)
    filt = cartpole_filter(env)
    other = gym.make("Pendulum-v1")  # 1-D actions but no `state` / `time_to_go`
    with pytest.raises(TypeError, match="state_fn"):
        w = SafetyFilterWrapper(other, filt)
        w.reset(seed=0)
        w.step(np.zeros(1, dtype=np.float32))
    wide = gym.make("MountainCarContinuous-v0")
    wide.action_space = gym.spaces.Box(-1, 1, (2,))
    with pytest.raises(ValueError, match="control has dimension 1"):
        SafetyFilterWrapper(wide, filt)
