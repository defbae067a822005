"""The safety filter: the exact closed form, the cvxpy QP, and the filter's rules."""

from __future__ import annotations

import dataclasses

import cvxpy as cp
import numpy as np
import pytest
import torch
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from deepra.dynamics import ControlAffineDynamics
from deepra.filter import CvxpyBoxQP, FilterResult, SafetyFilter, solve_box_halfspace
from deepra.value import ValueEvaluation, ValueFunction

# OSQP (ADMM) does not reliably reach 1e-6 on these instances even at eps 1e-9 with
# polishing (it stops at max_iter on some well-posed ones), so the 1e-6 agreement is held
# with CLARABEL (interior point); OSQP is held to its own accuracy and to never being
# silently wrong.
OSQP_OPTS = dict(eps_abs=1e-7, eps_rel=1e-7, polishing=True, max_iter=20_000)
# Tight gaps: at a degenerate optimum (u_nom exactly on a bound) an interior point stays
# ~sqrt(gap) inside the box.
# equilibrate_enable=False: Clarabel 0.11 cycles to max_iter on some easy instances with its
# equilibration on (one is a regression case below); the reference needs none of it here.
CLARABEL_OPTS = dict(
    tol_gap_abs=1e-14, tol_gap_rel=1e-14, tol_feas=1e-12, max_iter=500, equilibrate_enable=False
)
# derandomize: the same examples every run, so a rare solver failure is a finding, not a CI flake
FAST = settings(max_examples=60, deadline=None, derandomize=True)

finite = st.floats(-3, 3, allow_nan=False)
# Constraint coefficients are zero or of a size a solver's absolute tolerance can resolve
# (with |a_i| ~ 1e-40 any iterative solver meets the constraint "to tolerance" anywhere).
coefficient = st.one_of(st.just(0.0), st.floats(0.01, 3), st.floats(-3, -0.01))


@st.composite
def instances(draw, m=None, feasible=True, any_a=False):
    """A random box, nominal action, constraint normal ``a`` and bound ``b``.

    ``any_a``: any float in ``a`` (tiny and subnormal too), for the closed form only.
    """
    m = m or draw(st.integers(1, 3))
    lo = np.array(draw(st.lists(st.floats(-2, 0.5), min_size=m, max_size=m)))
    width = np.array(draw(st.lists(st.floats(0.1, 3), min_size=m, max_size=m)))
    hi = lo + width
    u_nom = np.array(draw(st.lists(finite, min_size=m, max_size=m)))
    a = np.array(draw(st.lists(finite if any_a else coefficient, min_size=m, max_size=m)))
    # b from a point of the box, so the instance is feasible; strictly so for the
    # solver comparison, where a tolerance on feasibility would blur the answer.
    w = lo + width * np.array(draw(st.lists(st.floats(0.05, 0.95), min_size=m, max_size=m)))
    b = float(a @ w)
    if not feasible:
        vertex = np.where(a > 0, hi, lo)
        b = float(a @ vertex) + draw(st.floats(1e-3, 2))
    return u_nom, a, b, lo, hi


def check_feasible(u, a, b, lo, hi, tol=1e-9):
    assert np.all(u >= lo - tol) and np.all(u <= hi + tol)
    assert a @ u >= b - tol


@FAST
@given(instances(any_a=True))
def test_closed_form_feasible_and_optimal(inst):
    u_nom, a, b, lo, hi = inst
    sol = solve_box_halfspace(u_nom, a, b, lo, hi)
    assert sol.ok and sol.status == "optimal"
    check_feasible(sol.u, a, b, lo, hi)
    # Optimality of a projection onto a convex set: (u* - u_nom) . (w - u*) >= 0 for
    # every feasible w; test it on feasible box vertices and random feasible points.
    rng = np.random.default_rng(0)
    ws = lo + (hi - lo) * rng.random((200, a.size))
    # feasibility of the test points on the scaled constraint: with a denormal ``a``
    # (hypothesis found a = b = 5e-324) ``ws @ a`` rounds and calls infeasible points feasible
    scale = float(np.max(np.abs(a))) or 1.0
    ws = ws[ws @ (a / scale) >= b / scale]
    assert np.all((ws - sol.u) @ (sol.u - u_nom) >= -1e-9)


@FAST
@given(instances(m=1, any_a=True))
def test_closed_form_matches_brute_force_in_1d(inst):
    u_nom, a, b, lo, hi = inst
    # With subnormal a and b, a * u rounds to a few representable values, so the brute
    # force's float-feasible set is no longer the half-line a u >= b (found by hypothesis:
    # a = -5e-324, b = 1e-323); feasibility there is covered by the test above.
    assume(a[0] == 0 or abs(a[0]) > 1e-300)
    sol = solve_box_halfspace(u_nom, a, b, lo, hi)
    grid = np.linspace(lo[0], hi[0], 20001)
    ok = grid[a[0] * grid >= b]
    best = ok[np.argmin((ok - u_nom[0]) ** 2)]
    step = (hi[0] - lo[0]) / 20000
    assert abs(sol.u[0] - best) <= step + 1e-12


