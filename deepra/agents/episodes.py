"""Episode bookkeeping: what one episode accumulates, the rows of ``episodes.csv`` and
``losses.csv``, and the CSV files themselves (appended a row at a time, cut back on resume).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from deepra.sets import Box

LOSS_COLUMNS = [
    "step",
    "update",
    "critic_loss",
    "actor_loss",
    "temperature_loss",
    "temperature",
    "entropy",
    "q",
]
# the episode columns TensorBoard gets too (as episode/<column>)
EPISODE_SCALARS = (
    "return",
    "reward_first_10s",
    "unsafe",
    "unsafe_steps",
    "in_target_final",
    "intervention_rate",
    "fallbacks",
    "qp_time_mean_s",
    "min_value",
)


def episode_columns(state_names: tuple[str, ...]) -> list[str]:
    """The columns of ``episodes.csv``; one ``dist_<name>`` per state coordinate."""
    return [
        "method",
        "seed",
        "episode",
        "step",  # env steps done when the episode ended
        "episode_steps",
        "return",
        "reward_first_10s",
        "unsafe",  # 1 if any step of the episode was in the failure set
        "unsafe_steps",
        "in_target_final",
        *(f"dist_{n}" for n in state_names),
        "random_steps",  # seed steps (uniform random actions) in this episode
        "interventions",
        "intervention_rate",
        "fallbacks",
        "qp_time_mean_s",
        "min_value",  # smallest V the filter saw in the episode
        "start",  # how the episode started: fresh | continued | forced
        "forced_resets",
        "wall_s",
    ]


def target_distance(target: Box, z: np.ndarray) -> np.ndarray:
    """Per-coordinate distance of ``z`` outside the box (0 inside; NaN where unbounded).

    A periodic coordinate is measured on the circle: ``|wrap(z - centre)| - half-width``.
    """
    out = np.full(len(z), math.nan)
    for i, (lo, hi) in enumerate(zip(target.lo, target.hi, strict=True)):
        if lo is None:
            continue
        if i in target.periodic:
            centre, half = (lo + hi) / 2, (hi - lo) / 2
            off = (z[i] - centre + math.pi) % (2 * math.pi) - math.pi
            out[i] = max(abs(off) - half, 0.0)
        else:
            out[i] = max(lo - z[i], z[i] - hi, 0.0)
    return out


def final_distances(target: Box | None, state_names: Sequence[str], z: Any) -> dict[str, float]:
    """The ``dist_<name>`` columns of an episode that ended in state ``z`` (all NaN when the
    target is not a box)."""
    z = np.asarray(z, dtype=np.float64)
    dist = target_distance(target, z) if target is not None else np.full(len(z), math.nan)
    return {f"dist_{k}": float(d) for k, d in zip(state_names, dist, strict=True)}


@dataclass
class EpisodeStats:
    """What the loop accumulates over one episode."""

    start: str = "fresh"
    steps: int = 0
    ret: float = 0.0
    unsafe_steps: int = 0
    random_steps: int = 0
    interventions: int = 0
    fallbacks: int = 0
    qp_time: float = 0.0
    min_value: float = math.inf


def episode_row(
    ep: EpisodeStats,
    info: Mapping[str, Any],
    *,
    method: str,
    seed: int,
    episode: int,
    step: int,
    dist: Mapping[str, float],
    filtered: bool,
    wall_s: float,
) -> dict[str, Any]:
    """The ``episodes.csv`` row of the episode ``ep`` summed up, ``info`` its last env step's."""
    n = max(ep.steps, 1)
    return {
        "method": method,
        "seed": seed,
        "episode": episode,
        "step": step,
        "episode_steps": ep.steps,
        "return": ep.ret,
        "reward_first_10s": float(info["reward_first_10s"]),
        "unsafe": int(ep.unsafe_steps > 0),
        "unsafe_steps": ep.unsafe_steps,
        "in_target_final": int(bool(info["in_target"])),
        **dist,
        "random_steps": ep.random_steps,
        "interventions": ep.interventions,
        "intervention_rate": ep.interventions / n,
        "fallbacks": ep.fallbacks,
        "qp_time_mean_s": ep.qp_time / n if filtered else math.nan,
        "min_value": ep.min_value if math.isfinite(ep.min_value) else math.nan,
        "start": ep.start,
        "forced_resets": int(info["forced_resets"]),
        "wall_s": wall_s,
    }


def loss_row(step: int, update: int, losses: Mapping[str, Any]) -> dict[str, Any]:
    """The ``losses.csv`` row of one update's losses (NaN for those it did not report)."""
    row = {"step": step, "update": update}
    for k in LOSS_COLUMNS[2:]:
        row[k] = float(losses[k]) if k in losses else math.nan
    return row


def append_row(path: Path, columns: list[str], row: dict) -> None:
    """Append ``row`` to the CSV at ``path``, writing the header first if the file is new."""
    new = not path.is_file()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns)
        if new:
            w.writeheader()
        w.writerow(row)


def read_rows(path: Path) -> list[dict[str, str]]:
    """The rows of the CSV at ``path`` (none if there is no file)."""
    if not path.is_file():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def truncate_csv(path: Path, keep: Callable[[dict], bool]) -> None:
    """Keep the rows ``keep`` accepts (rows written after the checkpoint are dropped)."""
    if not path.is_file():
        return
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        header, rows = reader.fieldnames, [r for r in reader if keep(r)]
    tmp = path.with_suffix(".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=header)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)
