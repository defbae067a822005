"""SAC pieces: the squashed-Gaussian log-density, the bootstrap target, one update, the config."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch.distributions import Normal, TanhTransform, TransformedDistribution

from deepra.agents import SAC, Actor, Batch, SACConfig, squashed_gaussian_log_prob

SMALL = SACConfig(hidden=(32, 32), batch_size=16)


def test_log_prob_matches_the_change_of_variables_density():
    g = torch.Generator().manual_seed(0)
    mu = torch.randn(500, 3, generator=g, dtype=torch.float64)
    log_std = torch.rand(500, 3, generator=g, dtype=torch.float64) * 3 - 2
    u = mu + log_std.exp() * torch.randn(500, 3, generator=g, dtype=torch.float64)
    ours = squashed_gaussian_log_prob(u, mu, log_std, torch.ones(3, dtype=torch.float64))
    # torch's own change of variables: a = tanh(u), log|da/du| = log(1 - tanh(u)^2)
    ref = TransformedDistribution(Normal(mu, log_std.exp()), [TanhTransform()])
    torch.testing.assert_close(ours, ref.log_prob(torch.tanh(u)).sum(-1), rtol=1e-9, atol=1e-7)
    # and written out by hand for a scaled box: p(a) = N(atanh(a')) / (scale (1 - a'^2))
    scale = torch.tensor([2.0, 0.5, 1.0], dtype=torch.float64)
    a_unit = torch.tanh(u)
    by_hand = (Normal(mu, log_std.exp()).log_prob(u) - torch.log(scale * (1 - a_unit**2))).sum(-1)
    torch.testing.assert_close(squashed_gaussian_log_prob(u, mu, log_std, scale), by_hand)


def test_log_prob_is_finite_where_tanh_saturates():
    u = torch.tensor([[30.0], [-30.0]])
    lp = squashed_gaussian_log_prob(u, torch.zeros(2, 1), torch.zeros(2, 1), torch.ones(1))
    assert torch.isfinite(lp).all()


def test_sampled_actions_follow_the_stated_density():
    """Monte Carlo: a histogram of the actor's samples against exp(log_prob) on a [-2, 2] box."""
    torch.manual_seed(0)
    actor = Actor(3, 1, (16,), (-5.0, 2.0), torch.tensor([-2.0]), torch.tensor([2.0]))
    obs = torch.randn(1, 3).expand(200_000, 3)
    with torch.no_grad():
        a, logp = actor.sample(obs)
    assert float(a.abs().max()) <= 2.0
    edges = np.linspace(-2, 2, 41)
    hist, _ = np.histogram(a[:, 0].numpy(), bins=edges, density=True)
    # the density at bin centres, from log_prob of the deterministic map at those actions
    mu, log_std = actor(obs[:1])
    centres = torch.tensor((edges[:-1] + edges[1:]) / 2, dtype=torch.float32)[:, None]
    u = torch.atanh(centres / 2)
    dens = squashed_gaussian_log_prob(u, mu.detach(), log_std.detach(), actor.scale).exp()
    dens = dens.numpy()
    assert np.all(np.abs(hist - dens) <= 0.02 + 0.05 * dens), np.abs(hist - dens).max()
    # the mean of log p over samples is minus the entropy: compare with the histogram's
    p = np.clip(hist, 1e-12, None)
    entropy_hist = -np.sum(hist * np.log(p) * np.diff(edges))
    assert abs(-float(logp.mean()) - entropy_hist) < 0.05


def _batch(n: int, terminated: float, truncated: float) -> Batch:
    g = torch.Generator().manual_seed(1)
    return Batch(
        obs=torch.randn(n, 5, generator=g),
        action=torch.rand(n, 1, generator=g) * 2 - 1,
        reward=torch.rand(n, generator=g),
        next_obs=torch.randn(n, 5, generator=g),
        terminated=torch.full((n,), terminated),
        truncated=torch.full((n,), truncated),
    )


def test_target_bootstraps_through_truncation_but_not_termination():
    agent = SAC(5, 1, SMALL)
    b = _batch(64, 0.0, 0.0)
    torch.manual_seed(3)
    y_plain = agent.target_q(b.reward, b.next_obs, b.terminated)
    # truncated does not even enter the target
    torch.manual_seed(3)
    y_trunc = agent.target_q(b.reward, b.next_obs, _batch(64, 0.0, 1.0).terminated)
    torch.testing.assert_close(y_trunc, y_plain)
    # terminated: exactly the reward
    y_term = agent.target_q(b.reward, b.next_obs, torch.ones(64))
    torch.testing.assert_close(y_term, b.reward)
    # and without termination: r + gamma (min Q' - alpha log pi), recomputed by hand
    torch.manual_seed(3)
    with torch.no_grad():
        a2, lp2 = agent.actor.sample(b.next_obs)
        q1, q2 = agent.critic_target(b.next_obs, a2)
        expect = b.reward + 0.99 * (torch.min(q1, q2) - 0.1 * lp2)
    torch.testing.assert_close(y_plain, expect)


