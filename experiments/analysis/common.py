"""What the analysis scripts share: the repository's paths, the results-directory argument,
the cached grid values named by a problem config, chunked evaluation of a value function,
and the reach-avoid sweeps of ``reproduce_cpu100k`` that ``sweep_compare`` and
``sweep_reward_spread`` read.

The scripts run as modules from the repository root, e.g.
``python -m experiments.analysis.sweep_compare --help``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import torch

REPO_ROOT = Path(__file__).resolve().parents[2]
RESULTS = REPO_ROOT / "experiments" / "results"
ARCHIVE = RESULTS / "archive"
CHUNK = 200_000


def parser(doc: str | None) -> argparse.ArgumentParser:
    """An argument parser whose description is the script's docstring."""
    return argparse.ArgumentParser(
        description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )


def add_dir(p: argparse.ArgumentParser, flag: str, default: Path, what: str) -> None:
    """A directory option with its default (an absolute path in this checkout) in ``--help``."""
    p.add_argument(
        flag, type=Path, default=default, metavar="DIR", help=f"{what} (default: %(default)s)"
    )


def add_base_dir(p: argparse.ArgumentParser) -> None:
    """``--base-dir``: the directory the config's ``cache_dir`` (``.cache/deepra``) is under."""
    add_dir(p, "--base-dir", REPO_ROOT, "the directory the grid cache_dir is relative to")


def named_paths(args: list[str]) -> list[tuple[str, Path]]:
    """``NAME=PATH`` arguments as ``(name, path)`` pairs."""
    bad = [a for a in args if "=" not in a]
    if bad:
        raise SystemExit(f"expected NAME=VALUE.pt, got {bad}")
    return [(a.split("=", 1)[0], Path(a.split("=", 1)[1])) for a in args]


def cached_grid_path(problem: str, base_dir: Path = REPO_ROOT) -> Path:
    """The cache file ``experiments/solve_grid.py problem=<problem>`` writes (default
    ``n_times``, no dense end), from the config's hash (``deepra.grid.io.config_hash``, named
    as ``deepra.grid.io.solve_cached`` names it). Nothing is solved."""
    from deepra.config import app_config, resolve_path
    from deepra.grid.grid import Grid
    from deepra.grid.io import config_hash, output_times
    from deepra.grid.solver import SolverSettings
    from deepra.problem import problem_from_config

    cfg = app_config("solve_grid", [f"problem={problem}"])
    pcfg = cfg["problem"]
    grid = Grid.from_config(pcfg["grid"], problem_from_config(pcfg).dynamics.periodic_dims)
    times = output_times(pcfg["horizon"], cfg["n_times"])
    key = config_hash(pcfg, grid, times, SolverSettings(**cfg["solver"]))
    return resolve_path(cfg["cache_dir"], base_dir) / f"grid-{key[:16]}.pt"


def load_cached_grid(problem: str, base_dir: Path = REPO_ROOT) -> Any:
    """The cached grid value of ``problem`` (see :func:`cached_grid_path`); exits if missing."""
    from deepra.grid.io import load

    path = cached_grid_path(problem, base_dir)
    if not path.is_file():
        raise SystemExit(f"{path} is missing: run experiments/solve_grid.py problem={problem}")
    return load(path)


def load_value_file(path: Path, raw: bool = False) -> Any:
    """A network file or a grid artifact, by its format tag; ``raw``: a network's ``V``
    itself, not ``V - delta`` at the level its file stores."""
    from deepra.grid.io import FORMAT, load
    from deepra.neural.value import NeuralValue

    if not Path(path).is_file():
        raise SystemExit(f"{path}: no such file")
    from deepra.checkpoint import load_data

    data = load_data(path, "network or grid-value file", SystemExit, mmap=True)
    tag = data.get("format") if isinstance(data, dict) else None
    if tag == FORMAT:
        return load(path)
    return NeuralValue.load(path, delta=0.0 if raw else None)


def write_csv(path: Path, rows: list[dict]) -> None:
    """``rows`` as a CSV with a header: the union of their keys, in first-seen order (a key a
    row lacks is left empty)."""
    import csv

    keys = list(dict.fromkeys(k for r in rows for k in r))
    with Path(path).open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys, restval="")
        w.writeheader()
        w.writerows(rows)


def chunked_values(value: Any, points: torch.Tensor, t: float, chunk: int = CHUNK) -> torch.Tensor:
    """``value.value(points, t)`` on the CPU, ``chunk`` points at a time, without gradients."""
    with torch.no_grad():
        return torch.cat(
            [value.value(points[i : i + chunk], t).cpu() for i in range(0, len(points), chunk)]
        )


# The reach-avoid sweeps of reproduce_cpu100k, by label: (where, folder under it). "current":
# the --results-dir (experiments/results/reproduce_cpu100k); "archive": the --archive-dir
# (experiments/results/archive/reproduce_cpu100k), the superseded sweeps.
SWEEP_DIRS = {
    "bang-bang": ("archive", "bang_bang_fallback/runs"),
    "best of 21": ("archive", "discrete_fallback/runs"),
    "best of 21, V - 0.05": ("archive", "value_buffer/runs"),
    "V - 0.05, margin band 0.04": ("current", "runs"),
    "margin band 0.04, time observed": ("archive", "time_obs/runs"),
    "V - 0.05, margin band 0.01": ("current", "band_0.01/runs"),
}
METHODS = ("sac_racbf", "sac_racbf_noreset")
SEEDS = (13, 23, 33, 43, 53)
ESCAPE = 650.0  # 10 s reward of the upper plateau (0.89 of SAC's 728)


def sweeps(results_dir: Path, archive_dir: Path) -> dict[str, Path]:
    """The run folders of :data:`SWEEP_DIRS` under the two directories."""
    where = {"current": results_dir, "archive": archive_dir}
    return {name: where[w] / sub for name, (w, sub) in SWEEP_DIRS.items()}


def add_sweep_dirs(p: argparse.ArgumentParser) -> None:
    """``--results-dir`` and ``--archive-dir`` of the reproduce_cpu100k sweeps."""
    add_dir(p, "--results-dir", RESULTS / "reproduce_cpu100k", "the current sweeps (Table 1's)")
    add_dir(p, "--archive-dir", ARCHIVE / "reproduce_cpu100k", "the superseded sweeps")
