"""Soft actor-critic (Haarnoja et al. 2018), in the style of pytorch_sac and CleanRL.

One file, read top to bottom:

1. :class:`SACConfig`: the hyperparameters (defaults: pytorch_sac's, which the paper's
   authors used: 2x1024 ReLU networks, lr 1e-4 everywhere, batch 1024, gamma 0.99,
   tau 0.005, critic target updated every 2 updates, initial temperature 0.1 learned,
   target entropy ``-|A|``).
2. :func:`squashed_gaussian_log_prob`: the log-density of ``a = tanh(u)`` (scaled to the
   action box) for ``u ~ N(mu, std)``, by the change of variables.
3. :class:`Actor`: the tanh-squashed Gaussian policy.
4. :class:`Critic`: two Q networks (clipped double Q).
5. :class:`SAC`: the agent: networks, target critic, learnable temperature, optimisers,
   :meth:`SAC.act`, :meth:`SAC.target_q` and one :meth:`SAC.update`.

The bootstrap target is ``r + gamma * (1 - terminated) * (min_i Q'_i(s', a') - alpha log pi(a'|s'))``.
A time-limit end (a truncation) is *not* a termination: the target bootstraps through it,
which is why the replay buffer keeps the two flags apart and the target sees only
``terminated``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

LOG_2 = math.log(2.0)
LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


# --- 1. hyperparameters -------------------------------------------------------------------------
@dataclass(frozen=True)
class SACConfig:
    """SAC hyperparameters; the defaults are pytorch_sac's (docs/reference.md, "SAC")."""

    hidden: tuple[int, ...] = (1024, 1024)  # hidden layer widths of actor and critics (ReLU)
    batch_size: int = 1024
    actor_lr: float = 1e-4
    critic_lr: float = 1e-4
    temperature_lr: float = 1e-4
    betas: tuple[float, float] = (0.9, 0.999)  # Adam, all three optimisers
    gamma: float = 0.99
    tau: float = 0.005  # Polyak rate of the target critic
    target_update_every: int = 2  # updates between target-critic updates
    actor_update_every: int = 1  # updates between actor (and temperature) updates
    init_temperature: float = 0.1
    learn_temperature: bool = True
    target_entropy: float | None = None  # None: -|A|
    log_std_bounds: tuple[float, float] = (-5.0, 2.0)

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> SACConfig:
        """From a plain mapping (the ``agent`` node); unknown keys are a ``ValueError``."""
        known = {f.name for f in fields(cls)}
        unknown = set(cfg) - known
        if unknown:
            raise ValueError(f"unknown key(s) {sorted(unknown)} in agent; known: {sorted(known)}")
        kw = {k: tuple(v) if isinstance(v, list | tuple) else v for k, v in cfg.items()}
        return cls(**kw)

    def __post_init__(self) -> None:
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"agent.hidden must be a non-empty list of widths, got {self.hidden}")
        if self.batch_size < 1:
            raise ValueError(f"agent.batch_size must be >= 1, got {self.batch_size}")
        if not 0 < self.gamma <= 1 or not 0 < self.tau <= 1:
            raise ValueError("agent.gamma and agent.tau must be in (0, 1]")
        if self.target_update_every < 1 or self.actor_update_every < 1:
            raise ValueError("agent.target_update_every and actor_update_every must be >= 1")
        if not self.init_temperature > 0:
            raise ValueError(f"agent.init_temperature must be > 0, got {self.init_temperature}")
        lo, hi = self.log_std_bounds
        if not lo < hi:
            raise ValueError(f"agent.log_std_bounds must be [lo, hi] with lo < hi, got {lo, hi}")


class Batch(NamedTuple):
    """A minibatch of transitions: ``obs (B, n)``, ``action (B, m)``, the rest ``(B,)``."""

    obs: Tensor
    action: Tensor
    reward: Tensor
    next_obs: Tensor
    terminated: Tensor
    truncated: Tensor  # kept for bookkeeping; the target must not use it


