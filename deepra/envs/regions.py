"""The target and failure regions drawn into the cartpole's frames (Fig. 1).

The regions are drawn from the problem's own sets, as zero-velocity slices: along the rail,
red where every pole angle is unsafe and green where some angle is in the target; around
the hinge (moving with the cart), red where the pole angle is unsafe at a safe rail
position and green where it is in the target at the target's rail position.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from deepra.envs.model import CART_HEIGHT

RED = np.array([0.9, 0.1, 0.1, 0.35], dtype=np.float32)
GREEN = np.array([0.1, 0.9, 0.2, 0.35], dtype=np.float32)


def intervals(mask: np.ndarray, xs: np.ndarray) -> list[tuple[float, float]]:
    """The ``[lo, hi]`` runs of ``xs`` where ``mask`` holds."""
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if start is not None and (not m or i == len(mask) - 1):
            stop = i if m else i - 1
            out.append((float(xs[start]), float(xs[stop])))
            start = None
    return out


@dataclass(frozen=True)
class Regions:
    """What to draw: rail intervals and pole-angle spokes, unsafe and target."""

    rail_unsafe: list[tuple[float, float]]
    rail_target: list[tuple[float, float]]
    angles_unsafe: np.ndarray
    angles_target: np.ndarray

    @classmethod
    def from_env(cls, env, n: int = 360) -> Regions:
        prob, r = env.problem, env.params.slider_range
        xs = np.linspace(-r, r, 2 * n + 1)
        ths = np.linspace(-math.pi, math.pi, n, endpoint=False)
        X, TH = np.meshgrid(xs, ths, indexing="ij")
        z = torch.zeros(*X.shape, 4, dtype=torch.float64)
        z[..., 0], z[..., 1] = torch.as_tensor(X), torch.as_tensor(TH)
        unsafe = (prob.safety_function(z) < 0).numpy()
        target = prob.in_target(z).numpy()
        rail_unsafe, rail_target = unsafe.all(1), target.any(1)
        safe_x = np.flatnonzero(~rail_unsafe)
        # Angle slices: at the safe rail position nearest the centre, and at the target's.
        i_safe = safe_x[np.argmin(np.abs(xs[safe_x]))] if len(safe_x) else len(xs) // 2
        hit = np.flatnonzero(rail_target)
        i_tgt = hit[len(hit) // 2] if len(hit) else None
        return cls(
            rail_unsafe=intervals(rail_unsafe, xs),
            rail_target=intervals(rail_target, xs),
            angles_unsafe=ths[unsafe[i_safe]],
            angles_target=ths[target[i_tgt]] if i_tgt is not None else ths[:0],
        )

    def draw(self, scene: mujoco.MjvScene, cart_x: float, length: float) -> None:
        """Append translucent geoms to a scene after ``update_scene``."""
        z = CART_HEIGHT
        for lo, hi in self.rail_unsafe:
            _box(scene, (lo + hi) / 2, z - 0.13, (hi - lo) / 2, RED)
        for lo, hi in self.rail_target:
            _box(scene, (lo + hi) / 2, z - 0.13, (hi - lo) / 2, GREEN)
        for ths, rgba in ((self.angles_unsafe, RED), (self.angles_target, GREEN)):
            for th in ths:
                tip = (cart_x + length * math.sin(th), -0.05, z + length * math.cos(th))
                _line(scene, (cart_x, -0.05, z), tip, rgba)


def _add(scene: mujoco.MjvScene) -> mujoco.MjvGeom | None:
    if scene.ngeom >= scene.maxgeom:
        return None
    scene.ngeom += 1
    return scene.geoms[scene.ngeom - 1]


def _box(scene: mujoco.MjvScene, cx: float, cz: float, half: float, rgba: np.ndarray) -> None:
    g = _add(scene)
    if g is not None:
        size = np.array([max(half, 0.005), 0.03, 0.02])
        pos = np.array([cx, 0.0, cz])
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_BOX, size, pos, np.eye(3).ravel(), rgba)


def _line(scene: mujoco.MjvScene, a: Sequence[float], b: Sequence[float], rgba) -> None:
    g = _add(scene)
    if g is not None:
        mujoco.mjv_initGeom(
            g, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).ravel(), rgba
        )
        mujoco.mjv_connector(
            g, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.006, np.asarray(a, float), np.asarray(b, float)
        )
