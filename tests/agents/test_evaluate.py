"""A trained actor behind a filter, without learning (deepra.agents.evaluate)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from agent_helpers import TINY, tiny_config
from reference import load_experiment

from deepra.agents.evaluate import evaluate, evaluate_batch, load_actor, rate_bounds
from deepra.agents.sac import SAC, SACConfig
from deepra.agents.train import build_filter
from deepra.config import app_config
from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.problem import problem_from_config
from deepra.stats import clopper_pearson_upper

ROOT = Path(__file__).resolve().parents[2]
TRAIN = load_experiment("train_agent")
APP = load_experiment("evaluate_agent")


@pytest.fixture(scope="module")
def actor_file(tmp_path_factory, grid_cache):
    out = tmp_path_factory.mktemp("trained")
    TRAIN.run(tiny_config(grid_cache), out)
    return out / "actor.pt"


def eval_config(cache_dir, actor, *overrides, method="sac_cbf"):
    return app_config(
        "evaluate_agent",
        [
            f"method={method}",
            *TINY,
            f"cache_dir={cache_dir}",
            f"evaluate.actor={actor}",
            "evaluate.episodes=3",
            *overrides,
        ],
    )


def test_app_writes_episodes_and_summary(grid_cache, actor_file, tmp_path):
    summary = APP.run(eval_config(grid_cache, actor_file), tmp_path)
    with (tmp_path / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["episode"]) for r in rows] == [0, 1, 2]
    for r in rows:  # in the target at the end exactly when no coordinate is outside it
        dist = [float(r[f"dist_{n}"]) for n in ("x", "theta", "xdot", "thetadot")]
        assert int(r["in_target_final"]) == int(max(dist) == 0)
        assert int(r["unsafe"]) == int(int(r["unsafe_steps"]) > 0)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved["episodes"] == 3 and saved["evaluate"]["episodes"] == 3
    assert saved["value"]["source"] == "grid" and saved["value"]["delta"] is None
    table = load_experiment("tabulate_evaluations").table([str(tmp_path)])
    assert f"| {summary['pct_in_target']:.1f} |" in table.splitlines()[2]
    assert "| 0 | none | 3 |" in table.splitlines()[2]  # no shift, no disturbance, 3 episodes
    by_dir = load_experiment("tabulate_evaluations").table([str(tmp_path)], by_dir=True)
    assert by_dir.splitlines()[2].startswith(f"| {tmp_path.name} |")
    shifted = APP.run(eval_config(grid_cache, actor_file, "value.delta=0.05"), tmp_path / "s")
    assert shifted["value"]["delta"] == 0.05
    assert "| 0.05 | none | 3 |" in load_experiment("tabulate_evaluations").table(
        [str(tmp_path / "s")]
    )
    # env.disturbance: the worst case for the filter's own value, recorded in the summary
    adv = APP.run(
        eval_config(grid_cache, actor_file, "env.disturbance=adversarial"), tmp_path / "a"
    )
    assert adv["disturbance"] == "adversarial"
    assert "| adversarial | 3 |" in load_experiment("tabulate_evaluations").table(
        [str(tmp_path / "a")]
    )
    assert summary["pct_in_target"] == pytest.approx(
        100 * np.mean([int(r["in_target_final"]) for r in rows])
    )


def test_unfiltered_deterministic_episode_is_the_actor_in_the_env(grid_cache, actor_file):
    """The same episode by hand: the file's actor through SAC.act, then env.step."""
    cfg = eval_config(grid_cache, actor_file, method="sac")
    cfg.pop("evaluate")
    rows = evaluate(cfg, actor_file, 2, seed=5, deterministic=True)
    assert all(r["interventions"] == 0 and r["fallbacks"] == 0 for r in rows)

    state = torch.load(actor_file, weights_only=True)
    env = CartpoleSwingupEnv(cfg["env"], problem=cfg["problem"])
    agent = SAC(5, 1, SACConfig.from_config(state["config"]["agent"]))
    agent.actor.load_state_dict(state["actor"])
    obs, _ = env.reset(seed=5)
    for row in rows:
        ret, done = 0.0, False
        while not done:
            obs, reward, term, trunc, info = env.step(agent.act(obs, deterministic=True))
            ret += reward
            done = term or trunc
        assert row["return"] == pytest.approx(ret, rel=1e-9)
        assert row["in_target_final"] == int(info["in_target"])
        obs, _ = env.reset()


def test_same_seed_same_episodes_and_the_filter_acts(grid_cache, actor_file):
    cfg = eval_config(grid_cache, actor_file, "filter.margin=2.0")
    cfg.pop("evaluate")
    a = evaluate(cfg, actor_file, 2, seed=1)
    b = evaluate(cfg, actor_file, 2, seed=1)
    assert a == b
    assert sum(r["interventions"] for r in a) > 0  # a large margin: the filter changes actions


def test_bad_actor_files_and_missing_actor(grid_cache, tmp_path):
    with pytest.raises(FileNotFoundError, match="no actor file"):
        load_actor(tmp_path / "nope.pt", 5, 1)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="not a readable deepra actor file"):
        load_actor(bad, 5, 1)
    torch.save({"weights": 1}, bad)
    with pytest.raises(ValueError, match="not a train_agent actor file"):
        load_actor(bad, 5, 1)
    cfg = eval_config(grid_cache, "null")
    cfg["evaluate"]["actor"] = None
    with pytest.raises(ValueError, match="evaluate.actor is required"):
        APP.run(cfg, tmp_path / "out")
    cfg["evaluate"].update(actor="x.pt", episodez=3)
    with pytest.raises(ValueError, match="episodez"):
        APP.run(cfg, tmp_path / "out")


