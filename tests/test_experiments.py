"""Smoke tests of the user-facing entry points: the Hydra configs and experiments/solve_grid.py."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import OmegaConf
from reference import load_experiment

from deepra.grid.grid import Grid

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"

# A 2-D problem on a tiny grid: solves in well under a second without compiling.
TINY = [
    "problem=double_integrator",
    "problem.grid.shape=[31,31]",
    "problem.horizon=1.0",
    "n_times=5",
    "solver.compile=false",
    "progress=false",
    "figure.slice_times=[-0.5,-1.0]",
    "figure.resolution=41",
]


def _compose(overrides):
    with initialize_config_dir(config_dir=str(CONF), version_base=None):
        return compose("solve_grid", overrides=list(overrides))


def test_solve_grid_writes_artifact_figure_and_csv(tmp_path):
    cfg = _compose([*TINY, f"cache_dir={tmp_path / 'cache'}"])
    app = load_experiment("solve_grid")
    out = tmp_path / "run"
    summary = app.run(cfg, out)

    artifact = Path((out / "artifact.txt").read_text().strip())
    assert artifact.is_file() and artifact.parent == (tmp_path / "cache").resolve()
    assert (out / "zero_level_sets.png").stat().st_size > 10_000
    assert json.loads((out / "summary.json").read_text())["cached"] is False

    with open(out / "zero_level_sets.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "x", "v", "V"]
    body = [[float(c) for c in r] for r in rows[1:]]
    assert len(body) == 2 * 41 * 41
    assert {r[0] for r in body} == {-0.5, -1.0}
    for t in (-0.5, -1.0):
        vs = [r[3] for r in body if r[0] == t]
        assert all(math.isfinite(v) for v in vs)
        share = sum(v >= 0 for v in vs) / len(vs)
        assert 0.02 < share < 0.8, (t, share)
    # more time to go, more states can reach the target: the set grows backward in time
    shares = summary["share_nonnegative_nodes"]
    assert 0 < shares["-0.5"] < shares["-1"] < 1

    # the same config again is served from the cache
    again = app.run(cfg, tmp_path / "run2")
    assert again["cached"] is True and again["artifact"] == summary["artifact"]


def test_unknown_keys_give_clear_errors(tmp_path):
    with pytest.raises(ConfigCompositionException, match=r"solver\.no_such_key"):
        _compose([*TINY, "solver.no_such_key=1"])
    with pytest.raises(ConfigCompositionException, match=r"problem\.grid\.nodes"):
        _compose([*TINY, "problem.grid.nodes=3"])
    with pytest.raises(MissingConfigException, match="cartpole_demo"):  # lists the options
        _compose(["problem=no_such_problem"])

    app = load_experiment("solve_grid")
    # forced in with '+', the app itself still refuses them, naming the key
    cfg = _compose([*TINY, "+solver.no_such_key=1", f"cache_dir={tmp_path}"])
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['no_such_key'\] in solver"):
        app.run(cfg, tmp_path / "out")
    cfg = _compose([*TINY, "+problem.wind=3", f"cache_dir={tmp_path}"])
    with pytest.raises(ValueError, match=r"unknown problem key\(s\) \['wind'\]"):
        app.run(cfg, tmp_path / "out")
    cfg = _compose([*TINY, "+colour=red", f"cache_dir={tmp_path}"])
    with pytest.raises(ValueError, match=r"\['colour'\] in the solve_grid config"):
        app.run(cfg, tmp_path / "out")
    cfg = _compose([*TINY, "figure.dims=[x,theta]", f"cache_dir={tmp_path}"])
    with pytest.raises(ValueError, match=r"unknown state 'theta'.*\[x, v\]"):
        app.run(cfg, tmp_path / "out")


def test_cartpole_config_is_the_papers_problem():
    from deepra.grid.grid import Grid
    from deepra.problem import problem_from_config

    cfg = _compose([])
    assert cfg.problem.name == "cartpole" and cfg.n_times == 101
    assert list(cfg.figure.slice_times) == [-0.8, -1.6, -2.4, -3.2]
    p = problem_from_config(cfg.problem)
    assert p.horizon == 10.0 and p.mode.value == "tube"
    dyn = p.dynamics
    assert (dyn.M, dyn.m, dyn.l, dyn.g, dyn.gear) == (1.0, 0.1, 1.0, 9.81, 10.0)
    assert dyn.d_hi.tolist() == [0.02, 0.02, 0.05, 0.05]
    grid = Grid.from_config(cfg.problem.grid, dyn.periodic_dims)
    assert grid.shape == (51,) * 4 and grid.periodic_dims == (1,)
    assert grid.lo == pytest.approx((-1.9, -math.pi, -10, -10))
    assert grid.hi == pytest.approx((1.9, math.pi, 10, 10))

    pi = math.pi
    x = torch.tensor(
        [
            [-0.95, pi, 0.0, 0.0],  # target centre, hanging down
            [-0.95, -pi + 0.2, 0.05, -0.2],  # target across the +-pi seam
            [-0.95, pi - 0.3, 0.0, 0.0],  # just outside the target's arc
            [-0.7, pi, 0.0, 0.0],  # x outside the target
        ],
        dtype=torch.float64,
    )
    assert (p.target_function(x) >= 0).tolist() == [True, True, False, False]
    y = torch.tensor(
        [
            [0.0, 0.0, 0.0, 0.0],  # upright, centred: safe
            [1.6, 0.0, 0.0, 0.0],  # |x| > 1.5
            [0.0, 0.5, 0.0, 0.0],  # pi/8 < theta < pi/4
            [0.0, 0.3, 0.0, 0.0],  # below pi/8: safe
            [0.0, 0.0, 0.0, 21.0],  # the authors' speed bound
        ],
        dtype=torch.float64,
    )
    assert (p.safety_function(y) < 0).tolist() == [False, True, True, False, True]

    demo = _compose(["problem=cartpole_demo"])
    assert demo.problem.target == cfg.problem.target and demo.problem.failure == cfg.problem.failure
    assert demo.problem.dynamics == cfg.problem.dynamics
    assert -demo.problem.horizon <= min(demo.figure.slice_times)


def test_command_line_entry_point(tmp_path):
    """The real `python experiments/solve_grid.py ...`: Hydra run dir, cwd-relative cache."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    cmd = [sys.executable, str(ROOT / "experiments" / "solve_grid.py"), *TINY, "cache_dir=cache"]
    cmd.append("hydra.run.dir=out")
    res = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "share of grid nodes with V >= 0" in res.stdout
    assert (tmp_path / "out" / "zero_level_sets.png").is_file()
    assert (tmp_path / "out" / "zero_level_sets.csv").is_file()
    assert list((tmp_path / "cache").glob("grid-*.pt"))


