"""The grid solver against analytic answers and against hj_reachability.

Analytic cases (double integrator ``xdot = v, vdot = u + d``, ``|u| <= 1``):

* Reach tube, target ``x >= 1``, no failure to speak of, horizon ``tau``: with ``u = +1``
  the largest position reached by time ``s`` is ``x + v s + s^2/2``, convex in ``s``, so
  ``V = max(x - 1, x + v tau + tau^2/2 - 1)`` (it satisfies ``V_tau = V_x v + |V_v|`` where
  the second branch is active, and the tube's ``max(V, l)`` elsewhere). The zero level set
  for ``x < 1`` is ``x = 1 - max(0, v tau + tau^2/2)``: a straight line with a corner at
  ``v = -tau/2`` where it meets ``x = 1``.
* Reach-avoid tube with a speed limit (failure ``v > vbar``): the fastest way to the right
  accelerates until ``v = vbar`` and then coasts, so the boundary for ``v <= vbar`` is
  ``x = 1 - d(v)``, ``d = v s1 + s1^2/2 + vbar (tau - s1)``, ``s1 = clip(vbar - v, 0, tau)``.
* Avoid only, keep ``|x| <= 1`` against ``|d| <= 0.2``: braking at ``a = 1 - 0.2`` stops
  within ``v^2 / (2a)``, so the boundary is ``x = 1 - v^2/(2a)`` for ``v > 0`` (horizon
  longer than any stopping time in the region measured).

hj_reachability cross-checks solve the same problem on the same grid with the same scheme
(WENO5 + TVD-RK3, Lax-Friedrichs with the per-node bound, CFL 0.75, same postprocessing).
"""

from __future__ import annotations

import math
import warnings

import jax
import numpy as np
import pytest
import torch

jax.config.update("jax_enable_x64", True)  # hj in float64: the reference must be the tight one


from deepra.crosscheck import HJCartPole, HJDoubleIntegrator, hj_solve  # noqa: E402
from deepra.dynamics import CartPole, ControlAffineDynamics, DoubleIntegrator  # noqa: E402
from deepra.grid import Grid, SolverSettings, solve  # noqa: E402
from deepra.problem import ReachAvoidProblem  # noqa: E402
from deepra.sets import Box, Complement, Union  # noqa: E402

PI = math.pi
F64 = dict(compile=False, dtype="float64", device="cpu")


def settings(accuracy="very_high", **kw):
    return SolverSettings.with_accuracy(accuracy, **{**F64, **kw})


# --- level-set helpers ------------------------------------------------------------------------
def crossing_along_x(V, xs, j, rising=True):
    """x where V[:, j] crosses zero (linear interpolation): the first rising / last falling one."""
    col = V[:, j]
    if rising:
        idx = np.where((col[:-1] < 0) & (col[1:] >= 0))[0]
        i = idx[0]
    else:
        idx = np.where((col[:-1] >= 0) & (col[1:] < 0))[0]
        i = idx[-1]
    return xs[i] - col[i] * (xs[i + 1] - xs[i]) / (col[i + 1] - col[i])


def level_set_errors(V, grid, exact_x, v_range, rising=True):
    xs, vs = (c.numpy() for c in grid.coordinate_vectors())
    js = [j for j, v in enumerate(vs) if v_range[0] <= v <= v_range[1]]
    return np.array([crossing_along_x(V, xs, j, rising) - exact_x(vs[j]) for j in js]), vs[js]


def observed_orders(errs):
    return [math.log2(errs[i] / errs[i + 1]) for i in range(len(errs) - 1)]


def fmt(xs):
    return "[" + ", ".join(f"{float(x):.3g}" for x in xs) + "]"


# --- analytic reach tube ----------------------------------------------------------------------
TAU = 1.0
BIG = 1e3


def tube_problem(dynamics=None):
    return ReachAvoidProblem(
        dynamics or DoubleIntegrator(1.0),
        Box((1.0, None), (BIG, None)),  # l = x - 1 on the grid
        Complement(Box((-100.0, -100.0), (100.0, 100.0))),  # g ~ 100: never active
        TAU,
        "tube",
    )


def tube_boundary(v):
    return 1 - np.maximum(0.0, v * TAU + TAU**2 / 2)


def tube_value(x, v):
    return np.maximum(x - 1, x + v * TAU + TAU**2 / 2 - 1)


