"""Control- and disturbance-affine dynamics ``f(x, u, d) = f0(x) + G(x) u + D(x) d``.

A subclass writes ``f0``, ``G`` and ``D``; everything the solvers and the filter need
(Hamiltonian, optimal control and disturbance, Lax-Friedrichs bounds) is derived here once
from the affine structure and the box input sets, batched over leading dimensions.

Sign convention (REFERENCE.md): ``H(x, p) = max_u min_d p . f(x, u, d)``; the control
maximises the value, the disturbance minimises it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor


def _as_bounds(lo: Sequence[float], hi: Sequence[float], name: str) -> tuple[Tensor, Tensor]:
    lo_t = torch.as_tensor(lo, dtype=torch.float64).reshape(-1)
    hi_t = torch.as_tensor(hi, dtype=torch.float64).reshape(-1)
    if lo_t.shape != hi_t.shape:
        raise ValueError(f"{name} bounds have different lengths: {lo_t.numel()} and {hi_t.numel()}")
    if not bool(torch.all(lo_t <= hi_t)):
        raise ValueError(f"{name} box needs lo <= hi, got lo={lo_t.tolist()} hi={hi_t.tolist()}")
    return lo_t, hi_t


class ControlAffineDynamics:
    """Base class: box control set ``[u_lo, u_hi]``, box disturbance set ``[d_lo, d_hi]``.

    Subclasses set ``state_names`` and ``periodic_dims`` and implement :meth:`f0`,
    :meth:`G` and :meth:`D` for states of shape ``(..., n)``.
    """

    state_names: tuple[str, ...] = ()
    periodic_dims: tuple[int, ...] = ()

    def __init__(
        self,
        control_lo: Sequence[float],
        control_hi: Sequence[float],
        disturbance_lo: Sequence[float] | None = None,
        disturbance_hi: Sequence[float] | None = None,
    ) -> None:
        self.u_lo, self.u_hi = _as_bounds(control_lo, control_hi, "control")
        if disturbance_lo is None:
            disturbance_lo = disturbance_hi = [0.0] * self.state_dim
        self.d_lo, self.d_hi = _as_bounds(disturbance_lo, disturbance_hi, "disturbance")

    # --- what a subclass writes -------------------------------------------------------
    def f0(self, x: Tensor) -> Tensor:
        """Drift, ``(..., n)``."""
        raise NotImplementedError

    def G(self, x: Tensor) -> Tensor:
        """Control matrix, ``(..., n, m)``."""
        raise NotImplementedError

    def D(self, x: Tensor) -> Tensor:
        """Disturbance matrix, ``(..., n, k)``; default: additive on every state."""
        eye = torch.eye(self.state_dim, self.disturbance_dim, dtype=x.dtype, device=x.device)
        return eye.expand(*x.shape[:-1], self.state_dim, self.disturbance_dim)

    # --- sizes ------------------------------------------------------------------------
    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    @property
    def control_dim(self) -> int:
        return self.u_lo.numel()

    @property
    def disturbance_dim(self) -> int:
        return self.d_lo.numel()

    def control_box(self, like: Tensor) -> tuple[Tensor, Tensor]:
        """Centre and half-width of the control box, in ``like``'s dtype and device."""
        return self._centre_radius(self.u_lo, self.u_hi, like)

    def disturbance_box(self, like: Tensor) -> tuple[Tensor, Tensor]:
        """Centre and half-width of the disturbance box, in ``like``'s dtype and device."""
        return self._centre_radius(self.d_lo, self.d_hi, like)

    @staticmethod
    def _centre_radius(lo: Tensor, hi: Tensor, like: Tensor) -> tuple[Tensor, Tensor]:
        lo = lo.to(dtype=like.dtype, device=like.device)
        hi = hi.to(dtype=like.dtype, device=like.device)
        return (hi + lo) / 2, (hi - lo) / 2

    def check_state(self, x: Tensor) -> Tensor:
        if not isinstance(x, Tensor):
            x = torch.as_tensor(x, dtype=torch.get_default_dtype())
        if x.shape[-1:] != (self.state_dim,):
            raise ValueError(
                f"{type(self).__name__} expects states of shape (..., {self.state_dim}) "
                f"[{', '.join(self.state_names)}], got {tuple(x.shape)}"
            )
        return x

    # --- derived ----------------------------------------------------------------------
    def f(self, x: Tensor, u: Tensor, d: Tensor | None = None) -> Tensor:
        """Full vector field ``f0 + G u + D d``."""
        x = self.check_state(x)
        out = self.f0(x) + (self.G(x) @ u.unsqueeze(-1)).squeeze(-1)
        if d is not None:
            out = out + (self.D(x) @ d.unsqueeze(-1)).squeeze(-1)
        return out

    def hamiltonian(self, x: Tensor, p: Tensor) -> Tensor:
        """``max_u min_d p . f(x, u, d)`` in closed form for box inputs."""
        x = self.check_state(x)
        su = (p.unsqueeze(-2) @ self.G(x)).squeeze(-2)
        sd = (p.unsqueeze(-2) @ self.D(x)).squeeze(-2)
        cu, ru = self.control_box(x)
        cd, rd = self.disturbance_box(x)
        return (
            (p * self.f0(x)).sum(-1)
            + (su * cu + su.abs() * ru).sum(-1)
            + (sd * cd - sd.abs() * rd).sum(-1)
        )

    def optimal_control(self, x: Tensor, p: Tensor) -> Tensor:
        """``argmax_u p . G(x) u`` over the box (the box centre where the switch is zero)."""
        x = self.check_state(x)
        su = (p.unsqueeze(-2) @ self.G(x)).squeeze(-2)
        cu, ru = self.control_box(x)
        return cu + ru * torch.sign(su)

    def optimal_disturbance(self, x: Tensor, p: Tensor) -> Tensor:
        """``argmin_d p . D(x) d`` over the box."""
        x = self.check_state(x)
        sd = (p.unsqueeze(-2) @ self.D(x)).squeeze(-2)
        cd, rd = self.disturbance_box(x)
        return cd - rd * torch.sign(sd)

    def dissipation_bound(self, x: Tensor) -> Tensor:
        """Per state ``max_{u, d} |f_i(x, u, d)|`` over the boxes, ``(..., n)``.

        Since ``dH/dp = f(x, u*, d*)``, this bounds ``|dH/dp_i|`` for every costate, which is
        what Lax-Friedrichs dissipation and the CFL condition need.
        """
        x = self.check_state(x)
        cu, ru = self.control_box(x)
        cd, rd = self.disturbance_box(x)
        G, Dm = self.G(x), self.D(x)
        centre = (
            self.f0(x) + (G @ cu.unsqueeze(-1)).squeeze(-1) + (Dm @ cd.unsqueeze(-1)).squeeze(-1)
        )
        return (
            centre.abs()
            + (G.abs() @ ru.unsqueeze(-1)).squeeze(-1)
            + (Dm.abs() @ rd.unsqueeze(-1)).squeeze(-1)
        )

    def wrap(self, x: Tensor) -> Tensor:
        """Wrap periodic coordinates to ``[-pi, pi)``."""
        if not self.periodic_dims:
            return x
        x = x.clone()
        for i in self.periodic_dims:
            x[..., i] = torch.remainder(x[..., i] + math.pi, 2 * math.pi) - math.pi
        return x

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(self.state_names)})"


