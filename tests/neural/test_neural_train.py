"""Training: curriculum, schedule, sampling, config errors, checkpoints and exact resume."""

from __future__ import annotations

import math
import os
import signal

import pytest
import torch
from neural_helpers import neural_config, train_config

from deepra.neural.trainer import (
    CHECKPOINT,
    NeuralConfig,
    Trainer,
    learning_rate,
    time_range,
)
from deepra.neural.value import CheckpointError, NeuralValue


def test_curriculum_widens_linearly_after_pretraining():
    cfg = neural_config(
        overrides=[
            "neural.train.iterations=110",
            "neural.curriculum.pretrain_iterations=10",
            "neural.curriculum.widen_iterations=null",  # the rest of the run
        ]
    )
    assert [time_range(cfg, 2.0, k) for k in (0, 9)] == [0.0, 0.0]
    assert time_range(cfg, 2.0, 10) == pytest.approx(2.0 / 100)
    assert time_range(cfg, 2.0, 59) == pytest.approx(1.0)
    assert time_range(cfg, 2.0, 109) == pytest.approx(2.0)
    fixed = neural_config(overrides=["neural.curriculum.widen_iterations=0"])
    assert time_range(fixed, 2.0, 5) == 2.0 and time_range(fixed, 2.0, 4) == 0.0
    short = neural_config(overrides=["neural.curriculum.widen_iterations=10"])
    assert time_range(short, 2.0, 9) == pytest.approx(1.0) and time_range(short, 2.0, 29) == 2.0


def test_learning_rate_schedules():
    cos = neural_config(overrides=["neural.train.iterations=100"])
    assert learning_rate(cos, 0) == pytest.approx(cos.optim.lr)
    mid = (cos.optim.lr + cos.optim.lr_final) / 2
    assert learning_rate(cos, 50) == pytest.approx(mid)
    assert learning_rate(cos, 100) == pytest.approx(cos.optim.lr_final)
    const = neural_config(overrides=["neural.optim.schedule=constant"])
    assert learning_rate(const, 17) == const.optim.lr


def test_distillation_phase_has_its_own_time_range_and_schedule():
    cfg = neural_config(
        overrides=[
            "neural.train.iterations=300",
            "neural.curriculum.distill_iterations=100",
            "neural.curriculum.distill_grid=[11,11]",
            "neural.curriculum.pretrain_iterations=10",
            "neural.curriculum.widen_iterations=100",
            "neural.optim.refine_lr=1e-4",
        ]
    )
    # distilling: the whole horizon; then the curriculum counts from its end
    assert time_range(cfg, 2.0, 0) == time_range(cfg, 2.0, 99) == 2.0
    assert time_range(cfg, 2.0, 100) == time_range(cfg, 2.0, 109) == 0.0
    assert time_range(cfg, 2.0, 110) == pytest.approx(2.0 / 100)
    assert time_range(cfg, 2.0, 209) == pytest.approx(2.0)
    o = cfg.optim
    assert learning_rate(cfg, 0) == pytest.approx(o.lr)
    assert learning_rate(cfg, 50) == pytest.approx((o.lr + o.lr_final) / 2)
    assert learning_rate(cfg, 100) == pytest.approx(1e-4)  # the second schedule's start
    assert learning_rate(cfg, 200) == pytest.approx((1e-4 + o.lr_final) / 2)
    assert learning_rate(cfg, 300) == pytest.approx(o.lr_final)
    with pytest.raises(ValueError, match="needs a teacher"):
        Trainer(train_config()["problem"], cfg, "unused")
    with pytest.raises(ValueError, match="below train.iterations"):
        neural_config(overrides=["neural.curriculum.distill_iterations=30",
                                 "neural.curriculum.distill_grid=[11,11]"])  # fmt: skip
    with pytest.raises(ValueError, match=">= 2 nodes"):
        neural_config(overrides=["neural.curriculum.distill_grid=[11,1]"])


class _Plane:
    """A teacher with known values: ``V(x, t) = 0.3 + x_0 + t``."""

    def value(self, x, t):
        return 0.3 + x[..., 0] + t