@FAST
@given(instances(feasible=False, any_a=True))
def test_closed_form_reports_infeasible(inst):
    u_nom, a, b, lo, hi = inst
    sol = solve_box_halfspace(u_nom, a, b, lo, hi)
    assert not sol.ok and sol.status == "infeasible"


_QPS: dict[tuple, CvxpyBoxQP] = {}


def cvxpy_qp(lo, hi, solver: str) -> CvxpyBoxQP:
    """One problem per box and solver, reused across examples as the filter reuses it."""
    key = (tuple(lo), tuple(hi), solver)
    if key not in _QPS:
        _QPS.clear()  # hypothesis draws fresh boxes; keep few problems alive
        opts = OSQP_OPTS if solver == "OSQP" else CLARABEL_OPTS
        _QPS[key] = CvxpyBoxQP(lo, hi, solver, opts, exact_fallback=False)  # an independent check
    return _QPS[key]


@FAST
@given(instances())
def test_closed_form_and_cvxpy_agree(inst):
    u_nom, a, b, lo, hi = inst
    exact = solve_box_halfspace(u_nom, a, b, lo, hi)
    clarabel = cvxpy_qp(lo, hi, "CLARABEL").solve(u_nom, a, b)
    assert clarabel.ok, clarabel.status
    np.testing.assert_allclose(clarabel.u, exact.u, atol=1e-6, rtol=0)
    check_feasible(clarabel.u, a, b, lo, hi, tol=1e-6)


def test_clarabel_reference_solves_the_instance_it_once_cycled_on():
    # hypothesis found it: with equilibration on, Clarabel 0.11.1 hit max_iter here
    u_nom, a, b = np.array([0.5625, 0.5]), np.array([-2.0, 0.0]), -1.28125
    lo, hi = np.array([0.40625, -2.0]), np.array([0.78125, -1.875])
    sol = CvxpyBoxQP(lo, hi, "CLARABEL", CLARABEL_OPTS, exact_fallback=False).solve(u_nom, a, b)
    assert sol.ok, sol.status
    np.testing.assert_allclose(sol.u, [0.5625, -1.875], atol=1e-6, rtol=0)
    np.testing.assert_allclose(solve_box_halfspace(u_nom, a, b, lo, hi).u, sol.u, atol=1e-6)
    # the filter's own CLARABEL path (default options) retries without equilibration
    default = CvxpyBoxQP(lo, hi, "CLARABEL").solve(u_nom, a, b)
    assert default.ok and "retried without equilibration" in default.status
    np.testing.assert_allclose(default.u, sol.u, atol=1e-6)
    kept = CvxpyBoxQP(lo, hi, "CLARABEL", {"equilibrate_enable": True}).solve(u_nom, a, b)
    assert "retried" not in kept.status  # an explicit setting is the user's: no retry
    infeasible = CvxpyBoxQP(lo, hi, "CLARABEL").solve(u_nom, a, 10.0)
    assert not infeasible.ok and infeasible.status == "infeasible"


def test_a_solver_error_falls_back_on_the_closed_form():
    # a random hypothesis draw in CI: Clarabel with the tight options errors out here,
    # although u_nom itself is the answer (a . u_nom = -0.0078 >= b)
    u_nom, a, b = np.array([0.0625]), np.array([-0.125]), -0.015625
    lo, hi = np.array([0.0]), np.array([2.0])
    raw = CvxpyBoxQP(lo, hi, "CLARABEL", CLARABEL_OPTS, exact_fallback=False).solve(u_nom, a, b)
    assert not raw.ok and raw.status.startswith("solver error")
    sol = CvxpyBoxQP(lo, hi, "CLARABEL", CLARABEL_OPTS).solve(u_nom, a, b)
    assert sol.ok and sol.status == "optimal (closed form after " + raw.status + ")"
    np.testing.assert_array_equal(sol.u, u_nom)
    infeasible = CvxpyBoxQP(lo, hi, "CLARABEL", CLARABEL_OPTS).solve(u_nom, a, 1.0)
    assert not infeasible.ok and infeasible.status == "infeasible"  # no fallback past a proof


# Found by a hypothesis sweep: OSQP stops at max_iter here (u_nom's clip sits on the
# constraint's edge); kept so that the failure branch below runs on every test run.
OSQP_HITS_MAX_ITER = (
    np.array([1.906185739160053, -2.319150037645681, -1.7005928567185231]),
    np.array([0.1, 0.1, 0.0]),
    0.013687875813168649,
    np.array([0.0, 0.0, -1.7005928567185231]),
    np.array([0.1, 0.22107166247126, 0.20559288244152985]),
)


@FAST
@example(OSQP_HITS_MAX_ITER)
@given(instances())
def test_osqp_is_accurate_or_says_it_failed(inst):
    u_nom, a, b, lo, hi = inst
    exact = solve_box_halfspace(u_nom, a, b, lo, hi)
    # the independent truth: every instance drawn here is feasible, with this minimiser
    assert exact.ok and exact.status == "optimal"
    check_feasible(exact.u, a, b, lo, hi)
    osqp = cvxpy_qp(lo, hi, "OSQP").solve(u_nom, a, b)
    if osqp.ok:
        np.testing.assert_allclose(osqp.u, exact.u, atol=1e-4, rtol=0)
        check_feasible(osqp.u, a, b, lo, hi, tol=1e-5)
    else:
        # A feasible QP, so the one honest failure is running out of iterations (cvxpy's
        # "user_limit"): never a claim of infeasibility, never an answer with it.
        assert osqp.u is None
        assert osqp.status == cp.USER_LIMIT, osqp.status


