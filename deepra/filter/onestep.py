"""The discrete-time check behind the lookahead and the fallback: ``V`` one RK4 step ahead.

For candidate actions at a state, one RK4 step of the model under the disturbance worst for
``grad V`` (zero-order hold, periodic dims wrapped) and the value there at ``t + dt``. The
same :func:`rk4` serves one state in numpy (the per-step path) and a batch in torch.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from deepra.dynamics import ControlAffineDynamics
from deepra.filter.constraint import A, disturbance_switch, namespace, worst_disturbance
from deepra.value import ValueFunction


def affine_field(terms: tuple, u: A, d: A, additive: bool = False) -> A:
    """``f0 + G u + D d`` from ``terms = (f0, G, D)``, broadcasting over leading dims;
    ``additive``: ``D`` is the identity, unused (may be ``None``)."""
    f0, G, D = terms
    if u.ndim == 1 and G.ndim == 2:  # one state, one action: the per-step case, cheapest
        return f0 + G @ u + (d if additive else D @ d)
    return f0 + (G @ u[..., None])[..., 0] + (d if additive else (D @ d[..., None])[..., 0])


def rk4(
    field: Callable[[A], A], x: A, dt: float, periodic_dims: Sequence[int], k1: A | None = None
) -> A:
    """One RK4 step of ``x' = field(x)`` (``k1``: ``field(x)`` if known), wrapped."""
    k1 = field(x) if k1 is None else k1
    k2 = field(x + 0.5 * dt * k1)
    k3 = field(x + 0.5 * dt * k2)
    k4 = field(x + dt * k3)
    x1 = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    one = x1.ndim == 1  # one state: index by element (a 0-d view costs ~3 us a wrap)
    for i in periodic_dims:
        col = i if one else (..., i)
        x1[col] = (x1[col] + math.pi) % (2 * math.pi) - math.pi
    return x1


def weights(n: int, like: A) -> A:
    """``n`` points evenly over ``[0, 1]`` (numpy's, on both paths), in ``like``'s kind."""
    w = _linspace(n)
    return torch.tensor(w, dtype=like.dtype, device=like.device) if torch.is_tensor(like) else w


@functools.lru_cache(maxsize=16)
def _linspace(n: int) -> np.ndarray:
    w = np.linspace(0.0, 1.0, n)
    w.flags.writeable = False  # shared by every call
    return w


def segment(u: A, u_end: A, w: A) -> A:
    """``(..., K, m)`` points ``u + w_k (u_end - u)`` for ``u``, ``u_end`` of shape ``(..., m)``."""
    return u[..., None, :] + w[:, None] * (u_end - u)[..., None, :]


def take_rows(cand: A, pick: A) -> A:
    """``cand[b, pick[b]]`` for each row ``b`` of ``cand (B, K, m)``."""
    return cand[namespace(cand).arange(len(cand)), pick]


def best_value(v1: A) -> A:
    """Per row, the first candidate with the largest ``V(x')`` (NaN counts as ``-inf``)."""
    xp = namespace(v1)
    return xp.where(xp.isnan(v1), -math.inf, v1).argmax(-1)


