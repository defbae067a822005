"""The one interface every value function implements (grid and neural alike).

The filter, the plots and the metrics only ever call these methods, so they never care
whether ``V`` came from a grid or a network.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor


@dataclass(frozen=True)
class ValueEvaluation:
    """``V``, ``dV/dt`` and ``grad_x V`` at a batch of states, shapes ``(...)``, ``(...)``, ``(..., n)``."""

    value: Tensor
    dvdt: Tensor
    grad: Tensor


class ValueFunction(abc.ABC):
    """``V(x, t)`` on ``t in [-horizon, 0]``, batched over leading dimensions of ``x``.

    Time conventions (REFERENCE.md): ``t = 0`` is the deadline, time-to-go ``tau = -t``.
    For ``t < -horizon`` implementations return the frozen ``V(x, -horizon)`` with
    ``dV/dt = 0``.
    """

    state_dim: int
    horizon: float

    @abc.abstractmethod
    def evaluate(self, x: Tensor, t: Tensor | float) -> ValueEvaluation:
        """Value and both derivatives in one pass."""

    def evaluate_one(self, x: np.ndarray, t: float) -> tuple[float, float, np.ndarray]:
        """``(V, dV/dt, grad V)`` at one state ``x`` (float64, shape ``(n,)``), for per-step use.

        The default goes through :meth:`evaluate`; implementations override it with a path
        free of per-call torch overhead (the filter calls it every control step).
        """
        ev = self.evaluate(torch.as_tensor(x, dtype=torch.float64), float(t))
        return float(ev.value), float(ev.dvdt), ev.grad.detach().cpu().numpy().astype(np.float64)

    def values_at(self, x: np.ndarray, t: float) -> np.ndarray:
        """``V`` at ``K`` states ``x`` (float64, shape ``(K, n)``) at one time, as numpy: the
        filter's discrete-time fallback scores its candidate next states with it. The default
        calls :meth:`evaluate_one` per state; :class:`GridValue` vectorises it."""
        return np.array([self.evaluate_one(xi, t)[0] for xi in x], dtype=np.float64)

    def value(self, x: Tensor, t: Tensor | float) -> Tensor:
        return self.evaluate(x, t).value

    def time_derivative(self, x: Tensor, t: Tensor | float) -> Tensor:
        return self.evaluate(x, t).dvdt

    def gradient(self, x: Tensor, t: Tensor | float) -> Tensor:
        return self.evaluate(x, t).grad

    def __call__(self, x: Tensor, t: Tensor | float) -> Tensor:
        return self.value(x, t)

    def _check_inputs(self, x: Tensor, t: Tensor | float) -> tuple[Tensor, Tensor]:
        x = torch.as_tensor(x)
        if not torch.is_floating_point(x):
            x = x.to(torch.get_default_dtype())
        if x.ndim == 0 or x.shape[-1] != self.state_dim:
            raise ValueError(
                f"{type(self).__name__} expects states of shape (..., {self.state_dim}), got {tuple(x.shape)}"
            )
        t = torch.as_tensor(t, dtype=x.dtype, device=x.device)
        try:
            t = torch.broadcast_to(t, x.shape[:-1])
        except RuntimeError:
            raise ValueError(
                f"times of shape {tuple(t.shape)} do not broadcast to the batch {tuple(x.shape[:-1])}"
            ) from None
        if not torch.isfinite(x).all() or not torch.isfinite(t).all():
            raise ValueError(f"{type(self).__name__} got non-finite states or times")
        return x, t


class ShiftedValue(ValueFunction):
    """``V(x, t) - delta``: a value function whose zero level is ``base``'s ``delta`` level.

    Filtering on ``V - delta`` keeps the state in ``{V >= delta}``, a buffer of ``delta``
    against the value function's own error (grid discretisation, a network's residual).

    ``within = T`` applies the shift only near the deadline: in full while the time-to-go is
    at most ``T``, ramping in linearly over the ``ramp`` seconds before, none earlier. The
    ramp's rate enters ``dV/dt``, so a filter on it sees the level rise. A buffer at the
    deadline is what brings a reach-avoid state into the target's interior; before the
    return to base it only narrows what the agent may do. The ramp must end within the
    base's horizon, where the filter reads ``dV/dt`` (beyond it the filter sets it to 0).
    """

    def __init__(
        self, base: ValueFunction, delta: float, within: float | None = None, ramp: float = 1.0
    ) -> None:
        if not np.isfinite(delta):
            raise ValueError(f"value shift delta must be finite, got {delta}")
        if within is not None:
            if not (np.isfinite(within) and within >= 0):
                raise ValueError(f"value shift 'within' must be finite and >= 0, got {within}")
            if not (np.isfinite(ramp) and ramp > 0):
                raise ValueError(f"value shift ramp must be finite and > 0, got {ramp}")
            if within + ramp > base.horizon:
                raise ValueError(
                    f"value shift within + ramp = {within + ramp:g} s exceeds the value's "
                    f"horizon {base.horizon:g} s (the filter freezes V beyond it)"
                )
        self.base, self.delta = base, float(delta)
        self.within = None if within is None else float(within)
        self.ramp = float(ramp)
        self.state_dim, self.horizon = base.state_dim, base.horizon

    def _weight(self, t: Tensor | float) -> tuple[Tensor | float, Tensor | float]:
        """The share of ``delta`` applied at time ``t`` and its time derivative."""
        if self.within is None:
            return 1.0, 0.0
        if torch.is_tensor(t):
            u = (t + self.within + self.ramp) / self.ramp  # 0 at tau = within + ramp, 1 at within
            inside = (u > 0) & (u < 1)
            return u.clamp(0, 1), inside.to(t.dtype) / self.ramp
        u = (float(t) + self.within + self.ramp) / self.ramp
        return min(max(u, 0.0), 1.0), (1.0 / self.ramp if 0 < u < 1 else 0.0)

    def evaluate(self, x: Tensor, t: Tensor | float) -> ValueEvaluation:
        ev = self.base.evaluate(x, t)
        if self.within is None:
            return ValueEvaluation(ev.value - self.delta, ev.dvdt, ev.grad)
        w, dw = self._weight(torch.as_tensor(t, dtype=ev.value.dtype, device=ev.value.device))
        return ValueEvaluation(ev.value - self.delta * w, ev.dvdt - self.delta * dw, ev.grad)

    def evaluate_one(self, x: np.ndarray, t: float) -> tuple[float, float, np.ndarray]:
        v, vt, g = self.base.evaluate_one(x, t)
        w, dw = self._weight(float(t))
        return v - self.delta * w, vt - self.delta * dw, g

    def values_at(self, x: np.ndarray, t: float) -> np.ndarray:
        return self.base.values_at(x, t) - self.delta * self._weight(float(t))[0]

    def __repr__(self) -> str:
        if self.within is not None:
            return (
                f"ShiftedValue({self.base!r}, delta={self.delta:g}, within={self.within:g}, "
                f"ramp={self.ramp:g})"
            )
        return f"ShiftedValue({self.base!r}, delta={self.delta:g})"
