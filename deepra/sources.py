"""The value an app config names: ``value.source: grid | neural``, both behind
:class:`~deepra.value.ValueFunction`, so the filter, plots and metrics never care which.

Above both value implementations (:mod:`deepra.grid`, :mod:`deepra.neural`), below the apps
and :mod:`deepra.agents` that filter with it.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from deepra.config import resolve_path
from deepra.problem import ReachAvoidProblem

VALUE_SOURCES = ("grid", "neural")


def load_value(
    cfg: Mapping[str, Any],
    base_dir: str | os.PathLike,
    problem: ReachAvoidProblem | None = None,
) -> tuple[Any, str]:
    """The value function an app config names in its ``value`` node, and where it came from.

    ``value.source``: ``grid``, the grid solution of ``cfg["problem"]`` (solved or loaded
    from the cache, :func:`deepra.grid.io.solve_from_config`), evaluated as ``V - value.delta``
    where ``delta`` is set (a buffer against the grid's own error); ``neural``, the network at
    ``value.path`` (checked against ``cfg["problem"]``), evaluated as ``V - value.delta``
    (``delta`` null: the level stored in the file, e.g. by ``experiments/certify_value.py``).

    ``value.delta`` is the one name for the level an app's value is shifted by
    (conf/value_source/): the filter keeps ``V >= delta``. experiments/filter_rollouts.py
    takes a list of them, calling this once per level. ``problem``: the one the app already
    built from ``cfg["problem"]``, passed down instead of built again.
    """
    vcfg, pcfg = cfg["value"], cfg["problem"]
    source, delta = vcfg.get("source"), vcfg.get("delta")
    if delta is not None and (not isinstance(delta, (int, float)) or isinstance(delta, bool)):
        raise ValueError(f"value.delta must be a number or null, got {delta!r}")
    if source == "grid":
        from deepra.grid.io import solve_from_config

        value, path, cached = solve_from_config(cfg, Path(base_dir), problem=problem)
        where = f"grid {path} ({'cached' if cached else 'solved now'})"
        end = value.metadata.get("dense_end")
        if end:
            where += (
                f", its last {end['span']:g} s from {end['artifact']} ({end['n_times']} slices)"
            )
        if delta:
            from deepra.value import ShiftedValue

            value = ShiftedValue(value, float(delta))
            where += f", filtered on V - {float(delta):g}"
        return value, where
    if source == "neural":
        if not vcfg.get("path"):
            raise ValueError("value.source=neural needs value.path (a trained network file)")
        from deepra.neural.value import NeuralValue

        path = resolve_path(vcfg["path"], base_dir)
        value = NeuralValue.load(path, problem=problem or pcfg, delta=delta)
        return value, f"neural {path} (delta {value.delta:g})"
    raise ValueError(f"value.source must be one of {VALUE_SOURCES}, got {source!r}")
