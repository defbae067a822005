"""The gymnasium swing-up env: API, reward, bookkeeping, resets, bad input, seeding."""

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

from deepra.envs import ENV_ID
from deepra.envs.cartpole_env import CartpoleSwingupEnv, env_config, wrap_angle
from deepra.envs.rewards import make_tolerance, swingup_reward, tolerance
from deepra.envs.scalar_sets import compile_set


@pytest.fixture
def env() -> CartpoleSwingupEnv:
    e = CartpoleSwingupEnv()
    yield e
    e.close()


def gl_available() -> bool:
    try:
        e = CartpoleSwingupEnv(render_mode="rgb_array", width=32, height=24)
        e.reset(seed=0)
        e.render()
        e.close()
        return True
    except Exception:  # no EGL / OSMesa here: MuJoCo raises from its GL context creation
        return False


# --- API -----------------------------------------------------------------------------
def test_check_env_passes() -> None:
    e = gym.make(ENV_ID).unwrapped
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # x has no hard bound
        check_env(e, skip_render_check=not gl_available())


def test_registered_and_config_overrides() -> None:
    e = gym.make(ENV_ID, episode_steps=7, start="hanging")
    assert e.unwrapped.episode_steps == 7 and e.unwrapped.start == "hanging"
    e.reset(seed=1)
    for i in range(7):
        _, _, term, trunc, info = e.step(np.zeros(1, dtype=np.float32))
        assert not term and trunc == (i == 6)
    assert info["time_to_go"] == 0.0
    with pytest.raises(ValueError, match="start"):
        CartpoleSwingupEnv(start="upright")
    with pytest.raises(ValueError, match="unknown"):
        CartpoleSwingupEnv({**env_config(), "gear": 5})
    with pytest.raises(ValueError, match="missing"):
        CartpoleSwingupEnv({"problem": "cartpole"})
    with pytest.raises(FileNotFoundError):
        CartpoleSwingupEnv("no_such_env")


def test_params_come_from_the_problem_config(env: CartpoleSwingupEnv) -> None:
    d, p = env.problem.dynamics, env.params
    assert (p.cart_mass, p.pole_mass, p.pole_length, p.gravity, p.gear) == (
        d.M,
        d.m,
        d.l,
        d.g,
        d.gear,
    )
    cfg = env_config()
    assert (p.timestep, p.slider_range) == (cfg["timestep"], cfg["slider_range"])
    assert env.model.opt.timestep == p.timestep


def test_observation_layout_and_wrapped_state(env: CartpoleSwingupEnv) -> None:
    z = [0.3, 3.0, -0.5, 2.0]
    obs, info = env.reset(seed=0, options={"state": z})
    np.testing.assert_allclose(obs, [0.3, math.cos(3.0), math.sin(3.0), -0.5, 2.0], rtol=1e-6)
    assert obs.dtype == np.float32 and info["reset_kind"] == "given"
    # Spin the pole through +-pi: the reported theta stays on [-pi, pi).
    env.reset(options={"state": [0.0, 3.1, 0.0, 8.0]})
    for _ in range(20):
        obs, _, _, _, info = env.step(np.zeros(1))
        th = info["z"][1]
        assert -math.pi <= th < math.pi
        np.testing.assert_allclose([math.cos(th), math.sin(th)], obs[1:3], atol=1e-6)
    assert info["z"][1] < 0  # crossed the branch cut


# --- reward ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs",
    [
        dict(margin=2.0),
        dict(margin=5.0),
        dict(margin=1.0, value_at_margin=0.0, sigmoid="quadratic"),
        dict(bounds=(-0.5, 1.0), margin=0.7, sigmoid="gaussian", value_at_margin=0.3),
        dict(bounds=(-0.5, 1.0), margin=0.7, sigmoid="linear", value_at_margin=0.2),
        dict(bounds=(-0.5, 1.0), margin=0.7, sigmoid="quadratic", value_at_margin=0.2),
        dict(bounds=(0.25, 0.5)),
    ],
)
def test_tolerance_matches_dm_control(kwargs: dict) -> None:
    from dm_control.utils import rewards

    xs = np.concatenate([np.linspace(-12, 12, 2001), [-0.5, 1.0, 0.25, 0.5, 0.0]])
    ref = rewards.tolerance(xs, **kwargs)
    tol = make_tolerance(**kwargs)
    np.testing.assert_allclose([tol(float(x)) for x in xs], ref, rtol=0, atol=1e-12)
    assert tolerance(0.3, **kwargs) == pytest.approx(float(rewards.tolerance(0.3, **kwargs)))


