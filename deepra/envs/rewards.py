"""dm_control's ``tolerance`` reward shaping and the cartpole swing-up reward, in plain floats.

Our own implementation of the semantics documented in ``dm_control.utils.rewards``
(checked against it in the tests). Scalars and ``math`` for the env, which calls it every
step (NumPy's per-call overhead would dominate a cartpole step), and
:func:`swingup_reward_batch` on arrays for :class:`~deepra.envs.batch.EnvBatch`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

SIGMOIDS = ("gaussian", "linear", "quadratic")


def make_tolerance(
    bounds: tuple[float, float] = (0.0, 0.0),
    margin: float = 0.0,
    sigmoid: str = "gaussian",
    value_at_margin: float = 0.1,
) -> Callable[[float], float]:
    """``x -> 1`` inside ``bounds``, falling off with ``sigmoid`` to ``value_at_margin`` at
    distance ``margin`` outside (0 outside when ``margin == 0``)."""
    lo, hi = float(bounds[0]), float(bounds[1])
    if lo > hi:
        raise ValueError(f"tolerance: lower bound {lo} > upper bound {hi}")
    if margin < 0:
        raise ValueError(f"tolerance: margin must be >= 0, got {margin}")
    if sigmoid not in SIGMOIDS:
        raise ValueError(f"tolerance: unknown sigmoid {sigmoid!r}; supported: {SIGMOIDS}")
    v = float(value_at_margin)
    if sigmoid == "gaussian" and not 0 < v < 1:
        raise ValueError(f"tolerance: gaussian needs 0 < value_at_margin < 1, got {v}")
    if not 0 <= v < 1:
        raise ValueError(f"tolerance: {sigmoid} needs 0 <= value_at_margin < 1, got {v}")

    if margin == 0:
        return lambda x: 1.0 if lo <= x <= hi else 0.0

    if sigmoid == "gaussian":
        # exp(-0.5 (d s)^2) = v at d = 1.
        k = math.log(v) / (margin * margin)

        def shape(dist: float) -> float:
            return math.exp(k * dist * dist)
    else:
        s = (math.sqrt(1.0 - v) if sigmoid == "quadratic" else 1.0 - v) / margin
        sq = sigmoid == "quadratic"

        def shape(dist: float) -> float:
            a = dist * s
            if a >= 1.0:
                return 0.0
            return 1.0 - a * a if sq else 1.0 - a

    def tol(x: float) -> float:
        if x < lo:
            return shape(lo - x)
        if x > hi:
            return shape(x - hi)
        return 1.0

    return tol


def tolerance(x: float, **kwargs) -> float:
    """One-off :func:`make_tolerance` (build the closure once where speed matters)."""
    return make_tolerance(**kwargs)(x)


_centered = make_tolerance(margin=2.0)
_small_control = make_tolerance(margin=1.0, value_at_margin=0.0, sigmoid="quadratic")
_small_velocity = make_tolerance(margin=5.0)


def swingup_reward(x: float, cos_theta: float, thetadot: float, u: float) -> float:
    """dm_control's smooth swing-up reward, in [0, 1]:
    ``upright * centered * small_control * small_velocity`` (docs/reference.md)."""
    upright = (cos_theta + 1.0) / 2.0
    centered = (1.0 + _centered(x)) / 2.0
    small_control = (4.0 + _small_control(u)) / 5.0
    small_velocity = (1.0 + _small_velocity(thetadot)) / 2.0
    return upright * centered * small_control * small_velocity


# The three shapes of the swing-up reward in closed form, for arrays (EnvBatch): bounds
# (0, 0), so the distance outside is |x|; gaussian exp(ln(v) (d / margin)^2) with v = 0.1,
# quadratic 1 - (d / margin)^2 clipped at 0.
_LN_TENTH = math.log(0.1)


def swingup_reward_batch(
    x: np.ndarray, cos_theta: np.ndarray, thetadot: np.ndarray, u: np.ndarray
) -> np.ndarray:
    """:func:`swingup_reward` elementwise over arrays (float64)."""
    upright = (cos_theta + 1.0) / 2.0
    centered = (1.0 + np.exp(_LN_TENTH / 4.0 * x * x)) / 2.0
    small_control = (4.0 + np.maximum(1.0 - u * u, 0.0)) / 5.0
    small_velocity = (1.0 + np.exp(_LN_TENTH / 25.0 * thetadot * thetadot)) / 2.0
    return upright * centered * small_control * small_velocity
