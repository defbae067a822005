"""Disturbances in the simulator against the analytic model: a disturbed MuJoCo step equals
one RK4 step of ``f + D d`` with the same ``d``, and ``d`` stays in the problem's box."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from deepra.envs.cartpole_env import CartpoleSwingupEnv, EnvSettings
from deepra.envs.disturbance import disturbed_step

TOL = 1e-6
BOX = np.array([0.02, 0.02, 0.05, 0.05])  # conf/problem/cartpole.yaml's disturbance


def _wrap(th: float) -> float:
    return (th + math.pi) % (2 * math.pi) - math.pi


def _starts(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)  # away from the rail's ends: no joint-limit force
    return np.column_stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-math.pi, math.pi, n),
                            rng.uniform(-6, 6, n), rng.uniform(-8, 8, n)])  # fmt: skip


def test_a_zero_disturbance_is_mujocos_own_step():
    env = CartpoleSwingupEnv()
    model = env.model
    a, b = mujoco.MjData(model), mujoco.MjData(model)
    for z in _starts(50):
        for data in (a, b):
            mujoco.mj_resetData(model, data)
            data.qpos[:], data.qvel[:], data.ctrl[0] = z[:2], z[2:], 0.3
        mujoco.mj_step(model, a)
        disturbed_step(model, b, env.problem.dynamics, np.zeros(4))
        np.testing.assert_allclose(b.qpos, a.qpos, atol=1e-10, rtol=0)
        np.testing.assert_allclose(b.qvel, a.qvel, atol=1e-10, rtol=0)
        assert b.time == pytest.approx(a.time)


@pytest.mark.parametrize("kind", ["uniform", "bang_bang"])
def test_a_disturbed_step_matches_the_rk4_model(kind):
    env = CartpoleSwingupEnv(disturbance=kind)
    model = env.problem.dynamics
    rng = np.random.default_rng(1)
    for k, z in enumerate(_starts(200, seed=2)):
        env.reset(seed=k, options={"state": z})
        u = rng.uniform(-1, 1)
        _, _, _, _, info = env.step(np.array([u]))
        d = np.array(info["disturbance"])
        assert np.all(np.abs(d) <= BOX + 1e-15)
        if kind == "bang_bang":
            np.testing.assert_allclose(np.abs(d), BOX)
        x = torch.tensor(z, dtype=torch.float64)
        want = model.rk4_step(x, torch.tensor([u], dtype=torch.float64),
                              torch.tensor(d), env.dt).numpy()  # fmt: skip
        got = np.array(info["z"], dtype=np.float64)
        diff = got - want
        diff[1] = _wrap(diff[1])
        assert np.max(np.abs(diff)) < TOL, (z, d, diff)


def test_the_disturbance_moves_the_state_as_the_model_says():
    """The check above could pass with d ignored if d were tiny: here it is not."""
    z = np.array([0.0, 0.5, 0.0, 0.0])
    plain, hit = CartpoleSwingupEnv(), CartpoleSwingupEnv(disturbance="bang_bang")
    plain.reset(options={"state": z})
    hit.reset(seed=0, options={"state": z})
    for _ in range(100):
        *_, p = plain.step(np.zeros(1))
        *_, h = hit.step(np.zeros(1))
    assert p["disturbance"] == [0.0] * 4
    assert np.max(np.abs(np.array(h["z"]) - np.array(p["z"]))) > 1e-3


def test_adversarial_needs_a_value_and_takes_its_worst_case():
    env = CartpoleSwingupEnv(disturbance="adversarial")
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="set_adversary"):
        env.step(np.zeros(1))
    grad = np.array([1.0, -2.0, 0.0, 3.0])
    env.set_adversary(lambda x, tau: grad)
    *_, info = env.step(np.zeros(1))
    # argmin_d grad . d over the box (D = I): against the sign, the centre where grad is 0
    np.testing.assert_allclose(info["disturbance"], [-0.02, 0.02, 0.0, -0.05])


def test_an_unknown_disturbance_is_named():
    with pytest.raises(ValueError, match="disturbance must be one of"):
        EnvSettings(disturbance="gusty")
    assert EnvSettings.from_config({"timestep": 0.01, "slider_range": 1.8, "episode_steps": 10,
                                    "reward_steps": 5, "start": "target", "no_reset": False}
                                   ).disturbance == "none"  # fmt: skip
