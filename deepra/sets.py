"""Sets as signed-distance-like functions: ``s(x) >= 0`` inside, ``< 0`` outside.

A target is used as ``l = s_T`` (``l >= 0`` in the target) and a failure set ``F`` as
``g = -s_F`` (``g < 0`` in the failure set), following docs/reference.md. Boxes may constrain
only some coordinates; a periodic coordinate's interval lives on the circle, so an interval
around ``pi`` (hanging down) is one connected arc.
"""

from __future__ import annotations

import ast
import math
import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

_BINOPS = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
}


def parse_number(value: Any) -> float | None:
    """A float from a number or an arithmetic string such as ``"pi/8"``; ``None`` passes."""
    if value is None:
        return None
    if isinstance(value, int | float):
        return float(value)
    if not isinstance(value, str):
        raise ValueError(f"expected a number or an expression such as 'pi/8', got {value!r}")

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, int | float):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id in ("pi", "inf"):
            return math.pi if node.id == "pi" else math.inf
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](ev(node.left), ev(node.right))
        raise ValueError(f"cannot read {value!r} as a number (allowed: numbers, pi, + - * /)")

    try:
        return ev(ast.parse(value.strip(), mode="eval"))
    except SyntaxError as e:
        raise ValueError(f"cannot read {value!r} as a number") from e


class Set:
    """A region of state space given by a signed-distance-like function."""

    def __call__(self, x: Tensor) -> Tensor:
        return self.signed_distance(x)

    def signed_distance(self, x: Tensor) -> Tensor:
        raise NotImplementedError

    def contains(self, x: Tensor) -> Tensor:
        return self.signed_distance(x) >= 0

    def __and__(self, other: Set) -> Set:
        return Intersection((self, other))

    def __or__(self, other: Set) -> Set:
        return Union((self, other))

    def __invert__(self) -> Set:
        return Complement(self)

    def to_config(self) -> dict:
        raise NotImplementedError


@dataclass(frozen=True)
class Box(Set):
    """``lo_i <= x_i <= hi_i`` for the constrained coordinates (``None`` = unconstrained).

    Inside, the value is the distance to the nearest face; outside, minus the largest
    violation (an L-infinity signed distance). ``periodic`` lists coordinates on the circle
    ``[-pi, pi)``; their interval may run past ``pi`` (e.g. ``[pi - 0.25, pi + 0.25]``).
    ``scale`` (optional, one positive number per coordinate) multiplies each coordinate's
    face distance, e.g. ``1 / half-width`` to measure every coordinate in units of the box's
    own size. The set is the same; only the shape of the function changes, which matters
    for a reach-avoid value whose size is capped by the target's thinnest side.
    """

    lo: tuple[float | None, ...]
    hi: tuple[float | None, ...]
    periodic: tuple[int, ...] = ()
    scale: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        lo = tuple(parse_number(v) for v in self.lo)
        hi = tuple(parse_number(v) for v in self.hi)
        if len(lo) != len(hi):
            raise ValueError(f"Box lo and hi differ in length: {len(lo)} and {len(hi)}")
        for i, (a, b) in enumerate(zip(lo, hi, strict=True)):
            if (a is None) != (b is None):
                raise ValueError(f"Box coordinate {i}: give both lo and hi, or neither")
            if a is not None and not a <= b:
                raise ValueError(f"Box coordinate {i}: lo={a} > hi={b}")
            if a is not None and i in self.periodic and b - a >= 2 * math.pi:
                raise ValueError(f"Box coordinate {i} is periodic; its interval must be < 2 pi")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "periodic", tuple(int(i) for i in self.periodic))
        if self.scale is not None:
            scale = tuple(parse_number(v) for v in self.scale)
            if len(scale) != len(lo) or not all(
                v is not None and math.isfinite(v) and v > 0 for v in scale
            ):
                raise ValueError(
                    f"Box scale must be {len(lo)} finite positive numbers, got {list(self.scale)}"
                )
            object.__setattr__(self, "scale", scale)

    @property
    def dim(self) -> int:
        return len(self.lo)

    def signed_distance(self, x: Tensor) -> Tensor:
        if x.shape[-1] != self.dim:
            raise ValueError(
                f"Box over {self.dim} coordinates got states of shape {tuple(x.shape)}"
            )
        terms = []
        for i, (a, b) in enumerate(zip(self.lo, self.hi, strict=True)):
            if a is None:
                continue
            xi = x[..., i]
            if i in self.periodic:
                centre, half = (a + b) / 2, (b - a) / 2
                off = torch.remainder(xi - centre + math.pi, 2 * math.pi) - math.pi
                terms.append(half - off.abs())
            else:  # min of the two face distances: the same, and finite for an infinite bound
                terms.append(torch.minimum(xi - a, b - xi))
            if self.scale is not None:
                terms[-1] = terms[-1] * self.scale[i]
        if not terms:
            return torch.full(x.shape[:-1], math.inf, dtype=x.dtype, device=x.device)
        return torch.stack(terms, -1).amin(-1)

    def to_config(self) -> dict:
        cfg = {"type": "box", "lo": list(self.lo), "hi": list(self.hi)}
        cfg["periodic"] = list(self.periodic)
        if self.scale is not None:
            cfg["scale"] = list(self.scale)
        return cfg