def test_tolerance_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="lower bound"):
        make_tolerance(bounds=(1, 0))
    with pytest.raises(ValueError, match="gaussian"):
        make_tolerance(margin=1, value_at_margin=0.0)
    with pytest.raises(ValueError, match="sigmoid"):
        make_tolerance(margin=1, sigmoid="tanh")


def test_swingup_reward_matches_dm_control_task() -> None:
    from dm_control import suite

    dm = suite.load("cartpole", "swingup", task_kwargs={"random": 0})
    physics, task = dm.physics, dm.task
    rng = np.random.default_rng(0)
    for _ in range(300):
        x, th, xd, thd = rng.uniform([-3, -7, -10, -15], [3, 7, 10, 15])
        u = rng.uniform(-1.0, 1.0)
        with physics.reset_context():
            physics.named.data.qpos["slider"] = x
            physics.named.data.qpos["hinge_1"] = th
            physics.named.data.qvel["slider"] = xd
            physics.named.data.qvel["hinge_1"] = thd
            physics.data.ctrl[0] = u
        ref = task.get_reward(physics)
        assert swingup_reward(x, math.cos(th), thd, u) == pytest.approx(ref, abs=1e-12)


def test_reward_first_10s_and_time_to_go(env: CartpoleSwingupEnv) -> None:
    _, info = env.reset(seed=3)
    assert info["time_to_go"] == pytest.approx(15.0)
    rewards, rng = [], np.random.default_rng(0)
    for _ in range(env.episode_steps):
        _, r, term, trunc, info = env.step(rng.uniform(-1, 1, 1))
        assert 0.0 <= r <= 1.0 and not term
        rewards.append(r)
    assert trunc and env.episode_steps == 1500 and env.reward_steps == 1000
    assert info["reward_first_10s"] == pytest.approx(sum(rewards[:1000]), rel=1e-12)
    assert info["time_to_go"] == pytest.approx(0.0)


# --- reach-avoid bookkeeping -----------------------------------------------------------
def test_scalar_sets_equal_torch_sets(env: CartpoleSwingupEnv) -> None:
    rng = np.random.default_rng(1)
    z = rng.uniform([-2.0, -math.pi, -25, -25], [2.0, math.pi, 25, 25], (4000, 4))
    z[:500, 1] = rng.choice([-math.pi, math.pi - 1e-12, math.pi / 8, math.pi / 4], 500)
    z[500:1000] = rng.uniform([-1.2, 2.8, -0.2, -0.4], [-0.7, 3.5, 0.2, 0.4], (500, 4))
    zt = torch.as_tensor(z, dtype=torch.float64)
    l_ref = env.problem.target_function(zt).numpy()
    g_ref = env.problem.safety_function(zt).numpy()
    lf, sf = compile_set(env.problem.target), compile_set(env.problem.failure)
    np.testing.assert_allclose([lf(tuple(r)) for r in z], l_ref, atol=1e-12)
    np.testing.assert_allclose([-sf(tuple(r)) for r in z], g_ref, atol=1e-12)
    assert (l_ref >= 0).any() and (g_ref < 0).any()


def test_info_flags_follow_the_sets(env: CartpoleSwingupEnv) -> None:
    _, info = env.reset(options={"state": [-0.95, math.pi, 0.0, 0.0]})
    assert info["in_target"] and not info["unsafe"] and info["l"] > 0
    _, info = env.reset(options={"state": [0.0, 0.5, 0.0, 0.0]})  # inside pi/8 < th < pi/4
    assert info["unsafe"] and info["g"] < 0 and not info["in_target"]
    _, info = env.reset(options={"state": [1.6, 0.0, 0.0, 0.0]})  # |x| > 1.5
    assert info["unsafe"]


def test_default_start_is_uniform_in_the_target(env: CartpoleSwingupEnv) -> None:
    zs = []
    for seed in range(200):
        _, info = env.reset(seed=seed)
        assert info["in_target"] and not info["unsafe"]
        zs.append(info["z"])
    zs = np.array(zs)
    assert zs[:, 0].min() < -1.05 and zs[:, 0].max() > -0.85  # spread over x in [-1.1, -0.8]
    assert (zs[:, 1] > 0).any() and (zs[:, 1] < 0).any()  # both sides of the +-pi cut


