"""Fresh training states and times for each iteration (:class:`Sampler`)."""

from __future__ import annotations

import math

import torch
from torch import Tensor

from deepra.neural.model import ValueNetwork
from deepra.neural.settings import SamplingConfig
from deepra.sets import Box


class Sampler:
    """Fresh training states and times from one generator on the training device.

    A batch is: uniform states in the grid bounds; ``near_target_share`` of it uniform in the
    target box grown by ``near_target_margin`` times its width on each constrained side (a
    small target, like the cartpole's 3e-6 of the state box, is otherwise never sampled, and
    a free network then never sees ``V >= 0``); ``near_failure_share`` from a uniform pool,
    those with ``|g| < near_failure_band`` first; ``near_level_share`` from a uniform pool of
    ``(x, tau)``, those where the current network's ``|V|`` is smallest (its zero level set
    moves as it learns, so the pool is scored afresh each iteration, without gradients);
    ``error_share`` from the trainer's error pool (:meth:`set_error_pool`, RAR-D), with
    probability proportional to a power of the loss's error there.
    """

    def __init__(
        self,
        model: ValueNetwork,
        lo: list[float],
        hi: list[float],
        cfg: SamplingConfig,
        generator: torch.Generator,
    ) -> None:
        self.model, self.cfg, self.gen = model, cfg, generator
        dev, dt = model.device, model.dtype
        self.lo = torch.as_tensor(lo, dtype=dt, device=dev)
        self.span = torch.as_tensor(hi, dtype=dt, device=dev) - self.lo
        self.problem = model.problem
        if cfg.near_target_share > 0:
            self.target_lo, self.target_span = self._target_box(lo, hi)
        self.error_pool: tuple[Tensor, Tensor, Tensor] | None = None  # x, tau, probabilities

    def _target_box(self, lo: list[float], hi: list[float]) -> tuple[Tensor, Tensor]:
        target = self.problem.target
        if target is None:
            raise ValueError("sampling near_target_share > 0 needs a target (avoid has none)")
        if not isinstance(target, Box):
            raise ValueError(
                f"sampling near_target_share > 0 needs a box target, got {type(target).__name__}"
            )
        periodic = set(self.problem.dynamics.periodic_dims)
        m = self.cfg.near_target_margin
        box_lo, box_hi = list(lo), list(hi)
        for i, (a, b) in enumerate(zip(target.lo, target.hi, strict=True)):
            if a is None:
                continue
            a, b = a - m * (b - a), b + m * (b - a)
            if i in periodic:  # an arc: sampled as is, wrapped after
                box_lo[i], box_hi[i] = a, min(b, a + 2 * math.pi)
            else:
                box_lo[i], box_hi[i] = max(a, lo[i]), min(b, hi[i])
        t_lo = torch.as_tensor(box_lo, dtype=self.lo.dtype, device=self.lo.device)
        return t_lo, torch.as_tensor(box_hi, dtype=self.lo.dtype, device=self.lo.device) - t_lo

    def _rand(self, *shape: int) -> Tensor:
        return torch.rand(*shape, generator=self.gen, device=self.lo.device, dtype=self.lo.dtype)

    def uniform(self, n: int) -> Tensor:
        return self.lo + self.span * self._rand(n, self.lo.numel())

    def near_target(self, n: int) -> Tensor:
        x = self.target_lo + self.target_span * self._rand(n, self.lo.numel())
        return self.problem.dynamics.wrap(x)

    def near_failure(self, n: int) -> Tensor:
        """``n`` states from a uniform pool, those within the band first (random order)."""
        pool = self.uniform(n * self.cfg.near_failure_pool)
        near = self.problem.safety_function(pool).abs() < self.cfg.near_failure_band
        keys = self._rand(pool.shape[0]) + (~near).to(pool.dtype)
        return pool[torch.argsort(keys)[:n]]

    def times(self, n: int, tau_max: float) -> Tensor:
        return tau_max * self._rand(n).pow(self.cfg.time_power)

    def near_level(self, n: int, tau_max: float) -> tuple[Tensor, Tensor]:
        """``n`` of a uniform pool of ``(x, tau)``: those of smallest ``|V|``."""
        pool_x = self.uniform(n * self.cfg.near_level_pool)
        pool_tau = self.times(pool_x.shape[0], tau_max)
        with torch.no_grad():
            score = self.model(pool_x, pool_tau).abs()
        keep = torch.topk(score, n, largest=False).indices
        return pool_x[keep], pool_tau[keep]

    @property
    def n_error(self) -> int:
        """Samples per batch from the error pool."""
        return int(round(self.cfg.error_share * self.cfg.batch_size))

    def error_candidates(self, tau_max: float) -> tuple[Tensor, Tensor]:
        """The uniform ``(x, tau)`` the trainer scores for the next error pool."""
        x = self.uniform(self.n_error * self.cfg.error_pool)
        return x, self.times(x.shape[0], tau_max)

    def set_error_pool(self, x: Tensor, tau: Tensor, error: Tensor) -> None:
        """The candidates and their loss errors: later batches draw from them with
        probability ``error^error_power`` (uniformly where every error is 0)."""
        if not (x.shape[0] == tau.shape[0] == error.shape[0] > 0):
            raise ValueError(
                f"an error pool needs as many states, times and errors (> 0), got "
                f"{x.shape[0]}, {tau.shape[0]}, {error.shape[0]}"
            )
        w = error.detach().abs().to(self.lo.dtype).pow(self.cfg.error_power)
        w = torch.nan_to_num(w, nan=0.0, posinf=0.0)
        if not bool(w.sum() > 0):
            w = torch.ones_like(w)
        self.error_pool = (x.detach(), tau.detach(), w / w.sum())

    def from_error_pool(self, n: int) -> tuple[Tensor, Tensor]:
        if self.error_pool is None:
            raise RuntimeError("sampling error_share > 0: set_error_pool first (the trainer does)")
        x, tau, p = self.error_pool
        pick = torch.multinomial(p, n, replacement=True, generator=self.gen)
        return x[pick], tau[pick]

    def sample(self, tau_max: float) -> tuple[Tensor, Tensor]:
        """States ``(N, n)`` and time-to-go ``(N,)``."""
        c = self.cfg
        n_target = int(round(c.near_target_share * c.batch_size))
        n_fail = int(round(c.near_failure_share * c.batch_size))
        n_level = int(round(c.near_level_share * c.batch_size))
        n_error = self.n_error
        n_rest = c.batch_size - n_target - n_fail - n_level - n_error
        parts = [self.uniform(n_rest)]
        if n_target:
            parts.append(self.near_target(n_target))
        if n_fail:
            parts.append(self.near_failure(n_fail))
        tau = self.times(c.batch_size - n_level - n_error, tau_max)
        if n_level:
            x_level, tau_level = self.near_level(n_level, tau_max)
            parts.append(x_level)
            tau = torch.cat([tau, tau_level])
        if n_error:
            x_error, tau_error = self.from_error_pool(n_error)
            parts.append(x_error)
            tau = torch.cat([tau, tau_error])
        x = torch.cat(parts)
        # the terminal share is spread over all parts: every k-th sample sits at tau = 0
        n_term = int(round(c.terminal_share * c.batch_size))
        if n_term:
            idx = torch.linspace(0, c.batch_size - 1, n_term, device=x.device).round().long()
            tau[idx] = 0.0
        return x, tau
