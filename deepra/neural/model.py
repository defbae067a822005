"""SIREN value networks over (normalised state, time-to-go), DeepReach style.

``ValueNetwork(x, tau)`` returns ``V`` for states ``x`` (physical units, ``(..., n)``) and
time-to-go ``tau = -t`` (``(...)``). Two choices shape it (``ModelConfig``):

* ``input``: ``features`` feeds periodic coordinates as ``(sin, cos)`` so ``V`` is periodic
  by construction and every other coordinate mapped to ``[-1, 1]`` from the problem's grid
  bounds; ``raw`` mimics DeepReach: periodic coordinates wrapped to ``[-pi, pi)`` and divided
  by ``angle_margin * pi`` (1.2 in DeepReach), no sin/cos, so ``V`` jumps at the seam.
* ``boundary``: ``construction`` imposes the terminal condition exactly,
  ``V = w(tau) V0(x) + tau * s * NN(x, tau)`` with ``V0 = min(l, g)`` (``g`` for avoid-only)
  and ``s = output_scale``; ``loss`` is DeepReach's original free network ``V = s * NN`` whose
  terminal condition is learned through a boundary loss.

  ``w = 1`` (``terminal_decay: null``) is DeepReach's exact form. Its weakness: every kink of
  ``V0`` (box sets give ridges along the diagonals from their corners) stays in ``V`` at the
  same place for every ``tau``, while the true solution's kinks move, and the smooth network
  cannot cancel a kink. ``terminal_decay: k`` fades the terminal term,
  ``w = exp(-tau / (k T))``, so the network alone carries ``V`` once ``tau >> k T``; ``V(x, 0)``
  is still exactly ``V0``.

``target_scale`` trains on the same problem with its box target measured in units of the box
(:func:`rescaled_target`): the same zero level set, values of order one inside it.

The terminal part ``V0`` is computed in the dtype of ``x`` (float64 callers get the exact
terminal value); only the network itself runs in the model's dtype.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import MISSING, asdict, dataclass, fields, replace
from typing import Any

import torch
from torch import Tensor, nn

from deepra.problem import ReachAvoidProblem
from deepra.sets import Box

INPUTS = ("features", "raw")
BOUNDARIES = ("construction", "loss")
INITS = ("deepreach", "torch")


def dataclass_from_config(cls: type, cfg: Mapping[str, Any] | None, where: str) -> Any:
    """Build a config dataclass, naming unknown and missing keys in a ``ValueError``."""
    cfg = dict(cfg or {})
    known = {f.name for f in fields(cls)}
    unknown = set(cfg) - known
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} in {where}; known: {sorted(known)}")
    # fields with a default may be left out (configs and checkpoints older than the field)
    required = {f.name for f in fields(cls) if f.default is MISSING}
    missing = required - set(cfg)
    if missing:
        raise ValueError(f"{where} is missing key(s) {sorted(missing)}")
    return cls(**cfg)


@dataclass(frozen=True)
class ModelConfig:
    """The network's shape and parametrisation (the ``neural.model`` config node)."""

    width: int  # neurons per sine layer
    depth: int  # number of sine layers (the output layer is linear and extra)
    omega_0: float  # sine frequency factor, sin(omega_0 (W z + b))
    init: str  # deepreach | torch
    input: str  # features | raw
    angle_margin: float  # raw input: periodic coordinates divided by angle_margin * pi
    boundary: str  # construction | loss
    terminal_decay: float | None  # construction: w = exp(-tau / (decay T)); null: w = 1
    output_scale: float  # s in V = w V0 + tau s NN (or V = s NN)
    squash: float | None = None  # c: learn V for l, g mapped through c tanh(. / c); null: raw
    value_cap: float | None = None  # V <- min(V, cap): an exact bound (tube/set: sup l); null: none
    # learn the value of a rescaled box target: "unit" (each side in units of its half-width)
    # or one positive factor per coordinate; same zero level set, see ``rescaled_target``
    target_scale: str | tuple[float, ...] | None = None
    # features input: sinh stretch per coordinate (0: linear), as the grid's stretched axes:
    # a thin target at 0 velocity gets more of the network's [-1, 1] input range
    input_stretch: tuple[float, ...] | None = None
    # V <- min(V, g): the obstacle bound V <= g of every reach-avoid value, exact by
    # construction (ConDR-style), so no loss term needs to teach it
    failure_bound: bool = False
    # time-to-go enters as 2 asinh(s tau / T) / asinh(s) - 1 (null: linear in tau): more of
    # the input range for the first seconds, where the thin sets near the deadline change fast
    time_stretch: float | None = None
    # m fixed random Fourier features of the encoded input z, fed as [z, sin(2 pi B z),
    # cos(2 pi B z)] with B ~ N(0, fourier_scale^2) (Tancik et al. 2020); 0: z alone
    fourier_features: int = 0
    fourier_scale: float = 1.0

    def __post_init__(self) -> None:
        if self.width < 1 or self.depth < 1:
            raise ValueError(f"model width and depth must be >= 1, got {self.width}, {self.depth}")
        if not self.omega_0 > 0:
            raise ValueError(f"model omega_0 must be positive, got {self.omega_0}")
        for name, value, options in (
            ("init", self.init, INITS),
            ("input", self.input, INPUTS),
            ("boundary", self.boundary, BOUNDARIES),
        ):
            if value not in options:
                raise ValueError(f"unknown model {name} {value!r}; expected one of {options}")
        if not self.angle_margin >= 1:
            raise ValueError(f"model angle_margin must be >= 1, got {self.angle_margin}")
        if self.terminal_decay is not None and not self.terminal_decay > 0:
            raise ValueError(
                f"model terminal_decay must be positive or null, got {self.terminal_decay}"
            )
        if not self.output_scale > 0:
            raise ValueError(f"model output_scale must be positive, got {self.output_scale}")
        if self.value_cap is not None and not self.value_cap > 0:
            raise ValueError(f"model value_cap must be positive or null, got {self.value_cap}")
        if self.squash is not None and not self.squash > 0:
            raise ValueError(f"model squash must be positive or null, got {self.squash}")
        if self.time_stretch is not None and not self.time_stretch > 0:
            raise ValueError(
                f"model time_stretch must be positive or null, got {self.time_stretch}"
            )
        if isinstance(self.fourier_features, bool) or not isinstance(self.fourier_features, int):
            raise ValueError(
                f"model fourier_features must be an integer >= 0, got {self.fourier_features!r}"
            )
        if self.fourier_features < 0 or not self.fourier_scale > 0:
            raise ValueError(
                "model fourier_features must be >= 0 and fourier_scale positive, got "
                f"{self.fourier_features} and {self.fourier_scale}"
            )
        if self.target_scale is not None and self.target_scale != "unit":
            scale = _numbers(
                self.target_scale, "target_scale", "null, 'unit' or a list of positive numbers"
            )
            if not scale or not all(v > 0 for v in scale):
                raise ValueError(
                    f"model target_scale entries must be finite and > 0, got {self.target_scale!r}"
                )
            object.__setattr__(self, "target_scale", scale)
        if self.input_stretch is not None:
            stretch = _numbers(
                self.input_stretch, "input_stretch", "null or a list of numbers >= 0"
            )
            if not all(v >= 0 for v in stretch):
                raise ValueError(f"model input_stretch entries must be >= 0, got {list(stretch)}")
            object.__setattr__(self, "input_stretch", stretch)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> ModelConfig:
        return dataclass_from_config(cls, cfg, "neural.model")

    def to_config(self) -> dict[str, Any]:
        cfg = asdict(self)
        for key in ("target_scale", "input_stretch"):
            if isinstance(cfg[key], tuple):
                cfg[key] = list(cfg[key])
        return cfg


