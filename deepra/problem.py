"""Reach-avoid problems: dynamics + target + failure set + horizon + mode."""

from __future__ import annotations

import enum
import inspect
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import torch
from torch import Tensor

from deepra.dynamics import (
    CartPole,
    ControlAffineDynamics,
    DoubleIntegrator,
    import_class,
    import_path,
)
from deepra.sets import Set, set_from_config


class Mode(str, enum.Enum):
    """Which variational inequality is solved (docs/reference.md).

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
    # The failure set's boundary (s_F = 0) is failure too: g < 0 there, not g = 0. With
    # false (the authors' convention) a state exactly on a face counts as safe.
    failure_closed: bool = False
    # The value aims at the target shrunk by this much (l = s_T - margin), so that the
    # value's own numerical error on the way in does not cost the deadline; the env still
    # scores the real target (:meth:`in_target`). 0 is the paper's target; avoid mode
    # ignores it with the target.
    target_margin: float = 0.0
    config: Mapping[str, Any] | None = None  # the config it was built from, for metadata

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", Mode(self.mode))
        if not self.horizon > 0:
            raise ValueError(f"horizon must be positive, got {self.horizon}")
        if self.mode is not Mode.AVOID and self.target is None:
            raise ValueError(f"mode {self.mode.value!r} needs a target set")
        margin = _number(self.target_margin, "target_margin")
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"target_margin must be finite and >= 0, got {margin}")
        object.__setattr__(self, "target_margin", margin)

    def to_config(self) -> dict[str, Any]:
        """The problem as plain data, its dynamics named by import path: what files record,
        and what :func:`problem_from_config` rebuilds it from in any process."""
        if self.config is not None:
            # the config as written (its cache keys stay), unless the problem was changed
            # after it was built (dataclasses.replace keeps the old config)
            cfg = _plain(dict(self.config))
            cfg["dynamics"] = canonical_dynamics_config(cfg["dynamics"])
            if _same_problem(problem_from_config(cfg), self):
                return cfg
        cfg = {"dynamics": self.dynamics.to_config()}
        try:
            cfg["target"] = None if self.target is None else self.target.to_config()
            cfg["failure"] = self.failure.to_config()
        except NotImplementedError:
            raise ValueError(
                "the problem's sets cannot be written to a file: give each Set subclass a "
                "to_config (deepra.sets' boxes, unions, intersections and complements have one)"
            ) from None
        cfg["horizon"] = float(self.horizon)
        cfg["mode"] = self.mode.value
        if self.failure_closed:  # absent when false, so older configs keep their cache keys
            cfg["failure_closed"] = True
        if self.target_margin:  # the same
            cfg["target_margin"] = self.target_margin
        return cfg

    def target_function(self, x: Tensor) -> Tensor:
        """The value's ``l(x)``: ``>= 0`` in the target shrunk by ``target_margin``."""
        return self.target.signed_distance(x) - self.target_margin

    def in_target(self, x: Tensor) -> Tensor:
        """Whether ``x`` is in the target itself (what an episode is scored by); never, for
        a problem without one."""
        if self.target is None:
            return torch.zeros(x.shape[:-1], dtype=torch.bool)
        return self.target.signed_distance(x) >= 0

    def safety_function(self, x: Tensor) -> Tensor:
        """``g(x) < 0`` in the failure set (on its boundary too, if ``failure_closed``)."""
        g = -self.failure.signed_distance(x)
        if self.failure_closed:  # one ulp down: g = 0 on a face becomes negative
            g = torch.nextafter(g, torch.full_like(g, -math.inf))
        return g

    def scalar_safety(self, s_failure: float) -> float:
        """``g`` of one state from its failure-set value ``s_F`` (the per-step env path)."""
        g = -s_failure
        return math.nextafter(g, -math.inf) if self.failure_closed else g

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


# Short names for deepra's own systems (``name: cartpole``); any other class is named by
# its import path (``_target_: mypkg.systems.MySystem``) and needs no registering.
DYNAMICS: Mapping[str, type[ControlAffineDynamics]] = MappingProxyType(
    {"cartpole": CartPole, "double_integrator": DoubleIntegrator}
)


