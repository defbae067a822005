"""experiments/analysis/missed_episode_traces.py: the last time to go at a level, the choice
of episodes, and a replay of an at-scale job that reproduces the job's deterministic
episodes from their recorded starts."""

from __future__ import annotations

import csv
import gzip
import math

import numpy as np
import pytest
from agent_helpers import TINY, tiny_config
from reference import load_experiment

from deepra.config import app_config
from experiments.analysis import missed_episode_traces as mt

TRAIN = load_experiment("train_agent")
APP = load_experiment("evaluate_agent")


def test_last_time_to_go_at_or_above_a_level():
    # three filter calls (0.3, 0.2 and 0.1 s to go), four episodes
    v = np.array([[1.0, -1.0, -1.0, 0.0], [1.0, 1.0, -1.0, -0.5], [-1.0, 1.0, -1.0, -0.5]])
    got = mt.last_tau_at_or_above(v, 0.0, 0.1)
    assert got[:2] == pytest.approx([0.2, 0.1]) and math.isnan(got[2])
    assert got[3] == pytest.approx(0.3)
    assert mt.last_tau_at_or_above(v, -0.5, 0.1)[3] == pytest.approx(0.1)


def _row(actor, hit, speed=0.0):
    return {"actor": actor, "in_target_final": str(hit), "start_xdot": str(speed),
            "start_thetadot": "0.0"}  # fmt: skip


def test_pick_takes_as_many_in_target_as_missed_per_actor_and_skips_fast_starts():
    rows = [_row("a", 0)] * 3 + [_row("a", 1)] * 5 + [_row("b", 1)] * 4
    rows += [_row("c", 0), _row("c", 0, speed=25.0), _row("c", 1), _row("c", 1)]
    got = mt.pick(rows, per_actor=2, rng=np.random.default_rng(0))
    count = lambda a, g: sum(r["actor"] == a and r["group"] == g for r in got)  # noqa: E731
    assert [count("a", g) for g in mt.GROUPS] == [2, 2]
    assert [count("b", g) for g in mt.GROUPS] == [0, 0]  # no missed episode to pair
    assert [count("c", g) for g in mt.GROUPS] == [1, 1]  # the 25 m/s start is refused
    assert all(r["in_target_final"] == ("0" if r["group"] == "missed" else "1") for r in got)


def test_a_replay_reproduces_the_jobs_deterministic_episodes(grid_cache, tmp_path):
    trained = tmp_path / "trained"
    TRAIN.run(tiny_config(grid_cache), trained)
    cfg = app_config(
        "evaluate_agent",
        ["method=sac_cbf", *TINY, f"cache_dir={grid_cache}", f"evaluate.actor=[{trained}/actor.pt]",
         "evaluate.episodes=6", "evaluate.envs=6", "evaluate.deterministic=true",
         "env.disturbance=adversarial"],
    )  # fmt: skip
    job = tmp_path / "job"
    APP.run(cfg, job)
    with (job / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    # pick() needs both outcomes; relabel the job's first three episodes as missed (the
    # replay's own outcome is what is checked, against the job's recorded end distances)
    for i, r in enumerate(rows):
        r["in_target_final"] = "0" if i < 3 else "1"
    with gzip.open(job / "episodes.csv.gz", "wt", newline="") as fh:  # as committed jobs are
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    out = tmp_path / "out"
    changes = [t for t in TINY if t.split("=")[0].startswith(("problem.", "env.", "n_times"))]
    mt.main([str(job), "--out", str(out), "--per-actor", "3", "--set", *changes,
             f"cache_dir={grid_cache}"])  # fmt: skip
    with (out / "episodes.csv").open(newline="") as fh:
        replays = list(csv.DictReader(fh))
    assert len(replays) == 6 and sorted(r["group"] for r in replays).count("missed") == 3
    recorded = {(r["chain"], r["episode"]): r for r in rows}
    for r in replays:
        job_row = recorded[(r["chain"], r["episode"])]
        for k in ("x", "theta", "xdot", "thetadot"):
            assert float(r[f"end_excess_{k}"]) == pytest.approx(
                float(job_row[f"dist_{k}"]), abs=1e-6
            )
        inside = all(float(r[f"end_excess_{k}"]) == 0 for k in ("x", "theta", "xdot", "thetadot"))
        assert int(r["replay_in_target"]) == int(inside)
    assert (out / "traces.png").is_file() and (out / "traces.csv").is_file()
    assert "| missed |" in (out / "table.md").read_text()
