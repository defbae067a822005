"""EnvBatch against the env it batches: row for row the same simulation, reward and tests."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dm_control.utils import rewards as dm_rewards

from deepra.envs.batch import EnvBatch, wrap_angles
from deepra.envs.cartpole_env import CartpoleSwingupEnv, wrap_angle
from deepra.envs.rewards import swingup_reward, swingup_reward_batch


def _starts(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1.2, 1.2, n), rng.uniform(-math.pi, math.pi, n),
                            rng.uniform(-3, 3, n), rng.uniform(-4, 4, n)])  # fmt: skip


def _grad(z: np.ndarray) -> np.ndarray:
    """A state-dependent stand-in for grad V: the adversary's sign pattern changes along
    the trajectory."""
    z = np.atleast_2d(z)
    return np.column_stack([np.sin(3 * z[:, 0]), np.cos(z[:, 1]), z[:, 2] - 0.1, -z[:, 3]])


@pytest.mark.parametrize("disturbance", ["none", "adversarial"])
def test_each_row_is_the_env_with_the_same_actions(disturbance):
    n, steps = 5, 120
    starts = _starts(n)
    envs = [CartpoleSwingupEnv(episode_steps=steps, disturbance=disturbance) for _ in range(n)]
    for env, z in zip(envs, starts, strict=True):
        env.reset(options={"state": z})
        env.set_adversary(lambda x, tau: _grad(x)[0])
    batch = EnvBatch(CartpoleSwingupEnv(episode_steps=steps, disturbance=disturbance), n)
    assert list(batch.reset(states=starts)) == ["given"] * n
    rng = np.random.default_rng(1)
    rewards = np.zeros(n)
    for _ in range(steps):
        u = rng.uniform(-1.3, 1.3, (n, 1))  # some clipped
        obs = batch.observation()
        for i, env in enumerate(envs):
            np.testing.assert_allclose(obs[i], env._obs(env.state), atol=1e-6)
        res = batch.step(u, _grad(batch.z))
        for i, env in enumerate(envs):
            _, r, _, trunc, info = env.step(u[i])
            np.testing.assert_allclose(res.z[i], info["z"], rtol=0, atol=1e-12)
            assert res.reward[i] == pytest.approx(r, abs=1e-12)
            assert res.unsafe[i] == info["unsafe"] and res.in_target[i] == info["in_target"]
            np.testing.assert_allclose(res.disturbance[i], info["disturbance"], atol=1e-15)
            assert res.truncated == trunc
            rewards[i] = info["reward_first_10s"]
        assert batch.time_to_go == pytest.approx(envs[0].time_to_go)
    np.testing.assert_allclose(batch.reward_10s, rewards, atol=1e-9)
    assert res.truncated
    moved = np.abs(batch.z - starts).max()
    assert moved > 0.1  # the check above compared real trajectories
    if disturbance == "adversarial":
        assert np.abs(res.disturbance).max() > 0


def test_no_reset_continues_each_row_and_forces_a_reset_off_the_rail():
    env = CartpoleSwingupEnv(episode_steps=5, no_reset=True)
    batch = EnvBatch(env, 3, seed=4)
    starts = np.array([[0.0, 0.1, 0.0, 0.0], [1.0, 0.0, 3.0, 0.0], [-0.5, 3.0, 0.0, 1.0]])
    batch.reset(states=starts)
    for _ in range(5):
        batch.step(np.ones((3, 1)))
    batch.q[1, 0] = 2.5  # as if the cart had left the rail
    end = batch.z
    kinds = batch.reset()
    assert list(kinds) == ["continued", "forced", "continued"]
    np.testing.assert_array_equal(batch.z[[0, 2]], end[[0, 2]])
    assert list(batch.forced_resets) == [0, 1, 0]
    lo, hi = env._target_box
    z = batch.z[1]
    assert (z[[0, 2, 3]] >= lo[[0, 2, 3]]).all() and (z[[0, 2, 3]] <= hi[[0, 2, 3]]).all()
    assert abs(wrap_angles(np.array([z[1] - (lo[1] + hi[1]) / 2]))[0]) <= (hi[1] - lo[1]) / 2
    fresh = EnvBatch(CartpoleSwingupEnv(episode_steps=5), 3, seed=4)  # no_reset off
    fresh.reset(states=starts)
    assert set(fresh.reset()) == {"fresh"}


def test_fresh_starts_are_in_the_env_start_box():
    env = CartpoleSwingupEnv()
    batch = EnvBatch(env, 500, seed=0)
    assert set(batch.reset()) == {"fresh"}
    lo, hi = env._target_box
    z = batch.z
    assert ((z[:, [0, 2, 3]] >= lo[[0, 2, 3]]) & (z[:, [0, 2, 3]] <= hi[[0, 2, 3]])).all()
    off = np.abs(wrap_angles(z[:, 1] - (lo[1] + hi[1]) / 2))
    assert (off <= (hi[1] - lo[1]) / 2 + 1e-12).all()
    assert z[:, 0].std() > 0.05  # not one start repeated


def test_errors_name_the_problem():
    batch = EnvBatch(CartpoleSwingupEnv(episode_steps=2), 2)
    with pytest.raises(RuntimeError, match="reset"):
        batch.step(np.zeros((2, 1)))
    with pytest.raises(ValueError, match="shape"):
        batch.reset(states=np.zeros((3, 4)))
    with pytest.raises(ValueError, match="off the rail"):
        batch.reset(states=np.array([[0.0] * 4, [5.0, 0, 0, 0]]))
    with pytest.raises(ValueError, match="start speed"):
        batch.reset(states=np.array([[0.0] * 4, [0.0, 0, 30.0, 0]]))
    batch.reset()
    with pytest.raises(ValueError, match=r"shape \(2, 1\)"):
        batch.step(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        batch.step(np.array([[0.0], [math.nan]]))
    batch.step(np.zeros((2, 1)))
    batch.step(np.zeros((2, 1)))
    with pytest.raises(RuntimeError, match="truncated"):
        batch.step(np.zeros((2, 1)))
    adv = EnvBatch(CartpoleSwingupEnv(disturbance="adversarial"), 2)
    adv.reset()
    with pytest.raises(ValueError, match="grad V"):
        adv.step(np.zeros((2, 1)))
    with pytest.raises(ValueError, match="at least one row"):
        EnvBatch(CartpoleSwingupEnv(), 0)


def test_batch_reward_is_the_scalar_reward_and_dm_controls():
    rng = np.random.default_rng(0)
    x, c, w, u = (
        rng.uniform(-3, 3, 400),
        rng.uniform(-1, 1, 400),
        rng.uniform(-15, 15, 400),
        rng.uniform(-1, 1, 400),
    )
    got = swingup_reward_batch(x, c, w, u)
    want = [swingup_reward(*a) for a in zip(x, c, w, u, strict=True)]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    ref = (  # dm_control's own tolerance, composed as its cartpole task composes it
        (c + 1)
        / 2
        * (1 + dm_rewards.tolerance(x, margin=2))
        / 2
        * (4 + dm_rewards.tolerance(u, margin=1, value_at_margin=0, sigmoid="quadratic"))
        / 5
        * (1 + dm_rewards.tolerance(w, margin=5))
        / 2
    )
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    assert wrap_angles(np.array([math.pi]))[0] == wrap_angle(math.pi)
