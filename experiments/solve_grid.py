"""Solve a reach-avoid value function on a grid (cached), and plot its zero level sets.

    python experiments/solve_grid.py                          # the paper's cartpole, 51^4
    python experiments/solve_grid.py problem=cartpole_demo    # coarse grid, about a minute
    python experiments/solve_grid.py problem=double_integrator solver.compile=false

Config: conf/solve_grid.yaml and conf/problem/*.yaml. Writes into the Hydra run dir
(``outputs/solve_grid/<date>/<time>/``): ``zero_level_sets.png``, ``zero_level_sets.csv``
(``t, <dim0>, <dim1>, V``), ``summary.json`` and ``artifact.txt`` (the path of the cached
grid value, loadable with ``deepra.grid.io.load``). Never prompts.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from deepra.config import SOLVE_GRID_KEYS, check_keys, original_cwd, resolve_path, run_app
from deepra.grid.grid import Grid
from deepra.grid.io import solve_to_deadline
from deepra.grid.solver import SolverSettings
from deepra.plotting import plot_figure_config
from deepra.problem import problem_from_config

TOP_LEVEL_KEYS = SOLVE_GRID_KEYS
FIGURE_KEYS = {"dims", "fixed", "slice_times", "resolution", "bounds"}


def solver_settings(cfg: Mapping[str, Any]) -> SolverSettings:
    known = {f.name for f in fields(SolverSettings)}
    check_keys(cfg, known, "solver")
    return SolverSettings(**dict(cfg))


def run(
    cfg: DictConfig | Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
) -> dict:
    """The app's logic: solve (or load from cache), plot, write outputs, return the summary."""
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    plain.pop("hydra", None)
    check_keys(plain, TOP_LEVEL_KEYS, "the solve_grid config")
    fig_cfg = dict(plain["figure"])
    check_keys(fig_cfg, FIGURE_KEYS, "figure")
    problem_cfg = plain["problem"]
    if "grid" not in problem_cfg:
        raise ValueError(
            "the problem config needs a 'grid' node (lo, hi, shape, periodic_dims, ...)"
        )

    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    cache_dir = resolve_path(plain["cache_dir"], base_dir)

    problem = problem_from_config(problem_cfg)  # validates before any solving
    grid = Grid.from_config(problem_cfg["grid"], problem.dynamics.periodic_dims)
    settings = solver_settings(plain["solver"])
    late = [t for t in fig_cfg["slice_times"] if not -problem.horizon <= float(t) <= 0]
    if late:  # before the solve, not after it
        raise ValueError(
            f"figure.slice_times {late} lie outside the problem's [-{problem.horizon:g}, 0]"
        )

    name = problem_cfg.get("name", type(problem.dynamics).__name__)
    mode, horizon = problem.mode.value, problem.horizon
    print(f"[solve_grid] problem {name}: {problem.dynamics!r}, mode {mode}, horizon {horizon:g} s")
    print(
        f"[solve_grid] grid {grid.describe()} = {grid.num_nodes:,} nodes; {plain['n_times']} output times"
        + (
            f" + {plain['dense_end']['n_times']} over the last {plain['dense_end']['span']:g} s"
            if plain.get("dense_end")
            else ""
        )
    )
    sys.stdout.flush()
    t0 = time.perf_counter()
    value, path, was_cached = solve_to_deadline(
        problem,
        grid,
        plain["n_times"],
        plain.get("dense_end"),
        settings,
        cache_dir,
        progress=bool(plain["progress"]),
    )
    n_times = value.times.numel()
    wall = time.perf_counter() - t0
    (output_dir / "artifact.txt").write_text(f"{path.resolve()}\n")

    png = output_dir / "zero_level_sets.png"
    csv_path = output_dir / "zero_level_sets.csv"
    _, data = plot_figure_config(value, problem, fig_cfg, name, png, csv_path)

    shares = {}
    for t in fig_cfg["slice_times"]:
        shares[f"{float(t):g}"] = float((value.at_time(float(t)) >= 0).double().mean())
    summary = {
        "problem": name,
        "grid": grid.describe(),
        "nodes": grid.num_nodes,
        "times": n_times,
        "cached": was_cached,
        "solve_seconds": None if was_cached else value.metadata.get("solve_seconds"),
        "wall_seconds": wall,
        "steps": value.metadata.get("steps"),
        "device": value.metadata.get("device"),
        "artifact": str(path.resolve()),
        "figure": str(png.resolve()),
        "csv": str(csv_path.resolve()),
        "share_nonnegative_nodes": shares,
        "share_nonnegative_slice": dict(
            zip([f"{t:g}" for t in data.times], data.share_nonnegative(), strict=True)
        ),
    }
    (output_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")

    how = "cached (not re-solved)"
    if not was_cached:
        how = f"solved in {summary['solve_seconds']:.1f} s"
        how += f" ({summary['steps']} steps on {summary['device']})"
    print(f"[solve_grid] {how}; artifact {path}")
    print("[solve_grid] share of grid nodes with V >= 0:")
    for t, s in shares.items():
        print(f"    t = {float(t):6.2f} s: {100 * s:.3g} %")
    print(f"[solve_grid] figure {png}")
    print(f"[solve_grid] data   {csv_path}")
    return summary


@hydra.main(config_path="../conf", config_name="solve_grid", version_base=None)
def main(cfg: DictConfig) -> None:
    run_app(run, cfg)


if __name__ == "__main__":
    main()