def test_hanging_start_is_dm_controls() -> None:
    e = CartpoleSwingupEnv(start="hanging")
    _, info = e.reset(seed=0)
    x, th, xd, thd = info["z"]
    assert abs(x) < 0.05 and abs(abs(th) - math.pi) < 0.05 and abs(xd) < 0.05


# --- resets ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("state", "match"),
    [
        ([0.0, 0.0, 0.0], "shape"),
        ([[0.0, 0.0, 0.0, 0.0]], "shape"),
        ([0.0, float("nan"), 0.0, 0.0], "finite"),
        ([0.0, 0.0, float("inf"), 0.0], "finite"),
        ([1.81, 0.0, 0.0, 0.0], "rail"),
        ([-2.5, 0.0, 0.0, 0.0], "rail"),
        ([0.0, 0.0, 1e6, 0.0], r"xdot = 1000000.0 is beyond the start-speed bound \+-20"),
        ([0.0, 0.0, 0.0, -20.5], "thetadot = -20.5 is beyond the start-speed bound"),
    ],
)
def test_reset_rejects_bad_states(env: CartpoleSwingupEnv, state: list, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        env.reset(options={"state": state})


def test_reset_rejects_unknown_options(env: CartpoleSwingupEnv) -> None:
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"z": [0, 0, 0, 0]})


def test_step_before_reset_raises(env: CartpoleSwingupEnv) -> None:
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(1))


def test_step_after_truncation_raises_until_reset() -> None:
    e = CartpoleSwingupEnv(episode_steps=5)
    e.reset(seed=0, options={"state": [0.0, 0.0, 20.0, -20.0]})  # the bound itself is allowed
    for _ in range(5):
        *_, trunc, _ = e.step(np.zeros(1))
    assert trunc and e.time_to_go == 0.0
    with pytest.raises(RuntimeError, match="truncated at its deadline.*call reset"):
        e.step(np.zeros(1))
    e.reset()
    e.step(np.zeros(1))  # a new episode steps again


def test_no_reset_continues_from_the_final_state() -> None:
    e = CartpoleSwingupEnv(no_reset=True, episode_steps=50)
    _, info = e.reset(seed=0)
    assert info["reset_kind"] == "fresh"
    for _ in range(50):
        _, _, _, trunc, last = e.step(np.array([0.3]))
    assert trunc
    obs, info = e.reset()
    assert info["reset_kind"] == "continued" and info["forced_resets"] == 0
    np.testing.assert_array_equal(info["z"], last["z"])
    assert info["time_to_go"] == pytest.approx(0.5) and info["reward_first_10s"] == 0.0
    _, info = e.reset(seed=5)  # a seed always starts a fresh, reproducible run
    assert info["reset_kind"] == "fresh"


def test_no_reset_forces_a_real_reset_off_the_rail() -> None:
    e = CartpoleSwingupEnv(no_reset=True, episode_steps=30)
    e.reset(seed=0, options={"state": [1.75, 0.0, 8.0, 0.0]})
    for _ in range(30):  # slam into the soft slider limit and keep pushing past it
        _, _, _, _, info = e.step(np.array([1.0]))
    assert info["z"][0] > e.params.slider_range
    _, info = e.reset()
    assert info["reset_kind"] == "forced" and info["forced_resets"] == 1
    assert info["in_target"]


# --- actions ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("action", "match"),
    [
        (np.array([np.nan]), "finite"),
        (np.array([np.inf]), "finite"),
        (np.zeros(2), "shape"),
        (np.zeros((1, 1)), "shape"),
        (0.5, "shape"),
    ],
)
def test_bad_actions_raise(env: CartpoleSwingupEnv, action, match: str) -> None:
    env.reset(seed=0)
    z0 = env.data.qpos.copy()
    with pytest.raises(ValueError, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.data.qpos, z0)  # the simulation was not touched


def test_out_of_box_actions_are_clipped() -> None:
    a, b = CartpoleSwingupEnv(), CartpoleSwingupEnv()
    a.reset(seed=4)
    b.reset(seed=4)
    oa, ra, *_, ia = a.step(np.array([7.5]))
    ob, rb, *_, ib = b.step(np.array([1.0]))
    np.testing.assert_array_equal(oa, ob)
    assert ra == rb and ia["action_clipped"] and not ib["action_clipped"]


