"""The filter's settings: one frozen dataclass, checked once, built from an app's config.

``FilterSettings.from_config(cfg["filter"])`` is the one reader of a ``filter`` config node
(conf/train_agent.yaml, conf/demo.yaml; conf/filter_rollouts.yaml once per swept value), and
``SafetyFilter.from_settings(settings, dynamics, value_fn)`` the filter it describes. :class:`SafetyFilter` checks
its own keyword arguments through the same class.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    pass

SolverName = Literal["auto", "closed_form", "cvxpy"]
SOLVERS = ("auto", "closed_form", "cvxpy")
# The keys of an app's ``filter`` config node that :meth:`FilterSettings.from_config` reads,
# and those it needs (the others default to off).
FILTER_KEYS = frozenset(
    {
        "alpha",
        "margin",
        "margin_band",
        "lookahead_dt",
        "fallback_candidates",
        "solver",
    }
)
REQUIRED_KEYS = frozenset({"alpha", "margin", "solver"})


@dataclass(frozen=True)
class FilterSettings:
    """Everything a :class:`SafetyFilter` is configured by (see its docstring for each).

    ``alpha``: ``k >= 0`` for ``alpha(v) = k v``, or a callable on floats. The level the
    filter keeps the value above is the value's, not the filter's: an app's ``value.delta``
    (:func:`deepra.sources.load_value`, :class:`deepra.value.ShiftedValue`).
    ``cvxpy_solver`` and ``cvxpy_options`` are for ``solver="cvxpy"`` and not config keys.
    """

    alpha: float | Callable[[float], float] = 5.0
    margin: float = 0.0
    margin_band: float | None = None
    lookahead_dt: float | None = None
    fallback_candidates: int | None = None
    solver: SolverName = "auto"
    cvxpy_solver: str = "OSQP"
    cvxpy_options: Mapping[str, Any] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not callable(self.alpha):
            k = _number(self.alpha, "alpha")
            if not (math.isfinite(k) and k >= 0):
                raise ValueError(f"alpha must be a callable or a finite k >= 0, got {self.alpha}")
            object.__setattr__(self, "alpha", k)
        if self.solver not in SOLVERS:
            raise ValueError(
                f"solver must be 'auto', 'closed_form' or 'cvxpy', got {self.solver!r}"
            )
        margin = _number(self.margin, "margin")
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be finite and >= 0, got {self.margin}")
        object.__setattr__(self, "margin", margin)
        for name in ("margin_band", "lookahead_dt"):
            v = getattr(self, name)
            if v is not None:
                v = _number(v, name)
                if not (math.isfinite(v) and v > 0):
                    raise ValueError(f"{name} must be None or finite and > 0, got {v}")
                object.__setattr__(self, name, v)
        n = self.fallback_candidates
        if n is not None:
            if isinstance(n, bool) or not isinstance(n, int):
                raise ValueError(f"fallback_candidates must be None or an integer >= 2, got {n!r}")
            if n < 2:
                raise ValueError(f"fallback_candidates must be >= 2, got {n}")
            if self.lookahead_dt is None:
                raise ValueError("fallback_candidates needs lookahead_dt (the one-step check)")

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> FilterSettings:
        """The settings of a ``filter`` config node: a ``ValueError`` names every unknown or
        missing key, and the key of a bad value."""
        keys = set(cfg)
        unknown, missing = keys - FILTER_KEYS, REQUIRED_KEYS - keys
        if "value_shift" in unknown:
            raise ValueError(
                "filter.value_shift is now value.delta: the level is the value's, one name "
                "for it in every app (experiments/filter_rollouts.py sweeps a list of them)"
            )
        if unknown or missing:
            raise ValueError(
                f"filter config: unknown key(s) {sorted(unknown)}, missing {sorted(missing)}; "
                f"known: {sorted(FILTER_KEYS)}, required: {sorted(REQUIRED_KEYS)}"
            )
        values = {k: cfg[k] for k in cfg}
        for name, v in values.items():
            if name != "solver" and v is not None and not _is_number(v):
                raise ValueError(f"filter.{name} must be a number or null, got {v!r}")
        try:
            return cls(**values)
        except ValueError as e:
            raise ValueError(f"filter config: {e}") from None

    def as_kwargs(self) -> dict[str, Any]:
        """The settings as :class:`SafetyFilter` keyword arguments."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _number(v: Any, name: str) -> float:
    try:
        if isinstance(v, bool | str):
            raise TypeError
        return float(v)  # numpy scalars too
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {v!r}") from None
