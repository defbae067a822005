"""Upwind first derivatives against hj_reachability's, and their order of accuracy."""

from __future__ import annotations

import math

import jax
import numpy as np
import pytest
import torch

jax.config.update("jax_enable_x64", True)  # before any jax array exists: compare in float64

import hj_reachability as hj  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from hj_reachability import boundary_conditions as hj_bc  # noqa: E402
from hj_reachability.finite_differences import upwind_first as hj_up  # noqa: E402

from deepra.grid.upwind import SCHEMES, eno2, first_order, pad, weno3, weno5  # noqa: E402

PAIRS = {
    "upwind1": (first_order, hj_up.first_order),
    "eno2": (eno2, hj_up.ENO2),
    "weno3": (weno3, hj_up.WENO3),
    "weno5": (weno5, hj_up.WENO5),
}


def hj_along_axis(hj_scheme, v: np.ndarray, axis: int, h: float, periodic: bool):
    """hj_reachability's 1-D scheme applied to every line of ``v`` along ``axis``."""
    bc = hj_bc.periodic if periodic else hj_bc.extrapolate_away_from_zero
    moved = np.moveaxis(v, axis, -1)
    lines = jnp.asarray(moved.reshape(-1, moved.shape[-1]))
    left, right = jax.jit(jax.vmap(lambda line: hj_scheme(line, h, bc)))(lines)
    back = lambda a: np.moveaxis(np.asarray(a).reshape(moved.shape), -1, axis)  # noqa: E731
    return back(left), back(right)


def test_scheme_table_is_complete():
    assert set(SCHEMES) == set(PAIRS)
    assert all(SCHEMES[k] is PAIRS[k][0] for k in PAIRS)


@pytest.mark.parametrize("periodic", [True, False], ids=["periodic", "extrapolate"])
@pytest.mark.parametrize("name", list(PAIRS))
def test_1d_random_data_matches_hj(name, periodic):
    ours, theirs = PAIRS[name]
    rng = np.random.default_rng(0)
    n = 23  # one length for every trial: jax compiles each primitive once per shape
    for trial in range(5):
        h = float(rng.uniform(0.05, 2.0))
        v = rng.standard_normal(n) * rng.choice([0.01, 1.0, 100.0]) + rng.choice([-1.0, 0.0, 1.0])
        if trial == 0:  # a smooth line with a sign change and a kink
            x = np.linspace(-1, 1, n)
            v = np.abs(x - 0.3) - 0.5
        left, right = ours(torch.tensor(v), 0, h, periodic)
        want_l, want_r = hj_along_axis(theirs, v, 0, h, periodic)
        scale = max(1.0, np.abs(want_l).max(), np.abs(want_r).max())
        np.testing.assert_allclose(left.numpy(), want_l, rtol=1e-10, atol=1e-10 * scale)
        np.testing.assert_allclose(right.numpy(), want_r, rtol=1e-10, atol=1e-10 * scale)


@pytest.mark.parametrize("periodic", [True, False], ids=["periodic", "extrapolate"])
@pytest.mark.parametrize("name", list(PAIRS))
def test_each_axis_of_a_3d_array_matches_hj(name, periodic):
    ours, theirs = PAIRS[name]
    rng = np.random.default_rng(1)
    v = rng.standard_normal((7, 8, 23)) + 0.3
    for axis, h in enumerate([0.3, 0.7, 1.1]):
        left, right = ours(torch.tensor(v), axis, h, periodic)
        assert left.shape == right.shape == v.shape
        want_l, want_r = hj_along_axis(theirs, v, axis, h, periodic)
        np.testing.assert_allclose(left.numpy(), want_l, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(right.numpy(), want_r, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("periodic", [True, False], ids=["periodic", "extrapolate"])
def test_pad_matches_hj_boundary_conditions(periodic):
    rng = np.random.default_rng(2)
    v = rng.standard_normal((6, 5))
    v[0, 0], v[-1, 1] = 0.0, -0.0  # sign(0) = 0: no slope added
    bc = hj_bc.periodic if periodic else hj_bc.extrapolate_away_from_zero
    for width in (1, 2, 3):
        got = pad(torch.tensor(v), 0, width, periodic).numpy()
        want = np.stack([np.asarray(bc(jnp.asarray(v[:, j]), width)) for j in range(5)], 1)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_extrapolation_moves_away_from_zero():
    """Ghost cells never bring the value closer to zero, so no spurious zero level set."""
    v = torch.tensor(
        [0.5, 0.2, 0.6, -0.1, -0.4], dtype=torch.float64
    )  # slopes point towards 0 at both ends
    p = pad(v, 0, 3, periodic=False)
    np.testing.assert_allclose(p[:3].numpy(), [1.4, 1.1, 0.8])
    np.testing.assert_allclose(p[-3:].numpy(), [-0.7, -1.0, -1.3])


def test_grid_upwind_matches_hj_grid_helper():
    """hj's own n-D helper (Grid.upwind_grad_values) on a mixed periodic / bounded grid."""
    n = (7, 8, 23)
    domain = hj.sets.Box(jnp.array([-1.0, -math.pi, 0.0]), jnp.array([2.0, math.pi, 3.0]))
    grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(domain, n, periodic_dims=1)
    rng = np.random.default_rng(3)
    v = rng.standard_normal(n)
    want_l, want_r = jax.jit(lambda u: grid.upwind_grad_values(hj_up.WENO5, u))(jnp.asarray(v))
    for axis in range(3):
        left, right = weno5(torch.tensor(v), axis, float(grid.spacings[axis]), axis == 1)
        np.testing.assert_allclose(
            left.numpy(), np.asarray(want_l)[..., axis], rtol=1e-10, atol=1e-10
        )
        np.testing.assert_allclose(
            right.numpy(), np.asarray(want_r)[..., axis], rtol=1e-10, atol=1e-10
        )


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64], ids=str)
@pytest.mark.parametrize("name", list(PAIRS))
def test_linear_data_is_differentiated_exactly(name, dtype):
    ours = PAIRS[name][0]
    # negative at the left end, positive at the right, increasing: the ghost cells keep the slope
    v = (-1.0 + 0.25 * torch.arange(12, dtype=dtype)).reshape(1, 12)
    left, right = ours(v, 1, 0.1, False)
    assert left.dtype == dtype
    tol = 1e-10 if dtype == torch.float64 else 1e-4
    np.testing.assert_allclose(left.double().numpy(), 2.5, atol=tol)
    np.testing.assert_allclose(right.double().numpy(), 2.5, atol=tol)