def test_osqp_reports_its_iteration_limit_on_the_kept_instance():
    u_nom, a, b, lo, hi = OSQP_HITS_MAX_ITER
    osqp = CvxpyBoxQP(lo, hi, "OSQP", OSQP_OPTS, exact_fallback=False).solve(u_nom, a, b)
    assert not osqp.ok and osqp.status == cp.USER_LIMIT
    exact = solve_box_halfspace(u_nom, a, b, lo, hi)  # the closed form solves it
    assert exact.ok
    np.testing.assert_allclose(exact.u, [0.1, 0.036878758131686507, u_nom[2]], rtol=0, atol=1e-12)
    # and the interior-point reference agrees with it
    clarabel = CvxpyBoxQP(lo, hi, "CLARABEL", CLARABEL_OPTS, exact_fallback=False).solve(
        u_nom, a, b
    )
    assert clarabel.ok, clarabel.status
    np.testing.assert_allclose(clarabel.u, exact.u, atol=1e-6, rtol=0)


def test_cvxpy_problem_is_dpp_and_built_once():
    lo, hi = np.array([-1.0, -1.0]), np.array([1.0, 2.0])
    qp = CvxpyBoxQP(lo, hi, "OSQP", OSQP_OPTS)
    problem = qp.problem
    assert problem.is_dpp()
    for b in (0.5, 1.5, 2.5):
        sol = qp.solve(np.zeros(2), np.array([1.0, 1.0]), b)
        assert qp.problem is problem and sol.ok
        np.testing.assert_allclose(sol.u.sum(), b, atol=1e-6)
    assert not qp.solve(np.zeros(2), np.array([1.0, 1.0]), 3.5).ok  # beyond the vertex


def test_cvxpy_does_not_return_a_stale_solution():
    # Regression (found by the property test): with warm starts, OSQP 1.x rejected the
    # third update ("Problem data validation") and cvxpy 1.9 returned the second answer.
    lo = np.array([-1.250925, -0.94839159, -1.07381428])
    hi = np.array([0.41436916, 0.40983675, -0.97381428])
    u_nom = np.array([2.98224784, 1.04259746, -2.79704932])
    qp = CvxpyBoxQP(lo, hi, "OSQP", OSQP_OPTS, exact_fallback=False)
    for a, b in [
        ([2.43597495, 2.43597495, 0.0], -3.4503721391034334),
        ([0.0, 0.0, 2.43597495], -2.5284175430546107),
        ([0.0, 0.0, 2.43597495], -2.603604812144744),
    ]:
        a = np.array(a)
        got = qp.solve(u_nom, a, b)
        assert got.ok, got.status
        np.testing.assert_allclose(got.u, solve_box_halfspace(u_nom, a, b, lo, hi).u, atol=1e-6)


# --- through the filter ------------------------------------------------------------------


class Affine(ControlAffineDynamics):
    """Constant ``f0``, ``G``, ``D`` on a 2-D state, ``m`` inputs, a lopsided disturbance box."""

    state_names = ("p", "q")

    def __init__(self, G: np.ndarray, f0=(0.3, -0.2), d_lo=(-0.1, -0.3), d_hi=(0.2, 0.1)):
        m = G.shape[1]
        super().__init__([-1.0] * (m - 1) + [-0.5], [1.0] * m, list(d_lo), list(d_hi))
        self._G = torch.as_tensor(G, dtype=torch.float64)
        self._f0 = torch.tensor(f0, dtype=torch.float64)
        self._D = torch.tensor([[1.0, 0.5], [0.0, 2.0]], dtype=torch.float64)

    def f0(self, x):
        return self._f0.expand(*x.shape[:-1], 2)

    def G(self, x):
        return self._G.expand(*x.shape[:-1], *self._G.shape)

    def D(self, x):
        return self._D.expand(*x.shape[:-1], 2, 2)


class FakeValue(ValueFunction):
    """Constant value, time derivative and gradient; records the times it was asked for.

    It does not freeze beyond its horizon itself, so a test sees the filter's own rule.
    """

    state_dim = 2

    def __init__(self, value=0.5, dvdt=0.7, grad=(1.0, -0.5), horizon=2.0):
        self.v, self.vt, self.g, self.horizon = value, dvdt, torch.tensor(grad), horizon
        self.times: list[float] = []

    def evaluate(self, x, t):
        self.times.append(float(t))
        x = torch.as_tensor(x, dtype=torch.float64)
        batch = x.shape[:-1]
        return ValueEvaluation(
            value=torch.full(batch, self.v, dtype=torch.float64),
            dvdt=torch.full(batch, self.vt, dtype=torch.float64),
            grad=self.g.to(torch.float64).expand(*batch, 2),
        )