class OneStepCheck:
    """``V(x', t + dt)`` for candidate actions, and the level ``V + dt (-alpha(V) + extra)``
    it must reach. ``x`` is a batch ``(B, n)``: numpy (each row on the per-step path: numpy
    floats, :meth:`ValueFunction.evaluate_one`) or torch (the whole batch at once)."""

    def __init__(
        self,
        dynamics: ControlAffineDynamics,
        value_fn: ValueFunction,
        dt: float,
        cd: np.ndarray,
        rd: np.ndarray,
        additive_d: bool,
        numpy_batches: bool,
    ) -> None:
        self.dynamics, self.value_fn, self.dt = dynamics, value_fn, dt
        self.horizon = float(value_fn.horizon)
        self.cd, self.rd, self.additive_d = cd, rd, additive_d
        self.numpy_batches = numpy_batches
        self.periodic = tuple(dynamics.periodic_dims)
        # rk4's constants as 0-d arrays for OneState._steps_one_input
        consts = (0.5 * dt, dt, dt / 6, 2.0, math.pi, 2 * math.pi)
        self.rk4_constants = tuple(np.array(v) for v in consts)

    def need(self, v: A, alpha_v: A, extra) -> A:
        return v + self.dt * (-alpha_v + extra)

    def next_values(self, x: A, tau: A, p: A, cand: A, stop_at: np.ndarray | None = None) -> A:
        """``(B, K)`` values one step ahead of each row's state under each of its candidates
        ``cand (B, K, m)``. With ``stop_at (B,)`` a numpy row stops at its first candidate that
        reaches it (the rest NaN): what a first-passing choice needs, at a fraction of the cost."""
        if torch.is_tensor(x):
            return self._batch(x, tau, p, cand)
        rows = [
            self.at(x[i], tau[i], p[i]).values(cand[i], None if stop_at is None else stop_at[i])
            for i in range(len(x))
        ]
        return rows[0][None] if len(rows) == 1 else np.stack(rows)

    def next_time(self, tau):
        """``-(time-to-go after the step)``, within the value's horizon."""
        if torch.is_tensor(tau):
            return -(tau - self.dt).clamp(min=0.0, max=self.horizon)
        return -min(max(tau - self.dt, 0.0), self.horizon)

    def at(self, x: np.ndarray, tau, p: np.ndarray, terms: tuple | None = None) -> OneState:
        """The per-step path's view of one numpy state ``x (n,)`` (``p``: its ``grad V``;
        ``terms``: its ``dynamics.affine_terms`` if already known)."""
        return OneState(self, x, float(tau), p, terms)

    def _batch(self, x: Tensor, tau: Tensor, p: Tensor, cand: Tensor) -> Tensor:
        dyn = self.dynamics
        bsz, k, m = cand.shape
        cd = torch.as_tensor(self.cd, device=x.device)
        rd = torch.as_tensor(self.rd, device=x.device)
        s = disturbance_switch(p, None if self.additive_d else dyn.D(x), self.additive_d)
        d = worst_disturbance(s, cd, rd).repeat_interleave(k, 0)
        u = cand.reshape(bsz * k, m)
        x1 = rk4(
            lambda z: affine_field((dyn.f0(z), dyn.G(z), dyn.D(z)), u, d),
            x.repeat_interleave(k, 0),
            self.dt,
            self.periodic,
        )
        t1 = self.next_time(tau).repeat_interleave(k, 0)
        return self.value_fn.value(x1, t1).to(torch.float64).reshape(bsz, k)


