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

    Time conventions (docs/reference.md): ``t = 0`` is the deadline, time-to-go ``tau = -t``.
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
    """

    def __init__(self, base: ValueFunction, delta: float) -> None:
        if not np.isfinite(delta):
            raise ValueError(f"value shift delta must be finite, got {delta}")
        self.base, self.delta = base, float(delta)
        self.state_dim, self.horizon = base.state_dim, base.horizon

    def evaluate(self, x: Tensor, t: Tensor | float) -> ValueEvaluation:
        ev = self.base.evaluate(x, t)
        return ValueEvaluation(ev.value - self.delta, ev.dvdt, ev.grad)

    def evaluate_one(self, x: np.ndarray, t: float) -> tuple[float, float, np.ndarray]:
        v, vt, g = self.base.evaluate_one(x, t)
        return v - self.delta, vt, g

    def values_at(self, x: np.ndarray, t: float) -> np.ndarray:
        return self.base.values_at(x, t) - self.delta

    def __repr__(self) -> str:
        return f"ShiftedValue({self.base!r}, delta={self.delta:g})"
