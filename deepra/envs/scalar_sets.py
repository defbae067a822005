"""Per-state evaluation of :mod:`deepra.sets` on plain floats.

The sets' torch ``signed_distance`` is made for batches; on one state per env step its
per-op overhead would cost more than the MuJoCo step. This compiles a set (from the same
config) into a closure over a tuple of floats with identical values (tested).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from deepra.sets import Ball, Box, Complement, Intersection, Set, Union

ScalarFn = Callable[[Sequence[float]], float]


def compile_set(s: Set) -> ScalarFn:
    """``z -> s.signed_distance(z)`` for one state given as a sequence of floats."""
    if isinstance(s, Box):
        return _box(s)
    if isinstance(s, Ball):
        pairs, r = tuple(zip(s.dims, s.centre, strict=True)), s.radius
        return lambda z: r - math.sqrt(sum((z[i] - c) ** 2 for i, c in pairs))
    if isinstance(s, Complement):
        inner = compile_set(s.inner)
        return lambda z: -inner(z)
    if isinstance(s, Union | Intersection):
        parts = tuple(compile_set(p) for p in s.parts)
        agg = max if isinstance(s, Union) else min
        return lambda z: agg(p(z) for p in parts)
    raise ValueError(f"cannot evaluate a set of type {type(s).__name__} per state")


def _box(b: Box) -> ScalarFn:
    linear, circular = [], []
    for i, (a, c) in enumerate(zip(b.lo, b.hi, strict=True)):
        if a is None:
            continue
        if i in b.periodic:
            circular.append((i, (a + c) / 2, (c - a) / 2))
        else:
            linear.append((i, a, c))
    dim = b.dim
    two_pi = 2 * math.pi

    def sd(z: Sequence[float]) -> float:
        if len(z) != dim:
            raise ValueError(f"Box over {dim} coordinates got a state of length {len(z)}")
        out = math.inf
        for i, a, c in linear:
            out = min(out, z[i] - a, c - z[i])
        for i, centre, half in circular:
            off = (z[i] - centre + math.pi) % two_pi - math.pi
            out = min(out, half - abs(off))
        return out

    return sd