@dataclass(frozen=True)
class Ball(Set):
    """``|x[dims] - centre| <= radius`` (Euclidean) in the listed coordinates, any value in
    the others: a disc in the plane of two coordinates is a cylinder in the full state, as
    the collision set of DeepReach's Air3D. The value is ``radius - |x[dims] - centre|``,
    the Euclidean signed distance, positive inside like :class:`Box`'s. ``dims`` must not be periodic coordinates (their distance is not Euclidean)."""

    dims: tuple[int, ...]
    centre: tuple[float, ...]
    radius: float

    def __post_init__(self) -> None:
        dims = tuple(int(i) for i in self.dims)
        centre = tuple(parse_number(v) for v in self.centre)
        radius = parse_number(self.radius)
        if not dims or len(set(dims)) != len(dims) or min(dims) < 0:
            raise ValueError(f"Ball dims must be distinct coordinate indices, got {self.dims}")
        if len(centre) != len(dims) or any(c is None or not math.isfinite(c) for c in centre):
            raise ValueError(f"Ball centre must be {len(dims)} finite numbers, got {self.centre}")
        if radius is None or not (math.isfinite(radius) and radius > 0):
            raise ValueError(f"Ball radius must be finite and > 0, got {self.radius}")
        object.__setattr__(self, "dims", dims)
        object.__setattr__(self, "centre", centre)
        object.__setattr__(self, "radius", radius)

    def signed_distance(self, x: Tensor) -> Tensor:
        if x.shape[-1] <= max(self.dims):
            raise ValueError(
                f"Ball over coordinates {list(self.dims)} got states of shape {tuple(x.shape)}"
            )
        c = torch.as_tensor(self.centre, dtype=x.dtype, device=x.device)
        return self.radius - torch.linalg.vector_norm(x[..., list(self.dims)] - c, dim=-1)

    def to_config(self) -> dict:
        return {
            "type": "ball",
            "dims": list(self.dims),
            "centre": list(self.centre),
            "radius": self.radius,
        }


@dataclass(frozen=True)
class Union(Set):
    parts: tuple[Set, ...] = field(default_factory=tuple)

    def signed_distance(self, x: Tensor) -> Tensor:
        return torch.stack([p.signed_distance(x) for p in self.parts], -1).amax(-1)

    def to_config(self) -> dict:
        return {"type": "union", "sets": [p.to_config() for p in self.parts]}


@dataclass(frozen=True)
class Intersection(Set):
    parts: tuple[Set, ...] = field(default_factory=tuple)

    def signed_distance(self, x: Tensor) -> Tensor:
        return torch.stack([p.signed_distance(x) for p in self.parts], -1).amin(-1)

    def to_config(self) -> dict:
        return {"type": "intersection", "sets": [p.to_config() for p in self.parts]}


@dataclass(frozen=True)
class Complement(Set):
    inner: Set

    def signed_distance(self, x: Tensor) -> Tensor:
        return -self.inner.signed_distance(x)

    def to_config(self) -> dict:
        return {"type": "complement", "set": self.inner.to_config()}


def set_from_config(cfg: Mapping[str, Any], periodic: Sequence[int] = ()) -> Set:
    """Build a set from a config tree (``type: box | ball | union | intersection | complement``).

    ``periodic`` is the dynamics' periodic coordinates, used by boxes that do not list
    their own.
    """
    cfg = dict(cfg)
    kind = cfg.pop("type", None)
    allowed = {
        "box": {"lo", "hi", "periodic", "scale"},
        "ball": {"dims", "centre", "radius"},
        "union": {"sets"},
        "intersection": {"sets"},
        "complement": {"set"},
    }
    if kind not in allowed:
        raise ValueError(f"unknown set type {kind!r}; expected one of {sorted(allowed)}")
    unknown = set(cfg) - allowed[kind]
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} for a set of type {kind!r}")
    if kind == "box":
        if "lo" not in cfg or "hi" not in cfg:
            raise ValueError("a box set needs both 'lo' and 'hi'")
        scale = cfg.get("scale")
        return Box(
            tuple(cfg["lo"]),
            tuple(cfg["hi"]),
            tuple(cfg.get("periodic", periodic)),
            None if scale is None else tuple(scale),
        )
    if kind == "ball":
        missing = {"dims", "centre", "radius"} - set(cfg)
        if missing:
            raise ValueError(f"a ball set needs {sorted(missing)}")
        if set(cfg["dims"]) & set(periodic):
            raise ValueError(
                f"a ball set's dims {list(cfg['dims'])} include periodic coordinates "
                f"{list(periodic)}; its distance is Euclidean"
            )
        return Ball(tuple(cfg["dims"]), tuple(cfg["centre"]), cfg["radius"])
    if kind == "complement":
        return Complement(set_from_config(cfg["set"], periodic))
    parts = tuple(set_from_config(c, periodic) for c in cfg.get("sets", ()))
    if not parts:
        raise ValueError(f"a {kind} set needs a non-empty 'sets' list")
    return Union(parts) if kind == "union" else Intersection(parts)
