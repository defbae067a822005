"""Scenario certification: rollouts of a value's optimal control and the level ``delta``.

The truth is a fine grid solution of the double integrator (its level set matches the
analytic one to a tenth of a cell, tests/grid/test_solver.py): from states the grid calls
clearly unsafe no control can succeed, so every rollout there must be a violation, and the
grid's own optimal control must succeed from states it calls clearly safe. An optimistic
value (the grid plus a constant) must be pulled back by about that constant.
"""

from __future__ import annotations

import math

import pytest
import torch
from scipy import stats

from deepra.grid import Grid, solve
from deepra.grid.solver import SolverSettings
from deepra.neural.certify import certify, simulate_optimal, violation_bound
from deepra.problem import problem_from_config
from deepra.value import ShiftedValue

DI = {
    "name": "double_integrator",
    "dynamics": {"name": "double_integrator", "u_max": 1.0, "disturbance": 0.1},
    "target": {"type": "box", "lo": [-0.25, -0.25], "hi": [0.25, 0.25]},
    "failure": {
        "type": "complement",
        "set": {"type": "box", "lo": [-1.0, None], "hi": [1.0, None]},
    },
    "horizon": 2.0,
    "mode": "tube",
}
LO, HI = [-1.2, -2.0], [1.2, 2.0]


@pytest.fixture(scope="module")
def di():
    problem = problem_from_config(DI)
    grid = Grid.from_bounds([-1.5, -2.5], [1.5, 2.5], [121, 121])
    times = torch.linspace(-2.0, 0.0, 41, dtype=torch.float64)
    settings = SolverSettings(compile=False, device="cpu", dtype="float64")
    return problem, solve(problem, grid, times, settings, progress=False)


def test_violation_bound_is_clopper_pearson():
    # k = 0 has the closed form (1 - eps)^n = beta
    assert violation_bound(0, 1000, 1e-3) == pytest.approx(1 - 1e-3 ** (1 / 1000), rel=1e-9)
    eps = violation_bound(3, 500, 0.01)
    assert stats.binom.cdf(3, 500, eps) == pytest.approx(0.01, rel=1e-6)
    assert violation_bound(5, 5, 0.1) == 1.0
    with pytest.raises(ValueError, match="beta"):
        violation_bound(0, 10, 1.5)
    with pytest.raises(ValueError, match="k <= n"):
        violation_bound(11, 10, 0.1)


def test_rollouts_agree_with_the_grid_truth(di, one_thread):
    problem, gv = di
    gen = torch.Generator().manual_seed(0)
    x = torch.tensor(LO, dtype=torch.float64) + torch.tensor(
        [HI[0] - LO[0], HI[1] - LO[1]], dtype=torch.float64
    ) * torch.rand(4000, 2, generator=gen, dtype=torch.float64)
    t0 = -2.0
    v = gv.value(x, t0)
    out = simulate_optimal(gv, problem, x, t0, dt=0.01, disturbance="worst")
    unsafe, safe = v < -0.05, v > 0.05
    assert int(unsafe.sum()) > 500 and int(safe.sum()) > 200
    # no control beats the worst disturbance from a truly unsafe state
    assert bool(out.violated[unsafe].all())
    # the grid's own optimal control succeeds from clearly safe states
    assert float(out.violated[safe].double().mean()) < 0.02
    # the realised cost cannot exceed the value (V is the best achievable outcome)
    assert float((out.cost - v).max()) < 0.05
    # failed and reached are consistent with the cost
    assert not bool((out.failed & out.reached).any())
    assert bool((out.reached == (out.cost >= 0)).all())


def test_simulate_checks_its_inputs(di):
    problem, gv = di
    with pytest.raises(ValueError, match=r"shape \(N, 2\)"):
        simulate_optimal(gv, problem, torch.zeros(3), -1.0)
    with pytest.raises(ValueError, match="<= 0"):
        simulate_optimal(gv, problem, torch.zeros(3, 2), 0.5)
    with pytest.raises(ValueError, match="disturbance"):
        simulate_optimal(gv, problem, torch.zeros(3, 2), -1.0, disturbance="nasty")


def test_an_optimistic_value_is_pulled_back(di, one_thread):
    problem, gv = di
    optimistic = ShiftedValue(gv, -0.3)  # V + 0.3: calls unsafe states safe
    times = [-2.0, -1.5, -1.0, -0.5]
    cert = certify(
        optimistic,
        problem,
        LO,
        HI,
        times,
        n_calibrate=1500,
        n_verify=1000,
        beta=1e-3,
        truth=gv,
        n_volume=20000,
    )
    # states with V_true just below 0 violate, so delta must come up to about 0.3
    assert 0.2 < cert.delta < 0.36, cert
    assert cert.calibration_violations > 50
    assert cert.verify_violations <= 10
    assert cert.eps == pytest.approx(violation_bound(cert.verify_violations, 1000, 1e-3))
    assert cert.eps < 0.03
    assert cert.false_safe < 0.01
    assert 0.5 < cert.true_safe_kept <= 1.0
    assert cert.learned_share < cert.learned_share_at_zero


def test_certify_refuses_bad_times_and_an_empty_set(di):
    problem, gv = di
    with pytest.raises(ValueError, match="times"):
        certify(gv, problem, LO, HI, times=[0.5])
    with pytest.raises(RuntimeError, match="empty"):
        certify(
            ShiftedValue(gv, 100.0),
            problem,
            LO,
            HI,
            [-1.0],
            n_calibrate=10,
            n_verify=10,
            max_draws=300_000,
        )
    assert math.isfinite(violation_bound(0, 10, 0.5))


def test_safety_criterion_counts_only_failures(di, one_thread):
    problem, gv = di
    optimistic = ShiftedValue(gv, -0.3)
    kw = dict(times=[-2.0, -1.0], n_calibrate=800, n_verify=500, truth=gv, n_volume=5000)
    both = certify(optimistic, problem, LO, HI, **kw)
    safety = certify(optimistic, problem, LO, HI, criterion="safety", **kw)
    assert safety.criterion == "safety" and both.criterion == "reach_avoid"
    # failures are a subset of violations, so the safety level is never higher
    assert safety.delta <= both.delta
    assert safety.calibration_violations == safety.calibration_failures
    assert both.calibration_violations == both.calibration_failures + both.calibration_misses
    with pytest.raises(ValueError, match="criterion"):
        certify(gv, problem, LO, HI, [-1.0], criterion="comfort")
