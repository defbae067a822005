"""Control- and disturbance-affine dynamics ``f(x, u, d) = f0(x) + G(x) u + D(x) d``.

A subclass writes ``f0``, ``G`` and ``D``; everything the solvers and the filter need
(Hamiltonian, optimal control and disturbance, Lax-Friedrichs bounds) is derived here once
from the affine structure and the box input sets, batched over leading dimensions.

Sign convention (docs/reference.md): ``H(x, p) = max_u min_d p . f(x, u, d)``; the control
maximises the value, the disturbance minimises it.
"""

from __future__ import annotations

import importlib
import inspect
import math
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any

import numpy as np
import torch
from torch import Tensor


def _np_stack(xs: Sequence, dim: int = 0) -> np.ndarray:
    # np.array copies same-shape arrays in one call (np.stack costs ~4 us on the filter's
    # numpy batches of candidates); broadcast only when the shapes differ (a constant among
    # arrays), where np.array refuses the ragged list
    try:
        out = np.array(xs)
    except ValueError:
        return np.stack(np.broadcast_arrays(*xs), axis=dim)
    if dim == 0:
        return out
    if dim in (-1, out.ndim - 1):  # a transposed view: the same numbers, no copy
        return out.T if out.ndim == 2 else out.transpose((*range(1, out.ndim), 0))
    return np.moveaxis(out, 0, dim)


class _Point(tuple):
    """One state as Python floats; ``x[..., i]`` is a float, so f0/G/D run on ``math``.

    The filter evaluates a single state every control step, where numpy's per-call overhead
    (about 1 us per operation on 0-d arrays) would dominate; plain floats cost tens of ns.
    """

    __slots__ = ()

    def __getitem__(self, key):  # type: ignore[override]
        if isinstance(key, tuple) and len(key) == 2 and key[0] is Ellipsis:
            key = key[1]
        return tuple.__getitem__(self, key)

    @property
    def shape(self) -> tuple[int]:
        return (len(self),)


def _scalar_stack(xs: Sequence, dim: int = 0) -> np.ndarray:
    return np.array(xs, dtype=np.float64)


# The array functions f0, G and D may use: torch for tensors, numpy for arrays, math for
# one state (see _Point). Writing dynamics with ``ns = xp(x)`` makes all three work.
_NUMPY = SimpleNamespace(
    sin=np.sin, cos=np.cos, stack=_np_stack, zeros_like=np.zeros_like, ones_like=np.ones_like
)
_SCALAR = SimpleNamespace(
    sin=math.sin,
    cos=math.cos,
    stack=_scalar_stack,
    zeros_like=lambda v: 0.0,
    ones_like=lambda v: 1.0,
)


