"""The training loop: outputs, the action it learns from, resumption, config errors."""

from __future__ import annotations

import csv
import os
import signal

import numpy as np
import pytest
import torch
from agent_helpers import random_filter, tiny_config
from reference import load_experiment

from deepra.agents.episodes import target_distance
from deepra.agents.train import Trainer, train
from deepra.sets import Box

APP = load_experiment("train_agent")
TIMING = {"wall_s", "qp_time_mean_s"}  # columns that measure time, not the computation


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def _without_timing(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def test_tiny_run_writes_csv_tensorboard_and_checkpoint(grid_cache, tmp_path):
    out = tmp_path / "run"
    summary = APP.run(tiny_config(grid_cache), out)
    assert summary["finished"] and summary["steps"] == 300 and summary["episodes"] == 3

    rows = _rows(out / "episodes.csv")
    assert [int(r["episode"]) for r in rows] == [0, 1, 2]
    assert [int(r["step"]) for r in rows] == [100, 200, 300]
    r0 = rows[0]
    assert r0["method"] == "sac_cbf" and r0["seed"] == "13"
    for k in ("dist_x", "dist_theta", "dist_xdot", "dist_thetadot"):
        assert float(r0[k]) >= 0
    assert int(r0["random_steps"]) == 100 and int(rows[1]["random_steps"]) == 0
    assert all(0 <= float(r["intervention_rate"]) <= 1 for r in rows)
    assert float(r0["qp_time_mean_s"]) > 0
    assert all(r["start"] == "fresh" for r in rows)

    losses = _rows(out / "losses.csv")
    assert len(losses) == 200 // 20  # 200 updates (after 100 seed steps), logged every 20
    assert all(np.isfinite(float(r["critic_loss"])) for r in losses)
    assert float(losses[-1]["temperature"]) != 0.1  # learned

    events = list((out / "tb").glob("events.out.tfevents.*"))
    assert events and events[0].stat().st_size > 1000
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(out / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"episode/return", "episode/unsafe", "sac/critic_loss", "sac/temperature"} <= tags
    assert {"final_distance/x", "episode/intervention_rate"} <= tags

    # data only: the RNG states, buffer and env snapshot are tensors and plain values
    ckpt = torch.load(out / "checkpoint.pt", weights_only=True)
    assert ckpt["step"] == 300 and ckpt["buffer"]["size"] == 300
    assert (out / "actor.pt").is_file() and (out / "summary.json").is_file()
    actor = torch.load(out / "actor.pt", weights_only=True)
    assert actor["format"] == "deepra.sac_actor" and actor["format_version"] == 1


class _Recorder:
    """A filter stand-in that records each nominal and executed action of the real filter."""

    def __init__(self, filt):
        self.filt, self.calls = filt, []

    def __call__(self, x, tau, u_nom):
        r = self.filt(x, tau, u_nom)
        self.calls.append((np.array(u_nom), r.action.copy(), r.intervened))
        return r


def _record_env_rewards(trainer) -> list:
    """The env's reward of every step the trainer takes, in order (a list filled as it runs)."""
    rewards, env_step = [], trainer.env.step

    def step(u):
        out = env_step(u)
        rewards.append(out[1])
        return out

    trainer.env.step = step
    return rewards


@pytest.mark.parametrize("stored", ["executed", "nominal"])
def test_buffer_stores_the_executed_action_by_default(grid_cache, tmp_path, stored):
    over = [] if stored == "executed" else ["train.buffer_action=nominal"]
    cfg = tiny_config(grid_cache, "train.total_steps=150", *over)
    trainer = Trainer.from_config(cfg, tmp_path / "run")
    trainer.filter = rec = _Recorder(random_filter(trainer))
    trainer.run()
    nominal = np.array([c[0] for c in rec.calls], dtype=np.float32)
    executed = np.array([c[1] for c in rec.calls], dtype=np.float32)
    changed = np.array([c[2] for c in rec.calls])
    assert len(rec.calls) == 150 and 10 < changed.sum() < 140  # seed steps are filtered too
    want = executed if stored == "executed" else nominal
    np.testing.assert_array_equal(trainer.buffer.action[:150], want)
    assert not np.array_equal(
        trainer.buffer.action[:150], nominal if stored == "executed" else executed
    )


def test_intervention_penalty_is_charged_in_the_buffer_not_the_logs(grid_cache, tmp_path):
    c = 0.3
    cfg = tiny_config(
        grid_cache,
        "train.total_steps=150",
        "train.buffer_action=nominal",
        f"train.intervention_penalty={c}",
    )
    trainer = Trainer.from_config(cfg, tmp_path / "run")
    trainer.filter = rec = _Recorder(random_filter(trainer))
    env_rewards = _record_env_rewards(trainer)
    trainer.run()
    nominal = np.array([c_[0] for c_ in rec.calls])
    executed = np.array([c_[1] for c_ in rec.calls])
    r = np.array(env_rewards)
    want = r - c * ((executed - nominal) ** 2).sum(axis=1)
    assert (want < r - 1e-3).sum() > 10  # the filter changed actions, and that was charged
    np.testing.assert_allclose(trainer.buffer.reward[:150], want, rtol=1e-5, atol=1e-6)
    rows = _rows(tmp_path / "run" / "episodes.csv")
    logged = sum(float(row["return"]) for row in rows)
    steps = sum(int(row["episode_steps"]) for row in rows)
    assert steps > 0 and logged == pytest.approx(r[:steps].sum(), rel=1e-9)
    with pytest.raises(ValueError, match="intervention_penalty must be a number >= 0"):
        Trainer.from_config(
            {**cfg, "train": {**cfg["train"], "intervention_penalty": -1}}, tmp_path / "x"
        )


def test_buffer_both_stores_the_executed_and_the_changed_nominal_transition(grid_cache, tmp_path):
    c = 0.3
    cfg = tiny_config(
        grid_cache,
        "train.total_steps=150",
        "train.buffer_action=both",
        f"train.intervention_penalty={c}",
    )
    trainer = Trainer.from_config(cfg, tmp_path / "run")
    assert trainer.buffer.capacity == 300  # two transitions a step at most, none overwritten
    trainer.filter = rec = _Recorder(random_filter(trainer))
    env_rewards = _record_env_rewards(trainer)
    trainer.run()
    want_a, want_r = [], []
    for (u_nom, u, _), r in zip(rec.calls, env_rewards, strict=True):
        want_a.append(u)
        want_r.append(r)
        if np.any(u != u_nom):
            want_a.append(u_nom)
            want_r.append(r - c * float(((u - u_nom) ** 2).sum()))
    n = len(want_a)
    assert 150 + 10 < n == len(trainer.buffer)  # the filter changed more than ten actions
    np.testing.assert_allclose(trainer.buffer.action[:n], np.array(want_a), atol=1e-6)
    np.testing.assert_allclose(trainer.buffer.reward[:n], want_r, rtol=1e-5, atol=1e-6)


def test_resume_after_an_interruption_gives_the_uninterrupted_run(grid_cache, tmp_path):
    cfg = tiny_config(grid_cache, "train.checkpoint_every=1000")  # only the end / signal ones
    full = Trainer.from_config(cfg, tmp_path / "full")
    random_filter(full)  # one that intervenes and falls back, so its statistics are checked too
    full.run()

    def interrupt(trainer):
        if trainer.step == 170:  # mid-episode, after learning started
            os.kill(os.getpid(), signal.SIGINT)

    part = tmp_path / "part"
    first = Trainer.from_config(cfg, part)
    random_filter(first)
    s1 = first.run(callback=interrupt)
    assert s1["interrupted"] == "SIGINT" and s1["steps"] == 170 and not s1["finished"]
    assert not (part / "actor.pt").exists()
    resumed = Trainer.from_config({**cfg, "resume": True}, part)
    random_filter(resumed)
    s2 = resumed.run(resume=True)
    assert s2["finished"] and s2["steps"] == 300

    rows = _without_timing(_rows(part / "episodes.csv"))
    assert rows == _without_timing(_rows(full.output_dir / "episodes.csv"))
    assert sum(int(r["fallbacks"]) for r in rows) > 0 and len(rows) == 3
    assert _rows(part / "losses.csv") == _rows(full.output_dir / "losses.csv")
    for k, v in full.agent.actor.state_dict().items():
        assert torch.equal(v, resumed.agent.actor.state_dict()[k]), k
    for k, v in full.agent.critic.state_dict().items():
        assert torch.equal(v, resumed.agent.critic.state_dict()[k]), k
    np.testing.assert_array_equal(full.buffer.obs, resumed.buffer.obs)
    np.testing.assert_array_equal(full.env.state, resumed.env.state)


def test_resume_refuses_a_changed_config_and_fresh_refuses_an_old_checkpoint(grid_cache, tmp_path):
    cfg = tiny_config(grid_cache, "train.total_steps=120", method="sac")
    train(cfg, tmp_path)
    with pytest.raises(ValueError, match="already holds a checkpoint"):
        train(cfg, tmp_path)
    with pytest.raises(ValueError, match="differs in agent.batch_size"):
        train({**cfg, "resume": True, "agent": {**cfg["agent"], "batch_size": 8}}, tmp_path)
    # a checkpoint written before train.intervention_penalty existed resumes at its default
    ckpt = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    del ckpt["config"]["train"]["intervention_penalty"]
    torch.save(ckpt, tmp_path / "checkpoint.pt")
    penalised = {**cfg, "resume": True, "train": {**cfg["train"], "intervention_penalty": 0.1}}
    with pytest.raises(ValueError, match="differs in train.intervention_penalty"):
        train(penalised, tmp_path)
    # a longer run may continue
    longer = {**cfg, "resume": True, "train": {**cfg["train"], "total_steps": 150}}
    assert train(longer, tmp_path)["steps"] == 150
    assert len(_rows(tmp_path / "episodes.csv")) == 1
    # a truncated checkpoint is named as such, not a traceback from inside torch
    ckpt = tmp_path / "checkpoint.pt"
    ckpt.write_bytes(ckpt.read_bytes()[:1000])
    with pytest.raises(ValueError, match="not a readable deepra SAC checkpoint"):
        train(longer, tmp_path)


def test_no_reset_method_chains_episodes(grid_cache, tmp_path):
    cfg = tiny_config(grid_cache, "train.total_steps=200", method="sac_racbf_noreset")
    train(cfg, tmp_path)
    rows = _rows(tmp_path / "episodes.csv")
    assert [r["start"] for r in rows] == ["fresh", "continued"]
    assert cfg["problem"]["mode"] == "tube" and cfg["env"]["no_reset"] is True


def test_observe_time_reaches_the_agent_and_its_buffer(grid_cache, tmp_path):
    cfg = tiny_config(grid_cache, "train.total_steps=120", "env.observe_time=true")
    trainer = Trainer.from_config(cfg, tmp_path / "run")
    trainer.run()
    obs = trainer.buffer.obs[:120]
    assert obs.shape == (120, 7)
    k = np.arange(120) % cfg["env"]["episode_steps"]  # the phase restarts with each episode
    phase = 2 * np.pi * k / cfg["env"]["episode_steps"]
    np.testing.assert_allclose(obs[:, 5:], np.stack([np.cos(phase), np.sin(phase)], 1), atol=1e-6)


@pytest.mark.parametrize(
    "where, override",
    [
        ("the train_agent config", {"learning_rate": 1}),
        ("train", {"train": {"totl_steps": 5}}),
        ("agent", {"agent": {"hiden": [5]}}),
        ("filter", {"filter": {"alpah": 5}}),
        ("value", {"value": {"kind": "grid"}}),
        ("method", {"method": {"nme": "x"}}),
    ],
)
def test_unknown_config_keys_raise_and_name_them(grid_cache, tmp_path, where, override):
    cfg = tiny_config(grid_cache, method="sac")
    for k, v in override.items():
        cfg[k] = {**cfg[k], **v} if isinstance(v, dict) else v
    bad = next(iter(override.values()))
    bad = next(iter(bad)) if isinstance(bad, dict) else "learning_rate"
    with pytest.raises(ValueError, match=f"unknown key.*'{bad}'.*{where}"):
        APP.run(cfg, tmp_path)


def test_unknown_env_key_and_bad_values_raise(grid_cache, tmp_path):
    cfg = tiny_config(grid_cache, method="sac")
    with pytest.raises(ValueError, match="unknown.*'episode_len'"):
        APP.run({**cfg, "env": {**cfg["env"], "episode_len": 5}}, tmp_path)
    with pytest.raises(ValueError, match="buffer_action"):
        APP.run({**cfg, "train": {**cfg["train"], "buffer_action": "neither"}}, tmp_path)
    with pytest.raises(ValueError, match="value.source"):
        c = tiny_config(grid_cache)
        APP.run({**c, "value": {"source": "table", "path": None}}, tmp_path)
    with pytest.raises(ValueError, match="value.path"):
        c = tiny_config(grid_cache)
        APP.run({**c, "value": {"source": "neural", "path": None}}, tmp_path)
    # an older run config's env.problem naming other dynamics than the run's problem
    with pytest.raises(ValueError, match="different dynamics"):
        c = tiny_config(grid_cache, "problem.dynamics.gear=5.0")
        APP.run({**c, "env": {**c["env"], "problem": "cartpole"}}, tmp_path)


def test_the_env_simulates_the_runs_own_problem(grid_cache, tmp_path):
    """One problem node: the env's MuJoCo model and sets are the filter's problem's."""
    cfg = tiny_config(grid_cache, "problem.dynamics.gear=5.0", method="sac")
    trainer = Trainer.from_config(cfg, tmp_path / "run")
    assert trainer.env.problem is trainer.settings.problem
    assert trainer.env.params.gear == 5.0
    assert "problem" not in cfg["env"]
    # an older run config with its env.problem copy (same dynamics) still builds
    old = tiny_config(grid_cache, method="sac")
    old["env"] = {**old["env"], "problem": "cartpole"}
    assert Trainer.from_config(old, tmp_path / "old").env.params.gear == 10.0


def test_a_run_built_in_python_trains_and_records_itself(grid_cache, tmp_path):
    """The typed path: an AgentRun from objects, a value passed in, no config dict."""
    import dataclasses

    cfg = tiny_config(grid_cache, "train.total_steps=120")
    built = Trainer.from_config(cfg, tmp_path / "a")
    run = dataclasses.replace(built.settings, config=None)
    trainer = Trainer(run, tmp_path / "b", built.filter.value_fn, "the same grid")
    summary = trainer.run()
    assert summary["steps"] == 120 and "the same grid" in summary["filter"]
    record = trainer.cfg
    assert record["method"] == {"name": "sac_cbf", "filter": True}
    assert record["train"]["total_steps"] == 120 and record["agent"]["hidden"] == [32, 32]
    # its actor.pt loads like an app's (the agent node comes from the record)
    from deepra.agents.evaluate import load_actor

    assert load_actor(tmp_path / "b" / "actor.pt", 5, 1).net[0].in_features == 5
    with pytest.raises(TypeError, match="Trainer.from_config"):
        Trainer(cfg, tmp_path / "c")
    with pytest.raises(ValueError, match="needs a value function"):
        Trainer(run, tmp_path / "d")


def test_target_distance_per_coordinate():
    box = Box(
        lo=(-1.1, np.pi - 0.25, -0.1, -0.25), hi=(-0.8, np.pi + 0.25, 0.1, 0.25), periodic=(1,)
    )
    np.testing.assert_allclose(target_distance(box, np.array([-1.0, np.pi, 0.0, 0.0])), 0.0)
    np.testing.assert_allclose(target_distance(box, np.array([-1.0, -np.pi + 0.1, 0.0, 0.0])), 0.0)
    d = target_distance(box, np.array([0.2, 0.0, -0.6, 1.25]))
    np.testing.assert_allclose(d, [1.0, np.pi - 0.25, 0.5, 1.0])
    d = target_distance(box, np.array([-1.0, -(np.pi - 0.5), 0.0, 0.0]))  # across +-pi
    np.testing.assert_allclose(d, [0.0, 0.25, 0.0, 0.0], atol=1e-12)


def test_neural_value_hook_filters_with_a_saved_network(grid_cache, tmp_path):
    """``value: neural`` loads ``deepra.neural.value.NeuralValue`` (here an untrained network)."""
    nv = pytest.importorskip("deepra.neural.value")
    from deepra.neural import recipe

    cfg = tiny_config(grid_cache, "train.total_steps=120")
    model_cfg = recipe("small", model={"width": 16}).model
    net = nv.build_network(cfg["problem"], model_cfg)
    path = nv.NeuralValue(net).save(tmp_path / "value.pt", cfg["problem"])
    cfg["value"] = {"source": "neural", "path": str(path)}
    trainer = Trainer.from_config(cfg, tmp_path / "run")
    assert isinstance(trainer.filter.value_fn, nv.NeuralValue)
    assert trainer.filter_info.startswith("avoid value from neural")
    assert trainer.run()["steps"] == 120
    # a network trained for another problem is refused
    other = tiny_config(grid_cache, "train.total_steps=120", method="sac_racbf")
    other["value"] = cfg["value"]
    with pytest.raises(ValueError, match="mode"):
        Trainer.from_config(other, tmp_path / "run2")


def test_grid_value_delta_filters_on_the_shifted_value(grid_cache, tmp_path):
    """``value.delta`` on a grid value: the filter sees ``V - delta`` (a buffer against the
    grid's error); null or 0 leaves the grid value as it is; a non-number is named."""
    from deepra.grid.value import GridValue
    from deepra.value import ShiftedValue

    cfg = tiny_config(grid_cache, method="sac_racbf")
    plain = Trainer.from_config(cfg, tmp_path / "plain").filter.value_fn
    assert isinstance(plain, GridValue)
    assert isinstance(
        Trainer.from_config(
            {**cfg, "value": {**cfg["value"], "delta": 0}}, tmp_path / "z"
        ).filter.value_fn,
        GridValue,
    )
    shifted_trainer = Trainer.from_config(
        {**cfg, "value": {**cfg["value"], "delta": 0.05}}, tmp_path / "s"
    )
    shifted = shifted_trainer.filter.value_fn
    assert isinstance(shifted, ShiftedValue) and shifted.base.horizon == plain.horizon
    assert "V - 0.05" in shifted_trainer.filter_info
    x = np.array([-0.9, np.pi, 0.02, 0.0])
    (v0, vt0, g0), (v1, vt1, g1) = plain.evaluate_one(x, -1.0), shifted.evaluate_one(x, -1.0)
    assert v1 == pytest.approx(v0 - 0.05) and vt1 == vt0
    np.testing.assert_array_equal(g1, g0)
    with pytest.raises(ValueError, match="value.delta must be a number"):
        Trainer.from_config({**cfg, "value": {**cfg["value"], "delta": "big"}}, tmp_path / "b")


def test_an_adversarial_disturbance_attacks_the_filters_value(grid_cache, tmp_path):
    """env.disturbance=adversarial in training: the env takes d* for the filter's own value;
    plain SAC has no value to attack, and says so."""
    from deepra.agents.train import Trainer

    cfg = tiny_config(grid_cache, "train.total_steps=150", "env.disturbance=adversarial")
    trainer = Trainer.from_config(cfg, tmp_path / "adv")
    trainer.run()
    rows = list(csv.DictReader(open(tmp_path / "adv" / "episodes.csv")))
    assert rows and trainer.env.disturbance == "adversarial"
    x, tau = trainer.env.state, trainer.env.time_to_go
    grad = trainer.filter.value_fn.evaluate_one(x, -min(tau, trainer.filter.value_fn.horizon))[2]
    np.testing.assert_array_equal(trainer.env._grad_fn(x, tau), grad)
    plain = tiny_config(grid_cache, "env.disturbance=adversarial", method="sac")
    with pytest.raises(ValueError, match="adversarial is the worst case for a filter's value"):
        Trainer.from_config(plain, tmp_path / "sac")