def test_teacher_tau_keeps_the_teacher_labels_near_the_deadline():
    from deepra.neural.loss import backup_target

    over = ["neural.loss.kind=backup", "neural.model.boundary=construction",
            "neural.curriculum.distill_grid=[11,11]", "neural.sampling.batch_size=512"]  # fmt: skip
    cfg = neural_config(overrides=[*over, "neural.loss.teacher_tau=0.5"])
    assert cfg.uses_teacher and not neural_config(overrides=over).uses_teacher
    tr = Trainer(train_config()["problem"], cfg, "unused", teacher=_Plane())
    tr._refresh_target()
    x, tau = tr.sampler.sample(tr.problem.horizon)
    y = tr._backup_labels(x, tau)
    near = tau < 0.5
    assert 0 < int(near.sum()) < len(tau)
    # below teacher_tau the teacher's values; above it the one-step target, untouched
    torch.testing.assert_close(y[near], (0.3 + x[near, 0] - tau[near]).to(y.dtype))
    c = cfg.loss
    step = backup_target(tr.problem, tr.target, x, tau, c.backup_dt, c.backup_control)
    torch.testing.assert_close(y[~near], step[~near])
    assert not torch.allclose(y[near], step[near])
    with pytest.raises(ValueError, match="needs a teacher"):
        Trainer(train_config()["problem"], cfg, "unused")
    with pytest.raises(ValueError, match="teacher_tau > 0 needs curriculum.distill_grid"):
        neural_config(overrides=[*over[:2], "neural.loss.teacher_tau=0.5"])
    with pytest.raises(ValueError, match="needs loss.kind backup"):
        neural_config(overrides=["neural.loss.teacher_tau=0.5"])
    with pytest.raises(ValueError, match="teacher_tau must be finite"):
        neural_config(overrides=[*over, "neural.loss.teacher_tau=-1"])


def test_sampler_bounds_terminal_share_and_near_sets():
    cfg = neural_config(
        "cartpole",
        [
            "neural.sampling.batch_size=4000",
            "neural.sampling.terminal_share=0.25",
            "neural.sampling.near_target_share=0.25",
            "neural.sampling.near_target_margin=1.0",
            "neural.sampling.near_failure_share=0.25",
            "neural.sampling.near_failure_band=0.05",
            "neural.sampling.near_failure_pool=32",
        ],
    )
    tr = Trainer(train_config("cartpole")["problem"], cfg, "unused")
    x, tau = tr.sampler.sample(3.0)
    assert x.shape == (4000, 4) and tau.shape == (4000,) and x.dtype == torch.float32
    lo = torch.tensor([-1.9, -math.pi, -10, -10])
    assert (x >= lo - 1e-6).all() and (x < -lo + 1e-6).all()
    assert int((tau == 0).sum()) == 1000 and float(tau.max()) <= 3.0
    prob = tr.problem
    uniform, target, fail = x[:2000], x[2000:3000], x[3000:]
    # the target box grown by its width on each side: 3^4 = 81 times its volume
    in_target = prob.target_function(target) >= 0
    assert 1 / 81 / 2 < float(in_target.double().mean()) < 2 / 81
    assert float(target[:, 0].min()) >= -1.1 - 0.3 - 1e-6 and float(target[:, 0].max()) <= -0.5
    assert (target[:, 1].abs() >= math.pi - 0.75 - 1e-5).all()  # the arc across +-pi, wrapped
    assert int((prob.target_function(uniform) >= 0).sum()) == 0  # 3e-6 of the box
    # about 7 % of uniform states lie within the failure band; 32 candidates per sample suffice
    assert float((prob.safety_function(fail).abs() < 0.05).double().mean()) > 0.9
    assert float((prob.safety_function(uniform).abs() < 0.05).double().mean()) < 0.3
    # terminal samples are spread over all three parts
    for part in (slice(0, 2000), slice(2000, 3000), slice(3000, 4000)):
        assert int((tau[part] == 0).sum()) >= 200

    avoid = train_config("cartpole", ["problem.mode=avoid", "problem.target=null"])["problem"]
    with pytest.raises(ValueError, match="needs a target"):
        Trainer(avoid, cfg, "unused")


