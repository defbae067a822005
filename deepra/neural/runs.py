"""A training run in a directory: the run dir's checkpoint rule, :func:`prepare_run` and
:func:`finish_run` (what ``make train-value`` calls around :meth:`Trainer.fit`), and
:func:`train`, the same run from Python."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from deepra.grid.grid import Grid
from deepra.neural.settings import NeuralConfig
from deepra.neural.trainer import CHECKPOINT, Trainer
from deepra.neural.value import NeuralValue
from deepra.problem import ReachAvoidProblem, _plain
from deepra.value import ValueFunction

RESUME = (False, True, "auto")


def check_resume(output_dir: str | Path, resume: bool | str) -> Path:
    """The checkpoint path of a run dir, if ``resume`` allows what is there (see
    :func:`prepare_run`); a ``ValueError`` that says what to do otherwise."""
    if resume not in RESUME:
        raise ValueError(f"resume must be one of {RESUME}, got {resume!r}")
    checkpoint = Path(output_dir) / CHECKPOINT
    if resume is True and not checkpoint.is_file():
        raise ValueError(f"resume=true but there is no checkpoint at {checkpoint}")
    if resume is False and checkpoint.is_file():
        raise ValueError(
            f"{output_dir} already holds a checkpoint: pass resume=true to continue it, "
            "or choose another run dir"
        )
    return checkpoint


def prepare_run(
    problem_cfg: Mapping[str, Any],
    neural: NeuralConfig,
    output_dir: str | Path,
    evaluator: Any = None,
    resume: bool | str = False,
    teacher: ValueFunction | None = None,
) -> Trainer:
    """The :class:`Trainer` of a run in ``output_dir``, resumed from its checkpoint if there.

    ``resume``: ``False`` refuses a directory that holds a checkpoint, ``True`` needs one,
    ``"auto"`` continues one if it is there. ``teacher``: the labels of the distillation
    iterations (``curriculum.distill_iterations``).
    """
    output_dir = Path(output_dir)
    checkpoint = check_resume(output_dir, resume)
    output_dir.mkdir(parents=True, exist_ok=True)
    trainer = Trainer(problem_cfg, neural, output_dir, evaluator, teacher)
    if checkpoint.is_file():
        trainer.resume(checkpoint)
    return trainer


def finish_run(
    trainer: Trainer,
    name: str | None = None,
    callback: Callable[[Trainer], None] | None = None,
    extra: Mapping[str, Any] | None = None,
) -> tuple[NeuralValue | None, dict[str, Any]]:
    """Train to the end, then write ``value.pt``, ``zero_level_sets.png`` (with an
    evaluator) and ``summary.json`` (``extra`` entries first). Returns ``(value, summary)``;
    the value is ``None`` when a signal stopped the run (``summary["interrupted"]``; the
    checkpoint then holds its state)."""
    import json

    from deepra.neural.metrics import mean_over_times

    result = trainer.fit(callback=callback)
    summary: dict[str, Any] = {
        "problem": name,
        **dict(extra or {}),
        **{k: v for k, v in result.items() if k != "metrics"},
    }
    value, evaluator = None, trainer.evaluator
    if not result["interrupted"]:
        value = trainer.value()
        if evaluator is not None:
            per_time = evaluator.per_time(value)
            summary["metrics"] = per_time
            summary["metrics_mean"] = {k: mean_over_times(v) for k, v in per_time.items()}
            png = trainer.output_dir / "zero_level_sets.png"
            fig = evaluator.figure(value, title=f"{name or 'value'}: learned vs truth")
            fig.savefig(png, dpi=120)
            summary["figure"] = str(png.resolve())
    (trainer.output_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return value, summary


def train(
    problem: ReachAvoidProblem | Mapping[str, Any],
    recipe: str = "small",
    *,
    grid: Grid | Mapping[str, Any] | None = None,
    output_dir: str | Path | None = None,
    truth: ValueFunction | None = None,
    teacher: ValueFunction | None = None,
    resume: bool | str = False,
    eval_times: Sequence[float] | None = None,
    eval_states: int = 20000,
    figure_dims: Sequence[int | str] = (0, 1),
    name: str | None = None,
    **overrides: Any,
) -> NeuralValue:
    """Learn ``V`` for ``problem`` with the preset ``recipe`` (:mod:`deepra.neural.recipes`)
    and ``overrides`` (``model={"width": 32}``, ``**{"train.iterations": 500}``).

    The same trainer as ``make train-value``: a run directory (``output_dir``, default
    ``outputs/train_value/<name>/<time>``) with checkpoints, TensorBoard, ``value.pt`` and
    ``summary.json``; with ``truth`` (any :class:`~deepra.value.ValueFunction`, e.g. a
    :class:`~deepra.grid.GridValue`) the metrics against it at ``eval_times`` (default: four
    times over the horizon). ``teacher``: a coarse value of the same problem, the labels of
    the first ``curriculum.distill_iterations`` (the multi-fidelity warm start). ``grid`` (a :class:`~deepra.grid.Grid` or its config) bounds
    the states the network is trained on and scales its input; a problem config may carry it
    as its ``grid`` node.
    """
    from deepra.neural.metrics import Evaluator
    from deepra.problem import problem_config, problem_from_config

    if isinstance(problem, ReachAvoidProblem):
        cfg = problem.to_config()
    else:
        cfg = problem_config(problem)
        grid = cfg.pop("grid", None) if grid is None else grid
    if grid is None:
        raise ValueError(
            "train needs grid= (a deepra.grid.Grid or its config): its bounds are where the "
            "network is trained and scale its input"
        )
    grid_cfg = grid.to_bounds_config() if isinstance(grid, Grid) else _plain(dict(grid))
    built = problem if isinstance(problem, ReachAvoidProblem) else problem_from_config(cfg)
    name = name or cfg.pop("name", None) or type(built.dynamics).__name__
    cfg.pop("name", None)
    problem_cfg = {**cfg, "grid": grid_cfg}
    neural = NeuralConfig.from_config({"recipe": recipe, **overrides})
    if output_dir is None:
        output_dir = Path("outputs/train_value") / name / time.strftime("%Y-%m-%d/%H-%M-%S")
    box = Grid.from_config(grid_cfg, built.dynamics.periodic_dims)
    h = built.horizon
    times = [-h * k / 4 for k in (1, 2, 3, 4)] if eval_times is None else list(eval_times)
    names = built.dynamics.state_names
    dims = [names.index(d) if isinstance(d, str) else int(d) for d in figure_dims]
    mid = {i: (box.lo[i] + box.hi[i]) / 2 for i in range(box.ndim) if i not in dims}
    evaluator = Evaluator(
        truth, built, box.lo, box.hi, times, eval_states, 12345, dims, mid,
        [[box.lo[d], box.hi[d]] for d in dims], 101,
    )  # fmt: skip
    trainer = prepare_run(problem_cfg, neural, output_dir, evaluator, resume, teacher)
    value, summary = finish_run(trainer, name)
    if value is None:
        raise KeyboardInterrupt(
            f"training stopped by {summary['signal']}; resume it with "
            f"train(..., output_dir={str(output_dir)!r}, resume=True)"
        )
    value.metadata["path"] = summary["value"]
    value.metadata["summary"] = summary
    return value
