"""The training loss: residual of the variational inequality the grid solver solves.

With ``t in [-T, 0]`` (``t = 0`` the deadline) and ``V_t = dV/dt`` (``t`` increasing toward the
deadline, so ``V_t = -dV/dtau``), docs/reference.md's inequalities are

* tube: ``0 = min{g - V, max{l - V, V_t + H(x, grad V)}}``,
* set and avoid: ``0 = min{g - V, V_t + H(x, grad V)}``,

with ``H`` the problem dynamics' own Hamiltonian ``max_u min_d grad V . f``. The residual is
the right-hand side; its L1 or L2 mean is the PDE loss. Derivatives come from
:mod:`deepra.neural.derivatives` by the route ``derivatives`` names (autograd's double
backward, or the SIREN's backward or tangent pass by hand, or ``torch.func.jvp``; all exact),
with the graph to the parameters while training, so the loss can be differentiated again.

``boundary: loss`` networks also get DeepReach's boundary loss ``|V(x, 0) - V0(x)|`` with a
weight adapted from the ratio of the two losses' parameter-gradient norms.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import torch
from torch import Tensor, nn

from deepra.neural.derivatives import ROUTES, Derivatives, derivatives
from deepra.neural.model import ValueNetwork, dataclass_from_config, squash
from deepra.problem import Mode, ReachAvoidProblem
from deepra.value import ValueFunction

NORMS = ("l1", "l2")
KINDS = ("residual", "backup")
BACKUP_CONTROLS = ("vertices", "gradient")


@dataclass(frozen=True)
class LossConfig:
    """The ``neural.loss`` config node."""

    norm: str  # l1 | l2, for the PDE and the boundary loss alike
    boundary_weight: float  # initial weight of the boundary loss (boundary: loss only)
    adaptive_weight: bool  # adapt that weight from the gradient-norm ratio
    adaptive_every: int  # iterations between weight updates
    adaptive_momentum: float  # weight <- m weight + (1 - m) ratio
    max_boundary_weight: float  # cap, so a vanishing boundary gradient cannot blow it up
    kind: str = "residual"  # residual: the VI residual | backup: one-step dynamic programming
    backup_dt: float = 0.1  # backup: seconds per backup step
    target_every: int = 200  # backup: iterations between refreshes of the target network
    # backup: the step's control. vertices: the best of the box's vertices and centre by the
    # target's values; gradient: the one the target's gradient picks (argmax grad V . G u),
    # so the value noise is not maximised over (the maximisation bias of fitted value
    # iteration), as Double DQN decouples selection from evaluation
    backup_control: str = "vertices"
    # backup: take each candidate's value as the min of the target and the target before it
    # (one refresh older), a pessimistic pair against the same bias, as TD3's clipped double Q
    pessimistic: bool = False
    # how V's input derivatives are taken (deepra.neural.derivatives; the same numbers up to
    # float rounding): autograd (double backward) | reverse | tangent | jvp
    derivatives: str = "autograd"
    # time marching by causal weights (Wang, Sankaran and Perdikaris, 2022): the batch is cut
    # into causal_bins bins of time-to-go; bin k's loss counts with the weight
    # exp(-causal_eps * (the losses of the bins before it)), so the times near the deadline
    # converge before the later ones are learned on. 0: off (the plain mean)
    causal_eps: float = 0.0
    causal_bins: int = 16
    # a regression on labels y (the distillation phase, the backup loss): each error scaled
    # by eps / (|y| + eps), normalised to mean 1 over the batch, so the loss counts where the
    # sign of V, all the set metrics and the filter use, is decided. 0: off (equal weights)
    level_eps: float = 0.0
    # backup: below this time-to-go (seconds) the labels are the teacher's (the grid solve
    # of curriculum.distill_grid) instead of the one-step target, so the refinement only
    # works where the sets are wide and the teacher's slice at teacher_tau is its terminal
    # condition. 0: the backup target everywhere
    teacher_tau: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.teacher_tau) and self.teacher_tau >= 0):
            raise ValueError(f"loss teacher_tau must be finite and >= 0, got {self.teacher_tau}")
        if self.teacher_tau > 0 and self.kind != "backup":
            raise ValueError("loss teacher_tau > 0 needs loss.kind backup")
        if not (math.isfinite(self.level_eps) and self.level_eps >= 0):
            raise ValueError(f"loss level_eps must be finite and >= 0, got {self.level_eps}")
        if not (math.isfinite(self.causal_eps) and self.causal_eps >= 0) or self.causal_bins < 1:
            raise ValueError(
                f"loss causal_eps must be finite and >= 0 and causal_bins >= 1, got "
                f"{self.causal_eps}, {self.causal_bins}"
            )
        if self.derivatives not in ROUTES:
            raise ValueError(
                f"unknown loss derivatives {self.derivatives!r} (neural.loss.derivatives); "
                f"expected one of {ROUTES}"
            )
        if self.norm not in NORMS:
            raise ValueError(f"unknown loss norm {self.norm!r}; expected one of {NORMS}")
        if self.kind not in KINDS:
            raise ValueError(f"unknown loss kind {self.kind!r}; expected one of {KINDS}")
        if self.backup_control not in BACKUP_CONTROLS:
            raise ValueError(
                f"unknown loss backup_control {self.backup_control!r}; expected one of "
                f"{BACKUP_CONTROLS}"
            )
        if not self.backup_dt > 0 or self.target_every < 1:
            raise ValueError(
                f"loss backup_dt must be > 0 and target_every >= 1, got {self.backup_dt}, "
                f"{self.target_every}"
            )
        if not self.boundary_weight >= 0 or not self.max_boundary_weight > 0:
            raise ValueError("loss boundary_weight must be >= 0 and max_boundary_weight > 0")
        if self.adaptive_every < 1:
            raise ValueError(f"loss adaptive_every must be >= 1, got {self.adaptive_every}")
        if not 0 <= self.adaptive_momentum < 1:
            raise ValueError(
                f"loss adaptive_momentum must be in [0, 1), got {self.adaptive_momentum}"
            )

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> LossConfig:
        return dataclass_from_config(cls, cfg, "neural.loss")

    def to_config(self) -> dict[str, Any]:
        return asdict(self)


def vi_residual(
    mode: Mode, value: Tensor, dvdt: Tensor, ham: Tensor, l: Tensor | None, g: Tensor
) -> Tensor:
    """Right-hand side of the mode's variational inequality (zero for the exact ``V``)."""
    dyn = dvdt + ham
    if Mode(mode) is Mode.TUBE:
        dyn = torch.maximum(l - value, dyn)
    return torch.minimum(g - value, dyn)