# --- 2. the squashed Gaussian -------------------------------------------------------------------
def squashed_gaussian_log_prob(u: Tensor, mu: Tensor, log_std: Tensor, scale: Tensor) -> Tensor:
    """``log p(a)`` for ``a = bias + scale * tanh(u)``, ``u ~ N(mu, exp(log_std))``, summed over
    the action dims.

    Change of variables: ``log p(a) = log N(u) - sum log |da/du|`` with
    ``da/du = scale * (1 - tanh(u)^2)`` and ``log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))``,
    which stays finite where ``tanh(u)`` rounds to +-1.
    """
    gauss = -0.5 * ((u - mu) / log_std.exp()) ** 2 - log_std - LOG_SQRT_2PI
    log_det = 2.0 * (LOG_2 - u - F.softplus(-2.0 * u)) + torch.log(scale)
    return (gauss - log_det).sum(-1)


def mlp(inp: int, hidden: Sequence[int], out: int) -> nn.Sequential:
    """``Linear -> ReLU`` per hidden width, then a linear output; orthogonal weights, zero biases
    (pytorch_sac's initialisation)."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inp, width), nn.ReLU()]
        inp = width
    layers.append(nn.Linear(inp, out))
    net = nn.Sequential(*layers)
    for m in net:
        if isinstance(m, nn.Linear):
            nn.init.orthogonal_(m.weight)
            nn.init.zeros_(m.bias)
    return net


# --- 3. the actor -------------------------------------------------------------------------------
class Actor(nn.Module):
    """``pi(a|s)``: ``a = bias + scale * tanh(u)``, ``u ~ N(mu(s), std(s))``.

    ``log_std`` is squashed into ``log_std_bounds`` with a tanh, as in pytorch_sac.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int],
        log_std_bounds: tuple[float, float],
        action_low: Tensor,
        action_high: Tensor,
    ) -> None:
        super().__init__()
        self.net = mlp(obs_dim, hidden, 2 * act_dim)
        self.log_std_min, self.log_std_max = (float(b) for b in log_std_bounds)
        self.register_buffer("scale", (action_high - action_low) / 2)
        self.register_buffer("bias", (action_high + action_low) / 2)

    def forward(self, obs: Tensor) -> tuple[Tensor, Tensor]:
        """``mu, log_std`` of the pre-squash Gaussian."""
        mu, log_std = self.net(obs).chunk(2, dim=-1)
        span = self.log_std_max - self.log_std_min
        log_std = self.log_std_min + 0.5 * span * (torch.tanh(log_std) + 1)
        return mu, log_std

    def sample(self, obs: Tensor, deterministic: bool = False) -> tuple[Tensor, Tensor]:
        """A reparameterised action and its log-probability ``(B, m), (B,)``.

        ``deterministic`` returns the squashed mean (its log-probability is still the density
        at that action).
        """
        mu, log_std = self(obs)
        u = mu if deterministic else mu + log_std.exp() * torch.randn_like(mu)
        action = self.bias + self.scale * torch.tanh(u)
        return action, squashed_gaussian_log_prob(u, mu, log_std, self.scale)