def expected_constraint(dyn: Affine, fv: FakeValue, vt: float, k: float = 5.0):
    p = fv.g.numpy().astype(float)
    a = p @ dyn._G.numpy()
    s = p @ dyn._D.numpy()
    cd = (dyn.d_lo.numpy() + dyn.d_hi.numpy()) / 2
    rd = (dyn.d_hi.numpy() - dyn.d_lo.numpy()) / 2
    # Worst case over the disturbance box by brute force over its vertices.
    vertices = [
        np.array([i, j])
        for i in dyn.d_lo.numpy()[:1].tolist() + dyn.d_hi.numpy()[:1].tolist()
        for j in dyn.d_lo.numpy()[1:].tolist() + dyn.d_hi.numpy()[1:].tolist()
    ]
    worst = min(float(s @ d) for d in vertices)
    assert worst == pytest.approx(float(s @ cd - np.abs(s) @ rd))
    b = -k * fv.v - vt - float(p @ dyn._f0.numpy()) - worst
    return a, b


G2 = np.array([[1.0, 0.2], [0.4, -1.0]])
X = np.array([0.1, 0.2])


def test_constraint_terms_with_lopsided_disturbance():
    dyn, fv = Affine(G2), FakeValue()
    a, b = expected_constraint(dyn, fv, vt=fv.vt)
    _, a_f, b_f, _ = SafetyFilter(dyn, fv).constraint(X, 1.0)
    np.testing.assert_allclose(a_f, a)
    assert b_f == pytest.approx(b)


def test_beyond_horizon_uses_frozen_value_without_time_derivative():
    dyn, fv = Affine(G2), FakeValue(dvdt=0.7, horizon=2.0)
    filt = SafetyFilter(dyn, fv)
    _, _, b, _ = filt.constraint(X, 5.0)
    assert fv.times[-1] == -2.0
    assert b == pytest.approx(expected_constraint(dyn, fv, vt=0.0)[1])
    _, _, b_in, _ = filt.constraint(X, 1.5)
    assert fv.times[-1] == -1.5
    assert b_in == pytest.approx(expected_constraint(dyn, fv, vt=0.7)[1])


@FAST
@given(
    st.integers(1, 3).flatmap(
        lambda m: st.tuples(
            # Zero or resolvable entries: a solver fails on |a_i| ~ 1e-206 (the filter then
            # falls back and says so, which is right, but not what this test compares).
            st.lists(coefficient, min_size=2 * m, max_size=2 * m),
            st.lists(st.floats(-1.5, 1.5), min_size=m, max_size=m),
            st.floats(-1, 1),
            st.floats(0, 3),
        )
    )
)
def test_filter_solvers_agree_and_hold_the_constraint(args):
    g, u_nom, value, tau = args
    m = len(u_nom)
    dyn, fv = Affine(np.array(g).reshape(2, m)), FakeValue(value=value)
    exact = SafetyFilter(dyn, fv, solver="auto", margin=0.01)
    qp = SafetyFilter(
        dyn, fv, solver="cvxpy", cvxpy_solver="CLARABEL", cvxpy_options=CLARABEL_OPTS, margin=0.01
    )
    r1, r2 = exact(X, tau, u_nom), qp(X, tau, u_nom)
    assert r1.fallback == r2.fallback
    np.testing.assert_allclose(r1.action, r2.action, atol=1e-6)
    check_feasible(r1.action, np.zeros(m), -1.0, exact.lo, exact.hi)  # the box
    if not r1.fallback:
        assert r1.margin >= 0.01 - 1e-9  # the constraint, tightened by the margin
        assert r1.intervened == bool(np.max(np.abs(r1.action - np.array(u_nom))) > 1e-9)
    else:
        assert r1.reason and "infeasible" in r1.reason


def test_filter_passes_a_safe_action_and_corrects_an_unsafe_one():
    dyn = Affine(np.array([[1.0], [0.0]]), f0=(0.0, 0.0), d_lo=(0.0, 0.0), d_hi=(0.0, 0.0))
    fv = FakeValue(value=0.1, dvdt=0.0, grad=(1.0, 0.0))
    filt = SafetyFilter(dyn, fv, alpha=5.0)  # constraint: u >= -0.5
    r = filt(X, 1.0, np.array([0.2]))
    assert not r.intervened and r.action[0] == 0.2 and r.margin == pytest.approx(0.7)
    r = filt(X, 1.0, np.array([-0.5]))  # the box allows -0.5 exactly: on the boundary
    assert not r.intervened
    filt = SafetyFilter(dyn, fv, alpha=lambda v: 2.0 * v)  # constraint: u >= -0.2
    r = filt(X, 1.0, np.array([-0.5]))
    assert r.intervened and r.action[0] == pytest.approx(-0.2) and r.margin == pytest.approx(0.0)
    assert not r.fallback and r.reason is None and r.value == pytest.approx(0.1)
    assert r.solve_time_s >= 0
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.action = None  # type: ignore[misc]
    assert isinstance(r, FilterResult)


@pytest.mark.parametrize("solver", ["closed_form", "cvxpy"])
def test_infeasible_falls_back_to_optimal_control(solver):
    dyn = Affine(G2)
    fv = FakeValue(value=-5.0)  # -alpha(V) = 25: no action in the box can satisfy it
    r = SafetyFilter(dyn, fv, solver=solver)(X, 1.0, np.array([0.0, 0.0]))
    assert r.fallback and "infeasible" in r.reason
    expected = dyn.optimal_control(torch.tensor(X), fv.g.double()).numpy()
    np.testing.assert_array_equal(r.action, expected)
    assert r.margin < 0 and r.intervened


