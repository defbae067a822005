"""The settings of a training run: the ``neural`` node as frozen dataclasses.

Each part names its unknown and missing keys; :class:`NeuralConfig` is the whole node, or a
named preset of :mod:`deepra.neural.recipes` with overrides.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch

from deepra.neural.loss import (
    LossConfig,
)
from deepra.neural.model import ModelConfig, dataclass_from_config
from deepra.neural.recipes import merge, preset
from deepra.problem import _plain

SCHEDULES = ("constant", "cosine")
DTYPES = ("float32", "float64")


@dataclass(frozen=True)
class SamplingConfig:
    """``neural.sampling``: what each iteration trains on."""

    batch_size: int  # states (and times) per iteration
    terminal_share: float  # share of the batch at tau = 0 exactly
    near_target_share: float  # share drawn uniformly around the (box) target
    near_target_margin: float  # ... grown on each constrained side by this times its width
    near_failure_share: float  # share drawn near the failure boundary
    near_failure_band: float  # |g| below this counts as near
    near_failure_pool: int  # uniform candidates drawn per near-failure sample
    # tau = tau_max * U^p: p = 1 uniform; p > 1 puts more samples close to the deadline,
    # where the reach sets are thin (p = 2: 32 % of them in the first tenth, not 10 %)
    time_power: float = 1.0
    # adaptive sampling: this share of the batch comes from a pool of near_level_pool times
    # as many uniform (x, tau), those where the current network's |V| is smallest: the states
    # near the learned zero level set, where the filter's answer is decided
    near_level_share: float = 0.0
    near_level_pool: int = 4
    # residual-based adaptive sampling (RAR-D, Wu et al. 2023): every error_every iterations
    # error_pool times this share's count of uniform (x, tau) are scored by the loss's own
    # per-sample error e (the residual, or the distance to the backup or teacher label), and
    # this share of each batch is drawn from them with probability e^error_power / sum
    error_share: float = 0.0
    error_pool: int = 8
    error_every: int = 100
    error_power: float = 2.0

    def __post_init__(self) -> None:
        if self.error_pool < 1 or self.error_every < 1:
            raise ValueError(
                f"sampling error_pool and error_every must be >= 1, got {self.error_pool}, "
                f"{self.error_every}"
            )
        if not (math.isfinite(self.error_power) and self.error_power >= 0):
            raise ValueError(
                f"sampling error_power must be finite and >= 0, got {self.error_power}"
            )
        if not (math.isfinite(self.time_power) and self.time_power > 0):
            raise ValueError(f"sampling time_power must be finite and > 0, got {self.time_power}")
        if self.batch_size < 1:
            raise ValueError(f"sampling batch_size must be >= 1, got {self.batch_size}")
        for name in (
            "terminal_share",
            "near_target_share",
            "near_failure_share",
            "near_level_share",
            "error_share",
        ):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise ValueError(f"sampling {name} must be in [0, 1], got {v}")
        shares = (
            self.near_target_share + self.near_failure_share + self.near_level_share
            + self.error_share
        )  # fmt: skip
        if shares > 1:
            raise ValueError(
                "sampling near_target_share + near_failure_share + near_level_share + "
                f"error_share must be <= 1, got {shares:g}"
            )
        if self.near_level_pool < 1:
            raise ValueError(f"sampling near_level_pool must be >= 1, got {self.near_level_pool}")
        if not self.near_target_margin >= 0:
            raise ValueError("sampling near_target_margin must be >= 0")
        if not self.near_failure_band > 0 or self.near_failure_pool < 1:
            raise ValueError("sampling near_failure_band must be > 0 and near_failure_pool >= 1")


@dataclass(frozen=True)
class CurriculumConfig:
    """``neural.curriculum``: the sampled time range over training."""

    pretrain_iterations: int  # tau_max = 0 (boundary only) for these first iterations
    widen_iterations: int | None  # tau_max grows 0 -> horizon over these; null: the rest
    # multi-fidelity warm start: the first distill_iterations regress V on a grid solve of
    # the same problem with distill_grid nodes per axis (the teacher, solved and cached by
    # the app; seconds to minutes where the reference takes an hour), over the whole
    # horizon; pretrain and widen count from their end
    distill_iterations: int = 0
    distill_grid: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        if self.distill_grid is not None:
            try:
                shape = tuple(int(n) for n in self.distill_grid)
            except (TypeError, ValueError):
                raise ValueError(
                    f"curriculum distill_grid must be a list of node counts or null, "
                    f"got {self.distill_grid!r}"
                ) from None
            if not all(n >= 2 for n in shape):
                raise ValueError(f"curriculum distill_grid needs >= 2 nodes per axis, got {shape}")
            object.__setattr__(self, "distill_grid", shape)
        if self.distill_iterations < 0:
            raise ValueError("curriculum distill_iterations must be >= 0")
        if self.distill_iterations and self.distill_grid is None:
            raise ValueError(
                "curriculum distill_iterations > 0 needs curriculum.distill_grid (the teacher "
                "grid's nodes per axis, e.g. [31, 31, 31, 31])"
            )
        if self.pretrain_iterations < 0:
            raise ValueError("curriculum pretrain_iterations must be >= 0")
        if self.widen_iterations is not None and self.widen_iterations < 0:
            raise ValueError("curriculum widen_iterations must be >= 0 or null")


@dataclass(frozen=True)
class OptimConfig:
    """``neural.optim``: Adam and its learning-rate schedule."""

    lr: float
    lr_final: float  # the cosine schedule ends here (ignored by constant)
    schedule: str  # constant | cosine
    betas: tuple[float, float]
    grad_clip: float | None  # max global gradient norm; null: no clipping
    # after curriculum.distill_iterations the schedule starts again, from this rate (null:
    # lr) down to lr_final: the loss changes from the teacher's labels to the dynamics
    refine_lr: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))
        if self.refine_lr is not None and not self.refine_lr > 0:
            raise ValueError(f"optim refine_lr must be > 0 or null, got {self.refine_lr}")
        if self.schedule not in SCHEDULES:
            raise ValueError(f"unknown lr schedule {self.schedule!r}; expected one of {SCHEDULES}")
        if not self.lr > 0 or not self.lr_final >= 0:
            raise ValueError(
                f"optim lr must be > 0 and lr_final >= 0, got {self.lr}, {self.lr_final}"
            )
        if len(self.betas) != 2 or not all(0 <= b < 1 for b in self.betas):
            raise ValueError(f"optim betas must be two numbers in [0, 1), got {self.betas}")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ValueError(f"optim grad_clip must be positive or null, got {self.grad_clip}")


@dataclass(frozen=True)
class RunConfig:
    """``neural.train``: length, reproducibility, hardware and logging of a run."""

    iterations: int
    seed: int
    device: str  # auto (cuda if available) | cpu | cuda | cuda:N
    dtype: str  # float32 | float64
    threads: int | None  # torch.set_num_threads; null: leave torch's choice
    checkpoint_every: int  # iterations between checkpoints (0: only at the end / on signal)
    log_every: int  # iterations between TensorBoard scalars and progress-bar updates
    eval_every: int  # iterations between metric evaluations (0: only at the end)
    image_every: int  # iterations between level-set images (0: only at the end)
    progress: bool  # tqdm progress bar
    tensorboard: bool  # write TensorBoard event files
    # torch.compile the loss (and its derivatives); needs loss.derivatives other than
    # autograd for the residual loss (compiled code cannot be differentiated twice)
    compile: bool = False
    # a network file (value.pt) whose weights start the run instead of a random draw: a warm
    # start, e.g. from a network fitted to a coarse grid solve; same model and problem
    init_from: str | None = None

    def __post_init__(self) -> None:
        if self.init_from is not None and not isinstance(self.init_from, str | Path):
            raise ValueError(f"train init_from must be a file path or null, got {self.init_from!r}")
        if self.iterations < 0:
            raise ValueError(f"train iterations must be >= 0, got {self.iterations}")
        if self.dtype not in DTYPES:
            raise ValueError(f"train dtype must be one of {DTYPES}, got {self.dtype!r}")
        for name in ("checkpoint_every", "eval_every", "image_every"):
            if getattr(self, name) < 0:
                raise ValueError(f"train {name} must be >= 0")
        if self.log_every < 1:
            raise ValueError(f"train log_every must be >= 1, got {self.log_every}")
        if self.threads is not None and self.threads < 1:
            raise ValueError(f"train threads must be >= 1 or null, got {self.threads}")

    def torch_device(self) -> torch.device:
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return torch.device(self.device)


# Settings that may differ when resuming: they change how a run is watched, not its result
# (threads, the derivative route and compiling change only its float rounding; a checkpoint
# from before the last two keys existed resumes too).
RESUMABLE_CHANGES = {
    "train.device",
    "train.threads",
    "train.compile",
    "train.init_from",  # read only when a run starts; a resumed run has its own weights
    "loss.derivatives",
    "train.progress",
    "train.tensorboard",
    "train.checkpoint_every",
    "train.log_every",
    "train.eval_every",
    "train.image_every",
}

_PARTS = {
    "model": ModelConfig,
    "loss": LossConfig,
    "sampling": SamplingConfig,
    "curriculum": CurriculumConfig,
    "optim": OptimConfig,
    "train": RunConfig,
}


@dataclass(frozen=True)
class NeuralConfig:
    """The whole ``neural`` node."""

    model: ModelConfig
    loss: LossConfig
    sampling: SamplingConfig
    curriculum: CurriculumConfig
    optim: OptimConfig
    train: RunConfig

    def __post_init__(self) -> None:
        if (
            self.train.compile
            and self.loss.kind == "residual"
            and self.loss.derivatives == "autograd"
        ):
            raise ValueError(
                "neural.train.compile needs neural.loss.derivatives reverse, tangent or jvp for "
                "the residual loss: torch.compile cannot differentiate autograd's double backward"
            )
        if self.curriculum.distill_iterations >= max(self.train.iterations, 1):
            raise ValueError(
                f"curriculum distill_iterations ({self.curriculum.distill_iterations}) must be "
                f"below train.iterations ({self.train.iterations})"
            )
        if self.loss.teacher_tau > 0 and self.curriculum.distill_grid is None:
            raise ValueError(
                "loss teacher_tau > 0 needs curriculum.distill_grid (the teacher grid's nodes "
                "per axis, e.g. [31, 31, 31, 31])"
            )
        if self.uses_teacher and self.model.target_scale is not None:
            raise ValueError(
                "a teacher (curriculum distill_iterations, loss teacher_tau) needs "
                "model.target_scale null: the teacher's "
                "values are the problem's, not the rescaled target's"
            )
        if self.model.boundary == "loss" and self.sampling.terminal_share <= 0:
            raise ValueError(
                "model boundary 'loss' needs sampling.terminal_share > 0 (the boundary loss "
                "is evaluated on the samples at tau = 0)"
            )

    @property
    def uses_teacher(self) -> bool:
        """Whether the run needs the grid solve of ``curriculum.distill_grid``."""
        return bool(self.curriculum.distill_iterations) or self.loss.teacher_tau > 0

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> NeuralConfig:
        """The whole node, or ``{recipe: <preset name>, <overrides>}`` (:mod:`deepra.neural.recipes`)."""
        cfg = _plain(dict(cfg))
        if "recipe" in cfg:
            cfg = merge(preset(cfg.pop("recipe")), cfg)
        unknown = set(cfg) - set(_PARTS)
        if unknown:
            raise ValueError(f"unknown key(s) {sorted(unknown)} in neural; known: {sorted(_PARTS)}")
        missing = set(_PARTS) - set(cfg)
        if missing:
            raise ValueError(
                f"neural is missing key(s) {sorted(missing)}; start from a preset instead "
                "({'recipe': 'small', ...}, deepra.neural.recipes)"
            )
        return cls(
            **{k: dataclass_from_config(c, cfg[k], f"neural.{k}") for k, c in _PARTS.items()}
        )

    def to_config(self) -> dict[str, Any]:
        out = {k: asdict(getattr(self, k)) for k in _PARTS}
        out["optim"]["betas"] = list(out["optim"]["betas"])
        if out["curriculum"]["distill_grid"] is not None:
            out["curriculum"]["distill_grid"] = list(out["curriculum"]["distill_grid"])
        return out


def recipe(name: str, **overrides: Any) -> NeuralConfig:
    """The settings of preset ``name`` (:mod:`deepra.neural.recipes`) with ``overrides``
    (``model={"width": 32}`` or, as dotted keys, ``**{"model.width": 32}``)."""
    return NeuralConfig.from_config(merge(preset(name), overrides))


def time_range(cfg: NeuralConfig, horizon: float, iteration: int) -> float:
    """``tau_max`` at an iteration: the horizon while distilling, 0 while pretraining, then
    linear up to the horizon."""
    c = cfg.curriculum
    if iteration < c.distill_iterations:
        return horizon
    k = iteration - c.distill_iterations - c.pretrain_iterations
    if k < 0:
        return 0.0
    width = c.widen_iterations
    if width is None:
        width = cfg.train.iterations - c.distill_iterations - c.pretrain_iterations
    if width <= 0:
        return horizon
    return horizon * min(1.0, (k + 1) / width)


def learning_rate(cfg: NeuralConfig, iteration: int) -> float:
    """The rate at an iteration: constant, or cosine from ``lr`` to ``lr_final``; with a
    distillation phase, one cosine over it and another from ``refine_lr`` over the rest."""
    o, d, n = cfg.optim, cfg.curriculum.distill_iterations, cfg.train.iterations
    start = o.lr
    if iteration >= d > 0:
        start = o.lr if o.refine_lr is None else o.refine_lr
        iteration, n = iteration - d, n - d
    elif d > 0:
        n = d
    if o.schedule == "constant":
        return start
    frac = min(1.0, iteration / max(n, 1))
    return o.lr_final + (start - o.lr_final) * 0.5 * (1 + math.cos(math.pi * frac))
