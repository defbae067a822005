"""experiments/analysis/value_headroom.py: a set-mode value never exceeds the largest ``l``
(the target's half-width less its margin), which the headroom row must show; the counts are
checked against a direct count on the saved values."""

from __future__ import annotations

import pytest

from deepra.grid import Grid, SolverSettings, solve
from deepra.grid.io import save
from deepra.problem import problem_from_config
from experiments.analysis import value_headroom as vh

WALL = {"type": "complement", "set": {"type": "box", "lo": [-1.0, None], "hi": [1.0, None]}}


def _solve(mode: str, margin: float):
    p = problem_from_config({
        "dynamics": {"_target_": "deepra.dynamics.DoubleIntegrator", "u_max": 1.0},
        "target": {"type": "box", "lo": [-0.5, -0.4], "hi": [0.5, 0.4]},
        "failure": WALL, "horizon": 0.6, "mode": mode, "target_margin": margin,
    })  # fmt: skip
    grid = Grid.from_bounds([-1.5, -1.0], [1.5, 1.0], [61, 41])
    fast = SolverSettings(compile=False, dtype="float64", device="cpu")
    return solve(p, grid, [-0.6, -0.3, 0.0], fast, progress=False)


@pytest.mark.parametrize("margin", [0.0, 0.1])
def test_a_set_value_has_no_more_room_than_its_target_half_width(margin, tmp_path, capsys):
    v = _solve("set", margin)
    row = vh.headroom(v, 0.05)
    # the largest l is the box's smallest half-width (0.4) less the margin; V <= max l
    assert row["max_v"] <= 0.4 - margin + 1e-9
    assert row["max_v"] > 0.4 - margin - 0.1  # and the set is not empty of room
    assert row["headroom"] == pytest.approx(row["max_v"] - 0.05)
    first, after = v.values[0], v.values[1]
    assert row["nodes_v_ge_delta"] == int((first >= 0.05).sum())
    assert row["nodes_v_ge_0"] == int((first >= 0).sum())
    want = float(((first >= 0.05) & (after < 0.05)).sum()) / int((first >= 0.05).sum())
    assert row["share_dropping"] == pytest.approx(want)
    assert (row["mode"], row["target_margin"], row["next_slice_dt"]) == ("set", margin, 0.3)
    path = save(v, tmp_path / "v.pt")
    assert vh.main([f"name={path}"]) == 0
    assert f"| name | set | {margin:g} | {row['max_v']:.4f} |" in capsys.readouterr().out


def test_a_shorter_horizon_loses_nodes_from_the_frozen_slice():
    """On a value that is still growing in the horizon (a tube over 0.6 s), some nodes of
    V(-0.6) >= delta are below it at -0.3: the share is positive there."""
    row = vh.headroom(_solve("tube", 0.0), 0.05)
    assert row["share_dropping"] > 0


def test_the_per_slice_table_counts_the_nearest_slice():
    """Each stored slice once, and nothing for a time past the file's horizon."""
    v = _solve("set", 0.1)
    rows = vh.by_time(v, 0.05, [5.0, 0.6, 0.35, 0.31, 0.0])
    assert [r["tau"] for r in rows] == pytest.approx([0.6, 0.3, 0.0])
    for r, i in zip(rows, (0, 1, 2), strict=True):
        assert r["max_v"] == pytest.approx(float(v.values[i].max()), rel=1e-6)
        assert r["nodes_v_ge_delta"] == int((v.values[i].float() >= 0.05).sum())
    assert rows[2]["max_v"] <= 0.4 - 0.1 + 1e-6  # at the deadline V = l, at most max l