def test_tube_formula_is_right_by_simulation():
    """Brute-force check of the analytic answer: no bang-bang control beats u = +1."""
    rng = np.random.default_rng(0)
    x0, v0 = rng.uniform(-2, 1, 200), rng.uniform(-2, 2, 200)
    steps = 200
    dt = TAU / steps
    best = np.full(200, -np.inf)
    for trial in range(60):
        # piecewise-constant controls with up to 3 switches, plus the constant ones
        if trial == 0:
            u = np.ones((200, steps))
        elif trial == 1:
            u = -np.ones((200, steps))
        else:
            switches = np.sort(rng.integers(0, steps, (200, 3)), 1)
            k = np.arange(steps)
            u = rng.choice([-1.0, 1.0], (200, 1)) * (-1.0) ** (
                (k[None, :, None] >= switches[:, None, :]).sum(-1)
            )
        x, v, reached = x0.copy(), v0.copy(), x0 - 1
        for s in range(steps):  # exact integration of a constant control over dt
            x, v = x + v * dt + u[:, s] * dt**2 / 2, v + u[:, s] * dt
            reached = np.maximum(reached, x - 1)
        best = np.maximum(best, reached)
        if trial == 0:
            np.testing.assert_allclose(reached, tube_value(x0, v0), atol=1e-9)
    assert (best <= tube_value(x0, v0) + 1e-9).all()


def test_double_integrator_tube_matches_the_analytic_boundary():
    """Zero level set vs the analytic line-with-a-corner, at 41, 81, 161 nodes per axis.

    v in [-2.5, 2.5] puts the corner (v = -tau/2) on a node at every resolution, so the
    measurements are self-similar. Away from the grid edges means v <= 1.2 (the top edge
    at 2.5 reaches down to 2.5 - tau along the characteristics) and x* >= -2.
    """
    maxes, means, smooth = [], [], []
    for n in (41, 81, 161):
        grid = Grid.from_bounds([-3.0, -2.5], [3.0, 2.5], [n, n])
        gv = solve(tube_problem(), grid, [-TAU, 0.0], settings(), progress=False)
        V = gv.values[0].numpy()
        err, vs = level_set_errors(V, grid, tube_boundary, (-2.0, 1.2))
        h = 6.0 / (n - 1)
        assert np.abs(err).max() < 0.1 * h, f"n={n}: level set off by {np.abs(err).max():.2e}"
        maxes.append(np.abs(err).max())
        means.append(np.abs(err).mean())
        smooth.append(np.abs(err[(vs > -0.2)]).max())  # away from the corner: V is linear
        # where v < -tau/2 the answer is the target itself, V = x - 1, to rounding
        X, Vv = (s.numpy() for s in grid.states().unbind(-1))
        below = Vv < -TAU / 2 - 0.3
        np.testing.assert_allclose(V[below], (X - 1)[below], atol=1e-9)
    o_max, o_mean = observed_orders(maxes), observed_orders(means)
    print(
        f"\nDI tube WENO5 level-set error: max {fmt(maxes)} (orders {fmt(o_max)}), mean {fmt(means)} (orders {fmt(o_mean)}), away from the corner {fmt(smooth)}"
    )
    # the corner limits the max error to first order; the mean converges at second order
    assert all(o > 0.8 for o in o_max), o_max
    assert all(o > 1.6 for o in o_mean), o_mean
    assert smooth[1] < 1e-4 and smooth[2] < smooth[1] / 4


def test_double_integrator_tube_first_order_scheme_converges_at_first_order():
    errs = []
    for n in (41, 81, 161):
        grid = Grid.from_bounds([-3.0, -2.5], [3.0, 2.5], [n, n])
        gv = solve(tube_problem(), grid, [-TAU, 0.0], settings("low"), progress=False)
        err, _ = level_set_errors(gv.values[0].numpy(), grid, tube_boundary, (-2.0, 1.2))
        errs.append(np.abs(err).max())
    orders = observed_orders(errs)
    print(f"\nDI tube first order: level-set error {fmt(errs)}, orders {fmt(orders)}")
    assert all(0.8 < o < 1.3 for o in orders), orders


@pytest.mark.parametrize("dissipation", ["local", "global"])
@pytest.mark.parametrize("accuracy", ["medium", "high"])
def test_other_schemes_and_global_dissipation_are_close(accuracy, dissipation):
    grid = Grid.from_bounds([-3.0, -2.5], [3.0, 2.5], [81, 81])
    gv = solve(
        tube_problem(),
        grid,
        [-TAU, 0.0],
        settings(accuracy, dissipation=dissipation),
        progress=False,
    )
    err, _ = level_set_errors(gv.values[0].numpy(), grid, tube_boundary, (-2.0, 1.2))
    assert np.abs(err).max() < 0.02