ORDER = {"upwind1": (1.8, 2.2), "eno2": (3.6, 4.4), "weno3": (3.6, 9.0), "weno5": (28.0, 36.0)}


@pytest.mark.parametrize("name", list(PAIRS))
def test_order_of_accuracy_on_sin(name):
    """Max error of D^-, D^+ of sin on a periodic grid; ratio of errors when halving h."""
    ours = PAIRS[name][0]
    errs = []
    for N in (32, 64, 128):
        h = 2 * math.pi / N
        x = torch.arange(N, dtype=torch.float64) * h
        left, right = ours(torch.sin(x), 0, h, True)
        errs.append(
            max((left - torch.cos(x)).abs().max().item(), (right - torch.cos(x)).abs().max().item())
        )
    lo, hi = ORDER[name]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert all(lo <= r <= hi for r in ratios), f"{name}: errors {errs}, ratios {ratios}"


def test_one_sided_derivatives_are_upwind():
    """For a kink |x|, D^- sees the left slope and D^+ the right one (no smearing across)."""
    x = torch.linspace(-1, 1, 21, dtype=torch.float64)
    h = float(x[1] - x[0])
    v = x.abs() + 1.0
    j = 10  # the kink
    for name, (ours, _) in PAIRS.items():
        left, right = ours(v, 0, h, False)
        assert abs(left[j - 3] + 1) < 1e-9 and abs(right[j + 3] - 1) < 1e-9, name
        assert left[j] < 0 < right[j], name


def test_weno5_float32_stays_finite_on_steep_kinks():
    x = torch.linspace(-0.1, 0.1, 41, dtype=torch.float64)
    h = float(x[1] - x[0])
    v = 1e4 * x.abs() - 1.0
    want_l, want_r = weno5(v, 0, h, False)
    left, right = weno5(v.float(), 0, h, False)
    assert torch.isfinite(left).all() and torch.isfinite(right).all()
    tol = 50 * 1.2e-7 * v.abs().max().item() / h  # float32 rounding of v, divided by h
    np.testing.assert_allclose(left.double().numpy(), want_l.numpy(), rtol=0, atol=tol)
    np.testing.assert_allclose(right.double().numpy(), want_r.numpy(), rtol=0, atol=tol)


@pytest.mark.parametrize("slope", [1.0, 1e2, 3e3])
def test_weno5_float32_matches_float64_on_kinks(slope):
    x = torch.linspace(-0.1, 0.1, 41, dtype=torch.float64)
    h = float(x[1] - x[0])
    v = slope * x.abs() - 1.0
    want_l, want_r = weno5(v, 0, h, False)
    left, right = weno5(v.float(), 0, h, False)
    tol = 50 * 1.2e-7 * v.abs().max().item() / h  # float32 rounding of v, divided by h
    np.testing.assert_allclose(left.double().numpy(), want_l.numpy(), rtol=0, atol=tol)
    np.testing.assert_allclose(right.double().numpy(), want_r.numpy(), rtol=0, atol=tol)
