"""Axes and grids: node placement (hj_reachability's convention), sinh stretching, config."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from reference import sinh_parameters

from deepra.grid import Axis, Grid


def test_bounded_axis_includes_both_ends():
    a = Axis(-1.9, 1.9, 13)
    np.testing.assert_allclose(a.nodes().numpy(), np.linspace(-1.9, 1.9, 13), rtol=0, atol=1e-15)
    assert a.spacing == pytest.approx(3.8 / 12)
    assert a.nodes()[0].item() == -1.9 and a.nodes()[-1].item() == 1.9


def test_periodic_axis_excludes_the_endpoint():
    a = Axis(-math.pi, math.pi, 12, periodic=True)
    np.testing.assert_allclose(
        a.nodes().numpy(), np.linspace(-math.pi, math.pi, 12, endpoint=False), atol=1e-15
    )
    assert a.spacing == pytest.approx(2 * math.pi / 12)
    assert a.nodes()[-1].item() < math.pi


def test_grid_states_are_ij_ordered():
    g = Grid.from_bounds([0.0, -1.0, 0.0], [1.0, 1.0, 2 * math.pi], [3, 5, 4], periodic_dims=(2,))
    s = g.states()
    assert s.shape == (3, 5, 4, 3) and g.shape == (3, 5, 4) and g.ndim == 3 and g.num_nodes == 60
    assert g.periodic_dims == (2,)
    assert s[2, 0, 0].tolist() == [1.0, -1.0, 0.0]
    np.testing.assert_allclose(s[0, 4, 3].numpy(), [0.0, 1.0, 1.5 * math.pi])
    assert s.dtype == torch.float64 and g.states(torch.float32).dtype == torch.float32


@pytest.mark.parametrize(
    "lo, hi, c, beta", [(-10.0, 10.0, 0.0, 4.0), (-1.0, 3.0, 0.2, 2.5), (0.0, 1.0, 0.9, 6.0)]
)
def test_stretched_axis_is_the_sinh_map(lo, hi, c, beta):
    n = 21
    a = Axis(lo, hi, n, stretch=beta, centre=c)
    A, xi0 = sinh_parameters(lo, hi, c, beta)
    xi = np.arange(n) / (n - 1)
    want = c + A * np.sinh(beta * (xi - xi0))
    x = a.nodes().numpy()
    np.testing.assert_allclose(x, want, rtol=1e-9, atol=1e-9 * (hi - lo))
    assert x[0] == lo and x[-1] == hi and np.all(np.diff(x) > 0)
    # the finest cell is the one holding the centre (or its neighbour)
    k = int(np.argmin(np.diff(x)))
    j = int(np.searchsorted(x, c, side="right")) - 1
    assert abs(k - j) <= 1
    assert a.min_spacing() == pytest.approx(np.diff(x).min())
    # the map, its inverse and its metric are consistent
    xs = torch.tensor(np.linspace(lo, hi, 57))
    torch.testing.assert_close(a.to_physical(a.to_computational(xs)), xs, rtol=1e-12, atol=1e-12)
    z = torch.tensor(np.linspace(0.05, 0.95, 11))
    eps = 1e-6
    fd = (a.to_physical(z + eps) - a.to_physical(z - eps)) / (2 * eps)
    torch.testing.assert_close(a.metric(z), fd, rtol=1e-7, atol=1e-9)
    assert a.spacing == pytest.approx(1 / (n - 1))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(lo=1.0, hi=1.0, n=5), "finite lo < hi"),
        (dict(lo=0.0, hi=math.inf, n=5), "finite lo < hi"),
        (dict(lo=0.0, hi=1.0, n=1), "n >= 2"),
        (dict(lo=0.0, hi=1.0, n=2.5), "integer"),
        (dict(lo=0.0, hi=1.0, n=5, stretch=-1.0), "stretch must be >= 0"),
        (
            dict(lo=0.0, hi=1.0, n=5, stretch=1.0, periodic=True),
            "periodic axis cannot be stretched",
        ),
        (dict(lo=0.0, hi=1.0, n=5, stretch=1.0, centre=1.0), "centre"),
    ],
)
def test_axis_rejects_bad_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Axis(**kwargs)


def test_grid_from_bounds_errors():
    with pytest.raises(ValueError, match="one entry per dimension"):
        Grid.from_bounds([0.0], [1.0, 2.0], [3, 3])
    with pytest.raises(ValueError, match="periodic dims"):
        Grid.from_bounds([0.0, 0.0], [1.0, 1.0], [3, 3], periodic_dims=(2,))
    with pytest.raises(ValueError, match="stretch and centre"):
        Grid.from_bounds([0.0, 0.0], [1.0, 1.0], [3, 3], stretch=[0.0])


def test_grid_from_config():
    g = Grid.from_config(
        {
            "lo": [-1.9, "-pi"],
            "hi": [1.9, "pi"],
            "shape": [11, 12],
            "stretch": None,
            "centre": None,
        },
        periodic_dims=(1,),
    )
    assert g.shape == (11, 12) and g.periodic_dims == (1,)
    assert g.lo == (-1.9, -math.pi) and g.hi == (1.9, math.pi)
    with pytest.raises(ValueError, match=r"unknown grid key\(s\) \['size'\]"):
        Grid.from_config({"lo": [0], "hi": [1], "shape": [3], "size": 3})
    with pytest.raises(ValueError, match="missing 'shape'"):
        Grid.from_config({"lo": [0], "hi": [1]})


def test_grid_to_config_round_trips_through_axes():
    g = Grid.from_bounds(
        [-1.0, -math.pi],
        [2.0, math.pi],
        [7, 8],
        periodic_dims=(1,),
        stretch=[2.0, 0.0],
        centre=[0.5, 0.0],
    )
    again = Grid(tuple(Axis(**a) for a in g.to_config()["axes"]))
    assert again == g
    assert "stretch 2 at 0.5" in g.describe() and "periodic" in g.describe()
