"""The guarantee in MuJoCo, reduced for CI: the demo grid value, 3.2 s to the deadline.

The full study (the paper's 51^4 grid, 1,000 rollouts per policy, the alpha and margin
table) is ``experiments/filter_rollouts.py``; its results are committed under
``experiments/results/filter_rollouts/``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from deepra.config import app_config
from deepra.filter import SafetyFilter
from deepra.filter.rollouts import POLICIES, run_rollouts, sample_safe_states
from deepra.grid.io import solve_from_config
from deepra.problem import problem_from_config

ROOT = Path(__file__).resolve().parents[2]
DEFAULTS = app_config("filter_rollouts")["filter"]


pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(scope="module")
def demo():
    cfg = app_config("solve_grid", ["problem=cartpole_demo"])
    problem = problem_from_config(cfg["problem"])
    value, _, _ = solve_from_config(cfg, ROOT, progress=False)
    grid = value.grid
    lo = np.array([a.lo for a in grid.axes])
    hi = np.array([a.hi for a in grid.axes])
    starts = sample_safe_states(value, lo, hi, 100, value.horizon, np.random.default_rng(0))
    return problem, value, starts


@pytest.mark.parametrize("policy", POLICIES)
def test_default_filter_has_no_failures_where_the_unfiltered_policy_fails(demo, policy):
    problem, value, starts = demo
    filt = SafetyFilter(
        problem.dynamics, value, alpha=DEFAULTS["alpha"][0], margin=DEFAULTS["margin"][0]
    )
    on = run_rollouts(problem, filt, starts, value.horizon, policy, progress=False)
    off = run_rollouts(problem, filt, starts, value.horizon, policy, filtered=False, progress=False)
    assert off.failures >= 50, off  # the adversary really does drive into the failure set
    assert on.failures == 0, on
    assert on.interventions > 0 and off.interventions == 0
    assert on.steps == off.steps == len(starts) * round(value.horizon / 0.01)
    # the per-rollout flags add up to the counts, in the order of the starts
    assert len(off.failed) == len(on.missed) == len(starts)
    assert sum(off.failed) == off.failures and sum(on.missed) == on.misses


def test_the_app_runs_on_a_neural_value(tmp_path):
    """``value.source=neural``: the starts come from the network's own V - delta >= 0 and the
    filter runs on it (plumbing only; an untrained network is no safety filter)."""
    from reference import load_experiment

    from deepra.neural import recipe
    from deepra.neural.value import NeuralValue, build_network

    cfg = app_config(
        "filter_rollouts",
        ["problem=cartpole_demo", "rollouts.n=3", "rollouts.policies=[random]", "progress=false"],
    )
    model_cfg = recipe("small", model={"width": 16}).model
    torch.manual_seed(0)
    net = build_network(cfg["problem"], model_cfg)
    path = NeuralValue(net).save(tmp_path / "value.pt", cfg["problem"])
    # a negative level lifts the untrained network's values, so safe starts exist; the
    # starts are drawn from the unshifted value, at start_level
    cfg["value"] = {"source": "neural", "path": str(path), "delta": -0.5}
    cfg["rollouts"]["start_level"] = -0.5
    rows = load_experiment("filter_rollouts").run(cfg, tmp_path / "out", ROOT)
    assert [r["filtered"] for r in rows] == [True, False]
    assert all(r["rollouts"] == 3 for r in rows)
    assert rows[0]["grid"].startswith("neural") and "delta 0)" in rows[0]["grid"]
    assert all(r["delta"] == -0.5 and r["start_level"] == -0.5 for r in rows)
    # starts.csv: one row per start and configuration, its flags adding up to the counts
    import csv

    with (tmp_path / "out" / "starts.csv").open() as fh:
        starts = list(csv.DictReader(fh))
    assert len(starts) == 6 and {"x", "theta", "xdot", "thetadot"} <= set(starts[0])
    assert all(float(s["value"]) >= -0.5 for s in starts)  # drawn from V >= start_level
    for r in rows:
        mine = [s for s in starts if s["filtered"] == str(r["filtered"])]
        assert sum(s["failed"] == "True" for s in mine) == r["failures"]
        assert sum(s["missed"] == "True" for s in mine) == r["misses"]
    # rollouts.starts_file: the same states again (another filter's starts), in their order
    again = dict(cfg, rollouts={**cfg["rollouts"], "starts_file": str(tmp_path / "out" / "starts.csv"),
                                "n": 99, "unfiltered": False})  # fmt: skip
    load_experiment("filter_rollouts").run(again, tmp_path / "again", ROOT)
    with (tmp_path / "again" / "starts.csv").open() as fh:
        reused = list(csv.DictReader(fh))
    assert [(s["start"], s["x"], s["thetadot"]) for s in reused] == [
        (s["start"], s["x"], s["thetadot"]) for s in starts if s["filtered"] == "True"
    ]
    # rollouts.disturbance: the worst case against the filter's own value, recorded per row
    adv = {**again["rollouts"], "disturbance": "adversarial"}
    rows_adv = load_experiment("filter_rollouts").run(
        dict(cfg, rollouts=adv), tmp_path / "adv", ROOT
    )
    assert [r["disturbance"] for r in rows_adv] == ["adversarial"]
    assert "| adversarial |" in (tmp_path / "adv" / "rollouts.md").read_text()
    bad = dict(cfg, rollouts={**cfg["rollouts"], "starts_file": str(tmp_path / "nope.csv")})
    with pytest.raises(FileNotFoundError, match="rollouts.starts_file"):
        load_experiment("filter_rollouts").run(bad, tmp_path / "bad", ROOT)
    cfg["value"] = {"source": "neural", "path": str(tmp_path / "missing.pt")}
    with pytest.raises(ValueError, match="no network file"):
        load_experiment("filter_rollouts").run(cfg, tmp_path / "out2", ROOT)
    # the level has one name: the old filter.value_shift is refused and points to it
    cfg["value"] = {"source": "grid", "path": None, "delta": [0.0, 0.05]}
    with pytest.raises(ValueError, match="value_shift is now value.delta"):
        bad = {**cfg, "filter": {**cfg["filter"], "value_shift": [0.05]}}
        load_experiment("filter_rollouts").run(bad, tmp_path / "out3", ROOT)
    with pytest.raises(ValueError, match="value.delta must be a number"):
        bad = {**cfg, "value": {**cfg["value"], "delta": ["big"]}}
        load_experiment("filter_rollouts").run(bad, tmp_path / "out4", ROOT)


def test_the_app_sweeps_grid_levels_from_the_same_unshifted_starts(tmp_path):
    """``value.delta`` as a list: one run per level on V - delta; the starts are drawn
    from the unshifted V (they cover {V >= 0}, so some start below the level)."""
    import csv

    from reference import load_experiment

    cfg = app_config(
        "filter_rollouts",
        [
            "problem=cartpole_demo",
            "rollouts.n=20",
            "rollouts.policies=[toward_failure]",
            "rollouts.unfiltered=false",
            "progress=false",
            "value.delta=[0,0.05]",
        ],
    )
    rows = load_experiment("filter_rollouts").run(cfg, tmp_path / "out", ROOT)
    assert [r["delta"] for r in rows] == [0.0, 0.05]
    assert all(r["start_level"] == 0.0 for r in rows)
    with (tmp_path / "out" / "starts.csv").open() as fh:
        starts = list(csv.DictReader(fh))
    assert {s["delta"] for s in starts} == {"0.0", "0.05"}
    assert all(float(s["value"]) >= 0.0 for s in starts)
    # the filter's value at each start is V - delta: the lowest it saw is at most that
    for r in rows:
        mine = [float(s["value"]) for s in starts if float(s["delta"]) == r["delta"]]
        assert r["min_value"] <= min(mine) - r["delta"] + 1e-9


def test_rows_written_with_value_shift_read_in_todays_terms():
    """A grid row's shift was already its level; a network row's was on top of its file's."""
    from reference import load_experiment

    legacy_row = load_experiment("filter_rollouts").legacy_row
    grid = {"grid": "51 over [-1.9, 1.9] ...", "value_shift": "0.05", "start_level": "0.0"}
    want = {"grid": grid["grid"], "delta": 0.05, "start_level": 0.0, "disturbance": "none"}
    assert legacy_row(grid) == want
    net = {"grid": "neural v.pt (delta 0.541218)", "value_shift": "0.0", "start_level": "0.0"}
    got = legacy_row(net)
    assert got["delta"] == pytest.approx(0.541218) and got["start_level"] == pytest.approx(0.541218)
    today = {"grid": "neural v.pt (delta 0)", "delta": 0.3, "start_level": 0.3,
             "disturbance": "uniform"}  # fmt: skip
    assert legacy_row(today) is today
    # rows from before the simulator's disturbances had none
    assert legacy_row({"delta": 0.3, "start_level": 0.0})["disturbance"] == "none"
