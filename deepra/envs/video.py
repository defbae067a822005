"""Episode videos of the cartpole env with the target and failure regions drawn in (Fig. 1):
:func:`write_video`, :func:`record_episode` and ``python -m deepra.envs.video OUT.gif``.
The regions themselves are :mod:`deepra.envs.regions`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from deepra.envs.regions import Regions, intervals

__all__ = ["Regions", "intervals", "record_episode", "write_video"]


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: float) -> Path:
    """Write RGB frames to ``.gif`` (Pillow) or ``.mp4`` (imageio-ffmpeg's bundled ffmpeg)."""
    path = Path(path)
    frames = list(frames)
    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".gif":
        from PIL import Image

        imgs = [Image.fromarray(f) for f in frames]
        # GIF delays are whole centiseconds; round to the nearest.
        ms = max(10, int(round(100 / fps)) * 10)
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=ms, loop=0)
    elif path.suffix == ".mp4":
        import imageio_ffmpeg

        h, w = frames[0].shape[:2]
        writer = imageio_ffmpeg.write_frames(
            str(path), (w, h), fps=fps, macro_block_size=1, quality=7
        )
        writer.send(None)
        for f in frames:
            writer.send(np.ascontiguousarray(f))
        writer.close()
    else:
        raise ValueError(f"unknown video format {path.suffix!r}; use .gif or .mp4")
    return path


def record_episode(
    env,
    policy: Callable[[np.ndarray], np.ndarray],
    path: str | Path,
    steps: int | None = None,
    every: int = 2,
    seed: int | None = None,
    options: dict | None = None,
) -> Path:
    """Run ``policy`` for one episode (or ``steps``) and write every ``every``-th frame."""
    if getattr(env, "render_mode", None) != "rgb_array":
        raise ValueError("record_episode needs an env made with render_mode='rgb_array'")
    obs, _ = env.reset(seed=seed, options=options)
    frames = [env.render()]
    steps = env.unwrapped.episode_steps if steps is None else steps
    for t in range(steps):
        obs, _, term, trunc, _ = env.step(policy(obs))
        if (t + 1) % every == 0:
            frames.append(env.render())
        if term or trunc:
            break
    return write_video(frames, path, fps=1.0 / (env.unwrapped.dt * every))


def main() -> None:
    """``python -m deepra.envs.video OUT.gif|OUT.mp4``: a seeded random-action episode."""
    import argparse

    import deepra.envs  # noqa: F401  (headless GL default, registration)
    from deepra.envs.cartpole_env import CartpoleSwingupEnv

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--start", choices=("target", "hanging"), default="target")
    args = ap.parse_args()
    env = CartpoleSwingupEnv(render_mode="rgb_array", start=args.start)
    rng = np.random.default_rng(args.seed)
    steps = int(round(args.seconds / env.dt))
    path = record_episode(env, lambda _: rng.uniform(-1, 1, 1), args.out, steps, seed=args.seed)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
