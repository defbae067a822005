"""Training a value network: sampling, curriculum, optimisation, logging, checkpoints.

Every setting comes from the ``neural`` config node (``conf/neural/*.yaml``); each part is a
frozen dataclass that names unknown and missing keys. One iteration:

1. draw ``batch_size`` fresh states uniformly in the problem's grid bounds (optionally shares
   around the target box and near the failure boundary, see :class:`Sampler`) and time-to-go
   ``tau`` uniform in ``[0, tau_max]``, a share exactly at ``tau = 0``;
   ``tau_max`` is 0 during the pretraining iterations and then widens linearly to the horizon
   (DeepReach's curriculum);
2. the VI residual of :mod:`deepra.neural.loss` (and, for ``boundary: loss``, the boundary
   loss with its adaptive weight; pretraining then uses the boundary loss alone), or with
   ``loss.kind: backup`` the error to a one-step dynamic-programming target computed from a
   frozen copy of the network refreshed every ``loss.target_every`` iterations;
3. one Adam step, learning rate constant or cosine-decayed.

All randomness of a run after initialisation comes from one ``torch.Generator`` on the
training device; a checkpoint stores it with the model, the optimiser and the loss weight, so
a resumed run repeats an uninterrupted one exactly (same device, same thread count).
Checkpoints are written atomically every ``checkpoint_every`` iterations and when SIGINT or
SIGTERM arrives (the loop finishes its iteration, saves and returns).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from deepra.checkpoint import stop_on_signals
from deepra.neural.loss import (
    AdaptiveWeight,
    LossConfig,
    backup_target,
    derivatives,
    reduce,
    residual,
)
from deepra.neural.model import ModelConfig, ValueNetwork, dataclass_from_config
from deepra.neural.value import (
    CheckpointError,
    NeuralValue,
    build_network,
    check_problem,
    config_differences,
    network_from_payload,
    normalisation_bounds,
    read_network_file,
    save_network,
)
from deepra.problem import _plain
from deepra.sets import Box

SCHEDULES = ("constant", "cosine")
DTYPES = ("float32", "float64")
CHECKPOINT = "checkpoint.pt"
FINAL = "value.pt"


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

    def __post_init__(self) -> None:
        if not (math.isfinite(self.time_power) and self.time_power > 0):
            raise ValueError(f"sampling time_power must be finite and > 0, got {self.time_power}")
        if self.batch_size < 1:
            raise ValueError(f"sampling batch_size must be >= 1, got {self.batch_size}")
        for name in ("terminal_share", "near_target_share", "near_failure_share"):
            v = getattr(self, name)
            if not 0 <= v <= 1:
                raise ValueError(f"sampling {name} must be in [0, 1], got {v}")
        if self.near_target_share + self.near_failure_share > 1:
            raise ValueError("sampling near_target_share + near_failure_share must be <= 1")
        if not self.near_target_margin >= 0:
            raise ValueError("sampling near_target_margin must be >= 0")
        if not self.near_failure_band > 0 or self.near_failure_pool < 1:
            raise ValueError("sampling near_failure_band must be > 0 and near_failure_pool >= 1")


@dataclass(frozen=True)
class CurriculumConfig:
    """``neural.curriculum``: the sampled time range over training."""

    pretrain_iterations: int  # tau_max = 0 (boundary only) for these first iterations
    widen_iterations: int | None  # tau_max grows 0 -> horizon over these; null: the rest

    def __post_init__(self) -> None:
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

    def __post_init__(self) -> None:
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))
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

    def __post_init__(self) -> None:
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


# Settings that may differ when resuming: they change how a run is watched, not its result.
RESUMABLE_CHANGES = {
    "train.device",
    "train.threads",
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
        if self.model.boundary == "loss" and self.sampling.terminal_share <= 0:
            raise ValueError(
                "model boundary 'loss' needs sampling.terminal_share > 0 (the boundary loss "
                "is evaluated on the samples at tau = 0)"
            )

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> NeuralConfig:
        cfg = _plain(dict(cfg))
        unknown = set(cfg) - set(_PARTS)
        if unknown:
            raise ValueError(f"unknown key(s) {sorted(unknown)} in neural; known: {sorted(_PARTS)}")
        missing = set(_PARTS) - set(cfg)
        if missing:
            raise ValueError(f"neural is missing key(s) {sorted(missing)}")
        return cls(
            **{k: dataclass_from_config(c, cfg[k], f"neural.{k}") for k, c in _PARTS.items()}
        )

    def to_config(self) -> dict[str, Any]:
        out = {k: asdict(getattr(self, k)) for k in _PARTS}
        out["optim"]["betas"] = list(out["optim"]["betas"])
        return out


def time_range(cfg: NeuralConfig, horizon: float, iteration: int) -> float:
    """``tau_max`` at an iteration: 0 while pretraining, then linear up to the horizon."""
    c = cfg.curriculum
    k = iteration - c.pretrain_iterations
    if k < 0:
        return 0.0
    width = c.widen_iterations
    if width is None:
        width = cfg.train.iterations - c.pretrain_iterations
    if width <= 0:
        return horizon
    return horizon * min(1.0, (k + 1) / width)


def learning_rate(cfg: NeuralConfig, iteration: int) -> float:
    o = cfg.optim
    if o.schedule == "constant":
        return o.lr
    frac = min(1.0, iteration / max(cfg.train.iterations, 1))
    return o.lr_final + (o.lr - o.lr_final) * 0.5 * (1 + math.cos(math.pi * frac))


class Sampler:
    """Fresh training states and times from one generator on the training device.

    A batch is: uniform states in the grid bounds; ``near_target_share`` of it uniform in the
    target box grown by ``near_target_margin`` times its width on each constrained side (a
    small target, like the cartpole's 3e-6 of the state box, is otherwise never sampled, and
    a free network then never sees ``V >= 0``); ``near_failure_share`` from a uniform pool,
    those with ``|g| < near_failure_band`` first.
    """

    def __init__(
        self,
        model: ValueNetwork,
        lo: list[float],
        hi: list[float],
        cfg: SamplingConfig,
        generator: torch.Generator,
    ) -> None:
        self.model, self.cfg, self.gen = model, cfg, generator
        dev, dt = model.device, model.dtype
        self.lo = torch.as_tensor(lo, dtype=dt, device=dev)
        self.span = torch.as_tensor(hi, dtype=dt, device=dev) - self.lo
        self.problem = model.problem
        if cfg.near_target_share > 0:
            self.target_lo, self.target_span = self._target_box(lo, hi)

    def _target_box(self, lo: list[float], hi: list[float]) -> tuple[Tensor, Tensor]:
        target = self.problem.target
        if target is None:
            raise ValueError("sampling near_target_share > 0 needs a target (avoid has none)")
        if not isinstance(target, Box):
            raise ValueError(
                f"sampling near_target_share > 0 needs a box target, got {type(target).__name__}"
            )
        periodic = set(self.problem.dynamics.periodic_dims)
        m = self.cfg.near_target_margin
        box_lo, box_hi = list(lo), list(hi)
        for i, (a, b) in enumerate(zip(target.lo, target.hi, strict=True)):
            if a is None:
                continue
            a, b = a - m * (b - a), b + m * (b - a)
            if i in periodic:  # an arc: sampled as is, wrapped after
                box_lo[i], box_hi[i] = a, min(b, a + 2 * math.pi)
            else:
                box_lo[i], box_hi[i] = max(a, lo[i]), min(b, hi[i])
        t_lo = torch.as_tensor(box_lo, dtype=self.lo.dtype, device=self.lo.device)
        return t_lo, torch.as_tensor(box_hi, dtype=self.lo.dtype, device=self.lo.device) - t_lo

    def _rand(self, *shape: int) -> Tensor:
        return torch.rand(*shape, generator=self.gen, device=self.lo.device, dtype=self.lo.dtype)

    def uniform(self, n: int) -> Tensor:
        return self.lo + self.span * self._rand(n, self.lo.numel())

    def near_target(self, n: int) -> Tensor:
        x = self.target_lo + self.target_span * self._rand(n, self.lo.numel())
        return self.problem.dynamics.wrap(x)

    def near_failure(self, n: int) -> Tensor:
        """``n`` states from a uniform pool, those within the band first (random order)."""
        pool = self.uniform(n * self.cfg.near_failure_pool)
        near = self.problem.safety_function(pool).abs() < self.cfg.near_failure_band
        keys = self._rand(pool.shape[0]) + (~near).to(pool.dtype)
        return pool[torch.argsort(keys)[:n]]

    def sample(self, tau_max: float) -> tuple[Tensor, Tensor]:
        """States ``(N, n)`` and time-to-go ``(N,)``."""
        c = self.cfg
        n_target = int(round(c.near_target_share * c.batch_size))
        n_fail = int(round(c.near_failure_share * c.batch_size))
        parts = [self.uniform(c.batch_size - n_target - n_fail)]
        if n_target:
            parts.append(self.near_target(n_target))
        if n_fail:
            parts.append(self.near_failure(n_fail))
        x = torch.cat(parts)
        tau = tau_max * self._rand(c.batch_size).pow(c.time_power)
        # the terminal share is spread over all parts: every k-th sample sits at tau = 0
        n_term = int(round(c.terminal_share * c.batch_size))
        if n_term:
            idx = torch.linspace(0, c.batch_size - 1, n_term, device=x.device).round().long()
            tau[idx] = 0.0
        return x, tau


class Trainer:
    """One training run in ``output_dir`` (``checkpoint.pt``, ``value.pt``, ``tensorboard/``).

    ``evaluator`` (e.g. :class:`deepra.neural.metrics.Evaluator`) is called with the current
    :class:`NeuralValue` for metrics (``.metrics``) and images (``.figure``).
    """

    def __init__(
        self,
        problem_cfg: Mapping[str, Any],
        cfg: NeuralConfig,
        output_dir: str | Path,
        evaluator: Any = None,
    ) -> None:
        self.problem_cfg = _plain(dict(problem_cfg))
        self.cfg = cfg
        self.output_dir = Path(output_dir)
        self.evaluator = evaluator
        run = cfg.train
        self.device = run.torch_device()
        torch.manual_seed(run.seed)  # the initial weights
        model = build_network(self.problem_cfg, cfg.model)
        self.model = model.to(device=self.device, dtype=getattr(torch, run.dtype))
        self.problem = self.model.problem
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(run.seed)
        lo, hi = normalisation_bounds(self.problem_cfg)
        self.sampler = Sampler(self.model, lo, hi, cfg.sampling, self.generator)
        self.params = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.Adam(self.params, lr=cfg.optim.lr, betas=cfg.optim.betas)
        self.adaptive = AdaptiveWeight(cfg.loss)
        self.target: ValueNetwork | None = None  # loss kind backup: the frozen copy
        self.older: ValueNetwork | None = None  # ... and the one before it (loss.pessimistic)
        self.iteration = 0
        self.elapsed = 0.0  # training seconds over all sessions of this run
        self.last: dict[str, float] = {}

    # --- one iteration --------------------------------------------------------------------
    def step(self) -> dict[str, Tensor]:
        cfg, it = self.cfg, self.iteration
        tau_max = time_range(cfg, self.problem.horizon, it)
        lr = learning_rate(cfg, it)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        x, tau = self.sampler.sample(tau_max)
        pretraining = it < cfg.curriculum.pretrain_iterations
        out: dict[str, Tensor | float] = {"curriculum/tau_max": tau_max, "lr": lr}
        if cfg.loss.kind == "backup":
            if self.target is None or it % cfg.loss.target_every == 0:
                self._refresh_target()
            y = backup_target(
                self.problem,
                self.target,
                x,
                tau,
                cfg.loss.backup_dt,
                cfg.loss.backup_control,
                self.older if cfg.loss.pessimistic else None,
            )
            loss = reduce(self.model(x, tau) - y, cfg.loss.norm)
            out["loss/backup"] = loss
        elif cfg.model.boundary == "loss":
            at0 = tau == 0
            if pretraining:  # boundary only: no derivatives needed
                v0 = self.model(x[at0], tau[at0])
                loss = bc = reduce(v0 - self.model.terminal(x[at0]), cfg.loss.norm)
            else:
                d = derivatives(self.model, x, -tau, create_graph=True)
                pde = reduce(residual(self.problem, x, d, cfg.model.squash), cfg.loss.norm)
                bc = reduce(d.value[at0] - self.model.terminal(x[at0]), cfg.loss.norm)
                w = self.adaptive.update(it, pde, bc, self.params)
                loss = pde + w * bc
                out["loss/pde"] = pde
            out["loss/boundary"] = bc
            out["loss/boundary_weight"] = self.adaptive.weight
        else:
            d = derivatives(self.model, x, -tau, create_graph=True)
            loss = reduce(residual(self.problem, x, d, cfg.model.squash), cfg.loss.norm)
            out["loss/pde"] = loss
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.optim.grad_clip is not None:
            out["grad_norm"] = torch.nn.utils.clip_grad_norm_(self.params, cfg.optim.grad_clip)
        self.optimizer.step()
        out["loss/total"] = loss.detach()
        self.iteration += 1
        return out

    def _refresh_target(self) -> None:
        if self.target is None:
            self.target = copy.deepcopy(self.model).requires_grad_(False)
            # the first older copy is the same network: min(V, V) = V until the next refresh
            self.older = copy.deepcopy(self.target)
        else:
            self.older.load_state_dict(self.target.state_dict())
        self.target.load_state_dict(self.model.state_dict())

    # --- checkpoints ----------------------------------------------------------------------
    @property
    def checkpoint_path(self) -> Path:
        return self.output_dir / CHECKPOINT

    def training_state(self) -> dict[str, Any]:
        state = {
            "iteration": self.iteration,
            "elapsed": self.elapsed,
            "neural": self.cfg.to_config(),
            "optimizer": self.optimizer.state_dict(),
            "adaptive": self.adaptive.state_dict(),
            "generator": self.generator.get_state(),
            "torch_rng": torch.get_rng_state(),
        }
        if self.device.type == "cuda":
            state["cuda_rng"] = torch.cuda.get_rng_state_all()
        if self.target is not None:
            state["target"] = self.target.state_dict()
            state["older_target"] = self.older.state_dict()
        return state

    def save_checkpoint(self) -> Path:
        return save_network(
            self.model,
            self.problem_cfg,
            self.checkpoint_path,
            metadata={"iteration": self.iteration, "kind": "checkpoint"},
            training=self.training_state(),
        )

    def resume(self, path: str | Path | None = None) -> None:
        """Restore model, optimiser, loss weight, RNG states and the iteration from a checkpoint."""
        path = Path(path or self.checkpoint_path)
        payload = read_network_file(path)
        training = payload.get("training")
        if not isinstance(training, dict):
            raise CheckpointError(f"{path} holds a final network, not a training checkpoint")
        check_problem(payload["problem"], self.problem_cfg, str(path))
        diff = [
            d
            for d in config_differences(training["neural"], self.cfg.to_config())
            if d.split(":")[0] not in RESUMABLE_CHANGES
        ]
        if diff:
            raise ValueError(
                f"cannot resume from {path}: the neural config differs (checkpoint vs now): "
                + "; ".join(diff)
            )
        model = network_from_payload(payload, path)
        self.model.load_state_dict(model.state_dict())
        try:
            self.optimizer.load_state_dict(training["optimizer"])
            self.adaptive.load_state_dict(training["adaptive"])
            self.generator.set_state(training["generator"])
            torch.set_rng_state(training["torch_rng"])
            if self.device.type == "cuda" and "cuda_rng" in training:
                torch.cuda.set_rng_state_all(training["cuda_rng"])
            self.iteration = int(training["iteration"])
            self.elapsed = float(training["elapsed"])
            if "target" in training:
                self._refresh_target()
                self.target.load_state_dict(training["target"])
                # checkpoints from before loss.pessimistic have no older copy: the target
                self.older.load_state_dict(training.get("older_target", training["target"]))
        except (KeyError, RuntimeError, ValueError, TypeError) as e:
            raise CheckpointError(f"{path}: malformed training state: {e!r}") from None

    def value(self) -> NeuralValue:
        return NeuralValue(self.model, metadata={"iteration": self.iteration})

    # --- the loop -------------------------------------------------------------------------
    def fit(self, callback: Callable[[Trainer], None] | None = None) -> dict[str, Any]:
        """Train up to ``train.iterations``; returns a summary (``interrupted`` if a signal
        stopped it; the checkpoint then holds the state to resume from)."""
        from tqdm.auto import tqdm

        run = self.cfg.train
        threads = torch.get_num_threads()
        if run.threads is not None:  # for this run only; restored below
            torch.set_num_threads(run.threads)
        writer = self._writer()
        flag: dict[str, Any] = {}
        start_it, start_wall, start_elapsed = self.iteration, time.perf_counter(), self.elapsed
        bar = tqdm(
            total=run.iterations,
            initial=self.iteration,
            disable=not run.progress,
            desc="train",
            dynamic_ncols=True,
        )
        try:
            with stop_on_signals(flag):
                while self.iteration < run.iterations and not flag.get("stop"):
                    t0 = time.perf_counter()
                    scalars = self.step()
                    it = self.iteration
                    if it % run.log_every == 0 or it == run.iterations:
                        # float() waits for the device: only on logging iterations
                        self.last = {
                            k: float(torch.as_tensor(v).detach()) for k, v in scalars.items()
                        }
                        if writer is not None:
                            for k, v in self.last.items():
                                writer.add_scalar(k, v, it)
                        bar.set_postfix(loss=f"{self.last['loss/total']:.3g}", refresh=False)
                    self.elapsed += time.perf_counter() - t0  # training time, not evaluation
                    if run.eval_every and it % run.eval_every == 0 and it < run.iterations:
                        self._evaluate(writer, it, image=False)
                    if run.image_every and it % run.image_every == 0 and it < run.iterations:
                        self._image(writer, it)
                    if run.checkpoint_every and it % run.checkpoint_every == 0:
                        self.save_checkpoint()
                    bar.update(1)
                    if callback is not None:
                        callback(self)
            interrupted = self.iteration < run.iterations
            self.save_checkpoint()
            metrics: dict[str, float] = {}
            if not interrupted:
                save_network(
                    self.model,
                    self.problem_cfg,
                    self.output_dir / FINAL,
                    metadata={"iteration": self.iteration, "kind": "final"},
                )
                metrics = self._evaluate(writer, self.iteration, image=True)
        finally:
            bar.close()
            if writer is not None:
                writer.close()
            used_threads = torch.get_num_threads()
            torch.set_num_threads(threads)
        wall = time.perf_counter() - start_wall
        done = self.iteration - start_it
        session = self.elapsed - start_elapsed  # rates of this session's iterations only
        its = done / session if session > 0 and done else 0.0
        return {
            "iterations": self.iteration,
            "iterations_this_session": done,
            "interrupted": interrupted,
            "signal": flag.get("signal"),
            "train_seconds": self.elapsed,
            "wall_seconds_this_session": wall,
            "iterations_per_second": its,
            "points_per_second": its * self.cfg.sampling.batch_size,
            "device": str(self.device),
            "threads": used_threads,
            "last": self.last,
            "metrics": metrics,
            "checkpoint": str(self.checkpoint_path.resolve()),
            "value": None if interrupted else str((self.output_dir / FINAL).resolve()),
        }

    def _writer(self) -> Any:
        if not self.cfg.train.tensorboard:
            return None
        from torch.utils.tensorboard import SummaryWriter

        # purge_step drops events logged after the checkpoint by an interrupted session
        return SummaryWriter(
            str(self.output_dir / "tensorboard"), purge_step=self.iteration or None
        )

    def _evaluate(self, writer: Any, it: int, image: bool) -> dict[str, float]:
        if self.evaluator is None:
            return {}
        metrics = self.evaluator.metrics(self.value())
        if writer is not None:
            for k, v in metrics.items():
                writer.add_scalar(f"eval/{k}", v, it)
        if image:
            self._image(writer, it)
        return metrics

    def _image(self, writer: Any, it: int) -> None:
        if self.evaluator is None or writer is None:
            return
        from deepra.neural.metrics import figure_to_array

        fig = self.evaluator.figure(self.value(), title=f"iteration {it}")
        writer.add_image("level_sets", figure_to_array(fig), it, dataformats="HWC")