def test_intermediate_output_times_match_the_analytic_value():
    """Every requested slice is the solution at that time (V linear where measured)."""
    grid = Grid.from_bounds([-3.0, -2.5], [3.0, 2.5], [41, 41])
    times = [0.0, -0.25, -1.0, -0.5, -0.25]  # unsorted, with a duplicate
    gv = solve(tube_problem(), grid, times, settings(), progress=False)
    assert gv.times.tolist() == [-1.0, -0.5, -0.25, 0.0]
    X, Vv = (s.numpy() for s in grid.states().unbind(-1))
    for k, t in enumerate(gv.times.tolist()):
        tau = -t
        exact = np.maximum(X - 1, X + Vv * tau + tau**2 / 2 - 1)
        region = (Vv > -tau / 2 + 0.8) & (Vv < 1.2) & (np.abs(X) < 2.5)
        np.testing.assert_allclose(gv.values[k].numpy()[region], exact[region], atol=1e-4)
    # t = 0 is the terminal value itself
    np.testing.assert_allclose(gv.values[-1].numpy(), np.minimum(X - 1, BIG - X), atol=1e-12)


# --- analytic reach-avoid with a speed limit --------------------------------------------------
VBAR = 0.5


def speed_limit_boundary(v):
    s1 = np.clip(VBAR - v, 0.0, TAU)
    return 1 - np.maximum(0.0, v * s1 + s1**2 / 2 + VBAR * (TAU - s1))


def test_double_integrator_reach_avoid_speed_limit():
    prob = ReachAvoidProblem(
        DoubleIntegrator(1.0),
        Box((1.0, None), (BIG, None)),
        Box((None, VBAR), (None, BIG)),
        TAU,
        "tube",
    )
    errs = []
    for n in (41, 81, 161):
        grid = Grid.from_bounds([-3.0, -2.5], [3.0, 2.5], [n, n])
        V = solve(prob, grid, [-TAU, 0.0], settings(), progress=False).values[0].numpy()
        xs, vs = (c.numpy() for c in grid.coordinate_vectors())
        assert (V[:, vs > VBAR] < 0).all()  # already too fast: failed
        err, _ = level_set_errors(V, grid, speed_limit_boundary, (-0.45, 0.45))
        assert (err > -0.01 * (6 / (n - 1))).all(), "numerical safe set should not stick out"
        errs.append(np.abs(err).max())
    orders = observed_orders(errs)
    print(f"\nDI reach-avoid speed limit: level-set error {fmt(errs)}, orders {fmt(orders)}")
    # state-constrained optimal paths slide along v = vbar: slower than the free problem
    # (observed here: 0.077, 0.054, 0.032, orders 0.53 then 0.76)
    assert errs[-1] < 0.04 and all(o > 0.4 for o in orders), (errs, orders)


# --- analytic avoid -----------------------------------------------------------------------------
def test_double_integrator_avoid_braking_parabola():
    a = 1.0 - 0.2
    prob = ReachAvoidProblem(
        DoubleIntegrator(1.0, 0.2), None, Complement(Box((-1.0, None), (1.0, None))), 2.0, "avoid"
    )
    errs = []
    for n in (41, 81, 161):
        grid = Grid.from_bounds([-2.0, -2.0], [2.0, 2.0], [n, n])
        V = solve(prob, grid, [-2.0, 0.0], settings(), progress=False).values[0].numpy()
        err, _ = level_set_errors(V, grid, lambda v: 1 - v**2 / (2 * a), (0.1, 1.2), rising=False)
        # the mirror image for v < 0 (left wall)
        err_l, _ = level_set_errors(
            V, grid, lambda v: -1 + v**2 / (2 * a), (-1.2, -0.1), rising=True
        )
        errs.append(max(np.abs(err).max(), np.abs(err_l).max()))
        assert (err < 1e-9).all(), "the numerical safe set lies inside the true one"
    orders = observed_orders(errs)
    print(f"\nDI avoid braking parabola: level-set error {fmt(errs)}, orders {fmt(orders)}")
    assert errs[-1] < 2e-4 and all(o > 1.7 for o in orders), (errs, orders)
    # a disturbance that helped instead of hurting would give the a = 1.2 parabola: 0.1 away
    assert errs[0] < 0.25 * (1 / 1.6 - 1 / 2.4)