def residual(
    problem: ReachAvoidProblem, x: Tensor, d: Derivatives, squash_c: float | None = None
) -> Tensor:
    """The VI residual of ``problem`` at states ``x`` for value and derivatives ``d``
    (with ``l`` and ``g`` squashed by ``squash_c``, see :func:`deepra.neural.model.squash`)."""
    ham = problem.dynamics.hamiltonian(x, d.grad)
    g = squash(problem.safety_function(x), squash_c)
    l = squash(problem.target_function(x), squash_c) if problem.mode is Mode.TUBE else None
    return vi_residual(problem.mode, d.value, d.dvdt, ham, l, g)


def control_vertices(problem: ReachAvoidProblem, like: Tensor) -> Tensor:
    """The control box's vertices and its centre, ``(2^m + 1, m)``: the candidates of the
    backup's maximisation (an affine system's optimal control is bang-bang where the
    switching function is nonzero)."""
    c, r = problem.dynamics.control_box(like)
    m = c.numel()
    signs = torch.tensor(
        [[1.0 if (k >> i) & 1 else -1.0 for i in range(m)] for k in range(2**m)],
        dtype=like.dtype,
        device=like.device,
    )
    return torch.cat([c + signs * r, c.reshape(1, m)])


def backup_target(
    problem: ReachAvoidProblem,
    target: ValueNetwork,
    x: Tensor,
    tau: Tensor,
    dt: float,
    control: str = "vertices",
    older: ValueNetwork | None = None,
    route: str = "autograd",
) -> Tensor:
    """One dynamic-programming step of the mode's value, from the target network.

    ``V(x, tau) = min{g, max{l, max_u min_d V(x', tau - h)}}`` (tube; without ``l`` for set
    and avoid), with ``h = min(dt, tau)`` and ``x'`` the RK4 step of length ``h`` under a
    constant ``u`` (the control box's vertices and centre) and the disturbance that is worst
    for the target's ``grad V`` at ``x`` (``control="gradient"``: only the control that
    gradient picks, see :class:`LossConfig`); with ``older`` (the target before the last
    refresh) each candidate's value is the smaller of the two networks'. At ``tau - h = 0``
    the exact terminal value (squashed like the network's) replaces the network, so the
    boundary condition enters exactly for either parametrisation. ``route`` takes the
    target's gradient (:func:`deepra.neural.derivatives.derivatives`). Unlike the residual, which
    only relates ``V`` to its own derivatives, each refresh of the target carries the
    terminal information ``dt`` further back in time.
    """
    dyn = problem.dynamics
    with torch.no_grad():
        d = derivatives(target, x, -tau, create_graph=False, route=route)
        dist = dyn.optimal_disturbance(x, d.grad.to(x.dtype))
        if control == "gradient":
            candidates = dyn.optimal_control(x, d.grad.to(x.dtype)).unsqueeze(0)
        elif control == "vertices":
            candidates = control_vertices(problem, x).unsqueeze(1).expand(-1, x.shape[0], -1)
        else:
            raise ValueError(
                f"unknown backup control {control!r}; expected one of {BACKUP_CONTROLS}"
            )
    h = torch.minimum(tau, torch.full_like(tau, dt))
    prev = tau - h
    at_end = prev <= 0
    c = target.config.squash
    with torch.no_grad():
        # every candidate in one batch (C, N, .): one network pass instead of C
        k = candidates.shape[0]
        xn = dyn.rk4_step(x.expand(k, *x.shape), candidates, dist, h.unsqueeze(-1))
        prev_k = prev.expand(k, *prev.shape)
        v_next = target(xn, prev_k)
        if older is not None:
            v_next = torch.minimum(v_next, older(xn, prev_k))
        best = torch.where(at_end, target.terminal(xn), v_next).amax(0)
        g = squash(problem.safety_function(x), c)
        if problem.mode is Mode.TUBE:
            best = torch.maximum(best, squash(problem.target_function(x), c))
        return torch.minimum(best, g)