def test_near_level_share_takes_the_pools_smallest_values():
    share = [
        "neural.sampling.batch_size=1000",
        "neural.sampling.terminal_share=0",
        "neural.sampling.near_level_share=0.3",
        "neural.sampling.near_level_pool=8",
    ]
    cfg = neural_config("double_integrator", [*share, "neural.model.boundary=construction"])
    tr = Trainer(train_config("double_integrator")["problem"], cfg, "unused")
    state = tr.generator.get_state()
    x, tau = tr.sampler.sample(2.0)
    assert x.shape == (1000, 2) and tau.shape == (1000,) and float(tau.max()) <= 2.0
    with torch.no_grad():
        v = tr.model(x, tau).abs()
    level, rest = v[700:], v[:700]
    # replay the draws: the 300 kept are the 300 smallest |V| of the 2,400-point pool
    tr.generator.set_state(state)
    tr.sampler.uniform(700), tr.sampler.times(700, 2.0)
    pool_x = tr.sampler.uniform(2400)
    with torch.no_grad():
        pool_v = tr.model(pool_x, tr.sampler.times(2400, 2.0)).abs()
    torch.testing.assert_close(level.sort().values, pool_v.sort().values[:300])
    assert float(level.max()) <= float(pool_v.sort().values[300]) + 1e-7
    assert float(level.mean()) < 0.5 * float(rest.mean())
    with pytest.raises(ValueError, match="near_level_share"):
        neural_config("double_integrator", [*share, "neural.sampling.near_level_share=1.5"])
    with pytest.raises(ValueError, match="<= 1"):
        neural_config("cartpole", ["neural.sampling.near_target_share=0.5",
                                   "neural.sampling.near_level_share=0.6"])  # fmt: skip


def test_error_share_draws_from_the_pool_by_the_loss_error():
    share = [
        "neural.sampling.batch_size=1000",
        "neural.sampling.terminal_share=0",
        "neural.sampling.error_share=0.4",
        "neural.sampling.error_pool=5",
        "neural.model.boundary=construction",
        "neural.loss.kind=backup",
    ]
    pcfg = train_config("double_integrator")["problem"]
    tr = Trainer(pcfg, neural_config("double_integrator", share), "unused")
    s = tr.sampler
    with pytest.raises(RuntimeError, match="set_error_pool first"):
        s.sample(2.0)
    xc, tc = s.error_candidates(2.0)
    assert xc.shape == (2000, 2) and float(tc.max()) <= 2.0
    # all the error on three candidates, 1 : 2 : 3 -> probabilities 1 : 4 : 9 (power 2)
    err = torch.zeros(2000)
    err[[7, 70, 700]] = torch.tensor([1.0, 2.0, 3.0])
    s.set_error_pool(xc, tc, err)
    x, tau = s.sample(2.0)
    assert x.shape == (1000, 2) and tau.shape == (1000,)
    picked = x[600:]
    hits = [int((picked == xc[i]).all(1).sum()) for i in (7, 70, 700)]
    assert sum(hits) == 400 and hits[0] < hits[1] < hits[2]
    assert abs(hits[2] / 400 - 9 / 14) < 0.1
    assert torch.equal(tau[600:][(picked == xc[700]).all(1)], tc[700].expand(hits[2]))
    # the trainer scores the pool with the loss's own error: the backup target's distance
    tr._refresh_target()
    e = tr._point_errors(xc, tc, distilling=False, pretraining=False)
    with torch.no_grad():
        want = tr.model(xc, tc) - tr._backup_labels(xc, tc)
    torch.testing.assert_close(e, want)
    tr.step()
    assert tr.sampler.error_pool[0].shape == (2000, 2)
    # the VI residual's error, too
    res = Trainer(pcfg, neural_config("double_integrator", share[:-1]), "unused")
    res.step()
    assert float(res.sampler.error_pool[2].max()) < 1  # normalised probabilities
    with pytest.raises(ValueError, match="error_share must be <= 1"):
        neural_config("double_integrator", [*share, "neural.sampling.near_level_share=0.7"])
    with pytest.raises(ValueError, match="error_pool and error_every"):
        neural_config("double_integrator", [*share, "neural.sampling.error_every=0"])