def test_non_finite_value_falls_back():
    dyn = Affine(G2)
    r = SafetyFilter(dyn, FakeValue(value=float("nan")))(X, 1.0, np.zeros(2))
    assert r.fallback and "non-finite" in r.reason
    np.testing.assert_array_equal(
        r.action,
        dyn.optimal_control(
            torch.tensor(X), torch.tensor([1.0, -0.5], dtype=torch.float64)
        ).numpy(),
    )
    r = SafetyFilter(dyn, FakeValue(grad=(float("inf"), 0.0)))(X, 1.0, np.full(2, 0.3))
    assert r.fallback and "non-finite" in r.reason
    np.testing.assert_array_equal(r.action, [0.0, 0.25])  # the box centre
    r = SafetyFilter(dyn, FakeValue(dvdt=float("nan")))(X, 1.0, np.zeros(2))
    assert r.fallback


def test_solver_exception_falls_back(monkeypatch):
    filt = SafetyFilter(Affine(G2), FakeValue(), solver="cvxpy")

    def boom(*args):
        raise RuntimeError("broken solver")

    monkeypatch.setattr(filt.qp, "solve", boom)
    r = filt(X, 1.0, np.zeros(2))
    assert r.fallback and "broken solver" in r.reason


def test_cvxpy_filter_reuses_one_dpp_problem():
    filt = SafetyFilter(Affine(G2), FakeValue(), solver="cvxpy")
    problem = filt.qp.problem
    assert problem.is_dpp()
    for tau in (0.5, 1.0, 3.0):
        filt(X, tau, np.array([-1.0, -0.5]))
        assert filt.qp.problem is problem


@pytest.mark.parametrize(
    "x, tau, u_nom, match",
    [
        (X, 1.0, np.array([np.nan, 0.0]), "nominal action is not finite"),
        (X, 1.0, np.zeros(3), r"nominal action must have shape \(2,\)"),
        (np.array([0.1, np.nan]), 1.0, np.zeros(2), "state is not finite"),
        (np.zeros(3), 1.0, np.zeros(2), r"state must have shape \(2,\)"),
        (X, np.nan, np.zeros(2), "time-to-go"),
        (X, -0.1, np.zeros(2), "time-to-go"),
        (X, np.array([1.0, 2.0]), np.zeros(2), "time-to-go must be a scalar"),
    ],
)
def test_bad_inputs_are_clear_errors(x, tau, u_nom, match):
    with pytest.raises(ValueError, match=match):
        SafetyFilter(Affine(G2), FakeValue())(x, tau, u_nom)


def test_bad_configuration_is_rejected():
    with pytest.raises(ValueError, match="alpha"):
        SafetyFilter(Affine(G2), FakeValue(), alpha=-1.0)
    with pytest.raises(ValueError, match="solver"):
        SafetyFilter(Affine(G2), FakeValue(), solver="qp")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="margin"):
        SafetyFilter(Affine(G2), FakeValue(), margin=-0.1)


def test_with_a_grid_value_and_the_double_integrator():
    # V = 0.3 - 0.5 p + 0.8 v + 0.2 t is linear, so GridValue reproduces it and its
    # derivatives exactly and the constraint is known by hand.
    from deepra.dynamics import DoubleIntegrator
    from deepra.grid import Grid, GridValue

    grid = Grid.from_bounds([-2.0, -2.0], [2.0, 2.0], [5, 5])
    times = torch.tensor([-1.0, -0.5, 0.0], dtype=torch.float64)
    s = grid.states()
    vals = torch.stack([0.3 - 0.5 * s[..., 0] + 0.8 * s[..., 1] + 0.2 * t for t in times])
    dyn = DoubleIntegrator(u_max=1.0, disturbance=0.1)
    filt = SafetyFilter(dyn, GridValue(grid, times, vals), alpha=5.0)
    x = np.array([0.3, 0.0])
    for tau, vt in [(0.5, 0.2), (3.0, 0.0)]:  # beyond the 1 s horizon: frozen, V_t = 0
        v = 0.3 - 0.5 * x[0] + 0.8 * x[1] + 0.2 * -min(tau, 1.0)
        b = -5 * v - vt - (-0.5 * x[1]) + 0.8 * 0.1
        value, a_f, b_f, _ = filt.constraint(x, tau)
        assert value == pytest.approx(v) and b_f == pytest.approx(b)
        np.testing.assert_allclose(a_f, [0.8])
        r = filt(x, tau, np.array([-1.0]))
        assert not r.fallback and r.intervened
        assert r.action[0] == pytest.approx(b / 0.8) and r.margin == pytest.approx(0.0)


# --- the batched closed form ----------------------------------------------------------------


