"""Cartesian state grids: per-axis bounds, node count, periodicity and optional stretching.

A periodic axis spans ``[lo, hi)`` with ``n`` nodes (the endpoint is the first node again);
a bounded axis spans ``[lo, hi]`` with ``n`` nodes including both ends (hj_reachability's
convention). A bounded axis may be *stretched*: nodes are uniform in a computational
coordinate ``xi`` and mapped by ``x = c + A sinh(beta (xi - xi0))``, which packs nodes around
``c``. The solver works on the uniform ``xi`` lattice and turns ``dV/dxi`` into ``dV/dx`` with
the metric ``dx/dxi``, so WENO keeps its order; this is how a target thinner than a uniform
cell is resolved without refining the whole axis.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor


@dataclass(frozen=True)
class Axis:
    lo: float
    hi: float
    n: int
    periodic: bool = False
    stretch: float = 0.0  # beta; 0 = uniform
    centre: float = 0.0  # where a stretched axis packs its nodes

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise ValueError(f"axis needs finite lo < hi, got [{self.lo}, {self.hi}]")
        if int(self.n) != self.n or self.n < 2:
            raise ValueError(f"axis needs an integer n >= 2 nodes, got {self.n}")
        if self.stretch < 0:
            raise ValueError(f"axis stretch must be >= 0, got {self.stretch}")
        if self.stretch and self.periodic:
            raise ValueError("a periodic axis cannot be stretched")
        if self.stretch and not self.lo < self.centre < self.hi:
            raise ValueError(f"stretch centre {self.centre} must lie inside ({self.lo}, {self.hi})")

    @property
    def xi0(self) -> float:
        """Computational coordinate of the stretch centre (solved once by bisection)."""
        if not self.stretch:
            return 0.0
        b, target = self.stretch, (self.hi - self.centre) / (self.centre - self.lo)
        a, c = 1e-12, 1 - 1e-12

        def ratio(x0: float) -> float:
            return math.sinh(b * (1 - x0)) / math.sinh(b * x0)

        for _ in range(200):  # ratio decreases in x0
            m = (a + c) / 2
            a, c = (m, c) if ratio(m) > target else (a, m)
        return (a + c) / 2

    @property
    def scale(self) -> float:
        return (self.hi - self.centre) / math.sinh(self.stretch * (1 - self.xi0))

    @property
    def spacing(self) -> float:
        """Uniform spacing in physical units (unstretched axes) or in ``xi`` (stretched)."""
        if self.stretch:
            return 1.0 / (self.n - 1)
        return (self.hi - self.lo) / (self.n if self.periodic else self.n - 1)

    def xi_nodes(self) -> Tensor:
        return torch.arange(self.n, dtype=torch.float64) * self.spacing

    def to_physical(self, xi: Tensor) -> Tensor:
        if not self.stretch:
            return self.lo + xi
        return self.centre + self.scale * torch.sinh(self.stretch * (xi - self.xi0))

    def to_computational(self, x: Tensor) -> Tensor:
        if not self.stretch:
            return x - self.lo
        return self.xi0 + torch.asinh((x - self.centre) / self.scale) / self.stretch

    def metric(self, xi: Tensor) -> Tensor:
        """``dx/dxi`` at computational coordinates ``xi``."""
        if not self.stretch:
            return torch.ones_like(xi)
        return self.scale * self.stretch * torch.cosh(self.stretch * (xi - self.xi0))

    def nodes(self) -> Tensor:
        x = self.to_physical(self.xi_nodes())
        if not self.periodic:  # exact endpoints despite rounding in the map
            x[0], x[-1] = self.lo, self.hi
        return x

    def min_spacing(self) -> float:
        return float(torch.diff(self.nodes()).min())

    def to_config(self) -> dict:
        return dict(
            lo=self.lo,
            hi=self.hi,
            n=self.n,
            periodic=self.periodic,
            stretch=self.stretch,
            centre=self.centre,
        )


@dataclass(frozen=True)
class Grid:
    axes: tuple[Axis, ...]

    @classmethod
    def from_bounds(
        cls,
        lo: Sequence[float],
        hi: Sequence[float],
        shape: Sequence[int],
        periodic_dims: Sequence[int] = (),
        stretch: Sequence[float] | None = None,
        centre: Sequence[float] | None = None,
    ) -> Grid:
        d = len(shape)
        if not (len(lo) == len(hi) == d):
            raise ValueError(
                f"grid lo, hi and shape must have one entry per dimension; got {len(lo)}, {len(hi)}, {d}"
            )
        stretch = stretch or [0.0] * d
        centre = centre or [0.0] * d
        if len(stretch) != d or len(centre) != d:
            raise ValueError("grid stretch and centre need one entry per dimension")
        bad = [i for i in periodic_dims if not 0 <= i < d]
        if bad:
            raise ValueError(f"periodic dims {bad} out of range for a {d}-D grid")
        return cls(
            tuple(
                Axis(
                    float(lo[i]),
                    float(hi[i]),
                    int(shape[i]),
                    i in periodic_dims,
                    float(stretch[i]),
                    float(centre[i]),
                )
                for i in range(d)
            )
        )

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], periodic_dims: Sequence[int] = ()) -> Grid:
        known = {"lo", "hi", "shape", "stretch", "centre", "periodic_dims"}
        unknown = set(cfg) - known
        if unknown:
            raise ValueError(f"unknown grid key(s) {sorted(unknown)}; known: {sorted(known)}")
        from deepra.sets import parse_number

        def nums(key: str) -> list[float] | None:
            v = cfg.get(key)
            return None if v is None else [parse_number(x) for x in v]

        for key in ("lo", "hi", "shape"):
            if key not in cfg:
                raise ValueError(f"grid config is missing {key!r}")
        return cls.from_bounds(
            nums("lo"),
            nums("hi"),
            [int(n) for n in cfg["shape"]],
            tuple(cfg.get("periodic_dims", periodic_dims)),
            nums("stretch"),
            nums("centre"),
        )

    @property
    def ndim(self) -> int:
        return len(self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.n for a in self.axes)

    @property
    def periodic_dims(self) -> tuple[int, ...]:
        return tuple(i for i, a in enumerate(self.axes) if a.periodic)

    @property
    def num_nodes(self) -> int:
        return math.prod(self.shape)

    @property
    def lo(self) -> tuple[float, ...]:
        return tuple(a.lo for a in self.axes)

    @property
    def hi(self) -> tuple[float, ...]:
        return tuple(a.hi for a in self.axes)

    def coordinate_vectors(self, dtype: torch.dtype = torch.float64) -> list[Tensor]:
        return [a.nodes().to(dtype) for a in self.axes]

    def states(
        self, dtype: torch.dtype = torch.float64, device: str | torch.device = "cpu"
    ) -> Tensor:
        """All nodes as a ``(*shape, ndim)`` tensor."""
        vecs = [v.to(device) for v in self.coordinate_vectors(dtype)]
        return torch.stack(torch.meshgrid(*vecs, indexing="ij"), dim=-1)

    def to_config(self) -> dict:
        return {"axes": [a.to_config() for a in self.axes]}

    def to_bounds_config(self) -> dict:
        """The ``problem.grid`` node that :meth:`from_config` reads back to this grid."""
        return {
            "lo": list(self.lo),
            "hi": list(self.hi),
            "shape": list(self.shape),
            "periodic_dims": list(self.periodic_dims),
            "stretch": [a.stretch for a in self.axes],
            "centre": [a.centre for a in self.axes],
        }

    def describe(self) -> str:
        parts = []
        for a in self.axes:
            kind = (
                "periodic"
                if a.periodic
                else (f"stretch {a.stretch:g} at {a.centre:g}" if a.stretch else "uniform")
            )
            parts.append(f"{a.n} over [{a.lo:.4g}, {a.hi:.4g}] ({kind})")
        return " x ".join(parts)