def _numbers(value: Any, name: str, expected: str) -> tuple[float, ...]:
    """``value`` as a tuple of finite floats, or a ``ValueError`` naming ``model.name``."""
    try:
        if isinstance(value, str):
            raise TypeError
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"model {name} must be {expected}, got {value!r}") from None
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"model {name} entries must be finite, got {value!r}")
    return out


def rescaled_target(problem: ReachAvoidProblem, scale: str | Sequence[float]) -> ReachAvoidProblem:
    """``problem`` with its box target's face distances multiplied by ``scale`` (``"unit"``:
    ``1 / half-width`` for each constrained coordinate).

    The reach-avoid value's zero level set depends only on where ``l`` and ``g`` are
    non-negative, which a positive rescaling of each face distance leaves alone; what it
    changes is the value's size. On the paper's cartpole ``l`` is capped by the target's
    thinnest side (0.1 in xdot), so the values inside the safe set are hundredths against a
    range of about ten outside it, below the accuracy a network fits to; in units of the
    box the safe values are of order one.
    """
    target = problem.target
    if not isinstance(target, Box):
        raise ValueError(
            f"model target_scale needs a box target, got {type(target).__name__} "
            f"(problem mode {problem.mode.value!r})"
        )
    if scale == "unit":
        factors = [
            1.0 if a is None else 2.0 / (b - a) for a, b in zip(target.lo, target.hi, strict=True)
        ]
    else:
        factors = [float(v) for v in scale]
        if len(factors) != target.dim:
            raise ValueError(
                f"model target_scale needs {target.dim} entries (one per coordinate), "
                f"got {len(factors)}"
            )
    if target.scale is not None:
        factors = [a * b for a, b in zip(factors, target.scale, strict=True)]
    return replace(problem, target=replace(target, scale=tuple(factors)))