# --- periodic dimension ---------------------------------------------------------------------------
class CartOnCircle(ControlAffineDynamics):
    """``[x, theta, v]``: a double integrator carrying a heading it steers; nothing depends on theta."""

    state_names = ("x", "theta", "v")
    periodic_dims = (1,)

    def __init__(self):
        super().__init__([-1.0, -0.5], [1.0, 0.8], [0.0, 0.0, -0.0], [0.0, 0.0, 0.0])

    def f0(self, x):
        return torch.stack(
            [x[..., 2], torch.full_like(x[..., 0], 0.3), torch.zeros_like(x[..., 0])], -1
        )

    def G(self, x):
        G = torch.zeros(*x.shape[:-1], 3, 2, dtype=x.dtype)
        G[..., 2, 0] = 1.0
        G[..., 1, 1] = 1.0
        return G


def test_rotation_invariant_problem_has_theta_invariant_answer():
    prob = ReachAvoidProblem(
        CartOnCircle(),
        Box((1.0, None, None), (BIG, None, None)),
        Complement(Box((-100.0, None, -100.0), (100.0, None, 100.0))),
        TAU,
    )
    grid = Grid.from_bounds([-3.0, -PI, -2.5], [3.0, PI, 2.5], [41, 12, 41], periodic_dims=(1,))
    V = solve(prob, grid, [-TAU, 0.0], settings(), progress=False).values[0].numpy()
    spread = np.abs(V - V[:, :1, :]).max()
    assert spread < 1e-10, spread
    # and every slice is the double integrator's analytic answer
    g2 = Grid.from_bounds([-3.0, -2.5], [3.0, 2.5], [41, 41])
    for k in (0, 5, 11):
        err, _ = level_set_errors(V[:, k, :], g2, tube_boundary, (-2.0, 1.2))
        assert np.abs(err).max() < 0.1 * 6 / 40


class DoubleIntegratorOnCircle(ControlAffineDynamics):
    state_names = ("theta", "omega")
    periodic_dims = (0,)

    def __init__(self):
        super().__init__([-1.0], [1.0], [-0.1, -0.1], [0.1, 0.1])

    def f0(self, x):
        return torch.stack([x[..., 1], torch.zeros_like(x[..., 1])], -1)

    def G(self, x):
        z, o = torch.zeros_like(x[..., 0]), torch.ones_like(x[..., 0])
        return torch.stack([z, o], -1).unsqueeze(-1)