def dynamics_class(cfg: Mapping[str, Any]) -> type[ControlAffineDynamics]:
    """The class a dynamics node names: ``_target_`` (an import path) or ``name`` (a short
    name of :data:`DYNAMICS`)."""
    if "_target_" in cfg and "name" in cfg:
        raise ValueError("a dynamics node takes '_target_' (an import path) or 'name', not both")
    if "_target_" in cfg:
        return import_class(cfg["_target_"], ControlAffineDynamics)
    name = cfg.get("name")
    if name not in DYNAMICS:
        raise ValueError(
            f"unknown dynamics {name!r}; give '_target_: <module>.<Class>' (a subclass of "
            f"ControlAffineDynamics) or a name of {sorted(DYNAMICS)}"
        )
    return DYNAMICS[name]


def dynamics_from_config(cfg: Mapping[str, Any]) -> ControlAffineDynamics:
    """``{_target_: pkg.module.Class, <constructor arguments>}`` (or ``name: cartpole``) to a
    dynamics object."""
    cfg = dict(cfg)
    cls = dynamics_class(cfg)
    label = cfg.pop("_target_", None) or cfg.pop("name", None)  # one of them, never both
    sig = inspect.signature(cls.__init__)
    params = set(sig.parameters) - {"self"}
    takes_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values())
    unknown = set(cfg) - params
    if unknown and not takes_any:
        raise ValueError(
            f"unknown key(s) {sorted(unknown)} for dynamics {label!r}; known: {sorted(params)}"
        )
    return cls(**{k: (list(v) if isinstance(v, list | tuple) else v) for k, v in cfg.items()})


def canonical_dynamics_config(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """A dynamics node with its class named by import path (``name: cartpole`` resolved)."""
    cfg = _plain(dict(cfg))
    cls = dynamics_class(cfg)
    cfg.pop("name", None)
    cfg.pop("_target_", None)
    return {"_target_": import_path(cls), **cfg}


def problem_config(problem: ReachAvoidProblem | Mapping[str, Any]) -> dict[str, Any]:
    """The plain config of a problem, or of a problem config (validated by building it)."""
    if isinstance(problem, ReachAvoidProblem):
        return problem.to_config()
    cfg = _plain(dict(problem))
    problem_from_config(cfg)
    return cfg


def problem_key(problem_cfg: ReachAvoidProblem | Mapping[str, Any]) -> dict[str, Any]:
    """The parts of a problem config that define the math (not its label or grid), in one
    form whichever way the dynamics are named, for comparing problems and hashing them.

    deepra's own systems are keyed by their short name (as cache keys were before
    ``_target_``, so existing cache entries and files still match); others by import path.
    """
    if isinstance(problem_cfg, ReachAvoidProblem):
        problem_cfg = problem_cfg.to_config()
    key = {k: v for k, v in _plain(problem_cfg).items() if k not in ("name", "grid")}
    # settings at their defaults are dropped, so configs that name them keep the old keys
    if key.get("failure_closed") is False:
        del key["failure_closed"]
    margin = key.get("target_margin")
    if isinstance(margin, int | float) and not isinstance(margin, bool) and margin == 0:
        del key["target_margin"]
    if isinstance(key.get("dynamics"), Mapping):
        dyn = canonical_dynamics_config(key["dynamics"])
        cls = dynamics_class(dyn)
        short = {v: k for k, v in DYNAMICS.items()}.get(cls)
        if short is not None:
            dyn = {"name": short, **{k: v for k, v in dyn.items() if k != "_target_"}}
        key["dynamics"] = dyn
    return key


_PROBLEM_KEYS = {
    "dynamics",
    "target",
    "failure",
    "horizon",
    "mode",
    "failure_closed",
    "target_margin",
}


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
        part = "target_margin"
        margin = _number(cfg.get("target_margin", 0.0), "target_margin")
        part = "horizon"
        return ReachAvoidProblem(
            dynamics=dyn,
            target=target,
            failure=failure,
            horizon=float(cfg["horizon"]),
            mode=mode,
            failure_closed=_flag(cfg.get("failure_closed", False), "failure_closed"),
            target_margin=margin,
            config=_plain(cfg),
        )
    except (ValueError, TypeError) as e:
        raise ValueError(f"{where}: {part}: {e}") from e


def _flag(value: Any, key: str) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{key} must be true or false, got {value!r}")
    return value


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{key} must be a number, got {value!r}")
    return float(value)


def _same_problem(a: ReachAvoidProblem, b: ReachAvoidProblem) -> bool:
    return (
        a.dynamics.to_config() == b.dynamics.to_config()
        and a.target == b.target
        and a.failure == b.failure
        and a.horizon == b.horizon
        and a.mode is b.mode
        and a.failure_closed == b.failure_closed
        and a.target_margin == b.target_margin
    )


def _plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    return obj
