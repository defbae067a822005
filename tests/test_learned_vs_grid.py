"""experiments/analysis/learned_vs_grid on synthetic runs and rollouts: the table's totals
counted by hand, every output written, and a clear error when an arm is missing."""

from __future__ import annotations

import csv

import pytest

from deepra.agents.episodes import episode_columns
from experiments.analysis.common import REPO_ROOT
from experiments.analysis.learned_vs_grid import main, rollout_table

COLS = episode_columns(("x", "theta", "xdot", "thetadot"))
ROLL = ["policy", "filtered", "rollouts", "failures", "misses", "interventions", "fallbacks",
        "steps", "min_value", "rate_error_p01"]  # fmt: skip


def _run(path, method, seed, n=4):
    path.mkdir(parents=True)
    with open(path / "episodes.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLS)
        w.writeheader()
        for i in range(n):
            row = dict.fromkeys(COLS, 0)
            row.update(method=method, seed=seed, episode=i, step=1500 * (i + 1), start="fresh")
            row.update(reward_first_10s=10.0 * i + seed, min_value=-0.1 * i, in_target_final=i % 2)
            w.writerow(row)


def _rollouts(path, failures, misses, rate):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=ROLL)
        w.writeheader()
        for k, (f, m) in enumerate(zip(failures, misses, strict=True)):
            w.writerow(dict(policy=f"p{k}", filtered=True, rollouts=10, failures=f, misses=m,
                            interventions=50, fallbacks=10 * k, steps=100, min_value=-k,
                            rate_error_p01=rate - k))  # fmt: skip
            w.writerow(dict(policy=f"p{k}", filtered=False, rollouts=10, failures=10, misses=10,
                            interventions=0, fallbacks=0, steps=100, min_value=-9,
                            rate_error_p01="nan"))  # fmt: skip


def test_rollout_totals_are_counted_by_hand():
    def row(p, f, m, fb, v, r):
        return dict(policy=p, rollouts="10", failures=str(f), misses=str(m), interventions="40",
                    fallbacks=str(fb), steps="100", min_value=str(v), rate_error_p01=str(r))  # fmt: skip

    grid = [row("a", 1, 2, 10, -0.5, -1.0), row("b", 0, 3, 30, -0.2, -2.0)]
    learned = [row("a", 4, 10, 50, -1.5, -0.3), row("b", 5, 10, 70, -2.5, -0.1)]
    t = {(r["filter"], r["policy"]): r for r in rollout_table(grid, learned)}
    g, lv = t["grid", "all"], t["learned", "all"]
    assert (g["rollouts"], g["failures"], g["misses"]) == (20, 1, 5)
    assert (lv["rollouts"], lv["failures"], lv["misses"]) == (20, 9, 20)
    assert g["fallback_share"] == pytest.approx(0.2)  # mean of 0.1 and 0.3
    assert lv["min_value"] == -2.5 and g["rate_error_p01"] == -2.0
    assert t["learned", "b"]["changed_share"] == pytest.approx(0.4)


def test_main_writes_the_figure_tables_and_tensorboard(tmp_path):
    for s in (1, 2):
        _run(tmp_path / "grid" / f"g{s}", "sac_racbf", s)
        _run(tmp_path / "learned" / f"l{s}", "sac_racbf_learned", s)
    _rollouts(tmp_path / "g.csv", [1, 2], [0, 1], -1.5)
    _rollouts(tmp_path / "l.csv", [3, 4], [10, 10], -0.5)
    out = tmp_path / "out"
    args = ["--grid-runs", str(tmp_path / "grid"), "--learned-runs", str(tmp_path / "learned"),
            "--grid-rollouts", str(tmp_path / "g.csv"), "--learned-rollouts", str(tmp_path / "l.csv"),
            "--network", str(REPO_ROOT / "weights" / "cartpole_distilled_value.pt"),
            "--window", "1", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    md = (out / "rollouts.md").read_text()
    assert "| grid | all | 20 | **3** | **1** |" in md
    assert "| learned | all | 20 | **7** | **20** |" in md
    with open(out / "headline.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 4 * 2 * 4  # quantities x arms x episodes
    reward = [r for r in rows if r["quantity"] == "reward_first_10s" and r["value"] == "grid"]
    assert float(reward[2]["mean"]) == pytest.approx(20.0 + 1.5)  # seeds 1 and 2 at episode 2
    assert (out / "headline.png").stat().st_size > 20_000
    assert list((out / "tb").glob("events.out.tfevents.*"))


def test_a_missing_arm_is_named(tmp_path):
    _run(tmp_path / "grid" / "g1", "sac_racbf", 1)
    _rollouts(tmp_path / "g.csv", [1], [0], -1.0)
    args = ["--grid-runs", str(tmp_path / "grid"), "--learned-runs", str(tmp_path / "grid"),
            "--grid-rollouts", str(tmp_path / "g.csv"), "--learned-rollouts", str(tmp_path / "g.csv"),
            "--network", str(REPO_ROOT / "weights" / "cartpole_distilled_value.pt"),
            "--out", str(tmp_path / "out")]  # fmt: skip
    with pytest.raises(SystemExit, match="sac_racbf_learned"):
        main(args)


def test_traces_read_both_values_along_the_same_episode(tmp_path):
    """learned_vs_grid_traces on a tiny grid: one episode behind each filter, every step
    traced, and the learned value at the start is the network's own, less the 0.05 level."""
    import math

    import torch

    from deepra.neural.value import NeuralValue
    from experiments.analysis.learned_vs_grid_traces import main as traces_main

    out = tmp_path / "fixed"
    grid = ["problem.grid.shape=[9,9,9,9]", "solver.compile=false", f"cache_dir={tmp_path}"]
    actor = REPO_ROOT / "weights" / "demo_actor.pt"
    assert traces_main(["--actors", str(actor), "--episodes", "1", "--grid", *grid,
                        "--out", str(out)]) == 0  # fmt: skip
    with open(out / "episodes.csv", newline="") as fh:
        eps = list(csv.DictReader(fh))
    assert [e["filter"] for e in eps] == ["learned", "grid"]
    for e in eps:  # an unsafe episode says where it first failed
        assert (e["unsafe"] == "1") == (e["unsafe_time_to_go"] not in ("", "nan"))
    with open(out / "traces.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 1500
    assert all(
        math.isfinite(float(r["v_learned"])) and math.isfinite(float(r["v_grid"])) for r in rows
    )
    first = rows[0]
    x = torch.tensor([[float(first[k]) for k in ("x", "theta", "xdot", "thetadot")]])
    net = NeuralValue.load(REPO_ROOT / "weights" / "cartpole_distilled_value.pt", delta=0.0)
    assert float(first["time_to_go"]) == 15.0
    expect = float(net.value(x.double(), -10.0)) - 0.05  # frozen beyond the 10 s horizon
    assert float(first["v_learned"]) == pytest.approx(expect, abs=1e-5)
    assert "| learned | 1 |" in (out / "summary.md").read_text()