def test_update_trains_critic_actor_and_temperature_and_lags_the_target():
    torch.manual_seed(0)
    agent = SAC(5, 1, SMALL)
    before = {k: v.clone() for k, v in agent.state_dict()["critic"].items()}
    actor_before = [p.clone() for p in agent.actor.parameters()]
    alpha_before = float(agent.alpha.detach())
    target0 = [p.clone() for p in agent.critic_target.parameters()]
    out = agent.update(_batch(16, 0.0, 1.0))  # update 0: the target moves (0 % 2 == 0)
    assert {"critic_loss", "actor_loss", "temperature_loss", "temperature", "entropy", "q"} <= set(
        out
    )
    assert all(torch.isfinite(v) for v in out.values())
    after = agent.state_dict()["critic"]
    assert any(not torch.equal(before[k], after[k]) for k in before)
    assert any(
        not torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters(), strict=True)
    )
    assert float(agent.alpha.detach()) != alpha_before
    # Polyak: target = (1 - tau) target + tau critic
    for t0, t1, c in zip(
        target0, agent.critic_target.parameters(), agent.critic.parameters(), strict=True
    ):
        torch.testing.assert_close(t1, 0.995 * t0 + 0.005 * c)
    target1 = [p.clone() for p in agent.critic_target.parameters()]
    agent.update(_batch(16, 0.0, 0.0))  # update 1: target_update_every = 2, so it stays
    for a, b in zip(target1, agent.critic_target.parameters(), strict=True):
        assert torch.equal(a, b)


def test_actor_loss_does_not_train_the_critics():
    """The actor's loss must send no gradient into the critics: after one update the critics'
    ``.grad`` is the critic loss's gradient alone. (The optimiser clears ``.grad`` before each
    critic step, so a leak would not move the weights; what it corrupts is the critics'
    gradients, which is what this checks.)"""
    torch.manual_seed(0)
    cfg = SACConfig(hidden=(8,), batch_size=4, critic_lr=0.0)  # lr 0: the critics stay put
    agent = SAC(5, 1, cfg)
    twin = SAC(5, 1, cfg)
    twin.load_state_dict(agent.state_dict())
    b = _batch(4, 0.0, 0.0)
    torch.manual_seed(5)
    agent.update(b)  # update 0: the actor steps too (actor_update_every = 1)
    # the critic loss alone, by hand, with the same draw of a' in the target
    torch.manual_seed(5)
    y = twin.target_q(b.reward, b.next_obs, b.terminated)
    q1, q2 = twin.critic(b.obs, b.action)
    (torch.nn.functional.mse_loss(q1, y) + torch.nn.functional.mse_loss(q2, y)).backward()
    for p, want in zip(agent.critic.parameters(), twin.critic.parameters(), strict=True):
        assert p.grad is not None
        torch.testing.assert_close(p.grad, want.grad, rtol=1e-6, atol=1e-7)
    for a, b_ in zip(agent.critic.parameters(), twin.critic.parameters(), strict=True):
        assert torch.equal(a, b_)  # and lr 0 left the weights where they were


def test_act_is_in_the_action_box():
    agent = SAC(5, 2, SMALL, action_low=[-1.0, 0.0], action_high=[1.0, 3.0])
    for _ in range(20):
        a = agent.act(np.random.default_rng(0).normal(size=5) * 10)
        assert a.shape == (2,) and a.dtype == np.float64
        assert -1 <= a[0] <= 1 and 0 <= a[1] <= 3
    det = agent.act(np.zeros(5), deterministic=True)
    assert np.array_equal(det, agent.act(np.zeros(5), deterministic=True))


def test_state_dict_round_trip():
    torch.manual_seed(0)
    a = SAC(5, 1, SMALL)
    a.update(_batch(16, 0.0, 0.0))
    b = SAC(5, 1, SMALL)
    b.load_state_dict(a.state_dict())
    torch.manual_seed(7)
    out_a = a.update(_batch(16, 0.0, 0.0))
    torch.manual_seed(7)
    out_b = b.update(_batch(16, 0.0, 0.0))
    for k in out_a:
        assert torch.equal(out_a[k], out_b[k]), k


def test_config_rejects_unknown_and_bad_keys():
    assert SACConfig.from_config({"hidden": [64, 64], "batch_size": 8}).hidden == (64, 64)
    with pytest.raises(ValueError, match="unknown key.*'hiden'"):
        SACConfig.from_config({"hiden": [64]})
    with pytest.raises(ValueError, match="gamma"):
        SACConfig(gamma=1.5)
    with pytest.raises(ValueError, match="log_std_bounds"):
        SACConfig(log_std_bounds=(2.0, -5.0))
    assert math.isclose(SAC(5, 3, SMALL).target_entropy, -3.0)