def test_lockstep_episodes_replay_in_the_env_with_the_single_call_filter(grid_cache, actor_file):
    """Each lockstep episode, replayed from its recorded start through the env, the actor
    and the filter on a batch of one: the same unsafe steps, interventions, return and end.
    One row per actor and filter_batch in the replay, so that every action is computed on
    the same shapes as in the lockstep run (a batch of two can round the float32 actor's
    action differently in the last bit, and a grid gradient of exactly 0 can flip the sign
    of the optimal control; the cartpole amplifies either)."""
    cfg = eval_config(grid_cache, actor_file, "filter.margin=2.0")
    cfg.pop("evaluate")
    rows = evaluate_batch(cfg, [actor_file, actor_file], 3, 1, seed=3, deterministic=True)
    assert len(rows) == 6 and {r["chain"] for r in rows} == {0, 1}
    assert [r["episode"] for r in rows if r["chain"] == 0] == [0, 1, 2]
    problem = problem_from_config(cfg["problem"])
    filt = build_filter(cfg, grid_cache, problem)[0]
    env = CartpoleSwingupEnv(cfg["env"], problem=problem)
    actor = load_actor(actor_file, 5, 1)
    names = problem.dynamics.state_names
    for row in rows:
        obs, _ = env.reset(options={"state": [row[f"start_{k}"] for k in names]})
        ret, unsafe, interventions, done = 0.0, 0, 0, False
        while not done:
            with torch.no_grad():
                u = actor.sample(torch.as_tensor(obs).unsqueeze(0), True)[0][0].double().numpy()
            z = torch.as_tensor(env.state).unsqueeze(0)
            r = filt.filter_batch(z, env.time_to_go, torch.as_tensor(u).unsqueeze(0))
            interventions += int(r.intervened[0])
            obs, reward, _, done, info = env.step(r.action[0].numpy())
            ret += reward
            unsafe += info["unsafe"]
        assert row["unsafe_steps"] == unsafe
        assert row["interventions"] == interventions
        assert row["return"] == pytest.approx(ret, rel=1e-6)
        assert row["in_target_final"] == int(info["in_target"])
    assert sum(r["interventions"] for r in rows) > 0  # the filter acted in what was compared
    bounds = rate_bounds(rows)
    assert bounds["unsafe_episodes"] == sum(r["unsafe"] for r in rows)
    assert bounds["pct_unsafe_upper95"] > 100 * bounds["unsafe_episodes"] / 6


def test_lockstep_app_writes_bounds_and_refuses_bad_counts(grid_cache, actor_file, tmp_path):
    cfg = eval_config(grid_cache, actor_file, "evaluate.envs=2", "evaluate.episodes=2")
    cfg["evaluate"]["actor"] = [str(actor_file), str(actor_file)]
    summary = APP.run(cfg, tmp_path)
    assert summary["episodes"] == 4 and summary["evaluate"]["envs"] == 2
    assert summary["pct_unsafe_upper95"] == pytest.approx(
        100 * clopper_pearson_upper(summary["unsafe_episodes"], 4)
    )
    assert "| 2 actors |" in load_experiment("tabulate_evaluations").table([str(tmp_path)])
    cfg["evaluate"]["episodes"] = 3
    with pytest.raises(ValueError, match="multiple of envs"):
        APP.run(cfg, tmp_path / "bad")
    cfg["evaluate"].update(episodes=2, envs=0)
    with pytest.raises(ValueError, match="several actors need evaluate.envs"):
        APP.run(cfg, tmp_path / "bad")


@pytest.mark.parametrize(
    "experiment,method,train_experiment,problem",
    [
        ("safety_at_scale", "sac_racbf", "reproduce_cpu_racbf", "cartpole_resolved"),
        ("safety_at_scale_cbf", "sac_cbf", "reproduce_cpu_cbf", "cartpole_resolved"),
        ("safety_at_scale_margin", "sac_racbf", "reproduce_cpu_racbf", "cartpole_resolved_margin"),
    ],
)
def test_safety_at_scale_evaluates_table1s_filter(experiment, method, train_experiment, problem):
    """The at-scale study's filter, value and grid are the ones Table 1's runs trained
    behind (composed from the training sweep's own experiment file), on actor files that
    exist."""
    ev = app_config("evaluate_agent", [f"+experiment={experiment}", f"method={method}",
                                       f"problem={problem}"])  # fmt: skip
    tr = app_config("train_agent", [f"+experiment={train_experiment}", f"method={method}",
                                    f"problem={problem}"])  # fmt: skip
    for key in ("filter", "value", "dense_end", "problem", "method", "solver", "n_times"):
        assert ev[key] == tr[key], key
    assert ev["evaluate"]["episodes"] * len(ev["evaluate"]["actor"]) >= 10_000
    for path in ev["evaluate"]["actor"]:
        assert (ROOT / path).is_file(), path