def time_feature(u: Tensor, stretch: float | None) -> Tensor:
    """The time column from ``u = tau / T``: ``2 u - 1``, or with ``stretch`` s
    ``2 asinh(s u) / asinh(s) - 1`` (slope ``2 s / asinh(s)`` at the deadline)."""
    if stretch is None:
        return 2 * u - 1
    return 2 * torch.asinh(stretch * u) / math.asinh(stretch) - 1


def time_feature_slope(u: Tensor, stretch: float | None) -> Tensor | float:
    """d :func:`time_feature` / d u."""
    if stretch is None:
        return 2.0
    return 2 * stretch / math.asinh(stretch) * torch.rsqrt((stretch * u) ** 2 + 1)


def squash(v: Tensor, c: float | None) -> Tensor:
    """``c tanh(v / c)`` (identity for ``c = None``).

    Any increasing ``phi`` with ``phi(0) = 0`` maps the value of ``(l, g)`` to the value of
    ``(phi(l), phi(g))`` exactly: max and min commute with ``phi``, and the Hamiltonian is
    positively homogeneous in ``grad V``, so ``phi(V)`` solves the same variational
    inequality. Its zero level set, all the filter and the set metrics use, is unchanged. The
    squash keeps the values the network must fit within ``(-c, c)``: on the paper's cartpole
    the true ``V`` spans ``[-10, 0.1]``, and errors of a tenth of that range swamp the whole
    positive part.
    """
    return v if c is None else c * torch.tanh(v / c)


class Siren(nn.Module):
    """``depth`` sine layers of ``width`` and a linear output.

    ``init='deepreach'``: first layer ``U(+-1/n_in)``, every later layer (the output too)
    ``U(+-sqrt(6/n_in)/omega_0)``, so pre-activations stay of order one through the stack.
    """

    def __init__(self, in_features: int, width: int, depth: int, omega_0: float, init: str) -> None:
        super().__init__()
        self.omega_0 = float(omega_0)
        sizes = [in_features] + [width] * depth
        self.hidden = nn.ModuleList(
            nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:], strict=True)
        )
        self.out = nn.Linear(width, 1)
        if init == "deepreach":
            with torch.no_grad():
                for k, layer in enumerate([*self.hidden, self.out]):
                    n_in = layer.in_features
                    bound = 1.0 / n_in if k == 0 else math.sqrt(6.0 / n_in) / self.omega_0
                    layer.weight.uniform_(-bound, bound)
                    # biases keep torch's U(+-1/sqrt(n_in)): a phase spread for the sines

    def forward(self, z: Tensor) -> Tensor:
        for layer in self.hidden:
            z = torch.sin(self.omega_0 * layer(z))
        return self.out(z).squeeze(-1)