class OneState:
    """One state's terms shared by all its candidate actions (the per-step path, numpy): its
    ``(f0, G, D)``, the disturbance worst for its ``grad V`` and the time after the step."""

    __slots__ = ("check", "x", "at_x", "d", "t1", "floats")

    def __init__(
        self, check: OneStepCheck, x: np.ndarray, tau: float, p: np.ndarray, terms=None
    ) -> None:
        self.check, self.x = check, x
        # every candidate's first RK4 stage
        self.at_x = at_x = check.dynamics.affine_terms(x) if terms is None else terms
        s = disturbance_switch(p, at_x[2], check.additive_d)
        self.d = worst_disturbance(s, check.cd, check.rd)
        self.t1 = check.next_time(tau)
        # one input and an additive d: the RK4 step in plain floats (numpy ~1 us a call here)
        self.floats = check.additive_d and at_x[1].shape[1] == 1

    def step(self, c: np.ndarray) -> np.ndarray:
        """The RK4 step under one action ``c (m,)``."""
        check, d = self.check, self.d
        if self.floats:
            return np.array(self._step_floats(float(c[0])))
        aff, add = check.dynamics.affine_terms, check.additive_d
        return rk4(
            lambda z: affine_field(aff(z), c, d, add),
            self.x,
            check.dt,
            check.periodic,
            k1=affine_field(self.at_x, c, d, add),
        )

    def _step_floats(self, c: float) -> list[float]:
        """:meth:`step` for one input and an additive ``d``: :func:`rk4` in Python floats,
        operation for operation (the same numbers)."""
        aff, dt, d = self.check.dynamics.affine_terms, self.check.dt, self.d.tolist()

        def field(terms: tuple) -> list[float]:
            f0, G, _ = terms
            return [f + g * c + e for f, (g,), e in zip(f0.tolist(), G.tolist(), d, strict=True)]

        x, h = self.x.tolist(), 0.5 * dt
        k1 = field(self.at_x)
        k2 = field(aff([xi + h * k for xi, k in zip(x, k1, strict=True)]))
        k3 = field(aff([xi + h * k for xi, k in zip(x, k2, strict=True)]))
        k4 = field(aff([xi + dt * k for xi, k in zip(x, k3, strict=True)]))
        w = dt / 6
        x1 = [
            xi + w * (a + 2 * b + 2 * e + f)
            for xi, a, b, e, f in zip(x, k1, k2, k3, k4, strict=True)
        ]
        for i in self.check.periodic:
            x1[i] = (x1[i] + math.pi) % (2 * math.pi) - math.pi
        return x1

    def _steps_one_input(self, cand: np.ndarray) -> np.ndarray:
        """The RK4 steps under ``cand (K, 1)`` for one input and an additive ``d``: numpy ops
        on ``(K, n)`` arrays, ``f0`` and ``G`` once per stage for all candidates. It is
        :func:`rk4` operation for operation (the same numbers): ``G u`` is ``G[..., 0] * u``,
        a product of one term, and the constants are 0-d arrays, which numpy takes ~0.3 us
        faster per operation than Python floats."""
        f0_and_G, d, (h, dt, w, two, pi, tau) = (
            self.check.dynamics.f0_and_G,
            self.d,
            self.check.rk4_constants,
        )
        x = self.x

        def field(z: np.ndarray) -> np.ndarray:
            f, g = f0_and_G(z)
            return f + g[..., 0] * cand + d

        f0, G, _ = self.at_x
        k1 = f0 + G[:, 0] * cand + d
        k2 = field(x + h * k1)
        k3 = field(x + h * k2)
        k4 = field(x + dt * k3)
        x1 = x + w * (k1 + two * k2 + two * k3 + k4)
        for i in self.check.periodic:
            x1[:, i] = (x1[:, i] + pi) % tau - pi
        return x1

    def value(self, c: np.ndarray) -> float:
        """``V(x', t + dt)`` after the step under one action ``c (m,)``."""
        return self.check.value_fn.evaluate_one(self.step(c), self.t1)[0]

    def values(self, cand: np.ndarray, stop_at=None) -> np.ndarray:
        """``(K,)`` values after the steps under ``cand (K, m)``; with ``stop_at``, up to the
        first that reaches it (the rest NaN)."""
        check = self.check
        if stop_at is None and check.numpy_batches and self.floats:  # one input, additive d
            return check.value_fn.values_at(self._steps_one_input(cand), self.t1)
        if stop_at is None and check.numpy_batches:  # every candidate in one numpy pass
            dyn, d, add = check.dynamics, self.d, check.additive_d

            def many(z: np.ndarray) -> np.ndarray:
                return affine_field((dyn.f0(z), dyn.G(z), None if add else dyn.D(z)), cand, d, add)

            z = np.broadcast_to(self.x, (len(cand), len(self.x)))
            k1 = affine_field(self.at_x, cand, d, add)
            x1 = rk4(many, z, check.dt, check.periodic, k1=k1)
            return check.value_fn.values_at(x1, self.t1)
        if stop_at is None:
            return check.value_fn.values_at(np.stack([self.step(c) for c in cand]), self.t1)
        out = np.full(len(cand), math.nan)
        for k, c in enumerate(cand):
            out[k] = v1 = self.value(c)
            if v1 >= stop_at:
                break
        return out


def takes_numpy_batches(dyn: ControlAffineDynamics) -> bool:
    """Whether ``f0``, ``G`` and ``D`` return numpy arrays for a numpy batch of states (the
    dynamics are written with ``xp``), so that many RK4 steps can run as one numpy pass."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            z = np.zeros((2, dyn.state_dim))
            return all(isinstance(fn(z), np.ndarray) for fn in (dyn.f0, dyn.G, dyn.D))
    except Exception:
        return False