# --- 4. the critics -----------------------------------------------------------------------------
class Critic(nn.Module):
    """Two independent Q networks on ``[obs, action]`` (clipped double Q)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.q1 = mlp(obs_dim + act_dim, hidden, 1)
        self.q2 = mlp(obs_dim + act_dim, hidden, 1)

    def forward(self, obs: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([obs, action], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)


# --- 5. the agent -------------------------------------------------------------------------------
class SAC:
    """The SAC agent: actor, two critics and their targets, a learnable temperature.

    ``update(batch)`` does one gradient step of the critics and, every
    ``actor_update_every`` updates, one of the actor and the temperature; every
    ``target_update_every`` updates it moves the target critics by ``tau``. It returns the
    losses as detached tensors (converting them costs a sync; the caller does it when it logs).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        action_low: Sequence[float] | float = -1.0,
        action_high: Sequence[float] | float = 1.0,
        device: str | torch.device = "cpu",
    ) -> None:
        self.config = cfg = config or SACConfig()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.device = torch.device(device)
        lo = torch.as_tensor(action_low, dtype=torch.float32).expand(act_dim).clone()
        hi = torch.as_tensor(action_high, dtype=torch.float32).expand(act_dim).clone()
        if not bool((lo < hi).all()):
            raise ValueError(f"action bounds must satisfy low < high, got {lo} and {hi}")

        self.actor = Actor(obs_dim, act_dim, cfg.hidden, cfg.log_std_bounds, lo, hi).to(device)
        self.critic = Critic(obs_dim, act_dim, cfg.hidden).to(device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(
            math.log(cfg.init_temperature), device=self.device, requires_grad=True
        )
        self.target_entropy = (
            -float(act_dim) if cfg.target_entropy is None else float(cfg.target_entropy)
        )
        betas = tuple(cfg.betas)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, betas=betas)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, betas=betas)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.temperature_lr, betas=betas)
        self.updates = 0

    @property
    def alpha(self) -> Tensor:
        """The temperature ``exp(log_alpha)``."""
        return self.log_alpha.exp()

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """One action ``(m,)`` for one observation ``(n,)`` (float64, in the action box)."""
        o = torch.as_tensor(obs, dtype=torch.float32, device=self.device).unsqueeze(0)
        action, _ = self.actor.sample(o, deterministic=deterministic)
        return action[0].cpu().numpy().astype(np.float64)

    @torch.no_grad()
    def target_q(self, reward: Tensor, next_obs: Tensor, terminated: Tensor) -> Tensor:
        """``y = r + gamma (1 - terminated) (min Q'(s', a') - alpha log pi(a'|s'))``, ``a' ~ pi``.

        Truncation does not enter: a time-limit end bootstraps like any other transition.
        """
        next_action, next_logp = self.actor.sample(next_obs)
        q1, q2 = self.critic_target(next_obs, next_action)
        soft_v = torch.min(q1, q2) - self.alpha * next_logp
        return reward + self.config.gamma * (1.0 - terminated) * soft_v

    def update(self, batch: Batch) -> dict[str, Tensor]:
        cfg = self.config
        out: dict[str, Tensor] = {}

        # critics: regress both Q networks onto the soft Bellman target
        y = self.target_q(batch.reward, batch.next_obs, batch.terminated)
        q1, q2 = self.critic(batch.obs, batch.action)
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        out["critic_loss"] = critic_loss.detach()
        out["q"] = q1.detach().mean()

        # actor: maximise min Q - alpha log pi; temperature: drive the entropy to its target
        if self.updates % cfg.actor_update_every == 0:
            action, logp = self.actor.sample(batch.obs)
            self.critic.requires_grad_(False)  # the actor's loss must not train the critics
            aq1, aq2 = self.critic(batch.obs, action)
            self.critic.requires_grad_(True)
            actor_loss = (self.alpha.detach() * logp - torch.min(aq1, aq2)).mean()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            out["actor_loss"] = actor_loss.detach()
            out["entropy"] = -logp.detach().mean()
            if cfg.learn_temperature:
                alpha_loss = (self.alpha * (-logp.detach() - self.target_entropy)).mean()
                self.alpha_opt.zero_grad(set_to_none=True)
                alpha_loss.backward()
                self.alpha_opt.step()
                out["temperature_loss"] = alpha_loss.detach()

        # target critics: Polyak averaging every target_update_every updates
        if self.updates % cfg.target_update_every == 0:
            with torch.no_grad():
                src = list(self.critic.parameters())
                dst = list(self.critic_target.parameters())
                torch._foreach_lerp_(dst, src, cfg.tau)
        out["temperature"] = self.alpha.detach()
        self.updates += 1
        return out

    # --- checkpoints ----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "alpha_opt": self.alpha_opt.state_dict(),
            "updates": self.updates,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        # Optimisers keep the given state tensors (Adam's moments, its step count) and update
        # them in place: copy them, or two agents loaded from one dict would share them.
        self.actor_opt.load_state_dict(copy.deepcopy(state["actor_opt"]))
        self.critic_opt.load_state_dict(copy.deepcopy(state["critic_opt"]))
        self.alpha_opt.load_state_dict(copy.deepcopy(state["alpha_opt"]))
        self.updates = int(state["updates"])