def reduce(r: Tensor, norm: str) -> Tensor:
    """Mean absolute (``l1``) or mean squared (``l2``) residual."""
    if norm == "l1":
        return r.abs().mean()
    if norm == "l2":
        return r.square().mean()
    raise ValueError(f"unknown loss norm {norm!r}; expected one of {NORMS}")


def level_weighted(r: Tensor, y: Tensor, eps: float) -> Tensor:
    """The errors ``r`` of a regression on labels ``y`` scaled by ``eps / (|y| + eps)``,
    normalised to mean 1 over the batch (without gradients through the weights); ``r``
    itself for ``eps = 0``."""
    if eps == 0:
        return r
    w = eps / (y.detach().abs() + eps)
    return r * (w / w.mean())


def label_loss(pred: Tensor, y: Tensor, cfg: LossConfig) -> Tensor:
    """The regression loss of predictions on labels: ``cfg.norm`` of the errors, weighted
    by :func:`level_weighted` with ``cfg.level_eps``."""
    return reduce(level_weighted(pred - y, y, cfg.level_eps), cfg.norm)


def teacher_values(teacher: ValueFunction, x: Tensor, tau: Tensor, c: float | None) -> Tensor:
    """A teacher's values at ``(x, tau)`` as labels: without gradients, squashed like the
    network's (``model.squash``), in ``x``'s dtype (the distillation phase's regression)."""
    with torch.no_grad():
        return squash(teacher.value(x.double(), -tau.double()), c).to(x.dtype)


def causal_reduce(
    r: Tensor, tau: Tensor, horizon: float, norm: str, eps: float, bins: int
) -> tuple[Tensor, Tensor]:
    """The causally weighted loss over ``bins`` equal bins of ``tau`` in ``[0, horizon]``,
    and the weights (``LossConfig.causal_eps``): bin ``k``'s mean error counts with
    ``exp(-eps * sum_{j<k} L_j)``, the weights held constant (no gradient), averaged over the
    bins that hold samples. ``eps = 0`` is the mean of the bins' means."""
    e = r.abs() if norm == "l1" else r.square()
    k = (tau.to(e.dtype) * (bins / horizon)).long().clamp(0, bins - 1)
    sums = e.new_zeros(bins).index_add(0, k, e)
    counts = e.new_zeros(bins).index_add(0, k, torch.ones_like(e))
    per_bin = sums / counts.clamp(min=1)
    before = torch.cumsum(per_bin.detach(), 0) - per_bin.detach()
    w = torch.exp(-eps * before)
    filled = (counts > 0).to(e.dtype)
    return (w * per_bin * filled).sum() / filled.sum().clamp(min=1), w


def grad_norm(loss: Tensor, params: list[nn.Parameter]) -> Tensor:
    """``||d loss / d params||_2`` without touching ``.grad`` (keeps the graph)."""
    grads = torch.autograd.grad(loss, params, retain_graph=True, allow_unused=True)
    sq = [g.square().sum() for g in grads if g is not None]
    return torch.stack(sq).sum().sqrt() if sq else loss.new_zeros(())


class AdaptiveWeight:
    """Boundary-loss weight ``w <- m w + (1 - m) ||grad L_pde|| / ||grad L_bc||``.

    The ratio scales the boundary term so both losses pull on the parameters about equally
    hard (DeepReach's balancing); the moving average keeps it from jumping every update.
    """

    def __init__(self, cfg: LossConfig) -> None:
        self.cfg = cfg
        self.weight = float(cfg.boundary_weight)

    def update(self, iteration: int, pde: Tensor, bc: Tensor, params: list[nn.Parameter]) -> float:
        if self.cfg.adaptive_weight and iteration % self.cfg.adaptive_every == 0:
            g_pde, g_bc = grad_norm(pde, params), grad_norm(bc, params)
            if float(g_bc) > 0:
                ratio = float(g_pde / g_bc)
                m = self.cfg.adaptive_momentum
                self.weight = min(m * self.weight + (1 - m) * ratio, self.cfg.max_boundary_weight)
        return self.weight

    def state_dict(self) -> dict[str, float]:
        return {"weight": self.weight}

    def load_state_dict(self, state: Mapping[str, float]) -> None:
        self.weight = float(state["weight"])
