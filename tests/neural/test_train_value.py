"""experiments/train_value.py and evaluate_value.py end to end, double integrator on CPU.

The training test is the acceptance check of the CPU recipe (conf/neural/small.yaml): its fixed
budget (6000 iterations of 1000 points, about a minute on an idle core) reaches IoU >= 0.95
of ``{V >= 0}`` against a fine (201^2) grid solution. Its time against the 2-minute target is
measured by ``benchmarks/neural_di.py`` (``make bench``), not asserted here: a busy machine
would fail a wall-clock assertion.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from neural_helpers import CONF, TINY
from omegaconf import OmegaConf
from reference import load_experiment

from deepra.neural.value import CheckpointError, NeuralValue

ROOT = Path(__file__).resolve().parents[2]
DI = [
    "problem=double_integrator",
    "neural=small",
    "problem.grid.shape=[201,201]",  # the truth: a fine grid (2-D solves in seconds)
    "solver.compile=false",
    "solver.device=cpu",
    "neural.train.progress=false",
    "neural.train.threads=1",  # a small network gains nothing from more, and a busy CPU loses
]


def out_problem(overrides):
    return OmegaConf.to_container(
        _compose("evaluate_value", [overrides[0], overrides[2], "value=x"]).problem
    )


def _compose(name, overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return compose(name, overrides=list(overrides))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    base = tmp_path_factory.mktemp("di")
    cfg = _compose("train_value", [*DI, f"cache_dir={base / 'cache'}"])
    app = load_experiment("train_value")
    t0 = time.perf_counter()
    summary = app.run(cfg, base / "run")
    return base, summary, time.perf_counter() - t0


def test_double_integrator_trains_to_iou_095_on_cpu(trained):
    base, summary, wall = trained
    ms = summary["metrics_mean"]["states"]
    per_t = summary["metrics"]["states"]
    print(
        f"\nDI neural (cpu recipe): {summary['train_seconds']:.1f} s training, {wall:.1f} s wall, "
        f"{summary['iterations_per_second']:.0f} it/s on {summary['threads']} threads; "
        f"IoU mean {ms['iou']:.4f} per t {[round(m['iou'], 4) for m in per_t.values()]}, "
        f"false-safe {100 * ms['false_safe']:.2f} %, MSE {ms['mse']:.2g}"
    )
    assert ms["iou"] >= 0.95
    assert all(m["iou"] >= 0.9 for m in per_t.values())
    assert ms["false_safe"] < 0.01
    assert summary["metrics_mean"]["slice"]["iou"] >= 0.95
    run = base / "run"
    for name in ("value.pt", "checkpoint.pt", "summary.json", "zero_level_sets.png"):
        assert (run / name).is_file(), name
    assert json.loads((run / "summary.json").read_text())["iterations"] == 6000


def test_double_integrator_backup_loss_trains_to_iou_095(tmp_path):
    """The dynamic-programming loss (loss.kind=backup) on the same recipe and budget."""
    cfg = _compose(
        "train_value",
        [*DI, f"cache_dir={tmp_path / 'cache'}", "neural.loss.kind=backup",
         "neural.train.eval_every=0", "neural.train.image_every=0"],
    )  # fmt: skip
    summary = load_experiment("train_value").run(cfg, tmp_path / "run")
    ms = summary["metrics_mean"]["states"]
    print(
        f"\nDI neural, backup loss: IoU {ms['iou']:.4f}, false-safe {100 * ms['false_safe']:.2f} %"
    )
    assert ms["iou"] >= 0.95 and ms["false_safe"] < 0.01
    assert "loss/backup" in summary["last"]


def test_multi_fidelity_recipe_distils_a_coarse_grid_then_refines(trained, tmp_path, capsys):
    """curriculum.distill_*: the app solves the teacher on a coarse grid (cached), the first
    iterations regress on it, the rest use the backup loss; scored against the fine truth."""
    cache = tmp_path / "cache"
    cache.mkdir()
    for solved in (trained[0] / "cache").glob("grid-*.pt"):  # the fine truth, solved once
        (cache / solved.name).symlink_to(solved)
    mf = [
        *DI, f"cache_dir={cache}", "neural.loss.kind=backup",
        "neural.train.eval_every=0", "neural.train.image_every=0",
        "neural.train.iterations=3000", "neural.curriculum.distill_iterations=1500",
        "neural.curriculum.distill_grid=[31,31]", "neural.curriculum.pretrain_iterations=0",
        "neural.curriculum.widen_iterations=0", "neural.optim.refine_lr=2e-4",
        "neural.model.boundary=construction",
    ]  # fmt: skip
    app = load_experiment("train_value")
    summary = app.run(_compose("train_value", mf), tmp_path / "run")
    ms = summary["metrics_mean"]["states"]
    print(f"\nDI multi-fidelity: IoU {ms['iou']:.4f}, false-safe {100 * ms['false_safe']:.2f} %")
    assert ms["iou"] >= 0.95 and ms["false_safe"] < 0.01
    assert "loss/backup" in summary["last"] and summary["iterations"] == 3000
    out = capsys.readouterr().out
    assert "teacher: the grid solve on [31, 31] nodes, solved" in out
    assert len(list(cache.glob("grid-*.pt"))) == 2  # the truth and the teacher
    # the two-step form with the teacher kept near the deadline: no distillation iterations,
    # the app still loads the teacher (loss.teacher_tau), and the refined network holds
    refine = [*mf, "neural.curriculum.distill_iterations=0", "neural.loss.teacher_tau=0.5",
              "neural.train.iterations=300", f"neural.train.init_from={summary['value']}"]  # fmt: skip
    again = app.run(_compose("train_value", refine), tmp_path / "refined")
    assert "teacher: the grid solve on [31, 31] nodes, from the cache" in capsys.readouterr().out
    ms = again["metrics_mean"]["states"]
    assert ms["iou"] >= 0.95 and again["iterations"] == 300
    with pytest.raises(ValueError, match="needs 2 node counts"):
        app.run(
            _compose("train_value", [*mf, "neural.curriculum.distill_grid=[31,31,31]"]),
            tmp_path / "run3",
        )
    with pytest.raises(ValueError, match="needs curriculum.distill_grid"):
        app.run(
            _compose("train_value", [*mf, "neural.curriculum.distill_grid=null"]), tmp_path / "r4"
        )


def test_tensorboard_has_scalars_and_images(trained):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    base, _, _ = trained
    acc = EventAccumulator(str(base / "run" / "tensorboard"), size_guidance={"images": 0})
    acc.Reload()
    tags = acc.Tags()
    for tag in ("loss/total", "loss/pde", "loss/boundary", "loss/boundary_weight", "lr",
                "curriculum/tau_max", "eval/states/iou/mean", "eval/slice/false_safe/t=-2"):  # fmt: skip
        assert tag in tags["scalars"], tag
    assert "level_sets" in tags["images"]
    assert [e.step for e in acc.Images("level_sets")] == [3000, 6000]
    tau = acc.Scalars("curriculum/tau_max")
    assert tau[0].value == 0.0 and tau[-1].value == pytest.approx(2.0)


def test_evaluate_value_on_the_trained_network(trained, tmp_path):
    base, summary, _ = trained
    app = load_experiment("evaluate_value")
    value = base / "run" / "value.pt"
    over = [DI[0], DI[2], f"value={value}", "truth.source=file", f"truth.path={summary['truth']}"]
    cert = ["certify.n_calibrate=400", "certify.n_verify=600", "certify.n_volume=20000"]
    out = app.run(_compose("evaluate_value", [*over, "eval.states=5000", *cert]), tmp_path / "ev")
    assert out["metrics_mean"]["states"]["iou"] >= 0.95
    assert (tmp_path / "ev" / "metrics.json").is_file()
    c = out["certificate"]
    # a good network needs only a small correction, keeps most of the true safe set, and its
    # certified set {V >= delta} has few violations in fresh rollouts (measured: 4 of 600)
    assert 0.0 <= c["delta"] < 0.1
    assert c["verify_violations"] <= 6 and c["eps"] < 0.03
    assert c["true_safe_kept"] > 0.8 and c["false_safe"] < 0.005
    certified = NeuralValue.load(c["value"], problem=out_problem(DI))
    assert certified.delta == c["delta"]
    assert c["metrics_mean"]["states"]["false_safe"] <= out["metrics_mean"]["states"]["false_safe"]
    shifted = app.run(
        _compose("evaluate_value", [*over, "delta=0.1", "certify.enabled=false"]), tmp_path / "ev2"
    )
    assert "certificate" not in shifted
    assert shifted["delta"] == 0.1
    assert (
        shifted["metrics_mean"]["states"]["false_safe"]
        < out["metrics_mean"]["states"]["false_safe"]
    )
    wrong = ["problem=double_integrator", f"value={value}", "problem.dynamics.disturbance=0.2"]
    with pytest.raises(CheckpointError, match=r"dynamics\.disturbance: 0\.1 vs 0\.2"):
        app.run(_compose("evaluate_value", wrong), tmp_path / "ev3")


def test_bad_config_keys_are_refused(tmp_path):
    app = load_experiment("train_value")
    base = ["problem=double_integrator", *TINY]
    with pytest.raises(ConfigCompositionException, match=r"neural\.model\.colour"):
        _compose("train_value", [*base, "neural.model.colour=red"])
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['colour'\] in neural.model"):
        app.run(_compose("train_value", [*base, "+neural.model.colour=red"]), tmp_path / "a")
    with pytest.raises(ValueError, match=r"\['colour'\] in the train_value config"):
        app.run(_compose("train_value", [*base, "+colour=red"]), tmp_path / "b")
    with pytest.raises(ValueError, match=r"\['speed'\] in eval"):
        app.run(_compose("train_value", [*base, "+eval.speed=1"]), tmp_path / "c")
    with pytest.raises(ValueError, match=r"resume must be one of"):
        app.run(_compose("train_value", [*base, "resume=maybe"]), tmp_path / "d")
    with pytest.raises(ValueError, match="resume=true but there is no checkpoint"):
        app.run(_compose("train_value", [*base, "resume=true"]), tmp_path / "e")
    ok = app.run(_compose("train_value", base), tmp_path / "f")
    assert ok["iterations"] == 30 and ok["metrics"] == {}
    with pytest.raises(ValueError, match="already holds a checkpoint"):
        app.run(_compose("train_value", base), tmp_path / "f")
    again = app.run(_compose("train_value", [*base, "resume=auto"]), tmp_path / "f")
    assert again["iterations_this_session"] == 0


def test_command_line_sigterm_checkpoints_and_resumes(tmp_path):
    """The real script under SIGTERM: exit status 130, a checkpoint to resume from."""
    env = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}
    over = [*TINY, "problem=double_integrator", "neural.train.iterations=1000000"]
    cmd = [sys.executable, str(ROOT / "experiments" / "train_value.py"), *over]
    cmd.append("hydra.run.dir=out")
    proc = subprocess.Popen(
        cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    try:
        lines = []
        for line in proc.stdout:  # wait until training has started
            lines.append(line)
            if line.startswith("[train_value] problem"):
                break
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    output = "".join(lines) + rest
    assert proc.returncode == 130, output[-3000:]
    assert "stopped by SIGTERM" in output
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["interrupted"] and summary["iterations"] > 0
    value = NeuralValue.load(tmp_path / "out" / "checkpoint.pt")
    assert value.metadata["iteration"] == summary["iterations"]