def test_rotating_the_target_across_the_seam_rotates_the_answer():
    """The target arc centred at 0, then at pi (straddling the +-pi seam): same answer, rolled."""
    n = 40
    grid = Grid.from_bounds([-PI, -2.0], [PI, 2.0], [n, 41], periodic_dims=(0,))
    failure = Complement(Box((None, -3.0), (None, 3.0)))
    vals = []
    for centre in (0.0, PI):
        target = Box((centre - 0.4, -0.3), (centre + 0.4, 0.3), periodic=(0,))
        prob = ReachAvoidProblem(DoubleIntegratorOnCircle(), target, failure, 1.5, "tube")
        vals.append(solve(prob, grid, [-1.5, 0.0], settings(), progress=False).values[0].numpy())
    assert (vals[1] >= 0).sum() > 50  # a non-trivial reach set
    # the target moved by n/2 cells; so must the answer, to rounding
    np.testing.assert_allclose(vals[1], np.roll(vals[0], n // 2, axis=0), atol=1e-9)
    # the set spreads across the seam: both theta = -pi and theta = pi - h see it
    assert (vals[1][0] >= 0).any() and (vals[1][-1] >= 0).any()


# --- hj_reachability cross-checks ---------------------------------------------------------------
AUTHORS_DBAR = np.array([0.02, 0.02, 0.05, 0.05])


DI_TARGET = Box((0.5, -0.5), (1.5, 0.5))
DI_FAILURE = Union((Complement(Box((-2.5, -2.5), (2.5, 2.5))), Box((-0.5, -2.0), (0.0, 0.0))))


@pytest.mark.parametrize("mode", ["tube", "set", "avoid"])
def test_double_integrator_matches_hj_reachability(mode):
    prob = ReachAvoidProblem(
        DoubleIntegrator(1.0, 0.3), None if mode == "avoid" else DI_TARGET, DI_FAILURE, 1.0, mode
    )
    grid = Grid.from_bounds([-3.0, -3.0], [3.0, 3.0], [51, 51])
    times = [-1.0, -0.5, 0.0]
    ref = hj_solve(prob, grid, HJDoubleIntegrator(1.0, 0.3), times)
    ours = solve(prob, grid, times, settings(), progress=False).values.numpy()
    assert 0.02 < (ref[0] >= 0).mean() < 0.98  # a non-trivial answer
    # float64 on both sides; the ~1e-9 left is deepra's CFL step being 2e-8 shorter
    # (it measures the spacing in float32; see test_cfl_time_step_is_computed_in_float64)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-7)
    ours32 = solve(prob, grid, times, settings(dtype="float32"), progress=False).values.numpy()
    np.testing.assert_allclose(ours32, ref, rtol=0, atol=5e-5)


@pytest.mark.parametrize("accuracy", ["low", "medium", "high"])
def test_double_integrator_matches_hj_with_every_accuracy_preset(accuracy):
    prob = ReachAvoidProblem(DoubleIntegrator(1.0, 0.3), DI_TARGET, DI_FAILURE, 0.5, "tube")
    grid = Grid.from_bounds([-3.0, -3.0], [3.0, 3.0], [41, 41])
    ref = hj_solve(prob, grid, HJDoubleIntegrator(1.0, 0.3), [-0.5, 0.0], accuracy)
    ours = solve(prob, grid, [-0.5, 0.0], settings(accuracy), progress=False).values.numpy()
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-7)


def paper_sets():
    target = Box((-1.1, PI - 0.25, -0.1, -0.25), (-0.8, PI + 0.25, 0.1, 0.25), periodic=(1,))
    failure = Union(
        (
            Complement(Box((-1.5, None, -20.0, -20.0), (1.5, None, 20.0, 20.0))),
            Box((None, PI / 8, None, None), (None, PI / 4, None, None), periodic=(1,)),
        )
    )
    return target, failure


@pytest.mark.parametrize("case", ["tube", "tube_wide_base", "avoid"])
def test_cartpole_4d_matches_hj_reachability(case):
    """The paper's sets on a 13^4 grid (x +-1.9, theta periodic, velocities +-10), 0.4 s.

    On so coarse a grid the authors' base holds a single node, so the tube's sign pattern is
    nearly all negative; a wider base (x in [-1.2, -0.6], |theta| >= pi - 0.6, |xdot|,
    |thetadot| <= 1.5) and the avoid-only problem (the SAC-CBF baseline) give richer ones.
    """
    target, failure = paper_sets()
    if case == "tube_wide_base":
        target = Box((-1.2, PI - 0.6, -1.5, -1.5), (-0.6, PI + 0.6, 1.5, 1.5), periodic=(1,))
    mode = case.split("_")[0]
    horizon = 0.4
    prob = ReachAvoidProblem(
        CartPole(disturbance=tuple(AUTHORS_DBAR)),
        None if mode == "avoid" else target,
        failure,
        horizon,
        mode,
    )
    grid = Grid.from_bounds(
        [-1.9, -PI, -10.0, -10.0], [1.9, PI, 10.0, 10.0], [13] * 4, periodic_dims=(1,)
    )
    ref = hj_solve(prob, grid, HJCartPole(), [-horizon, 0.0])[0]
    gv = solve(prob, grid, [-horizon, 0.0], settings(), progress=False)
    ours = gv.values[0].numpy()
    agree = ((ours >= 0) == (ref >= 0)).mean()
    max_dv = np.abs(ours - ref).max()
    print(
        f"\ncartpole 13^4 {case} {horizon}s: sign agreement {100 * agree:.3f}%, max |dV| {max_dv:.3e}, V >= 0 on {100 * (ref >= 0).mean():.2f}% of nodes, {gv.metadata['steps']} steps"
    )
    assert (ref >= 0).sum() >= {"tube": 1, "tube_wide_base": 100, "avoid": 5000}[case]
    assert agree >= 0.995
    assert max_dv < 1e-6


# --- compiled path ------------------------------------------------------------------------------
def test_compiled_solver_matches_eager():
    prob = ReachAvoidProblem(DoubleIntegrator(1.0, 0.3), DI_TARGET, DI_FAILURE, 0.5, "tube")
    grid = Grid.from_bounds([-3.0, -3.0], [3.0, 3.0], [31, 31])
    common = dict(dtype="float32", device="cpu")
    eager = solve(
        prob, grid, [-0.5, -0.25, 0.0], SolverSettings(compile=False, **common), progress=False
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        compiled = solve(
            prob, grid, [-0.5, -0.25, 0.0], SolverSettings(compile=True, **common), progress=False
        )
    fell_back = [w for w in caught if "torch.compile failed" in str(w.message)]
    if fell_back:
        pytest.skip(f"torch.compile is unavailable here: {fell_back[0].message}")
    assert compiled.metadata["steps"] == eager.metadata["steps"]
    np.testing.assert_allclose(compiled.values.numpy(), eager.values.numpy(), rtol=0, atol=1e-5)


# --- API checks -------------------------------------------------------------------------------------
def test_solver_settings_validation_and_presets():
    for bad in (
        dict(scheme="weno7"),
        dict(integrator="rk4"),
        dict(dissipation="none"),
        dict(cfl=0.0),
        dict(cfl=1.5),
        dict(dtype="float16"),
    ):
        with pytest.raises(ValueError):
            SolverSettings(**bad)
    with pytest.raises(ValueError, match="unknown accuracy"):
        SolverSettings.with_accuracy("extreme")
    presets = {
        "low": ("upwind1", "rk1"),
        "medium": ("eno2", "rk2"),
        "high": ("weno3", "rk3"),
        "very_high": ("weno5", "rk3"),
    }
    for name, (scheme, integrator) in presets.items():
        s = SolverSettings.with_accuracy(name, compile=False)
        assert (s.scheme, s.integrator, s.compile) == (scheme, integrator, False)


def test_solve_rejects_bad_times_and_mismatched_grids():
    prob = tube_problem()
    grid = Grid.from_bounds([-3.0, -2.5], [3.0, 2.5], [11, 11])
    for times in ([], [0.5], [-2.0, 0.0], [float("nan")]):
        with pytest.raises(ValueError, match="times"):
            solve(prob, grid, times, settings(), progress=False)
    with pytest.raises(ValueError, match="grid is 3-D"):
        solve(
            prob,
            Grid.from_bounds([0, 0, 0], [1, 1, 1], [3, 3, 3]),
            [0.0],
            settings(),
            progress=False,
        )
    cart = ReachAvoidProblem(CartPole(), *paper_sets(), 0.1)
    with pytest.raises(ValueError, match="periodic in the dynamics but not in the grid"):
        solve(
            cart,
            Grid.from_bounds([-1, -PI, -1, -1], [1, PI, 1, 1], [3, 4, 3, 3]),
            [0.0],
            settings(),
            progress=False,
        )


def test_cfl_time_step_is_the_stated_bound():
    """dt = cfl / max_x sum_i alpha_i(x) / h_i: on this grid max |v| = 3, alpha_v = 1 + 0.3."""
    prob = ReachAvoidProblem(DoubleIntegrator(1.0, 0.3), DI_TARGET, DI_FAILURE, 0.5, "tube")
    grid = Grid.from_bounds([-3.0, -3.0], [3.0, 3.0], [51, 51])
    gv = solve(prob, grid, [-0.5, 0.0], settings(), progress=False)
    want = 0.75 / (3.0 / 0.12 + 1.3 / 0.12)
    assert gv.metadata["max_dt"] == pytest.approx(want, rel=1e-6)
    assert gv.metadata["steps"] == math.ceil(0.5 / want - 1e-9)


def test_cfl_time_step_is_computed_in_float64():
    prob = ReachAvoidProblem(DoubleIntegrator(1.0, 0.3), DI_TARGET, DI_FAILURE, 0.5, "tube")
    grid = Grid.from_bounds([-3.0, -3.0], [3.0, 3.0], [51, 51])
    gv = solve(prob, grid, [-0.1, 0.0], settings(), progress=False)
    assert gv.metadata["max_dt"] == pytest.approx(0.75 / (4.3 / 0.12), rel=1e-12)


def test_value_function_from_the_solver_is_usable():
    grid = Grid.from_bounds([-3.0, -2.5], [3.0, 2.5], [41, 41])
    gv = solve(tube_problem(), grid, [-TAU, -0.5, 0.0], settings(), progress=False)
    assert gv.horizon == TAU and gv.problem is not None
    assert gv.metadata["solver"]["scheme"] == "weno5" and gv.metadata["steps"] > 0
    # a state where V is linear: value and gradient as the analytic formula says
    x = torch.tensor([[0.0, 0.5]], dtype=torch.float64)
    ev = gv.evaluate(x, -TAU)
    np.testing.assert_allclose(ev.value.item(), tube_value(0.0, 0.5), atol=1e-5)
    np.testing.assert_allclose(ev.grad.numpy(), [[1.0, TAU]], atol=1e-4)