# --- seeding ---------------------------------------------------------------------------
def rollout(seed: int, n: int = 300) -> np.ndarray:
    e = gym.make(ENV_ID)
    e.action_space.seed(seed)
    obs = [e.reset(seed=seed)[0]]
    for _ in range(n):
        obs.append(e.step(e.action_space.sample())[0])
    return np.array(obs)


def test_seeding_is_reproducible() -> None:
    np.testing.assert_array_equal(rollout(13), rollout(13))
    assert not np.array_equal(rollout(13), rollout(23))


def test_wrap_angle() -> None:
    assert wrap_angle(math.pi) == -math.pi
    assert wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


# --- rendering -------------------------------------------------------------------------
def test_render_rgb_array() -> None:
    if not gl_available():
        pytest.skip("no OpenGL backend for MuJoCo (set MUJOCO_GL=egl or osmesa and install it)")
    e = CartpoleSwingupEnv(render_mode="rgb_array", width=64, height=48)
    e.reset(seed=0)
    frame = e.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    e.close()


def test_avoid_only_problem_needs_the_hanging_start() -> None:
    from deepra.config import problem_config

    cfg = problem_config("cartpole")
    cfg.pop("target")
    cfg["mode"] = "avoid"
    with pytest.raises(ValueError, match="target"):
        CartpoleSwingupEnv(problem=cfg)
    e = CartpoleSwingupEnv(problem=cfg, start="hanging")
    _, info = e.reset(seed=0)
    assert not info["in_target"] and info["l"] == -math.inf and not info["unsafe"]


def test_snapshot_continues_the_episode_exactly(env: CartpoleSwingupEnv) -> None:
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(60, 1)).astype(np.float32)
    for a in actions[:25]:
        env.step(a)
    snap = env.get_state()
    ahead = [env.step(a) for a in actions[25:]]
    other = CartpoleSwingupEnv()
    other.set_state(snap)  # a fresh env, never reset
    assert other.time_to_go == pytest.approx(env.episode_steps * env.dt - 25 * env.dt)
    again = [other.step(a) for a in actions[25:]]
    for (o1, r1, *_, i1), (o2, r2, *_, i2) in zip(ahead, again, strict=True):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2 and i1["reward_first_10s"] == i2["reward_first_10s"]
    # the env's own random stream continues too: the next fresh start is the same
    assert np.array_equal(env.reset()[0], other.reset()[0])
    with pytest.raises(ValueError, match="snapshot"):
        other.set_state({"steps": 1})
    with pytest.raises(ValueError, match="MuJoCo state of shape"):
        other.set_state(dict(snap, mujoco=np.zeros(3)))
    with pytest.raises(RuntimeError, match="reset"):
        CartpoleSwingupEnv().get_state()


# --- the time in the observation ---------------------------------------------------------
def test_observe_time_appends_a_periodic_phase() -> None:
    k_total = 40
    plain = CartpoleSwingupEnv(episode_steps=k_total)
    timed = CartpoleSwingupEnv(episode_steps=k_total, observe_time=True)
    assert plain.observation_space.shape == (5,) and timed.observation_space.shape == (7,)
    o_plain, _ = plain.reset(seed=3)
    o_timed, _ = timed.reset(seed=3)
    np.testing.assert_array_equal(o_timed[:5], o_plain)  # the same physics, one more feature
    np.testing.assert_allclose(o_timed[5:], [1.0, 0.0])
    first = o_timed
    rng = np.random.default_rng(0)
    for k in range(1, k_total + 1):
        u = rng.uniform(-1, 1, size=1)
        o_plain, *_ = plain.step(u)
        o_timed, _, _, trunc, info = timed.step(u)
        np.testing.assert_array_equal(o_timed[:5], o_plain)
        phase = 2 * math.pi * k / k_total
        np.testing.assert_allclose(o_timed[5:], [math.cos(phase), math.sin(phase)], atol=1e-6)
        assert timed.observation_space.contains(o_timed)
    # At truncation the phase has come round to a fresh episode's: what the bootstrapped
    # value of the last transition is read at, and in no-reset mode what follows.
    assert trunc and info["time_to_go"] == 0.0
    np.testing.assert_allclose(o_timed[5:], first[5:], atol=1e-6)


def test_run_configs_from_before_observe_time_still_load() -> None:
    cfg = env_config()
    del cfg["observe_time"]
    e = CartpoleSwingupEnv(cfg)
    assert not e.observe_time and e.reset(seed=0)[0].shape == (5,)
