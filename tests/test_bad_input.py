"""Bad input, tried as a new user would: each case gets an error that names the problem
(docs/errors.md lists them)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _app(script: str, *overrides: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run(
        [sys.executable, str(ROOT / "experiments" / script), *overrides],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def test_a_wrong_type_names_the_key_on_the_last_line(tmp_path):
    r = _app("solve_grid.py", "problem=double_integrator", "n_times=abc",
             f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 1
    last = r.stderr.strip().splitlines()[-1]
    assert (
        last
        == "solve_grid: error: n_times must be an integer (the number of output slices), got 'abc'"
    )
    assert "HYDRA_FULL_ERROR" not in r.stderr and "Traceback" not in r.stderr


def test_random_bytes_are_named_without_torchs_pickle_advice(tmp_path):
    bad = tmp_path / "actor.pt"
    bad.write_bytes(np.random.default_rng(0).bytes(4096))
    r = _app("evaluate_agent.py", f"evaluate.actor={bad}", f"hydra.run.dir={tmp_path / 'run'}",
             cwd=tmp_path)  # fmt: skip
    assert r.returncode == 1
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith(f"evaluate_agent: error: {bad} is not a readable deepra actor file")
    assert "weights_only=False" not in r.stderr


def test_the_env_refuses_a_step_past_its_deadline_and_a_start_too_fast():
    from deepra.envs.cartpole_env import CartpoleSwingupEnv

    env = CartpoleSwingupEnv(episode_steps=3)
    with pytest.raises(ValueError, match="xdot = 1000000.0 is beyond the start-speed bound"):
        env.reset(options={"state": [0.0, 0.0, 1e6, 0.0]})
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(1))
    with pytest.raises(RuntimeError, match="truncated at its deadline"):
        env.step(np.zeros(1))


def test_a_corrupt_cache_entry_is_named_before_it_is_solved_again(tmp_path):
    from deepra.grid.grid import Grid
    from deepra.grid.io import solve_cached
    from deepra.grid.solver import SolverSettings
    from deepra.problem import problem_from_config

    problem = {"dynamics": {"name": "double_integrator"}, "horizon": 0.2, "mode": "tube",
               "target": {"type": "box", "lo": [-0.5, -0.5], "hi": [0.5, 0.5]},
               "failure": {"type": "complement",
                           "set": {"type": "box", "lo": [-1.0, None], "hi": [1.0, None]}}}  # fmt: skip
    problem_from_config(problem)
    grid = Grid.from_config({"lo": [-1.5, -1.5], "hi": [1.5, 1.5], "shape": [21, 21]})
    fast = SolverSettings(compile=False)
    _, path, _ = solve_cached(problem, grid, [-0.1, 0.0], fast, tmp_path, progress=False)
    path.write_bytes(b"not a grid")
    with pytest.warns(
        UserWarning, match=f"solving again over the cache entry {path}: it is unreadable"
    ):
        _, _, cached = solve_cached(problem, grid, [-0.1, 0.0], fast, tmp_path, progress=False)
    assert not cached
