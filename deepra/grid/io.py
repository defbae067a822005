"""Saving, loading and caching solved grids.

An artifact is one ``torch.save`` file holding the values and everything needed to trust
them: the problem config, the grid, the output times, the solver settings, the package
version and a SHA-256 of the values. Writes are atomic (temporary file + rename), so an
interrupted save never leaves a half-written artifact under the final name.

``solve_cached`` keys artifacts by a hash of (problem, grid, times, solver settings), so a
sweep that asks for the same value function many times solves it once; concurrent jobs wait
on a file lock instead of solving twice.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

import deepra
from deepra.checkpoint import atomic_torch_save, read_payload
from deepra.grid.grid import Axis, Grid
from deepra.grid.solver import NUMERICS_VERSION, SolverSettings, solve
from deepra.grid.value import GridValue
from deepra.problem import ReachAvoidProblem, _plain, problem_from_config, problem_key

FORMAT = "deepra.grid_value"
FORMAT_VERSION = 1


class ArtifactError(ValueError):
    """A grid-value file is missing, corrupt, or does not match what was asked for."""


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


DENSE_END_KEYS = frozenset({"span", "n_times"})


def output_times(horizon: float, n_times: int) -> list[float]:
    """``n_times`` slices evenly over ``[-horizon, 0]`` (the apps' ``n_times``)."""
    if isinstance(n_times, bool) or not isinstance(n_times, int | float) or n_times != int(n_times):
        raise ValueError(
            f"n_times must be an integer (the number of output slices), got {n_times!r}"
        )
    n = int(n_times)
    if n < 2:
        raise ValueError(f"n_times must be at least 2 (t = -horizon and t = 0), got {n_times}")
    return torch.linspace(-float(horizon), 0.0, n, dtype=torch.float64).tolist()


def config_hash(
    problem_cfg: ReachAvoidProblem | Mapping[str, Any],
    grid: Grid,
    times: Sequence[float],
    settings: SolverSettings,
) -> str:
    """Stable hash of everything that determines the solution."""
    key = {
        "problem": problem_key(problem_cfg),
        "grid": grid.to_config(),
        "times": [round(float(t), 12) for t in times],
        "solver": settings.to_config(),
        "format": FORMAT_VERSION,
    }
    return hashlib.sha256(_canonical(key).encode()).hexdigest()


def _digest(values: torch.Tensor) -> str:
    arr = values.detach().cpu().contiguous().numpy()
    return hashlib.sha256(memoryview(arr).cast("B")).hexdigest()


def save(value: GridValue, path: str | os.PathLike) -> Path:
    """Write ``value`` atomically to ``path``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stored = None
    if value.problem is not None:
        try:  # the dynamics by import path and parameters: reloads in any process
            stored = value.problem.to_config()
        except ValueError as e:
            warnings.warn(f"{path}: the problem is not saved with the values ({e})", stacklevel=2)
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "deepra_version": deepra.__version__,
        # what produced the values: a solver run records the current numerics
        "numerics_version": value.metadata.get("numerics_version", NUMERICS_VERSION),
        "problem": None if stored is None else {k: v for k, v in stored.items() if k != "name"},
        "grid": value.grid.to_config(),
        "times": value.times.tolist(),
        "metadata": _plain(value.metadata),
        "sha256": _digest(value.values),
        "values": value.values.detach().cpu().contiguous(),
    }
    return atomic_torch_save(payload, path)


def load(
    path: str | os.PathLike,
    expect_problem: ReachAvoidProblem | Mapping[str, Any] | None = None,
    mmap: bool = False,
) -> GridValue:
    """Load an artifact; with ``expect_problem``, refuse one solved for another problem.
    ``mmap=True`` leaves the values backed by the file (for copying them elsewhere)."""
    path = Path(path)
    payload = read_payload(path, FORMAT, FORMAT_VERSION, "grid-value file", ArtifactError, mmap)
    try:
        values = payload["values"]
        grid = Grid(tuple(Axis(**a) for a in payload["grid"]["axes"]))
        times = torch.tensor(payload["times"], dtype=torch.float64)
    except (KeyError, TypeError, ValueError) as e:
        raise ArtifactError(f"{path} has malformed metadata: {e}") from None
    if _digest(values) != payload.get("sha256"):
        raise ArtifactError(f"{path} is corrupt: its values do not match the stored checksum")
    stored = payload.get("problem")
    if expect_problem is not None:
        want = problem_key(expect_problem)
        have = _stored_key(stored, path)
        if have != want:
            diff = sorted(
                k for k in set(want) | set(have or {}) if (have or {}).get(k) != want.get(k)
            )
            raise ArtifactError(
                f"{path} was solved for a different problem (differs in: {', '.join(diff)})"
            )
    try:
        problem = problem_from_config(stored) if stored is not None else None
    except ValueError as e:  # e.g. a class that cannot be imported here: name it
        raise ArtifactError(f"{path}: cannot rebuild its problem: {e}") from None
    meta = dict(payload.get("metadata") or {})
    meta["deepra_version"] = payload.get("deepra_version")
    meta["numerics_version"] = payload.get("numerics_version")
    meta["path"] = str(path)
    return GridValue(grid=grid, times=times, values=values, problem=problem, metadata=meta)


def _stored_key(stored: Mapping[str, Any] | None, path: Path) -> dict | None:
    if stored is None:
        return None
    try:
        return problem_key(stored)
    except ValueError as e:
        raise ArtifactError(f"{path}: cannot read its problem: {e}") from None


@contextlib.contextmanager
def _locked(lock_path: Path):
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    with open(lock_path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def solve_cached(
    problem_cfg: ReachAvoidProblem | Mapping[str, Any],
    grid: Grid,
    times: Sequence[float],
    settings: SolverSettings,
    cache_dir: str | os.PathLike,
    progress: bool = True,
    mmap: bool = False,
) -> tuple[GridValue, Path, bool]:
    """Solve once per configuration. Returns ``(value, path, was_cached)``; ``mmap``: a
    cached value stays backed by its file (see :func:`load`)."""
    times = [float(t) for t in times]
    key = config_hash(problem_cfg, grid, times, settings)
    path = Path(cache_dir) / f"grid-{key[:16]}.pt"
    with _locked(path.with_suffix(".lock")):
        if path.is_file():
            try:
                cached = load(path, expect_problem=problem_cfg, mmap=mmap)
                why = (
                    f"it was solved by numerics {cached.metadata.get('numerics_version')}, "
                    f"this code's are {NUMERICS_VERSION}"
                )
            except ArtifactError as e:
                cached, why = None, f"it is unreadable ({e})"  # recomputed, not trusted
            if cached is not None and cached.metadata.get("numerics_version") == NUMERICS_VERSION:
                return cached, path, True
            # a re-solve of the paper's grid takes most of an hour: say which file and why
            warnings.warn(f"solving again over the cache entry {path}: {why}", stacklevel=2)
            path.unlink()
        problem = (
            problem_cfg
            if isinstance(problem_cfg, ReachAvoidProblem)
            else problem_from_config(problem_cfg)
        )
        value = solve(problem, grid, times, settings, progress=progress)
        value.metadata["config_hash"] = key
        value.metadata["numerics_version"] = NUMERICS_VERSION
        save(value, path)
        return value, path, False


def solve_to_deadline(
    problem_cfg: ReachAvoidProblem | Mapping[str, Any],
    grid: Grid,
    n_times: int,
    dense_end: Mapping[str, Any] | None,
    settings: SolverSettings,
    cache_dir: str | os.PathLike,
    progress: bool = True,
) -> tuple[GridValue, Path, bool]:
    """``n_times`` slices over the whole horizon and, with ``dense_end = {span, n_times}``,
    that many over the last ``span`` seconds; returns ``(value, path, was_cached)`` of the
    long solve.

    The filter reads ``V`` and ``dV/dt`` linearly between slices, and near the deadline,
    where the reach set closes in on the target, 0.1 s between slices blurs it. The dense
    end is a second solve of the same problem over ``span`` seconds from the same terminal
    value (the same PDE, so the same answer up to where the integrator's steps fall),
    spliced in by :func:`deepra.grid.value.splice_end`. Both solves are cached, and the long
    one is the cache entry every other user of the problem shares.
    """
    from deepra.config import check_keys
    from deepra.grid.value import splice_end

    if isinstance(problem_cfg, ReachAvoidProblem):
        horizon = float(problem_cfg.horizon)
    else:
        horizon = float(problem_cfg["horizon"])
    times = output_times(horizon, n_times)
    if dense_end is None:
        return solve_cached(problem_cfg, grid, times, settings, cache_dir, progress)
    dense_end = dict(dense_end)  # checked before the long solve, not after it
    check_keys(dense_end, DENSE_END_KEYS, "dense_end")
    span, m = float(dense_end["span"]), int(dense_end["n_times"])
    if not (0 < span <= horizon):
        raise ValueError(f"dense_end.span must be in (0, horizon = {horizon:g}], got {span}")
    if m < 2:
        raise ValueError(f"dense_end.n_times must be at least 2, got {m}")
    # Memory: both pieces stay backed by their cache files (mmap), so the only copy in memory
    # is the spliced value, not long + end + spliced (benchmarks/splice_memory.py: on the
    # resolved cartpole with a 0.5 s / 101 end, a peak of 5.3 GB against 10.7 GB)
    value, path, cached = solve_cached(
        problem_cfg, grid, times, settings, cache_dir, progress, mmap=True
    )
    end, end_path, end_cached = solve_cached(
        _with_horizon(problem_cfg, span), grid, output_times(span, m), settings, cache_dir,
        progress, mmap=True,
    )  # fmt: skip
    spliced = splice_end(value, end)
    del value, end
    spliced.metadata["dense_end"] = {"span": span, "n_times": m, "artifact": str(end_path)}
    return spliced, path, cached and end_cached


def _with_horizon(
    problem: ReachAvoidProblem | Mapping[str, Any], horizon: float
) -> ReachAvoidProblem | dict[str, Any]:
    """The same problem over another horizon; its recorded config says so too, so the cache
    key is the one the config form gives."""
    if not isinstance(problem, ReachAvoidProblem):
        return dict(problem, horizon=horizon)
    config = None if problem.config is None else {**problem.config, "horizon": horizon}
    return dataclasses.replace(problem, horizon=horizon, config=config)


@dataclass(frozen=True)
class GridSolve:
    """One cached grid solve to the deadline, as every app asks for it: the problem on
    ``grid``, ``n_times`` slices over its horizon (and ``dense_end = {span, n_times}`` more
    over the last ``span`` seconds, see :func:`solve_to_deadline`), the solver's settings and
    the cache. :meth:`from_config` reads an app config; :meth:`run` solves or loads."""

    problem: ReachAvoidProblem
    grid: Grid
    n_times: int
    settings: SolverSettings
    cache_dir: Path
    dense_end: Mapping[str, Any] | None = None
    progress: bool = True

    @classmethod
    def from_config(
        cls,
        cfg: Mapping[str, Any],
        base_dir: str | os.PathLike,
        progress: bool | None = None,
        problem: ReachAvoidProblem | None = None,
    ) -> GridSolve:
        """From an app config: its ``problem`` (with a ``grid`` node), ``solver``,
        ``n_times``, ``dense_end`` (optional) and ``cache_dir`` (relative to ``base_dir``).
        ``problem``: the one the app already built from that node (else built here)."""
        from dataclasses import fields

        from deepra.config import check_keys, resolve_path

        pcfg = cfg["problem"]
        if "grid" not in pcfg:
            raise ValueError(
                "the problem config needs a 'grid' node (lo, hi, shape, periodic_dims, ...)"
            )
        problem = problem if problem is not None else problem_from_config(pcfg)
        check_keys(cfg["solver"], {f.name for f in fields(SolverSettings)}, "solver")
        show = bool(cfg.get("progress", True)) if progress is None else progress
        return cls(
            problem=problem,
            grid=Grid.from_config(pcfg["grid"], problem.dynamics.periodic_dims),
            n_times=int(cfg["n_times"]),
            settings=SolverSettings(**cfg["solver"]),
            cache_dir=resolve_path(cfg["cache_dir"], base_dir),
            dense_end=cfg.get("dense_end"),
            progress=show,
        )

    def run(self) -> tuple[GridValue, Path, bool]:
        """``(value, path, was_cached)``: the cached value, solved first if there is none."""
        return solve_to_deadline(
            self.problem,
            self.grid,
            self.n_times,
            self.dense_end,
            self.settings,
            self.cache_dir,
            progress=self.progress,
        )


def solve_from_config(
    cfg: Mapping[str, Any],
    base_dir: str | os.PathLike,
    progress: bool | None = None,
    problem: ReachAvoidProblem | None = None,
) -> tuple[GridValue, Path, bool]:
    """The cached grid value an app config names (:meth:`GridSolve.from_config`), as
    ``experiments/solve_grid.py`` solves it, so every app shares one cache entry."""
    return GridSolve.from_config(cfg, base_dir, progress, problem).run()