class CartPole(ControlAffineDynamics):
    """The paper's tip-mass cartpole: massless pole, point mass ``m_pole`` at length ``l``.

    State ``[x, theta, xdot, thetadot]`` with ``theta = 0`` upright (periodic), control
    ``u in [-1, 1]`` scaled by ``gear`` to a force, disturbance additive on all four
    state derivatives.
    """

    state_names = ("x", "theta", "xdot", "thetadot")
    periodic_dims = (1,)

    def __init__(
        self,
        cart_mass: float = 1.0,
        pole_mass: float = 0.1,
        pole_length: float = 1.0,
        gravity: float = 9.81,
        gear: float = 10.0,
        control_lo: Sequence[float] = (-1.0,),
        control_hi: Sequence[float] = (1.0,),
        disturbance: Sequence[float] = (0.02, 0.02, 0.05, 0.05),
    ) -> None:
        for name, v in dict(
            cart_mass=cart_mass, pole_mass=pole_mass, pole_length=pole_length
        ).items():
            if not v > 0:
                raise ValueError(f"CartPole {name} must be positive, got {v}")
        dbar = [float(v) for v in disturbance]
        if len(dbar) != 4 or min(dbar) < 0:
            raise ValueError(f"CartPole disturbance must be 4 non-negative half-widths, got {dbar}")
        super().__init__(control_lo, control_hi, [-v for v in dbar], dbar)
        self.M, self.m, self.l, self.g, self.gear = cart_mass, pole_mass, pole_length, gravity, gear

    def f0(self, x: Tensor) -> Tensor:
        th, xd, thd = x[..., 1], x[..., 2], x[..., 3]
        s, c = torch.sin(th), torch.cos(th)
        den = self.M + self.m * s * s
        xdd = self.m * s * (self.l * thd * thd - self.g * c) / den
        thdd = ((self.M + self.m) * self.g * s - self.m * self.l * thd * thd * s * c) / (
            self.l * den
        )
        return torch.stack([xd, thd, xdd, thdd], dim=-1)

    def G(self, x: Tensor) -> Tensor:
        th = x[..., 1]
        s, c = torch.sin(th), torch.cos(th)
        den = self.M + self.m * s * s
        z = torch.zeros_like(th)
        col = torch.stack([z, z, self.gear / den, -self.gear * c / (self.l * den)], dim=-1)
        return col.unsqueeze(-1)


class DoubleIntegrator(ControlAffineDynamics):
    """``xdot = v, vdot = u (+ d)``, ``|u| <= u_max``: the analytic test system."""

    state_names = ("x", "v")

    def __init__(self, u_max: float = 1.0, disturbance: float = 0.0) -> None:
        if u_max <= 0 or disturbance < 0:
            raise ValueError("DoubleIntegrator needs u_max > 0 and disturbance >= 0")
        super().__init__([-u_max], [u_max], [-disturbance], [disturbance])

    def f0(self, x: Tensor) -> Tensor:
        return torch.stack([x[..., 1], torch.zeros_like(x[..., 1])], dim=-1)

    def G(self, x: Tensor) -> Tensor:
        z, o = torch.zeros_like(x[..., 0]), torch.ones_like(x[..., 0])
        return torch.stack([z, o], dim=-1).unsqueeze(-1)

    def D(self, x: Tensor) -> Tensor:
        return self.G(x)