def test_resolved_cartpole_config_is_the_paper_problem_on_another_grid():
    paper = _compose(["problem=cartpole"]).problem
    resolved = _compose(["problem=cartpole_resolved"]).problem
    for key in ("dynamics", "target", "failure", "horizon", "mode"):
        assert resolved[key] == paper[key], key
    grid = Grid.from_config(OmegaConf.to_container(resolved.grid, resolve=True))
    assert grid.shape == (51, 51, 51, 51) and grid.periodic_dims == (1,)
    # the target's xdot half-width 0.1 spans more than one cell, unlike the paper's 0.4 spacing
    assert grid.axes[2].min_spacing() < 0.15 and grid.axes[3].min_spacing() < 0.2


def test_solve_grid_refuses_slice_times_outside_the_horizon_before_solving(tmp_path):
    cfg = _compose([*TINY, f"cache_dir={tmp_path / 'cache'}", "figure.slice_times=[-0.5,-2.0]"])
    with pytest.raises(ValueError, match=r"slice_times \[-2.0\] lie outside"):
        load_experiment("solve_grid").run(cfg, tmp_path / "run")
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").glob("*.pt"))


def test_solve_grid_dense_end_adds_the_slices(tmp_path):
    cfg = _compose([*TINY, f"cache_dir={tmp_path / 'cache'}", "dense_end={span:0.2,n_times:5}"])
    summary = load_experiment("solve_grid").run(cfg, tmp_path / "run")
    assert summary["times"] == 5 + 4  # t = 0 is shared
