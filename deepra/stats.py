"""Exact binomial bounds for rates measured by counting episodes.

A safety claim from ``k`` unsafe episodes in ``n`` is a claim about the unknown rate ``p``:
the one-sided Clopper-Pearson upper bound is the largest ``p`` that still gives ``k`` or
fewer events with probability at least ``1 - confidence``. With ``k = 0`` it is
``1 - (1 - confidence) ** (1 / n)``, about ``3 / n`` at 95 %.
"""

from __future__ import annotations

import math


def binomial_cdf(k: int, n: int, p: float) -> float:
    """``P(X <= k)`` for ``X ~ Binomial(n, p)``, summed in log space."""
    if p <= 0.0:
        return 1.0
    if p >= 1.0:
        return 1.0 if k >= n else 0.0
    lp, lq = math.log(p), math.log1p(-p)
    logs = [
        math.lgamma(n + 1) - math.lgamma(j + 1) - math.lgamma(n - j + 1) + j * lp + (n - j) * lq
        for j in range(k + 1)
    ]
    top = max(logs)
    return min(1.0, math.exp(top) * sum(math.exp(v - top) for v in logs))


def clopper_pearson_upper(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided exact upper bound on a rate from ``k`` events in ``n`` trials."""
    if not (isinstance(n, int) and isinstance(k, int)) or n < 1 or not 0 <= k <= n:
        raise ValueError(f"need whole numbers 0 <= k <= n, n >= 1; got k={k!r}, n={n!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    alpha = 1.0 - confidence
    if k == n:
        return 1.0
    if k == 0:
        return 1.0 - alpha ** (1.0 / n)
    lo, hi = k / n, 1.0  # the CDF falls in p; bisect to float resolution
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if binomial_cdf(k, n, mid) > alpha:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    return hi


def clopper_pearson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided exact interval: each side holds ``(1 - confidence) / 2`` of the tail."""
    one_side = 1.0 - (1.0 - confidence) / 2.0
    hi = clopper_pearson_upper(k, n, one_side)
    lo = 1.0 - clopper_pearson_upper(n - k, n, one_side) if k > 0 else 0.0
    return lo, hi


def separated(k1: int, n1: int, k2: int, n2: int, confidence: float = 0.95) -> bool:
    """Whether the two rates' exact two-sided intervals do not overlap (a conservative
    test: overlapping intervals do not prove the rates equal, only that these counts
    cannot tell them apart at this level)."""
    a, b = (
        clopper_pearson_interval(k1, n1, confidence),
        clopper_pearson_interval(k2, n2, confidence),
    )
    return a[1] < b[0] or b[1] < a[0]