@pytest.mark.parametrize("power,share", [(1.0, 0.1), (2.0, 0.1**0.5)])
def test_sampler_time_power_puts_samples_near_the_deadline(power, share):
    overrides = [
        "neural.sampling.batch_size=20000",
        "neural.sampling.terminal_share=0",
        "neural.model.boundary=construction",
    ]
    cfg = neural_config("double_integrator", [*overrides, f"neural.sampling.time_power={power}"])
    tr = Trainer(train_config("double_integrator")["problem"], cfg, "unused")
    _, tau = tr.sampler.sample(2.0)
    assert float(tau.min()) >= 0 and float(tau.max()) <= 2.0
    # P(tau < tau_max / 10) = 0.1^(1/p)
    assert float((tau < 0.2).double().mean()) == pytest.approx(share, abs=0.015)


def test_neural_config_errors_name_the_keys():
    plain = train_config()["neural"]
    NeuralConfig.from_config(plain)
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['optimiser'\] in neural;"):
        NeuralConfig.from_config({**plain, "optimiser": {}})
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['momentum'\] in neural.optim"):
        NeuralConfig.from_config({**plain, "optim": {**plain["optim"], "momentum": 0.9}})
    with pytest.raises(ValueError, match=r"neural.sampling is missing key\(s\) \['batch_size'\]"):
        s = dict(plain["sampling"])
        del s["batch_size"]
        NeuralConfig.from_config({**plain, "sampling": s})
    with pytest.raises(ValueError, match="terminal_share > 0"):
        NeuralConfig.from_config(
            {**plain, "sampling": {**plain["sampling"], "terminal_share": 0.0}}
        )
    with pytest.raises(ValueError, match="time_power must be finite and > 0, got 0"):
        NeuralConfig.from_config({**plain, "sampling": {**plain["sampling"], "time_power": 0}})
    with pytest.raises(ValueError, match="unknown lr schedule 'step'"):
        NeuralConfig.from_config({**plain, "optim": {**plain["optim"], "schedule": "step"}})


def _interrupt_at(k):
    def callback(trainer):
        if trainer.iteration == k:
            os.kill(os.getpid(), signal.SIGINT)  # the real signal path: handler, save, return

    return callback


@pytest.mark.parametrize(
    "boundary, kind",
    [
        ("construction", "residual"),
        ("loss", "residual"),
        ("loss", "backup"),
        ("loss", "pessimistic"),
    ],
)
def test_interrupted_and_resumed_run_equals_an_uninterrupted_one(tmp_path, boundary, kind):
    overrides = [
        f"neural.model.boundary={boundary}",
        "neural.loss.kind=" + ("backup" if kind == "pessimistic" else kind),
        f"neural.loss.pessimistic={kind == 'pessimistic'}",  # and the older target with it
        "neural.loss.target_every=5",  # backup: the target network must be checkpointed too
        "neural.loss.adaptive_every=3",
        "neural.sampling.near_failure_share=0.3",
        "neural.sampling.near_target_share=0.2",
        "neural.sampling.error_share=0.25",  # its pool is checkpointed too
        "neural.sampling.error_every=3",
        "neural.train.checkpoint_every=4",
    ]
    pcfg = train_config(overrides=overrides)["problem"]
    cfg = neural_config(overrides=overrides)

    full = Trainer(pcfg, cfg, tmp_path / "full")
    res_full = full.fit()
    assert not res_full["interrupted"] and res_full["iterations"] == 30

    part = Trainer(pcfg, cfg, tmp_path / "part")
    before = signal.getsignal(signal.SIGINT)  # SIG_IGN when the suite runs in the background
    res_part = part.fit(callback=_interrupt_at(13))
    assert res_part["interrupted"] and res_part["signal"] == "SIGINT"
    assert res_part["iterations"] == 13 and res_part["value"] is None
    assert not (tmp_path / "part" / "value.pt").exists()
    assert signal.getsignal(signal.SIGINT) is before  # the caller's handler is restored

    again = Trainer(pcfg, cfg, tmp_path / "part")
    again.resume()
    assert again.iteration == 13
    res_again = again.fit()
    assert res_again["iterations"] == 30 and res_again["iterations_this_session"] == 17
    for (k, a), b in zip(
        full.model.state_dict().items(), again.model.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b), k
    assert res_again["last"] == res_full["last"]
    assert torch.equal(full.generator.get_state(), again.generator.get_state())
    if boundary == "loss" and kind == "residual":
        assert full.adaptive.weight == again.adaptive.weight != cfg.loss.boundary_weight
    if kind == "backup":
        for a, b in zip(
            full.target.state_dict().values(), again.target.state_dict().values(), strict=True
        ):
            assert torch.equal(a, b)
    # the final file is a plain network; the checkpoint also loads as a value
    a = NeuralValue.load(tmp_path / "full" / "value.pt", problem=pcfg)
    b = NeuralValue.load(tmp_path / "part" / CHECKPOINT)
    x = torch.rand(10, 2, dtype=torch.float64)
    assert torch.equal(a.value(x, -1.0), b.value(x, -1.0))