def xp(x: Tensor | np.ndarray) -> SimpleNamespace | object:
    """The array namespace of ``x``: ``torch`` for tensors, numpy or ``math`` shims otherwise."""
    if isinstance(x, Tensor):
        return torch
    return _SCALAR if isinstance(x, _Point) else _NUMPY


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

    def __new__(cls, *args: Any, **kwargs: Any) -> ControlAffineDynamics:
        # the outermost constructor call, so that to_config can name it for any subclass
        # without each one recording its own arguments
        obj = super().__new__(cls)
        obj._init_args = (args, kwargs)
        return obj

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
        self._eye_np = np.eye(self.state_dim, self.disturbance_dim)
        self._scalar_ok = True

    # --- what a subclass writes -------------------------------------------------------
    def f0(self, x: Tensor) -> Tensor:
        """Drift, ``(..., n)``; written with :func:`xp` it also takes numpy arrays."""
        raise NotImplementedError

    def G(self, x: Tensor) -> Tensor:
        """Control matrix, ``(..., n, m)``."""
        raise NotImplementedError

    def f0_and_G(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """``(f0(x), G(x))``; a subclass may override it to share their common terms (the
        filter's numpy RK4 over candidate actions calls it once per stage)."""
        return self.f0(x), self.G(x)

    def D(self, x: Tensor) -> Tensor:
        """Disturbance matrix, ``(..., n, k)``; default: additive on every state."""
        shape = (*x.shape[:-1], self.state_dim, self.disturbance_dim)
        if isinstance(x, _Point):
            return self._eye_np
        if not isinstance(x, Tensor):
            return np.broadcast_to(self._eye_np, shape)
        eye = torch.eye(self.state_dim, self.disturbance_dim, dtype=x.dtype, device=x.device)
        return eye.expand(shape)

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

    def affine_terms(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(f0, G, D)`` at one state ``x`` of shape ``(n,)`` (an array or a sequence of
        floats) as float64 numpy arrays.

        The fast path for per-step use (the filter): subclasses written with :func:`xp` run
        on Python floats; others fall back to torch once and stay there.
        """
        if self._scalar_ok:
            try:
                # tolist: Python floats in one call (a generator of float() costs ~1 us)
                p = _Point(x.tolist() if isinstance(x, np.ndarray) else map(float, x))
                return (
                    np.asarray(self.f0(p), dtype=np.float64),
                    np.asarray(self.G(p), dtype=np.float64),
                    np.asarray(self.D(p), dtype=np.float64),
                )
            except (TypeError, AttributeError):
                self._scalar_ok = False
        xt = torch.as_tensor(np.asarray(x, dtype=np.float64))
        return self.f0(xt).numpy(), self.G(xt).numpy(), self.D(xt).numpy()

    # --- derived ----------------------------------------------------------------------
    def f(self, x: Tensor, u: Tensor, d: Tensor | None = None) -> Tensor:
        """Full vector field ``f0 + G u + D d``."""
        x = self.check_state(x)
        out = self.f0(x) + (self.G(x) @ u.unsqueeze(-1)).squeeze(-1)
        if d is not None:
            out = out + (self.D(x) @ d.unsqueeze(-1)).squeeze(-1)
        return out

    def rk4_step(self, x: Tensor, u: Tensor, d: Tensor | None, dt: float | Tensor) -> Tensor:
        """One RK4 step of length ``dt`` (a number, or ``(..., 1)`` per state) with ``u`` and
        ``d`` held constant (zero-order hold, as a controller applies them), wrapped."""
        k1 = self.f(x, u, d)
        k2 = self.f(x + 0.5 * dt * k1, u, d)
        k3 = self.f(x + 0.5 * dt * k2, u, d)
        k4 = self.f(x + dt * k3, u, d)
        return self.wrap(x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4))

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

    # --- files ------------------------------------------------------------------------
    def to_config(self) -> dict[str, Any]:
        """``{"_target_": import path, <constructor arguments>}``: the call that rebuilds this
        object in any process (:func:`dynamics_from_config`), as saved files record it.

        Only the arguments the object was built with are listed, so defaults stay defaults.
        """
        cls = type(self)
        args, kwargs = getattr(self, "_init_args", ((), {}))
        try:
            bound = inspect.signature(cls.__init__).bind(self, *args, **kwargs)
        except TypeError as e:  # an __init__ that changed its signature after construction
            raise ValueError(f"cannot record how {cls.__qualname__} was built: {e}") from None
        out: dict[str, Any] = {"_target_": import_path(cls)}
        params = inspect.signature(cls.__init__).parameters
        for name, value in list(bound.arguments.items())[1:]:
            if params[name].kind is inspect.Parameter.VAR_POSITIONAL:
                raise ValueError(
                    f"{cls.__qualname__} takes *{name}: give dynamics keyword parameters so "
                    "that files can record them"
                )
            if params[name].kind is inspect.Parameter.VAR_KEYWORD:
                out.update({k: _plain_parameter(v, cls, k) for k, v in value.items()})
            else:
                out[name] = _plain_parameter(value, cls, name)
        return out


def import_path(cls: type) -> str:
    """``module.QualifiedName`` of a class, as ``_target_`` names it."""
    return f"{cls.__module__}.{cls.__qualname__}"


def import_class(path: str, base: type | None = None) -> type:
    """The class at ``path`` (``pkg.module.Class`` or ``pkg.module:Class``), a subclass of
    ``base`` if given; a ``ValueError`` that names the path otherwise."""
    if not isinstance(path, str) or not path.strip():
        raise ValueError(f"_target_ must be an import path such as 'mypkg.MySystem', got {path!r}")
    if ":" in path:
        module_name, _, attr = path.partition(":")
        candidates = [(module_name, attr.split("."))]
    else:
        parts = path.split(".")
        candidates = [(".".join(parts[:i]), parts[i:]) for i in range(len(parts) - 1, 0, -1)]
    error: Exception | None = None
    for module_name, attrs in candidates:
        try:
            obj: Any = importlib.import_module(module_name)
        except ModuleNotFoundError as e:
            # only a missing prefix moves on; a module that fails inside is the user's error
            if e.name is not None and module_name.startswith(e.name):
                error = error or e
                continue
            raise ValueError(
                f"cannot import {path!r}: importing {module_name!r} failed: {e}"
            ) from e
        except Exception as e:  # noqa: BLE001 - whatever the user's module raises on import
            raise ValueError(
                f"cannot import {path!r}: importing {module_name!r} failed: {e}"
            ) from e
        try:
            for a in attrs:
                obj = getattr(obj, a)
        except AttributeError:
            raise ValueError(
                f"cannot import {path!r}: module {module_name!r} has no {'.'.join(attrs)!r}"
            ) from None
        if not isinstance(obj, type) or (base is not None and not issubclass(obj, base)):
            want = f"a subclass of {base.__name__}" if base is not None else "a class"
            raise ValueError(f"{path!r} is not {want}, got {obj!r}")
        return obj
    raise ValueError(
        f"cannot import {path!r}: {error} (is the module that defines it on the Python path?)"
    )


def _plain_parameter(value: Any, cls: type, name: str) -> Any:
    """A constructor argument as YAML/JSON data (tuples and arrays as lists)."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Tensor | np.ndarray):
        return value.tolist()
    if isinstance(value, Sequence):
        return [_plain_parameter(v, cls, name) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain_parameter(v, cls, name) for k, v in value.items()}
    raise ValueError(
        f"{cls.__qualname__} parameter {name!r} = {value!r} is not plain data (numbers, "
        "strings, lists): files cannot record it"
    )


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
        return self._f0(x, *self._trig(x))

    def G(self, x: Tensor) -> Tensor:
        return self._G(*self._trig(x))

    def f0_and_G(self, x: Tensor) -> tuple[Tensor, Tensor]:
        t = self._trig(x)  # once for both: each numpy call on a small batch costs ~0.5 us
        return self._f0(x, *t), self._G(*t)

    def _trig(self, x: Tensor) -> tuple:
        """``(ns, k, sin, cos, den)``: what ``f0`` and ``G`` share; ``k`` holds the constants."""
        ns = xp(x)
        k = self._constants(ns is _NUMPY and x.dtype == np.float64)
        s, c = ns.sin(x[..., 1]), ns.cos(x[..., 1])
        return ns, k, s, c, k.M + k.m * s * s

    def _constants(self, arrays: bool) -> SimpleNamespace:
        """The model's constants, products as Python would fold them (the same numbers); as
        0-d arrays for float64 numpy batches, where numpy takes them ~0.3 us faster per
        operation than Python floats."""
        key = (self.M, self.m, self.l, self.g, self.gear)
        cache = self.__dict__.setdefault("_k_cache", {})
        if arrays not in cache or cache[arrays][0] != key:  # built once (unless changed)
            M, m, l, g, gear = key
            k = dict(M=M, m=m, l=l, g=g, Mmg=(M + m) * g, ml=m * l, gear=gear, neg_gear=-gear)
            wrap = np.array if arrays else float
            cache[arrays] = key, SimpleNamespace(**{n: wrap(v) for n, v in k.items()})
        return cache[arrays][1]

    def _f0(self, x: Tensor, ns, k, s, c, den) -> Tensor:
        xd, thd = x[..., 2], x[..., 3]
        xdd = k.m * s * (k.l * thd * thd - k.g * c) / den
        thdd = (k.Mmg * s - k.ml * thd * thd * s * c) / (k.l * den)
        return ns.stack([xd, thd, xdd, thdd], dim=-1)

    def _G(self, ns, k, s, c, den) -> Tensor:
        z = ns.zeros_like(s)
        col = ns.stack([z, z, k.gear / den, k.neg_gear * c / (k.l * den)], dim=-1)
        return col[..., None]


class DoubleIntegrator(ControlAffineDynamics):
    """``xdot = v, vdot = u (+ d)``, ``|u| <= u_max``: the analytic test system."""

    state_names = ("x", "v")

    def __init__(self, u_max: float = 1.0, disturbance: float = 0.0) -> None:
        if u_max <= 0 or disturbance < 0:
            raise ValueError("DoubleIntegrator needs u_max > 0 and disturbance >= 0")
        super().__init__([-u_max], [u_max], [-disturbance], [disturbance])

    def f0(self, x: Tensor) -> Tensor:
        ns = xp(x)
        return ns.stack([x[..., 1], ns.zeros_like(x[..., 1])], dim=-1)

    def G(self, x: Tensor) -> Tensor:
        ns = xp(x)
        z, o = ns.zeros_like(x[..., 0]), ns.ones_like(x[..., 0])
        return ns.stack([z, o], dim=-1)[..., None]

    def D(self, x: Tensor) -> Tensor:
        return self.G(x)
