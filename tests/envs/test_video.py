"""Region overlay and episode videos (rendering tests skip without a GL backend)."""

import math

import numpy as np
import pytest

from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.envs.video import Regions, intervals, record_episode, write_video


def test_intervals() -> None:
    xs = np.arange(8.0)
    mask = np.array([1, 1, 0, 0, 1, 0, 1, 1], dtype=bool)
    assert intervals(mask, xs) == [(0.0, 1.0), (4.0, 4.0), (6.0, 7.0)]
    assert intervals(np.zeros(3, dtype=bool), xs[:3]) == []


def test_regions_follow_the_config_sets() -> None:
    reg = Regions.from_env(CartpoleSwingupEnv())
    # |x| > 1.5 unsafe at every angle; target x in [-1.1, -0.8] (cartpole.yaml).
    assert [round(abs(a), 2) for a, _ in reg.rail_unsafe] == [1.8, 1.5]
    assert reg.rail_target == [pytest.approx((-1.1, -0.8), abs=0.006)]
    assert reg.angles_unsafe.min() > math.pi / 8 and reg.angles_unsafe.max() < math.pi / 4
    assert np.all(np.abs(reg.angles_target) >= math.pi - 0.25)


def frames(n: int = 5) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (24, 32, 3), dtype=np.uint8) for _ in range(n)]


def test_write_gif(tmp_path) -> None:
    from PIL import Image

    p = write_video(frames(), tmp_path / "a.gif", fps=50)
    with Image.open(p) as im:
        assert im.n_frames == 5 and im.size == (32, 24)


def test_write_mp4(tmp_path) -> None:
    pytest.importorskip("imageio_ffmpeg", reason="MP4 needs imageio-ffmpeg")
    p = write_video(frames(), tmp_path / "a.mp4", fps=50)
    assert p.stat().st_size > 0


def test_write_video_rejects_bad_input(tmp_path) -> None:
    with pytest.raises(ValueError, match="format"):
        write_video(frames(), tmp_path / "a.avi", fps=50)
    with pytest.raises(ValueError, match="no frames"):
        write_video([], tmp_path / "a.gif", fps=50)


def test_record_episode(tmp_path) -> None:
    env = CartpoleSwingupEnv(render_mode="rgb_array", width=64, height=48)
    try:
        env.reset(seed=0)
        env.render()
    except Exception as e:  # MuJoCo cannot create a GL context here
        pytest.skip(f"no OpenGL backend for MuJoCo (MUJOCO_GL=egl or osmesa): {e}")
    p = record_episode(env, lambda obs: np.ones(1), tmp_path / "ep.gif", steps=10, seed=0)
    assert p.exists()
    with pytest.raises(ValueError, match="rgb_array"):
        record_episode(CartpoleSwingupEnv(), lambda obs: np.ones(1), tmp_path / "x.gif")
    env.close()


def test_cart_is_tinted_by_the_sets() -> None:
    env = CartpoleSwingupEnv(render_mode="rgb_array", width=160, height=120)
    try:
        env.reset(seed=0)
        env.render()
    except Exception as e:
        pytest.skip(f"no OpenGL backend for MuJoCo (MUJOCO_GL=egl or osmesa): {e}")

    def count(z, channel: int) -> int:
        env.reset(options={"state": z})
        f = env.render().astype(int)
        others = [c for c in range(3) if c != channel]
        return int(((f[..., channel] > 150) & (f[..., others].max(-1) < 120)).sum())

    neutral = [-0.5, 2.0, 0.0, 0.0]
    assert count([1.6, 2.0, 0.0, 0.0], 0) > count(neutral, 0) + 20  # unsafe: red cart
    assert count([-0.95, math.pi, 0.0, 0.0], 1) > count(neutral, 1) + 20  # target: green cart
    env.close()
