"""A user's own system through every app: the walkthrough script and the Hydra apps.

``experiments/my_systems.py`` is a module deepra never names; the apps reach its class by
the import path in ``conf/problem/damped_cart.yaml``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "MPLBACKEND": "Agg", "OMP_NUM_THREADS": "1"}


def _run(args: list[str], cwd: Path, timeout: int = 600) -> subprocess.CompletedProcess:
    out = subprocess.run(
        [sys.executable, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-4000:]
    return out


def test_the_walkthrough_takes_a_user_system_end_to_end(tmp_path):
    script = ROOT / "experiments" / "add_a_system.py"
    _run([str(script), "--out", "walk", "--iterations", "300", "--certify", "100"], tmp_path)
    report = json.loads((tmp_path / "walk" / "walkthrough.json").read_text())
    assert report["problem"]["dynamics"]["_target_"] == "my_systems.DampedCart"
    # the grid truth: from rest at x = -0.5 some control brings the cart back, so a good
    # share of the box is safe, but not all of it (|x| near the rail with speed is lost)
    assert 0.1 < report["grid"]["safe_share_t-2"] < 0.9
    # the learned value ran the app's trainer and was scored against the grid
    run = tmp_path / "walk" / "train_value"
    assert {"value.pt", "checkpoint.pt", "summary.json"} <= {p.name for p in run.iterdir()}
    assert 0.0 <= report["neural"]["iou"] <= 1.0
    cert = report["certificate"]
    assert cert["n_calibrate"] == 100 and cert["criterion"] == "safety"
    # the physics decides the rows: full push right from x = -0.5 at 1 m/s leaves the rail
    # (x'' = 1 - 0.5 x' gives x(2) = -0.5 + 4 - 2 (1 - e^-1) > 1); the grid filter keeps it on
    rows = report["filter"]
    assert rows["unfiltered"]["failed"] and rows["unfiltered"]["interventions"] == 0
    assert not rows["grid filter"]["failed"] and rows["grid filter"]["interventions"] > 0
    assert "learned filter (V - delta)" in rows
    # a fresh process rebuilt the user's class from the files alone
    assert report["reload"]["module"] == "my_systems"


def test_hydra_apps_reach_the_users_class_by_import_path(tmp_path):
    tiny = ["problem=damped_cart", "problem.grid.shape=[41,41]", "n_times=11"]
    solver = ["solver.compile=false", "solver.dtype=float64", "solver.device=cpu"]
    _run(
        [str(ROOT / "experiments" / "solve_grid.py"), *tiny, *solver, "progress=false",
         "cache_dir=cache", "hydra.run.dir=grid", "figure.resolution=41"],
        tmp_path,
    )  # fmt: skip
    (artifact,) = (tmp_path / "cache").glob("grid-*.pt")
    stored = torch.load(artifact, weights_only=True)["problem"]
    assert stored["dynamics"]["_target_"] == "my_systems.DampedCart"
    assert stored["failure_closed"] is True

    _run(
        [str(ROOT / "experiments" / "train_value.py"), *tiny, *solver, "neural=small",
         "neural.train.iterations=20", "neural.curriculum.pretrain_iterations=5",
         "neural.sampling.batch_size=64", "neural.train.progress=false",
         "neural.train.eval_every=0", "neural.train.image_every=0", "cache_dir=cache",
         "hydra.run.dir=net"],
        tmp_path,
    )  # fmt: skip
    payload = torch.load(tmp_path / "net" / "value.pt", weights_only=True)
    assert payload["problem"]["dynamics"]["_target_"] == "my_systems.DampedCart"
    summary = json.loads((tmp_path / "net" / "summary.json").read_text())
    assert summary["iterations"] == 20 and summary["truth"].endswith(artifact.name)