class ValueNetwork(nn.Module):
    """``V(x, tau)`` for one reach-avoid problem (see the module docstring).

    ``lo``/``hi`` are the bounds used to normalise the non-periodic coordinates (the
    problem's grid bounds); they are buffers, so they travel with the state dict.
    """

    def __init__(
        self,
        problem: ReachAvoidProblem,
        config: ModelConfig,
        lo: Sequence[float],
        hi: Sequence[float],
    ) -> None:
        super().__init__()
        n = problem.dynamics.state_dim
        if len(lo) != n or len(hi) != n:
            raise ValueError(f"normalisation bounds need {n} entries, got {len(lo)} and {len(hi)}")
        lo_t = torch.as_tensor([float(v) for v in lo], dtype=torch.float64)
        hi_t = torch.as_tensor([float(v) for v in hi], dtype=torch.float64)
        if not bool((hi_t > lo_t).all()):
            raise ValueError(
                f"normalisation bounds need lo < hi, got {lo_t.tolist()}, {hi_t.tolist()}"
            )
        # the problem the network learns (and its losses use): the given one, or one with
        # the same sets whose target distance is rescaled (``config.target_scale``)
        if config.target_scale is not None:
            problem = rescaled_target(problem, config.target_scale)
        self.problem = problem
        self.config = config
        self.state_dim = n
        self.horizon = float(problem.horizon)
        self.periodic = tuple(problem.dynamics.periodic_dims)
        self.plain = tuple(i for i in range(n) if i not in self.periodic)
        self.register_buffer("centre", (hi_t + lo_t) / 2)
        self.register_buffer("half_width", (hi_t - lo_t) / 2)
        if config.input == "features":
            n_in = len(self.plain) + 2 * len(self.periodic) + 1
        else:
            n_in = n + 1
        stretch = config.input_stretch
        if stretch is not None and (len(stretch) != n or config.input != "features"):
            raise ValueError(
                f"model input_stretch needs input 'features' and {n} entries (one per "
                f"coordinate; periodic ones ignored), got {len(stretch)} with input {config.input!r}"
            )
        self.stretch = None if stretch is None else tuple(float(v) for v in stretch)
        if config.fourier_features:
            # drawn from torch's global generator (seeded by the trainer), kept in the state dict
            b = torch.randn(config.fourier_features, n_in, dtype=torch.float64)
            self.register_buffer("fourier_b", 2 * math.pi * config.fourier_scale * b)
            n_in += 2 * config.fourier_features
        self.net = Siren(n_in, config.width, config.depth, config.omega_0, config.init)

    @property
    def dtype(self) -> torch.dtype:
        return self.net.out.weight.dtype

    @property
    def device(self) -> torch.device:
        return self.net.out.weight.device

    def encode(self, x: Tensor, tau: Tensor) -> Tensor:
        """Network input ``(..., n_in)`` in the model's dtype; time enters as ``2 tau/T - 1``."""
        dt = self.dtype
        x = x.to(dt)
        centre, half = self.centre.to(dt), self.half_width.to(dt)
        cols = []
        if self.config.input == "features":
            for i in self.plain:
                z = (x[..., i] - centre[i]) / half[i]
                # a grid axis of stretch b centred in the bounds puts its nodes at
                # x = c + h sinh(b z / 2) / sinh(b / 2), z uniform in [-1, 1]: invert that
                s = 0.0 if self.stretch is None else self.stretch[i] / 2
                if s > 0:
                    z = torch.asinh(z * math.sinh(s)) / s
                cols.append(z)
            for i in self.periodic:
                cols += [torch.sin(x[..., i]), torch.cos(x[..., i])]
        else:
            for i in range(self.state_dim):
                if i in self.periodic:
                    # wrap (slope 1, so autograd sees d/dx = 1/(margin pi)) like DeepReach's
                    # evaluation-time wrapping; the network never sees the other branches
                    w = torch.remainder(x[..., i] + math.pi, 2 * math.pi) - math.pi
                    cols.append(w / (self.config.angle_margin * math.pi))
                else:
                    cols.append((x[..., i] - centre[i]) / half[i])
        cols.append(time_feature(tau.to(dt) / self.horizon, self.config.time_stretch))
        return self.fourier(torch.stack(cols, dim=-1))

    def fourier(self, z: Tensor, jac: Tensor | None = None) -> Tensor | tuple[Tensor, Tensor]:
        """``[z, sin(B z), cos(B z)]`` with ``model.fourier_b`` (``z`` itself without
        Fourier features). With ``jac`` (``(N, n + 1, n_in)``, d z / d (x, tau)) the pair
        ``(features, their Jacobian)``."""
        if not self.config.fourier_features:
            return z if jac is None else (z, jac)
        b = self.fourier_b.to(z.dtype)
        phase = z @ b.T
        sin, cos = torch.sin(phase), torch.cos(phase)
        out = torch.cat([z, sin, cos], dim=-1)
        if jac is None:
            return out
        dphase = jac @ b.T  # (N, n + 1, m)
        djac = torch.cat([jac, cos.unsqueeze(-2) * dphase, -sin.unsqueeze(-2) * dphase], dim=-1)
        return out, djac

    def terminal(self, x: Tensor) -> Tensor:
        """``V(x, 0)``: ``min(l, g)``, or ``g`` for avoid-only (in ``x``'s dtype), squashed."""
        return squash(self.problem.terminal_value(x), self.config.squash)

    @property
    def cap(self) -> float | None:
        """The upper bound on ``V`` (squashed like the values), or None."""
        c = self.config.value_cap
        if c is None or self.config.squash is None:
            return c
        return self.config.squash * math.tanh(c / self.config.squash)

    def forward(self, x: Tensor, tau: Tensor) -> Tensor:
        out = self.config.output_scale * self.net(self.encode(x, tau)).to(x.dtype)
        if self.config.boundary == "construction":
            tau = tau.to(x.dtype)
            v0 = self.terminal(x)
            if self.config.terminal_decay is not None:
                v0 = v0 * torch.exp(-tau / (self.config.terminal_decay * self.horizon))
            out = v0 + tau * out
        if self.config.failure_bound:
            out = torch.minimum(out, squash(self.problem.safety_function(x), self.config.squash))
        if self.cap is not None:
            # a tube or set value never exceeds sup l; without the cap the backup's max over
            # u inflates errors upward (the maximisation bias of fitted value iteration)
            out = torch.clamp(out, max=self.cap)
        return out