@FAST
@given(st.integers(1, 3).flatmap(lambda m: st.lists(instances(m=m), min_size=1, max_size=8)))
def test_batched_projection_is_the_scalar_closed_form(batch):
    from deepra.filter.qp import solve_box_halfspace_batch as _project_batch

    # One box per batch (the filter's case); the instances' own boxes are reused row-wise.
    u_nom, a, b, lo, hi = (np.stack([inst[i] for inst in batch]) for i in range(5))
    u, feasible = _project_batch(*(torch.tensor(v) for v in (u_nom, a, b, lo, hi)))
    for i in range(len(batch)):
        sol = solve_box_halfspace(u_nom[i], a[i], float(b[i]), lo[i], hi[i])
        assert bool(feasible[i]) == sol.ok
        if sol.ok:
            np.testing.assert_allclose(u[i].numpy(), sol.u, atol=1e-9)


def _random_cartpole_grid_value(seed: int):
    """The cartpole with a coarse grid value of random numbers (a rough V: every branch of
    the filter runs), and the generator that drew it."""
    from deepra.dynamics import CartPole
    from deepra.grid import Grid, GridValue

    grid = Grid.from_bounds([-1.9, -np.pi, -6, -8], [1.9, np.pi, 6, 8], [5, 6, 5, 5], (1,))
    rng = np.random.default_rng(seed)
    times = torch.tensor([-1.0, -0.5, 0.0], dtype=torch.float64)
    gv = GridValue(grid, times, torch.tensor(rng.standard_normal((3, *grid.shape))))
    return CartPole(), gv, rng


def test_batched_filter_matches_single_calls_on_a_cartpole_grid_value():
    dyn, gv, rng = _random_cartpole_grid_value(5)
    filt = SafetyFilter(dyn, gv, alpha=5.0, margin=0.05)
    n = 300
    x = rng.uniform([-2, -4, -7, -9], [2, 4, 7, 9], (n, 4))
    tau = rng.uniform(0, 2.0, n)  # beyond the 1 s horizon too
    u_nom = rng.uniform(-1.5, 1.5, (n, 1))
    out = filt.filter_batch(torch.tensor(x), torch.tensor(tau), torch.tensor(u_nom))
    assert out.fallback.any() and (~out.fallback).any() and out.intervened.any()
    for i in range(n):
        r = filt(x[i], float(tau[i]), u_nom[i])
        assert bool(out.fallback[i]) == r.fallback
        np.testing.assert_allclose(out.action[i].numpy(), r.action, atol=1e-12)
        assert bool(out.intervened[i]) == r.intervened
        assert float(out.value[i]) == pytest.approx(r.value, abs=1e-12)
        assert float(out.margin[i]) == pytest.approx(r.margin, abs=1e-9)


def test_batched_filter_rejects_bad_shapes():
    filt = SafetyFilter(Affine(G2), FakeValue())
    with pytest.raises(ValueError, match=r"states must have shape \(B, 2\)"):
        filt.filter_batch(torch.zeros(3), 1.0, torch.zeros(3, 2))
    with pytest.raises(ValueError, match=r"nominal actions must have shape \(3, 2\)"):
        filt.filter_batch(torch.zeros(3, 2), 1.0, torch.zeros(3, 1))
    with pytest.raises(ValueError, match="not all finite"):
        filt.filter_batch(torch.zeros(3, 2), torch.tensor([1.0, np.nan, 1.0]), torch.zeros(3, 2))
    with pytest.raises(ValueError, match=">= 0"):
        filt.filter_batch(torch.zeros(3, 2), -1.0, torch.zeros(3, 2))


def test_margin_band_fades_the_margin_out_over_the_band():
    # constraint without margin: u >= -0.5 (see the test above); margin 0.4 over band 0.2
    dyn = Affine(np.array([[1.0], [0.0]]), f0=(0.0, 0.0), d_lo=(0.0, 0.0), d_hi=(0.0, 0.0))
    for value, extra in [(0.0, 0.4), (0.05, 0.3), (0.2, 0.0), (0.5, 0.0)]:
        fv = FakeValue(value=value, dvdt=0.0, grad=(1.0, 0.0))
        filt = SafetyFilter(dyn, fv, alpha=5.0, margin=0.4, margin_band=0.2)
        r = filt(X, 1.0, np.array([-1.0]))
        assert r.action[0] == pytest.approx(max(-5 * value + extra, -0.5), abs=1e-12)
        out = filt.filter_batch(torch.tensor([X]), 1.0, torch.tensor([[-1.0]]))
        assert float(out.action[0, 0]) == pytest.approx(r.action[0], abs=1e-12)
    with pytest.raises(ValueError, match="margin_band"):
        SafetyFilter(dyn, FakeValue(), margin=0.1, margin_band=0.0)


# --- the one-step lookahead -------------------------------------------------------------------


def _linear_di_value():
    """The double integrator with V = 0.3 - 0.5 p + 0.8 v + 0.2 t on a grid (exact for a
    linear V), and the exact one-step change of V under a constant ``u + d`` by hand."""
    from deepra.dynamics import DoubleIntegrator
    from deepra.grid import Grid, GridValue

    grid = Grid.from_bounds([-3.0, -3.0], [3.0, 3.0], [5, 5])
    times = torch.tensor([-1.0, -0.5, 0.0], dtype=torch.float64)
    s = grid.states()
    vals = torch.stack([0.3 - 0.5 * s[..., 0] + 0.8 * s[..., 1] + 0.2 * t for t in times])

    def v_next(x, tau, w, dt):  # p' = v, v' = w exactly: RK4 is exact on this system
        p1, v1 = x[0] + x[1] * dt + 0.5 * w * dt**2, x[1] + w * dt
        return 0.3 - 0.5 * p1 + 0.8 * v1 + 0.2 * -min(max(tau - dt, 0.0), 1.0)

    return DoubleIntegrator(u_max=1.0, disturbance=0.1), GridValue(grid, times, vals), v_next


