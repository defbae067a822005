"""The per-step call and ``filter_batch`` agree state by state, in every branch; and the
filter's settings come from one place (:class:`FilterSettings`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_filter import G2, Affine, FakeValue, _random_cartpole_grid_value

from deepra.config import app_config
from deepra.filter import FilterSettings, SafetyFilter, filter_from_config
from deepra.value import ShiftedValue


def _random_affine_grid_value(seed: int):
    """Two inputs, a non-identity ``D`` and dynamics not written with ``xp`` (the per-step
    path's other RK4 branch), under a rough random grid value."""
    from deepra.grid import Grid, GridValue

    grid = Grid.from_bounds([-2.0, -2.0], [2.0, 2.0], [6, 5])
    rng = np.random.default_rng(seed)
    times = torch.tensor([-1.0, -0.5, 0.0], dtype=torch.float64)
    gv = GridValue(grid, times, torch.tensor(0.3 * rng.standard_normal((3, *grid.shape))))
    return Affine(G2), gv, rng


def _random_spliced_shifted_cartpole_value(seed: int):
    """Table 1's kind of value on the random cartpole grid value: a dense end spliced in
    (:func:`~deepra.grid.value.splice_end`) and shifted by ``delta = 0.05``."""
    from deepra.grid import GridValue
    from deepra.grid.value import splice_end

    dyn, gv, rng = _random_cartpole_grid_value(seed)
    times = torch.linspace(-0.4, 0.0, 9, dtype=torch.float64)
    end = GridValue(gv.grid, times, torch.tensor(rng.standard_normal((9, *gv.grid.shape))))
    return dyn, ShiftedValue(splice_end(gv, end), 0.05), rng


def _random_double_integrator_grid_value(seed: int):
    """One input, ``D = G`` (not additive) and dynamics written with ``xp``: the per-step
    path's numpy pass over all candidates with ``D`` (not the one-input additive RK4)."""
    from deepra.dynamics import DoubleIntegrator
    from deepra.grid import Grid, GridValue

    grid = Grid.from_bounds([-2.0, -2.0], [2.0, 2.0], [7, 6])
    rng = np.random.default_rng(seed)
    times = torch.tensor([-1.0, -0.5, 0.0], dtype=torch.float64)
    gv = GridValue(grid, times, torch.tensor(0.3 * rng.standard_normal((3, *grid.shape))))
    return DoubleIntegrator(disturbance=0.3), gv, rng


CASES = {
    "cartpole, closed form only": (_random_cartpole_grid_value, {"margin": 0.05}),
    "cartpole, lookahead": (_random_cartpole_grid_value, {"margin": 0.05, "lookahead_dt": 0.01}),
    "cartpole, lookahead + fallback, margin band": (
        _random_cartpole_grid_value,
        {"margin": 0.3, "margin_band": 0.5, "lookahead_dt": 0.01, "fallback_candidates": 9},
    ),
    "cartpole, Table 1's settings on a spliced, shifted value": (
        _random_spliced_shifted_cartpole_value,
        {"margin": 0.2, "margin_band": 0.01, "lookahead_dt": 0.01, "fallback_candidates": 21},
    ),
    "double integrator (D = G), lookahead + fallback": (
        _random_double_integrator_grid_value,
        {"margin": 0.3, "lookahead_dt": 0.05, "fallback_candidates": 9},
    ),
    "two inputs, lookahead + fallback": (
        _random_affine_grid_value,
        {"margin": 0.2, "lookahead_dt": 0.05, "fallback_candidates": 7},
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_single_calls_and_the_batch_agree_on_random_states(case):
    make, kwargs = CASES[case]
    dyn, gv, rng = make(11)
    filt = SafetyFilter(dyn, gv, alpha=5.0, **kwargs)
    n = 150
    axes = (gv.base if isinstance(gv, ShiftedValue) else gv).grid.axes
    lo, hi = (np.array([a.lo for a in axes]), np.array([a.hi for a in axes]))
    x = rng.uniform(lo, hi, (n, dyn.state_dim))
    tau = rng.uniform(0, 2 * gv.horizon, n)  # beyond the horizon too
    u_nom = rng.uniform(-1.5, 1.5, (n, dyn.control_dim))
    out = filt.filter_batch(torch.tensor(x), torch.tensor(tau), torch.tensor(u_nom))
    reasons = []
    for i in range(n):
        r = filt(x[i], float(tau[i]), u_nom[i])
        reasons.append(r.reason or "")
        np.testing.assert_allclose(out.action[i].numpy(), r.action, atol=1e-12)
        assert bool(out.intervened[i]) == r.intervened
        assert bool(out.fallback[i]) == r.fallback
        assert float(out.value[i]) == pytest.approx(r.value, abs=1e-12)
        assert float(out.margin[i]) == pytest.approx(r.margin, abs=1e-9)
    # every branch of the configuration ran
    assert out.intervened.any() and (~out.intervened).any() and (~out.fallback).any()
    assert out.fallback.any()
    if "lookahead_dt" in kwargs:
        assert any(s.startswith("lookahead") for s in reasons)
    if "fallback_candidates" in kwargs:
        assert any(s.endswith("(passes)") for s in reasons)
        assert any(s.endswith("best one-step action") for s in reasons)


def test_the_lookahead_moves_actions_the_same_way_on_both_paths():
    dyn, gv, rng = _random_cartpole_grid_value(12)
    plain = SafetyFilter(dyn, gv, margin=0.05)
    ahead = SafetyFilter(dyn, gv, margin=0.05, lookahead_dt=0.01)
    x = torch.tensor(rng.uniform([-1.5, -3, -5, -7], [1.5, 3, 5, 7], (300, 4)))
    tau, u_nom = torch.tensor(rng.uniform(0, 2.0, 300)), torch.tensor(rng.uniform(-1, 1, (300, 1)))
    a0, a1 = plain.filter_batch(x, tau, u_nom), ahead.filter_batch(x, tau, u_nom)
    moved = ((a0.action - a1.action).abs()[:, 0] > 1e-9) & ~a1.fallback & ~a0.fallback
    assert moved.any()  # the check moved QP actions that then passed
    for i in moved.nonzero()[:, 0].tolist():
        r = ahead(x[i].numpy(), float(tau[i]), u_nom[i].numpy())
        assert not r.fallback and r.action[0] == pytest.approx(float(a1.action[i, 0]), abs=1e-12)


# --- FilterSettings ---------------------------------------------------------------------------


@pytest.mark.parametrize("app", ["train_agent", "demo"])
def test_the_apps_filter_nodes_build(app):
    cfg = app_config(app)["filter"]
    s = FilterSettings.from_config(cfg)
    assert s.alpha == cfg["alpha"] and s.margin == cfg["margin"] and s.solver == cfg["solver"]
    dyn, gv, _ = _random_cartpole_grid_value(0)
    filt = filter_from_config(dyn, gv, cfg)
    assert filt.settings == s and filt.lookahead_dt == cfg.get("lookahead_dt")
    assert filt.fallback_candidates == cfg.get("fallback_candidates")


def test_the_rollouts_filter_node_builds_once_per_swept_value():
    cfg = dict(app_config("filter_rollouts")["filter"])
    one = {**cfg, "alpha": cfg["alpha"][0], "margin": cfg["margin"][0]}
    s = FilterSettings.from_config(one)
    dyn, gv, _ = _random_cartpole_grid_value(0)
    # the filter runs on the value it is given; a level is the value's (ShiftedValue)
    assert SafetyFilter.from_settings(s, dyn, gv).value_fn is gv
    shifted = SafetyFilter.from_settings(s, dyn, ShiftedValue(gv, 0.05)).value_fn
    x = torch.zeros(1, 4, dtype=torch.float64)
    torch.testing.assert_close(shifted.value(x, -1.0), gv.value(x, -1.0) - 0.05)
    with pytest.raises(ValueError, match=r"filter\.(alpha|margin) must be a number"):
        FilterSettings.from_config(cfg)  # the sweep's lists are not one filter's settings


BASE = {"alpha": 5.0, "margin": 0.1, "solver": "closed_form"}


@pytest.mark.parametrize(
    "cfg, match",
    [
        ({**BASE, "lookahed_dt": 0.01}, r"unknown key\(s\) \['lookahed_dt'\]"),
        ({"alpha": 5.0, "solver": "auto"}, r"missing \['margin'\]"),
        ({**BASE, "alpha": "five"}, r"filter\.alpha"),
        ({**BASE, "alpha": -1.0}, "alpha must be"),
        ({**BASE, "margin": True}, r"filter\.margin"),
        ({**BASE, "margin": -0.5}, "margin must be"),
        ({**BASE, "margin_band": 0.0}, "margin_band"),
        ({**BASE, "lookahead_dt": -0.01}, "lookahead_dt"),
        ({**BASE, "lookahead_dt": 0.01, "fallback_candidates": 2.5}, "fallback_candidates"),
        ({**BASE, "fallback_candidates": 9}, "needs lookahead_dt"),
        ({**BASE, "solver": "qp"}, "solver"),
        ({**BASE, "value_shift": 0.05}, "value_shift is now value.delta"),
    ],
)
def test_bad_filter_configs_name_the_key(cfg, match):
    with pytest.raises(ValueError, match=match):
        FilterSettings.from_config(cfg)


def test_keyword_arguments_and_settings_make_the_same_filter():
    kwargs = dict(alpha=2.0, margin=0.3, margin_band=0.4, lookahead_dt=0.01, solver="auto")
    a = SafetyFilter(Affine(G2), FakeValue(), **kwargs)
    b = SafetyFilter.from_settings(FilterSettings(**kwargs), Affine(G2), FakeValue())
    assert a.settings == b.settings
    assert (a.margin, a.margin_band, a.lookahead_dt, a.solver) == (0.3, 0.4, 0.01, "closed_form")
    X = np.array([0.1, 0.2])
    ra, rb = a(X, 1.0, np.array([0.2, -0.4])), b(X, 1.0, np.array([0.2, -0.4]))
    np.testing.assert_array_equal(ra.action, rb.action)
