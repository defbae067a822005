"""Reading deepra's Hydra problem configs outside a Hydra app (benchmarks, scripts, tests)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

CONF_DIR = Path(os.environ.get("DEEPRA_CONF_DIR", Path(__file__).resolve().parents[1] / "conf"))


def problem_config(name: str, conf_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """The ``problem`` node selected by ``problem=<name>`` (defaults lists resolved), grid included."""
    conf_dir = Path(conf_dir or CONF_DIR).resolve()
    path = conf_dir / "problem" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.yaml")) if path.parent.is_dir() else []
        raise FileNotFoundError(f"no problem config {name!r} at {path}; known: {known}")
    return app_config("solve_grid", [f"problem={name}"], conf_dir)["problem"]


def app_config(
    config_name: str, overrides: list[str] = (), conf_dir: str | os.PathLike | None = None
) -> dict[str, Any]:
    """A whole app config (``conf/<config_name>.yaml`` with overrides), resolved to plain data."""
    conf_dir = Path(conf_dir or CONF_DIR).resolve()
    if GlobalHydra.instance().is_initialized():  # e.g. called from inside a Hydra app
        GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir), version_base=None):
        cfg = compose(config_name=config_name, overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


def check_keys(cfg: Mapping[str, Any], known: set[str], where: str) -> None:
    """A ``ValueError`` naming every key of ``cfg`` that is not in ``known``."""
    unknown = set(cfg) - known
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} in {where}; known: {sorted(known)}")


# The top-level keys of conf/solve_grid.yaml, which every app that solves or loads a grid
# value takes in through its defaults list.
SOLVE_GRID_KEYS = frozenset(
    {"problem", "solver", "n_times", "dense_end", "cache_dir", "progress", "figure"}
)


def run_app(run: Any, cfg: Any) -> Any:
    """Inside a ``@hydra.main`` function: ``run(cfg, <Hydra's run dir>, <original cwd>)``.

    In a single run, bad input (a ``ValueError`` or ``FileNotFoundError``, which deepra
    raises with a message naming the problem) ends the command with that message as its
    last line and exit status 1, not a traceback under Hydra's ``HYDRA_FULL_ERROR`` hint;
    ``HYDRA_FULL_ERROR=1`` keeps the traceback. A multirun reports per job as Hydra does."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    try:
        return run(cfg, hc.runtime.output_dir, original_cwd())
    except (ValueError, FileNotFoundError) as e:
        if hc.mode == RunMode.MULTIRUN or os.environ.get("HYDRA_FULL_ERROR") == "1":
            raise
        raise SystemExit(f"{hc.job.name}: error: {e}") from None


def original_cwd() -> Path:
    """Where the command was started: Hydra's original cwd inside an app, else the cwd (an
    app's ``run()`` called directly, e.g. from a test)."""
    import hydra

    try:
        return Path(hydra.utils.get_original_cwd())
    except ValueError:
        return Path.cwd()


def resolve_path(path: str | os.PathLike, base: str | os.PathLike) -> Path:
    """``~`` expanded; a relative path is taken relative to ``base``."""
    p = Path(os.path.expanduser(str(path)))
    return p if p.is_absolute() else Path(base) / p
