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
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from deepra.checkpoint import stop_on_signals
from deepra.compiling import compile_or_eager
from deepra.neural.loss import (
    AdaptiveWeight,
    backup_target,
    causal_reduce,
    derivatives,
    label_loss,
    level_weighted,
    reduce,
    residual,
    teacher_values,
)
from deepra.neural.model import ValueNetwork
from deepra.neural.sampling import Sampler
from deepra.neural.settings import (
    RESUMABLE_CHANGES,
    NeuralConfig,
    learning_rate,
    time_range,
)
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
from deepra.value import ValueFunction

CHECKPOINT = "checkpoint.pt"
FINAL = "value.pt"


class Trainer:
    """One training run in ``output_dir`` (``checkpoint.pt``, ``value.pt``, ``tensorboard/``).

    ``evaluator`` (e.g. :class:`deepra.neural.metrics.Evaluator`) is called with the current
    :class:`NeuralValue` for metrics (``.metrics``) and images (``.figure``). ``teacher``
    (any :class:`~deepra.value.ValueFunction`, a coarse grid solve of the same problem)
    gives the labels of the ``curriculum.distill_iterations`` first iterations, and with
    ``loss.teacher_tau`` those of the backup loss's samples closer to the deadline.
    """

    def __init__(
        self,
        problem_cfg: Mapping[str, Any],
        cfg: NeuralConfig,
        output_dir: str | Path,
        evaluator: Any = None,
        teacher: ValueFunction | None = None,
    ) -> None:
        self.problem_cfg = _plain(dict(problem_cfg))
        self.cfg = cfg
        self.output_dir = Path(output_dir)
        self.evaluator = evaluator
        if cfg.uses_teacher and teacher is None:
            raise ValueError(
                "curriculum distill_iterations > 0 or loss teacher_tau > 0 needs a teacher: a "
                "value function of the same problem (train_value solves it on "
                "curriculum.distill_grid)"
            )
        self.teacher = teacher
        run = cfg.train
        self.device = run.torch_device()
        torch.manual_seed(run.seed)  # the initial weights
        model = build_network(self.problem_cfg, cfg.model)
        self.model = model.to(device=self.device, dtype=getattr(torch, run.dtype))
        if run.init_from is not None:
            self._warm_start(Path(run.init_from).expanduser())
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
        self._pde, self._backup = self._pde_terms, self._backup_loss
        if run.compile:
            self._pde, self._backup = compiled(self._pde_terms), compiled(self._backup_loss)

    def _warm_start(self, path: Path) -> None:
        """Start from the weights of the network at ``path`` (``train.init_from``): one
        trained for the same problem with the same model settings."""
        if not path.is_file():
            raise FileNotFoundError(f"neural.train.init_from: no network file at {path}")
        start = NeuralValue.load(path, problem=self.problem_cfg)
        have, want = start.model.config.to_config(), self.cfg.model.to_config()
        diff = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
        if diff:
            raise ValueError(
                f"neural.train.init_from: {path} has other model settings: "
                + ", ".join(f"{k} {have.get(k)!r} vs {want.get(k)!r}" for k in diff)
            )
        self.model.load_state_dict(start.model.state_dict())

    # --- one iteration --------------------------------------------------------------------
    def step(self) -> dict[str, Tensor]:
        cfg, it = self.cfg, self.iteration
        tau_max = time_range(cfg, self.problem.horizon, it)
        lr = learning_rate(cfg, it)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        pretraining = it < cfg.curriculum.pretrain_iterations
        distilling = it < cfg.curriculum.distill_iterations
        backup = not distilling and cfg.loss.kind == "backup"
        if backup and (self.target is None or it % cfg.loss.target_every == 0):
            self._refresh_target()
        s = self.sampler
        if s.n_error and (s.error_pool is None or it % cfg.sampling.error_every == 0):
            xc, tc = s.error_candidates(tau_max)
            s.set_error_pool(xc, tc, self._point_errors(xc, tc, distilling, pretraining))
        x, tau = s.sample(tau_max)
        out: dict[str, Tensor | float] = {"curriculum/tau_max": tau_max, "lr": lr}
        if distilling:
            loss = self._distill_loss(x, tau)
            out["loss/distill"] = loss
        elif backup:
            loss = self._backup(x, tau)
            out["loss/backup"] = loss
        elif cfg.model.boundary == "loss":
            at0 = tau == 0
            if pretraining:  # boundary only: no derivatives needed
                v0 = self.model(x[at0], tau[at0])
                loss = bc = reduce(v0 - self.model.terminal(x[at0]), cfg.loss.norm)
            else:
                value, pde = self._pde(x, tau)
                bc = reduce(value[at0] - self.model.terminal(x[at0]), cfg.loss.norm)
                w = self.adaptive.update(it, pde, bc, self.params)
                loss = pde + w * bc
                out["loss/pde"] = pde
            out["loss/boundary"] = bc
            out["loss/boundary_weight"] = self.adaptive.weight
        else:
            loss = self._pde(x, tau)[1]
            out["loss/pde"] = loss
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.optim.grad_clip is not None:
            out["grad_norm"] = torch.nn.utils.clip_grad_norm_(self.params, cfg.optim.grad_clip)
        self.optimizer.step()
        out["loss/total"] = loss.detach()
        self.iteration += 1
        return out

    def _point_errors(self, x: Tensor, tau: Tensor, distilling: bool, pretraining: bool) -> Tensor:
        """Each sample's error under this iteration's loss, without gradients (the error
        pool's scores, ``sampling.error_share``)."""
        cfg = self.cfg
        if not distilling and cfg.loss.kind == "residual":
            if pretraining and cfg.model.boundary == "loss":
                with torch.no_grad():
                    return self.model(x, tau) - self.model.terminal(x)
            d = derivatives(self.model, x, -tau, False, cfg.loss.derivatives)
            return residual(self.problem, x, d, cfg.model.squash).detach()
        with torch.no_grad():
            if distilling:
                y = teacher_values(self.teacher, x, tau, cfg.model.squash)
            else:
                y = self._backup_labels(x, tau)
            return self.model(x, tau) - y

    def _pde_terms(self, x: Tensor, tau: Tensor) -> tuple[Tensor, Tensor]:
        """``V`` and the PDE loss at a batch (what ``train.compile`` compiles)."""
        cfg = self.cfg
        d = derivatives(self.model, x, -tau, True, cfg.loss.derivatives)
        return d.value, self._reduce(residual(self.problem, x, d, cfg.model.squash), tau)

    def _distill_loss(self, x: Tensor, tau: Tensor) -> Tensor:
        """The regression on the teacher's values (squashed like the network's)."""
        y = teacher_values(self.teacher, x, tau, self.cfg.model.squash)
        return label_loss(self.model(x, tau), y, self.cfg.loss)

    def _backup_loss(self, x: Tensor, tau: Tensor) -> Tensor:
        """The backup loss at a batch, target included (what ``train.compile`` compiles)."""
        y = self._backup_labels(x, tau)
        return self._reduce(level_weighted(self.model(x, tau) - y, y, self.cfg.loss.level_eps), tau)

    def _backup_labels(self, x: Tensor, tau: Tensor) -> Tensor:
        """The one-step targets, and the teacher's values below ``loss.teacher_tau`` (the
        one-step target is only computed for the others)."""
        cfg = self.cfg
        if cfg.loss.teacher_tau == 0:
            return self._one_step(x, tau)
        near = tau < cfg.loss.teacher_tau
        y = torch.empty_like(tau)
        far = ~near
        y[near] = teacher_values(self.teacher, x[near], tau[near], cfg.model.squash)
        if bool(far.any()):  # a batch all within teacher_tau has no one-step target
            y[far] = self._one_step(x[far], tau[far])
        return y

    def _one_step(self, x: Tensor, tau: Tensor) -> Tensor:
        cfg = self.cfg
        return backup_target(
            self.problem,
            self.target,
            x,
            tau,
            cfg.loss.backup_dt,
            cfg.loss.backup_control,
            self.older if cfg.loss.pessimistic else None,
            cfg.loss.derivatives,
        )

    def _reduce(self, r: Tensor, tau: Tensor) -> Tensor:
        """The PDE or backup loss of the errors ``r``: their mean, or causally weighted."""
        c = self.cfg.loss
        if c.causal_eps == 0:
            return reduce(r, c.norm)
        loss, _ = causal_reduce(r, tau, self.problem.horizon, c.norm, c.causal_eps, c.causal_bins)
        return loss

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
        if self.sampler.error_pool is not None:
            state["error_pool"] = list(self.sampler.error_pool)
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
        saved = training["neural"]
        try:  # a checkpoint from before a key existed has its default, which it ran with
            saved = NeuralConfig.from_config(saved).to_config()
        except (ValueError, TypeError):
            pass  # the differences below name what no longer parses
        diff = [
            d
            for d in config_differences(saved, self.cfg.to_config())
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
            if "error_pool" in training:
                self.sampler.error_pool = tuple(t.to(self.device) for t in training["error_pool"])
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


def compiled(fn: Callable[..., Any]) -> Callable[..., Any]:
    """The loss compiled, eager if compiling fails (:func:`deepra.compiling.compile_or_eager`).
    Graph breaks are allowed: the terminal value's gradient is a first-order
    ``torch.autograd.grad`` over the user's sets."""
    return compile_or_eager(fn, "training")