@pytest.mark.parametrize("margin", [0.0, 0.3])
def test_lookahead_takes_the_first_action_that_passes_the_exact_one_step_check(margin):
    dyn, gv, v_next = _linear_di_value()
    dt, k = 0.1, 5.0  # a long step, so the continuous condition's first-order error shows
    plain = SafetyFilter(dyn, gv, alpha=k, margin=margin)
    ahead = SafetyFilter(dyn, gv, alpha=k, margin=margin, lookahead_dt=dt)
    rng = np.random.default_rng(3)
    moved = 0
    for _ in range(200):
        x = rng.uniform([-1.0, -1.0], [1.0, 1.0])
        tau, u_nom = float(rng.uniform(0.05, 0.9)), rng.uniform(-1.0, 1.0, 1)
        r0, r = plain(x, tau, u_nom), ahead(x, tau, u_nom)
        if r0.fallback:  # infeasible QP: both take the optimal control
            assert r.fallback and r.action[0] == r0.action[0]
            continue
        v = 0.3 - 0.5 * x[0] + 0.8 * x[1] + 0.2 * -min(tau, 1.0)
        need = v + dt * (-k * v + margin)
        worst = -0.1  # dV/dv = 0.8 > 0: the worst disturbance pushes v down
        cands = [r0.action[0] + w * (1.0 - r0.action[0]) for w in np.linspace(0, 1, 5)]
        passing = [u for u in cands if v_next(x, tau, u + worst, dt) >= need - 1e-12]
        if passing:
            assert not r.fallback and r.action[0] == pytest.approx(passing[0], abs=1e-12)
        else:  # none passes: the best V(x') is the optimal control's (V' grows with u)
            assert r.fallback and "lookahead" in r.reason and r.action[0] == pytest.approx(1.0)
        moved += r.action[0] != r0.action[0]
    assert moved > 5  # the check really changed actions, toward the optimal control


def test_lookahead_batch_matches_single_calls_on_a_cartpole_grid_value():
    dyn, gv, rng = _random_cartpole_grid_value(7)
    filt = SafetyFilter(dyn, gv, alpha=5.0, margin=0.05, lookahead_dt=0.01)
    n = 200
    x = rng.uniform([-1.5, -3, -5, -7], [1.5, 3, 5, 7], (n, 4))
    tau, u_nom = rng.uniform(0, 2.0, n), rng.uniform(-1.5, 1.5, (n, 1))
    out = filt.filter_batch(torch.tensor(x), torch.tensor(tau), torch.tensor(u_nom))
    for i in range(n):
        r = filt(x[i], float(tau[i]), u_nom[i])
        assert bool(out.fallback[i]) == r.fallback
        np.testing.assert_allclose(out.action[i].numpy(), r.action, atol=1e-12)
    with pytest.raises(ValueError, match="lookahead_dt"):
        SafetyFilter(dyn, gv, lookahead_dt=0.0)


# --- the discrete-time fallback ---------------------------------------------------------------


def _discrete_choice(cands, v_next, need, u_nom):
    """The rule by hand: the passing candidate nearest ``u_nom`` (max-norm), else the best."""
    vals = [v_next(c) for c in cands]
    passing = [c for c, v1 in zip(cands, vals, strict=True) if v1 >= need - 1e-12]
    if passing:
        return min(passing, key=lambda c: float(np.max(np.abs(c - u_nom)))), True
    return cands[int(np.argmax(vals))], False


class BowlValue(ValueFunction):
    """``V = 0.2 - (v - 0.3)^2 - 0.1 p + 0.2 t`` on the double integrator, in closed form: the
    best one-step action is inside the control box, where a bang-bang fallback is not."""

    state_dim, horizon = 2, 1.0

    def evaluate(self, x, t):
        x = torch.as_tensor(x, dtype=torch.float64)
        t = torch.as_tensor(t, dtype=torch.float64)
        p, v = x[..., 0], x[..., 1]
        value = 0.2 - (v - 0.3) ** 2 - 0.1 * p + 0.2 * t
        grad = torch.stack([torch.full_like(p, -0.1), -2 * (v - 0.3)], -1)
        return ValueEvaluation(value=value, dvdt=torch.full_like(value, 0.2), grad=grad)