def test_resume_checks(tmp_path):
    pcfg = train_config()["problem"]
    cfg = neural_config(overrides=["neural.train.iterations=3"])
    tr = Trainer(pcfg, cfg, tmp_path)
    tr.fit()
    # watching settings may change; the recipe may not
    other = neural_config(overrides=["neural.train.iterations=3", "neural.train.log_every=7"])
    Trainer(pcfg, other, tmp_path).resume()
    changed = neural_config(overrides=["neural.train.iterations=3", "neural.optim.lr=0.5"])
    with pytest.raises(ValueError, match=r"neural config differs.*optim.lr: 0.002 vs 0.5"):
        Trainer(pcfg, changed, tmp_path).resume()
    moved = {**pcfg, "horizon": 3.0}
    with pytest.raises(CheckpointError, match=r"horizon: 2.0 vs 3.0"):
        Trainer(moved, cfg, tmp_path).resume()
    with pytest.raises(CheckpointError, match="a final network, not a training checkpoint"):
        Trainer(pcfg, cfg, tmp_path).resume(tmp_path / "value.pt")
    ck = tmp_path / CHECKPOINT
    ck.write_bytes(ck.read_bytes()[:100])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        Trainer(pcfg, cfg, tmp_path).resume()


def test_init_from_starts_from_a_saved_network(tmp_path):
    """``train.init_from``: the run starts from the file's weights (a warm start), and a file
    for another model or problem is refused with the difference named."""
    pcfg = train_config("double_integrator")["problem"]
    overrides = [
        "neural.model.width=16",
        "neural.train.iterations=3",
        "neural.train.progress=false",
    ]
    first = Trainer(pcfg, neural_config("double_integrator", overrides), tmp_path / "a")
    first.step()
    saved = first.value().save(tmp_path / "start.pt", pcfg)
    warm_cfg = neural_config(
        "double_integrator", [*overrides, f"neural.train.init_from={saved}", "neural.train.seed=7"]
    )
    warm = Trainer(pcfg, warm_cfg, tmp_path / "b")
    cold = Trainer(
        pcfg,
        neural_config("double_integrator", [*overrides, "neural.train.seed=7"]),
        tmp_path / "c",
    )
    for p_warm, p_first, p_cold in zip(
        warm.model.parameters(), first.model.parameters(), cold.model.parameters(), strict=True
    ):
        assert torch.equal(p_warm, p_first) and not torch.equal(p_warm, p_cold)
    wide = neural_config(
        "double_integrator",
        [*overrides[1:], "neural.model.width=32", f"neural.train.init_from={saved}"],
    )
    with pytest.raises(ValueError, match="other model settings: width 16 vs 32"):
        Trainer(pcfg, wide, tmp_path / "d")
    other = {**pcfg, "horizon": 1.0}
    with pytest.raises(CheckpointError, match="horizon"):
        Trainer(other, warm_cfg, tmp_path / "e")
    missing = neural_config("double_integrator", [*overrides, "neural.train.init_from=/no/such.pt"])
    with pytest.raises(FileNotFoundError, match="init_from"):
        Trainer(pcfg, missing, tmp_path / "f")
