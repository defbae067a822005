"""experiments/aggregate.py on synthetic runs: the statistics over seeds."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from reference import load_experiment

from deepra.agents.episodes import episode_columns

AGG = load_experiment("aggregate")
COLS = episode_columns(("x", "theta", "xdot", "thetadot"))


def _write_run(path, method, seed, unsafe, reward):
    path.mkdir(parents=True)
    with open(path / "episodes.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLS)
        w.writeheader()
        for i, (u, r) in enumerate(zip(unsafe, reward, strict=True)):
            row = dict.fromkeys(COLS, 0)
            row.update(method=method, seed=seed, episode=i, step=100 * (i + 1), unsafe=u)
            row.update(reward_first_10s=r, dist_x=0.1 * i, start="fresh")
            w.writerow(row)


def test_table_and_curves_take_mean_and_std_over_seeds(tmp_path):
    _write_run(tmp_path / "a", "sac", 1, [1, 1, 0, 0], [1, 2, 3, 4])  # 50 % unsafe
    _write_run(tmp_path / "b", "sac", 2, [1, 0, 0, 0], [3, 4, 5, 6])  # 25 %
    _write_run(tmp_path / "c", "sac_racbf", 1, [0, 0, 0], [0, 0, 0])
    res = AGG.aggregate([tmp_path], tmp_path / "out", window=1)
    t = {r["method"]: r for r in res["table1"]}
    assert t["sac"]["pct_unsafe_mean"] == pytest.approx(37.5)
    assert t["sac"]["pct_unsafe_std"] == pytest.approx(np.std([50, 25], ddof=1))
    # one seed has no sample spread: NaN (shown as "-"), not 0
    assert math.isnan(t["sac_racbf"]["pct_unsafe_std"]) and t["sac_racbf"]["seeds"] == 1
    c = AGG.curves(AGG.find_runs([tmp_path]), "reward_first_10s", window=2)
    np.testing.assert_allclose(c["sac"]["mean"], [2, 2.5, 3.5, 4.5])  # smoothed, then averaged
    np.testing.assert_allclose(c["sac"]["step"], [100, 200, 300, 400])
    assert math.isclose(c["sac"]["std"][0], np.std([1, 3], ddof=1))
    md = (tmp_path / "out" / "table1.md").read_text()
    assert "| SAC | 2 | 4 | 37.500 ± 17.678 | 99.437 |" in md
    assert not (tmp_path / "out" / "learned_vs_grid.md").exists()  # no learned arm here


def test_end_of_training_reward_against_sac_and_the_learned_arm(tmp_path):
    _write_run(tmp_path / "a", "sac", 1, [1, 1, 0, 0], [1, 2, 3, 4])
    _write_run(tmp_path / "b", "sac", 2, [1, 0, 0, 0], [3, 4, 5, 6])
    _write_run(tmp_path / "c", "sac_racbf", 1, [0, 0, 0, 0], [0, 0, 4, 5])
    _write_run(tmp_path / "d", "sac_racbf_learned", 1, [0, 1, 0, 0], [0, 0, 0, 9])
    res = AGG.aggregate([tmp_path], tmp_path / "out", last=2)
    t = {r["method"]: r for r in res["table1"]}
    assert t["sac"]["reward_first_10s_last_mean"] == pytest.approx((3.5 + 5.5) / 2)
    assert t["sac_racbf"]["reward_last_vs_sac"] == pytest.approx(4.5 / 4.5)
    assert t["sac_racbf_learned"]["reward_last_vs_sac"] == pytest.approx(4.5 / 4.5)
    assert t["sac_racbf_learned"]["pct_unsafe_mean"] == pytest.approx(25.0)
    md = (tmp_path / "out" / "learned_vs_grid.md").read_text()
    assert "| % unsafe | 0.000 | 25.000 |" in md
    with pytest.raises(ValueError, match="--last"):
        AGG.aggregate([tmp_path], tmp_path / "out", last=0)


def test_duplicate_runs_and_empty_dirs_are_errors(tmp_path):
    with pytest.raises(ValueError, match="no episodes.csv"):
        AGG.find_runs([tmp_path])
    _write_run(tmp_path / "a", "sac", 1, [0], [0])
    _write_run(tmp_path / "b", "sac", 1, [0], [0])
    with pytest.raises(ValueError, match="two runs of method 'sac' with seed 1"):
        AGG.find_runs([tmp_path])
    assert AGG.main([str(tmp_path / "nothing")]) == 2


def test_caption_lists_each_departure_from_the_papers_filter():
    agg = load_experiment("aggregate")
    paper = {
        "method": {"name": "sac_racbf", "filter": True},
        "problem": {"name": "cartpole"},
        "filter": {"alpha": 5.0, "margin": 0.0, "margin_band": None, "lookahead_dt": None,
                   "fallback_candidates": None},
        "value": {"source": "grid", "delta": None},
        "dense_end": None,
    }  # fmt: skip
    assert agg.departures(paper) == ["an infeasible QP takes the HJ optimal (bang-bang) control"]
    ours = {
        **paper,
        "problem": {"name": "cartpole_resolved",
                    "grid": {"shape": [51] * 4, "lo": [-1.9, "-pi", -6, -8],
                             "hi": [1.9, "pi", 6, 8], "stretch": [0, 0, 4, 4]}},
        "filter": {"alpha": 5.0, "margin": 0.2, "margin_band": 0.01, "lookahead_dt": 0.01,
                   "fallback_candidates": 21},
        "value": {"source": "grid", "delta": 0.05},
        "dense_end": {"span": 0.5, "n_times": 101},
    }  # fmt: skip
    found = agg.departures(ours)
    assert len(found) == 6
    for part in ("cartpole_resolved", "0.5 s", "V - 0.05", "margin 0.2", "0.01", "best of 21"):
        assert any(part in line for line in found), part
    assert agg.departures({**paper, "method": {"name": "sac", "filter": False}}) == []
    # set mode, a margin on the target and a failure set other than the paper's problem's
    # (conf/problem/cartpole.yaml: |x| <= 1.5, the pole's band, speeds within +-20)
    paper_failure = {"type": "union", "sets": [
        {"type": "complement", "set": {"type": "box", "lo": [-1.5, None, None, None],
                                       "hi": [1.5, None, None, None]}},
        {"type": "box", "lo": [None, "pi / 8", None, None], "hi": [None, "pi / 4", None, None]},
        {"type": "complement", "set": {"type": "box", "lo": [None, None, -20, -20],
                                       "hi": [None, None, 20, 20]}}]}  # fmt: skip
    same = {**paper, "problem": {"name": "cartpole", "mode": "tube", "failure": paper_failure}}
    assert agg.departures(same) == agg.departures(paper)
    box = {"type": "complement", "set": {"type": "box", "lo": [None, None, -6, -8],
                                          "hi": [None, None, 6, 8]}}  # fmt: skip
    failure = {**paper_failure, "sets": [*paper_failure["sets"][:2], box]}
    margin = {**paper, "problem": {"name": "cartpole", "mode": "set", "target_margin": 0.02,
                                   "failure": failure}}  # fmt: skip
    found = agg.departures(margin)
    assert any("in the target at the deadline" in line for line in found)
    assert any("shrunk by 0.02" in line for line in found)
    assert (
        "failure outside xdot -6..6, thetadot -8..8 in place of the paper's outside "
        "xdot -20..20, thetadot -20..20" in found
    )
    text = agg.caption({"sac_racbf": ours, "sac": {"method": {"filter": False}}}, agg.LABELS)
    assert "- SAC-RACBF: grid `cartpole_resolved`" in text and "- SAC:" not in text