def test_discrete_fallback_replaces_bang_bang_by_the_best_one_step_action():
    from deepra.dynamics import DoubleIntegrator

    dyn, bowl = DoubleIntegrator(u_max=1.0, disturbance=0.1), BowlValue()
    dt, k, n, margin = 0.05, 5.0, 11, 0.3
    bang = SafetyFilter(dyn, bowl, alpha=k, margin=margin, lookahead_dt=dt)
    disc = SafetyFilter(dyn, bowl, alpha=k, margin=margin, lookahead_dt=dt, fallback_candidates=n)
    rng = np.random.default_rng(4)
    changed = 0
    for _ in range(300):
        x = rng.uniform([-1.0, 0.15], [1.0, 0.45])  # v near the bowl's bottom, 0.3
        tau, u_nom = float(rng.uniform(0.1, 0.9)), rng.uniform(-1.0, 1.0, 1)
        r0, r = bang(x, tau, u_nom), disc(x, tau, u_nom)
        if not r0.fallback:  # the QP and its check passed: nothing changes
            assert not r.fallback and r.action[0] == r0.action[0]
            continue
        assert r.fallback and "best one-step action" in r.reason
        p, v = x
        value = 0.2 - (v - 0.3) ** 2 - 0.1 * p - 0.2 * tau
        need = value + dt * (-k * value + margin)
        d = -0.1 * np.sign(-2 * (v - 0.3))  # the disturbance worst for dV/dv

        def v_next(c, p=p, v=v, tau=tau, d=d):  # the double integrator's exact step
            w = c[0] + d
            p1, v1 = p + v * dt + 0.5 * w * dt**2, v + w * dt
            return 0.2 - (v1 - 0.3) ** 2 - 0.1 * p1 - 0.2 * (tau - dt)

        cands = [np.array([u]) for u in np.linspace(-1.0, 1.0, n)]
        want, passed = _discrete_choice(cands, v_next, need, u_nom)
        assert r.action[0] == pytest.approx(want[0], abs=1e-12)
        assert ("(passes)" in r.reason) == passed
        changed += abs(r.action[0]) < 1 - 1e-9
    assert changed > 5  # it picked actions inside the box, where bang-bang cannot


def test_discrete_fallback_walks_the_segment_to_the_optimal_control_for_two_inputs():
    from deepra.grid import Grid, GridValue

    dyn = Affine(np.array([[1.0, 0.5], [-0.3, 1.0]]))
    c0, c, ct = 0.05, np.array([0.4, -0.7]), 0.3  # V = c0 + c . x + ct t, exact on the grid
    grid = Grid.from_bounds([-4.0, -4.0], [4.0, 4.0], [5, 5])
    times = torch.tensor([-1.0, 0.0], dtype=torch.float64)
    s = grid.states().numpy()
    vals = torch.tensor(np.stack([c0 + s @ c + ct * t for t in (-1.0, 0.0)]))
    gv = GridValue(grid, times, vals)
    dt, k, n = 0.05, 5.0, 7
    filt = SafetyFilter(dyn, gv, alpha=k, margin=2.0, lookahead_dt=dt, fallback_candidates=n)
    G, f0, D = dyn._G.numpy(), dyn._f0.numpy(), dyn._D.numpy()
    sd = c @ D
    d = np.where(sd > 0, dyn.d_lo.numpy(), dyn.d_hi.numpy())  # worst for grad V
    lo, hi = dyn.u_lo.numpy(), dyn.u_hi.numpy()
    u_opt = np.where(c @ G > 0, hi, lo)
    rng = np.random.default_rng(8)
    seen = 0
    for _ in range(200):
        x = rng.uniform(-1.0, 1.0, 2)
        tau, u_nom = float(rng.uniform(0.1, 0.9)), rng.uniform(-1.5, 1.5, 2)
        r = filt(x, tau, u_nom)
        if not r.fallback:
            continue
        seen += 1
        v = c0 + c @ x - ct * tau
        need = v + dt * (-k * v + 2.0)
        u0 = np.clip(u_nom, lo, hi)
        cands = [u0 + w * (u_opt - u0) for w in np.linspace(0.0, 1.0, n)]

        def v_next(u, x=x, tau=tau):
            return c0 + c @ (x + dt * (f0 + G @ u + D @ d)) - ct * (tau - dt)

        want, _ = _discrete_choice(cands, v_next, need, u_nom)
        np.testing.assert_allclose(r.action, want, atol=1e-12)
    assert seen > 20


def test_discrete_fallback_batch_matches_single_calls_and_checks_its_setting():
    dyn, gv, rng = _random_cartpole_grid_value(9)
    filt = SafetyFilter(dyn, gv, alpha=5.0, margin=0.05, lookahead_dt=0.01, fallback_candidates=9)
    n = 200
    x = rng.uniform([-1.5, -3, -5, -7], [1.5, 3, 5, 7], (n, 4))
    tau, u_nom = rng.uniform(0, 2.0, n), rng.uniform(-1.5, 1.5, (n, 1))
    out = filt.filter_batch(torch.tensor(x), torch.tensor(tau), torch.tensor(u_nom))
    assert out.fallback.any()
    inner = 0
    for i in range(n):
        r = filt(x[i], float(tau[i]), u_nom[i])
        assert bool(out.fallback[i]) == r.fallback
        np.testing.assert_allclose(out.action[i].numpy(), r.action, atol=1e-12)
        inner += r.fallback and abs(abs(r.action[0]) - 1.0) > 1e-9
    assert inner > 0  # some fallbacks chose an action inside the box, not a vertex
    with pytest.raises(ValueError, match="needs lookahead_dt"):
        SafetyFilter(dyn, gv, fallback_candidates=9)
    for bad in (1, 2.5, True):
        with pytest.raises(ValueError, match="fallback_candidates"):
            SafetyFilter(dyn, gv, lookahead_dt=0.01, fallback_candidates=bad)
