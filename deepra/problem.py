"""Reach-avoid problems: dynamics + target + failure set + horizon + mode."""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from deepra.dynamics import CartPole, ControlAffineDynamics, DoubleIntegrator
from deepra.sets import Set, set_from_config


class Mode(str, enum.Enum):
    """Which variational inequality is solved (REFERENCE.md).

    - ``tube``: reach the target *by* t = 0 while avoiding F (the authors' code; default).
    - ``set``: be in the target *at* t = 0 while avoiding F (paper eq. 4).
    - ``avoid``: only avoid F (the SAC-CBF baseline); the target is ignored.
    """

    TUBE = "tube"
    SET = "set"
    AVOID = "avoid"


@dataclass(frozen=True)
class ReachAvoidProblem:
    dynamics: ControlAffineDynamics
    target: Set | None
    failure: Set
    horizon: float
    mode: Mode = Mode.TUBE
    config: Mapping[str, Any] | None = None  # the config it was built from, for metadata

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", Mode(self.mode))
        if not self.horizon > 0:
            raise ValueError(f"horizon must be positive, got {self.horizon}")
        if self.mode is not Mode.AVOID and self.target is None:
            raise ValueError(f"mode {self.mode.value!r} needs a target set")

    def target_function(self, x: Tensor) -> Tensor:
        """``l(x) >= 0`` in the target."""
        return self.target.signed_distance(x)

    def safety_function(self, x: Tensor) -> Tensor:
        """``g(x) < 0`` in the failure set."""
        return -self.failure.signed_distance(x)

    def terminal_value(self, x: Tensor) -> Tensor:
        """``V(x, 0)``: ``min(l, g)``, or ``g`` for avoid-only."""
        g = self.safety_function(x)
        if self.mode is Mode.AVOID:
            return g
        return torch.minimum(self.target_function(x), g)

    def project(self, v: Tensor, l: Tensor | None, g: Tensor) -> Tensor:
        """The obstacle step after each time step: ``min(max(V, l), g)`` (tube) or ``min(V, g)``."""
        if self.mode is Mode.TUBE:
            v = torch.maximum(v, l)
        return torch.minimum(v, g)


DYNAMICS = {"cartpole": CartPole, "double_integrator": DoubleIntegrator}


def dynamics_from_config(cfg: Mapping[str, Any]) -> ControlAffineDynamics:
    """``{name: cartpole, <constructor arguments>}`` to a dynamics object."""
    cfg = dict(cfg)
    name = cfg.pop("name", None)
    if name not in DYNAMICS:
        raise ValueError(f"unknown dynamics {name!r}; expected one of {sorted(DYNAMICS)}")
    cls = DYNAMICS[name]
    import inspect

    params = set(inspect.signature(cls.__init__).parameters) - {"self"}
    unknown = set(cfg) - params
    if unknown:
        raise ValueError(
            f"unknown key(s) {sorted(unknown)} for dynamics {name!r}; known: {sorted(params)}"
        )
    return cls(**{k: (list(v) if isinstance(v, list | tuple) else v) for k, v in cfg.items()})


_PROBLEM_KEYS = {"dynamics", "target", "failure", "horizon", "mode"}


def problem_from_config(cfg: Mapping[str, Any]) -> ReachAvoidProblem:
    """Build a problem from a plain config mapping (Hydra's ``problem`` node).

    Every error is a ``ValueError`` that names the problem (its ``name`` key, if any).
    """
    name = dict(cfg).get("name")
    where = f"problem {name!r}" if name is not None else "problem config"
    cfg = {k: v for k, v in dict(cfg).items() if k not in ("grid", "name")}
    unknown = set(cfg) - _PROBLEM_KEYS
    if unknown:
        raise ValueError(
            f"{where}: unknown problem key(s) {sorted(unknown)}; known: {sorted(_PROBLEM_KEYS)}"
        )
    for key in ("dynamics", "failure", "horizon"):
        if key not in cfg:
            raise ValueError(f"{where}: problem config is missing {key!r}")
    mode = cfg.get("mode", "tube")
    try:
        mode = Mode(mode)
    except ValueError:
        raise ValueError(
            f"{where}: unknown mode {mode!r}; expected one of {[m.value for m in Mode]}"
        ) from None
    part = "dynamics"
    try:
        dyn = dynamics_from_config(cfg["dynamics"])
        part = "target"
        target = cfg.get("target")
        target = None if target is None else set_from_config(target, dyn.periodic_dims)
        part = "failure"
        failure = set_from_config(cfg["failure"], dyn.periodic_dims)
        part = "horizon"
        return ReachAvoidProblem(
            dynamics=dyn,
            target=target,
            failure=failure,
            horizon=float(cfg["horizon"]),
            mode=mode,
            config=_plain(cfg),
        )
    except (ValueError, TypeError) as e:
        raise ValueError(f"{where}: {part}: {e}") from e


def _plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    return obj
