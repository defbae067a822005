"""Metrics against a truth: hand-counted sets, analytic value functions, a grid truth."""

from __future__ import annotations

import pytest
import torch

from deepra.grid import Grid, GridValue
from deepra.neural.metrics import (
    Evaluator,
    compare_on_slice,
    compare_on_states,
    draw_comparison,
    figure_to_array,
    load_truth,
    mean_over_times,
    sample_states,
    set_metrics,
)
from deepra.value import ValueEvaluation, ValueFunction


class Disc(ValueFunction):
    """``V = r(t) - |x|`` with ``r = 1 - t`` (an analytic 2-D value function)."""

    state_dim, horizon = 2, 1.0

    def __init__(self, shift: float = 0.0) -> None:
        self.shift = shift

    def evaluate(self, x, t):
        x, t = self._check_inputs(x, t)
        r = 1 - t + self.shift
        n = x.norm(dim=-1)
        return ValueEvaluation(r - n, -torch.ones_like(n), -x / n.clamp_min(1e-12)[..., None])


def test_set_metrics_by_hand():
    learned = torch.tensor([1.0, 1.0, -1.0, -1.0, 0.0, 2.0])
    truth = torch.tensor([1.0, -1.0, 1.0, -1.0, -2.0, 0.0])
    m = set_metrics(learned, truth)
    # safe sets: learned {0, 1, 4, 5}, truth {0, 2, 5}: intersection 2, union 5
    assert m["iou"] == pytest.approx(2 / 5)
    assert m["false_safe"] == pytest.approx(2 / 6)  # points 1 and 4
    assert m["false_unsafe"] == pytest.approx(1 / 6)  # point 2
    assert m["mse"] == pytest.approx((0 + 4 + 4 + 0 + 4 + 4) / 6)
    empty = set_metrics(-torch.ones(3), -torch.ones(3))
    assert empty == {"mse": 0.0, "iou": 1.0, "false_safe": 0.0, "false_unsafe": 0.0}
    with pytest.raises(ValueError, match="differ in shape"):
        set_metrics(torch.zeros(2), torch.zeros(3))


def test_compare_analytic_discs():
    """Radii 1.5 and 1.7 at t = -0.5: IoU = (1.5/1.7)^2 (up to sampling)."""
    x = sample_states([-2, -2], [2, 2], 200_000, seed=0)
    per_t = compare_on_states(Disc(), Disc(0.2), x, [-0.5, 0.0])
    assert per_t["-0.5"]["iou"] == pytest.approx((1.5 / 1.7) ** 2, abs=0.01)
    assert per_t["-0.5"]["false_safe"] == 0.0  # the learned disc is inside the true one
    assert per_t["-0.5"]["false_unsafe"] == pytest.approx(
        torch.pi * (1.7**2 - 1.5**2) / 16, abs=0.005
    )
    assert per_t["0"]["mse"] == pytest.approx(0.04)
    mean = mean_over_times(per_t)
    assert mean["mse"] == pytest.approx(0.04)
    on_slice, da, db = compare_on_slice(
        Disc(), Disc(0.2), [-0.5], [0, 1], None, [[-2, 2], [-2, 2]], 401
    )
    assert on_slice["-0.5"]["iou"] == pytest.approx((1.5 / 1.7) ** 2, abs=0.01)
    assert da.values.shape == (1, 401, 401)
    img = figure_to_array(draw_comparison(da, db, "discs"))
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype.name == "uint8"


def test_sample_states_own_generator():
    torch.manual_seed(0)
    a = sample_states([-1, 0], [1, 3], 1000, seed=5)
    state = torch.get_rng_state()
    b = sample_states([-1, 0], [1, 3], 1000, seed=5)
    assert torch.equal(a, b) and torch.equal(state, torch.get_rng_state())
    assert (a[:, 0] >= -1).all() and (a[:, 0] <= 1).all() and (a[:, 1] >= 0).all()


def test_evaluator_against_a_grid_truth():
    grid = Grid.from_bounds([-2.0, -2.0], [2.0, 2.0], [81, 81])
    times = torch.tensor([-1.0, 0.0], dtype=torch.float64)
    xs = grid.states()
    values = torch.stack([Disc().value(xs, float(t)) for t in times])
    truth = GridValue(grid, times, values)
    ev = Evaluator(truth, None, [-2, -2], [2, 2], [-1.0, -0.5], 5000, 1, [0, 1], None,
                   [[-2, 2], [-2, 2]], 51)  # fmt: skip
    m = ev.metrics(truth)
    assert m["states/iou/t=-1"] == 1.0 and m["slice/mse/mean"] == 0.0
    m2 = ev.metrics(Disc(0.1))
    assert 0.8 < m2["states/iou/mean"] < 1 and m2["states/false_safe/mean"] > 0
    assert ev.figure(Disc(), "x") is not None
    assert Evaluator(None, None, [-2, -2], [2, 2], [-1.0], 10, 1, [0, 1], None,
                     [[-2, 2], [-2, 2]], 11).metrics(Disc()) == {}  # fmt: skip


def test_load_truth_errors(tmp_path):
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['kind'\] in truth"):
        load_truth({"source": "grid", "path": None, "kind": 1}, {}, {}, 2, tmp_path, False)
    with pytest.raises(ValueError, match="unknown truth source 'oracle'"):
        load_truth({"source": "oracle", "path": None}, {}, {}, 2, tmp_path, False)
    with pytest.raises(ValueError, match="needs truth.path"):
        load_truth({"source": "file", "path": None}, {}, {}, 2, tmp_path, False)
    assert load_truth({"source": "none", "path": None}, {}, {}, 2, tmp_path, False) == (
        None,
        "none",
    )
