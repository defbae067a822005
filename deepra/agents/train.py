"""SAC on the modified cartpole, with the VB-CBF safety filter in front of the actor.

``train(cfg, output_dir)`` runs one training run from a plain config (the resolved
``conf/train_agent.yaml``; experiments/train_agent.py is the Hydra app around it):

- **Acting.** The first ``train.seed_steps`` actions are uniform in the action box, the
  rest are sampled from the actor. With ``method.filter`` every action, the random ones
  included (as the authors did), goes through :class:`~deepra.filter.SafetyFilter` at the
  env's state and time-to-go before the env sees it.
- **Learning.** The replay buffer stores the executed (filtered) action by default
  (``train.buffer_action: executed``; ``nominal`` stores the policy's own; ``both`` stores
  the executed transition and, when the filter changed the action, the nominal one beside
  it, as a shield that tells the agent what its own action led to), and keeps
  termination apart from truncation: the env's 15 s ends are truncations and bootstrap.
  ``train.intervention_penalty`` (c, default 0) stores ``reward - c * |u - u_nom|^2``
  instead of the env's reward (with ``both``: on the nominal transition only), so that an
  actor pushing into the constraint pays for it; the logged returns are the env's.
  One SAC update per env step (``train.updates_per_step``) once the seed steps are done.
- **Logging** (all in ``output_dir``): ``episodes.csv`` (one row per episode: return, reward
  over the first 10 s, unsafe, final state in the target, the final distance to the target
  box per state coordinate, filter intervention rate, fallbacks, mean QP time, ...),
  ``losses.csv`` (SAC losses and temperature every ``train.log_every`` updates), TensorBoard
  events under ``tb/`` (the same numbers), ``summary.json`` at the end, and a tqdm bar.
- **Checkpoints.** ``checkpoint.pt`` holds the networks, optimisers, replay buffer, every
  RNG state (torch, the seed-step actions, the buffer's sampler, the env's), the env's
  physical state and counters, written atomically (temporary file + ``os.replace``) every
  ``train.checkpoint_every`` steps, at the end, and on SIGINT/SIGTERM (the run then stops
  after the current step). ``resume=true`` continues from it; the continued run is the
  uninterrupted one, bit for bit, on the same machine and thread count.

This module is the loop, read top to bottom: :class:`Trainer` sets the run up, acts, learns,
logs and checkpoints. The config's keys and checks are in :mod:`deepra.agents.run_settings`,
the episode rows and CSV files in :mod:`deepra.agents.episodes`, the contents of
``checkpoint.pt`` and ``actor.pt`` in :mod:`deepra.agents.checkpoints`.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deepra.agents.checkpoints import (
    ACTOR_FORMAT,
    ACTOR_VERSION,
    CHECKPOINT_FORMAT,
    checkpoint_state,
    read_checkpoint,
    restore_state,
    save_actor,
)
from deepra.agents.episodes import (
    EPISODE_SCALARS,
    LOSS_COLUMNS,
    EpisodeStats,
    append_row,
    episode_columns,
    episode_row,
    final_distances,
    loss_row,
    read_rows,
    target_distance,
    truncate_csv,
)
from deepra.agents.replay import ReplayBuffer
from deepra.agents.run_settings import TOP, AgentRun
from deepra.agents.sac import SAC
from deepra.checkpoint import atomic_torch_save, stop_on_signals
from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.envs.disturbance import attach_adversary
from deepra.filter import FilterSettings, SafetyFilter
from deepra.problem import ReachAvoidProblem, problem_from_config
from deepra.sets import Box
from deepra.sources import load_value
from deepra.value import ValueFunction

# the names other modules import from here (the constants now live beside their users)
__all__ = [
    "ACTOR_FORMAT",
    "ACTOR_VERSION",
    "AgentRun",
    "CHECKPOINT_FORMAT",
    "TOP",
    "Trainer",
    "build_filter",
    "episode_columns",
    "target_distance",
    "train",
]


# --- the value function and the filter ----------------------------------------------------------
def build_filter(
    cfg: Mapping[str, Any], base_dir: Path, problem: ReachAvoidProblem | None = None
) -> tuple[SafetyFilter, str]:
    """The filter a run config names: its settings (checked before the value is solved or
    loaded) over the value of ``cfg["value"]`` for ``problem`` (default: built from
    ``cfg["problem"]``); and a line saying where the value came from."""
    settings = FilterSettings.from_config(cfg["filter"])
    problem = problem if problem is not None else problem_from_config(cfg["problem"])
    value, where = load_value(cfg, base_dir, problem)
    return SafetyFilter.from_settings(
        settings, problem.dynamics, value
    ), f"{problem.mode.value} value from {where}"


# --- the trainer --------------------------------------------------------------------------------
class Trainer:
    """One training run: ``Trainer(run, output_dir, value).run()``, or
    :meth:`from_config` from a plain ``train_agent`` config.

    ``run`` says what to train (:class:`~deepra.agents.run_settings.AgentRun`); ``value`` is
    the filter's value function (any :class:`~deepra.value.ValueFunction`, for
    ``run.problem``), needed exactly when ``run.filter`` is set; ``value_info`` says where it
    came from, for the logs."""

    def __init__(
        self,
        run: AgentRun,
        output_dir: str | os.PathLike,
        value: ValueFunction | None = None,
        value_info: str = "",
    ) -> None:
        if not isinstance(run, AgentRun):
            raise TypeError(
                f"Trainer takes an AgentRun, got {type(run).__name__}; for a plain config use "
                "Trainer.from_config(cfg, output_dir)"
            )
        if (run.filter is None) != (value is None):
            need = "a value function" if value is None else "no value function (plain SAC)"
            raise ValueError(f"method {run.method!r} needs {need}")
        self.settings = run
        self.cfg = run.record()
        tcfg = run.train
        self.agent_cfg = run.agent
        self.penalty = tcfg.intervention_penalty

        self.output_dir = Path(output_dir)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        self.method = run.method
        self.seed = tcfg.seed
        self.total_steps = tcfg.total_steps
        self.seed_steps = tcfg.seed_steps
        self.updates_per_step = tcfg.updates_per_step
        self.checkpoint_every = tcfg.checkpoint_every
        self.log_every = tcfg.log_every
        self.buffer_action = tcfg.buffer_action
        self.progress = run.progress
        self.device = torch.device(tcfg.device)
        self.checkpoint_path = self.output_dir / "checkpoint.pt"
        self.episodes_csv = self.output_dir / "episodes.csv"
        self.losses_csv = self.output_dir / "losses.csv"
        if tcfg.threads > 0:
            torch.set_num_threads(tcfg.threads)
        torch.manual_seed(self.seed)

        # one problem: the env simulates and scores the problem whose value the filter uses
        self.env = CartpoleSwingupEnv(run.env, problem=run.problem)
        problem = run.problem
        self.target = problem.target if isinstance(problem.target, Box) else None
        self.state_names = tuple(problem.dynamics.state_names)
        self.columns = episode_columns(self.state_names)

        self.filter: SafetyFilter | None = None
        self.filter_info = "none"
        if run.filter is not None:
            self.filter = SafetyFilter.from_settings(run.filter, problem.dynamics, value)
            self.filter_info = f"{problem.mode.value} value from {value_info or repr(value)}"
        attach_adversary(self.env, value)  # env.disturbance=adversarial attacks the filter's V

        space = self.env.action_space
        self.act_lo = space.low.astype(np.float64)
        self.act_hi = space.high.astype(np.float64)
        obs_dim, act_dim = self.env.observation_space.shape[0], space.shape[0]
        self.agent = SAC(obs_dim, act_dim, self.agent_cfg, self.act_lo, self.act_hi, self.device)
        self.buffer = ReplayBuffer(obs_dim, act_dim, tcfg.capacity, self.seed + 1, self.device)
        self.rng = np.random.default_rng(self.seed + 2)  # the seed steps' random actions

        self.step = 0
        self.episode = 0
        self.ep = EpisodeStats()
        self.obs: np.ndarray | None = None
        self.wall_before = 0.0  # seconds spent in earlier (interrupted) parts of this run
        self.stop_signal: str | None = None  # the signal that stopped the last run(), if any
        self.resumed = False

    @classmethod
    def from_config(
        cls,
        cfg: Mapping[str, Any],
        output_dir: str | os.PathLike,
        base_dir: str | os.PathLike | None = None,
    ) -> Trainer:
        """The app's edge: the run a plain ``train_agent`` config describes (checked whole
        first), with the value of its ``value`` node solved or loaded (paths relative to
        ``base_dir``, default the cwd) when its method filters."""
        run = AgentRun.from_config(cfg)
        value, where = None, ""
        if run.filter is not None:
            base = Path(base_dir) if base_dir else Path.cwd()
            value, where = load_value(run.config, base, run.problem)
        return cls(run, output_dir, value, where)

    # --- checkpoints ----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        return checkpoint_state(
            cfg=self.cfg,
            step=self.step,
            episode=self.episode,
            ep=self.ep,
            obs=self.obs,
            wall_s=self.wall_before + self._elapsed(),
            agent=self.agent,
            buffer=self.buffer,
            rng=self.rng,
            env=self.env,
        )

    def save_checkpoint(self) -> Path:
        atomic_torch_save(self.state_dict(), self.checkpoint_path)
        return self.checkpoint_path

    def load_checkpoint(self, path: Path) -> None:
        state = read_checkpoint(path, self.cfg)
        self.buffer = restore_state(
            state,
            agent=self.agent,
            buffer=self.buffer,
            rng=self.rng,
            env=self.env,
            device=self.device,
        )
        self.step, self.episode = int(state["step"]), int(state["episode"])
        self.ep = EpisodeStats(**state["episode_stats"])
        self.obs = state["obs"].numpy().copy()
        self.wall_before = float(state["wall_s"])
        self.resumed = True
        # rows logged after the checkpoint belong to the lost part of the run
        truncate_csv(self.episodes_csv, lambda r: int(r["episode"]) < self.episode)
        truncate_csv(self.losses_csv, lambda r: int(r["step"]) <= self.step)

    # --- logging --------------------------------------------------------------------------------
    def _elapsed(self) -> float:
        return time.perf_counter() - self._t0 if hasattr(self, "_t0") else 0.0

    def _end_episode(self, info: dict) -> dict:
        row = episode_row(
            self.ep,
            info,
            method=self.method,
            seed=self.seed,
            episode=self.episode,
            step=self.step,
            dist=final_distances(self.target, self.state_names, info["z"]),
            filtered=self.filter is not None,
            wall_s=self.wall_before + self._elapsed(),
        )
        append_row(self.episodes_csv, self.columns, row)
        for key in EPISODE_SCALARS:
            self.writer.add_scalar(f"episode/{key}", row[key], self.step)
        for k in self.state_names:
            self.writer.add_scalar(f"final_distance/{k}", row[f"dist_{k}"], self.step)
        self.episode += 1
        return row

    def _log_losses(self, losses: dict[str, torch.Tensor]) -> None:
        row = loss_row(self.step, self.agent.updates, losses)
        for k in LOSS_COLUMNS[2:]:
            if k in losses:
                self.writer.add_scalar(f"sac/{k}", row[k], self.step)
        append_row(self.losses_csv, LOSS_COLUMNS, row)

    # --- the loop -------------------------------------------------------------------------------
    def _act(self) -> tuple[np.ndarray, np.ndarray]:
        """``(nominal, executed)`` actions for the current state."""
        if self.step < self.seed_steps:
            u_nom = self.rng.uniform(self.act_lo, self.act_hi)
            self.ep.random_steps += 1
        else:
            u_nom = self.agent.act(self.obs)
        if self.filter is None:
            return u_nom, u_nom
        env, ep = self.env, self.ep
        r = self.filter(env.state, env.time_to_go, u_nom)
        ep.interventions += r.intervened
        ep.fallbacks += r.fallback
        ep.qp_time += r.solve_time_s
        if r.value < ep.min_value:  # NaN (a value error) compares False and is skipped
            ep.min_value = r.value
        return u_nom, r.action

    def train_step(self) -> None:
        """One env step, its transition stored, and the step's SAC updates."""
        u_nom, u = self._act()
        next_obs, reward, terminated, truncated, info = self.env.step(u)
        charged = (
            reward - self.penalty * float(np.sum((u - u_nom) ** 2)) if self.penalty else reward
        )
        if self.buffer_action == "both":
            self.buffer.add(self.obs, u, reward, next_obs, terminated, truncated)
            if np.any(u != u_nom):
                self.buffer.add(self.obs, u_nom, charged, next_obs, terminated, truncated)
        else:
            stored = u if self.buffer_action == "executed" else u_nom
            self.buffer.add(self.obs, stored, charged, next_obs, terminated, truncated)
        ep = self.ep
        ep.steps += 1
        ep.ret += reward
        ep.unsafe_steps += bool(info["unsafe"])
        learn = self.step >= self.seed_steps
        self.step += 1
        if learn:
            bs = self.agent_cfg.batch_size
            for _ in range(self.updates_per_step):
                losses = self.agent.update(self.buffer.sample(bs))
                if self.agent.updates % self.log_every == 0:
                    self._log_losses(losses)
        if terminated or truncated:
            row = self._end_episode(info)
            if self.bar is not None:
                self.bar.set_postfix(
                    ep=row["episode"],
                    ret=f"{row['return']:.0f}",
                    unsafe=row["unsafe"],
                    interv=f"{row['intervention_rate']:.2f}",
                    refresh=False,
                )
            self.obs, info = self.env.reset()
            self.ep = EpisodeStats(start=info["reset_kind"])
        else:
            self.obs = next_obs

    def start(self, resume: bool) -> str:
        """Resume from the checkpoint (``resume`` and one exists) or start fresh."""
        if self.checkpoint_path.is_file():
            if not resume:
                raise ValueError(
                    f"{self.output_dir} already holds a checkpoint; pass resume=true to "
                    "continue it, or use another output directory"
                )
            self.load_checkpoint(self.checkpoint_path)
            return f"resumed from {self.checkpoint_path} at step {self.step}"
        for stale in (self.episodes_csv, self.losses_csv):
            stale.unlink(missing_ok=True)
        self.obs, info = self.env.reset(seed=self.seed)
        self.ep = EpisodeStats(start=info["reset_kind"])
        how = "no checkpoint to resume from; " if resume else ""
        return how + "started fresh"

    def run(self, resume: bool = False, callback: Callable[[Trainer], None] | None = None) -> dict:
        """Train to ``train.total_steps`` (or until SIGINT/SIGTERM); returns the summary."""
        from torch.utils.tensorboard import SummaryWriter
        from tqdm.auto import tqdm

        how = self.start(resume)
        (self.output_dir / "config.json").write_text(json.dumps(self.cfg, indent=2) + "\n")
        print(
            f"[train_agent] {self.method}, seed {self.seed}: {how}; filter: {self.filter_info}; "
            f"{self.total_steps} steps into {self.output_dir}"
        )
        sys.stdout.flush()
        self.writer = SummaryWriter(
            str(self.output_dir / "tb"), purge_step=self.step if self.resumed else None
        )
        self.bar = None
        if self.progress:
            self.bar = tqdm(
                total=self.total_steps, initial=self.step, desc=self.method, mininterval=1.0
            )
        self._t0 = time.perf_counter()
        start_step = self.step

        flag: dict[str, Any] = {}
        try:
            with stop_on_signals(flag):
                while self.step < self.total_steps and not flag.get("stop"):
                    self.train_step()
                    if self.bar is not None:
                        self.bar.update(1)
                    if self.step % self.checkpoint_every == 0:
                        self.save_checkpoint()
                        self.writer.flush()
                    if callback is not None:
                        callback(self)
                self.stop_signal = flag.get("signal")
                if self.step % self.checkpoint_every != 0 or self.stop_signal is not None:
                    self.save_checkpoint()
        finally:
            if self.bar is not None:
                self.bar.close()
            self.writer.close()
        return self._summary(start_step)

    def _summary(self, start_step: int) -> dict:
        wall = self._elapsed()
        rows = read_rows(self.episodes_csv)
        unsafe = sum(int(r["unsafe"]) for r in rows)
        last = [float(r["reward_first_10s"]) for r in rows[-5:]]
        done = self.step >= self.total_steps
        summary = {
            "method": self.method,
            "seed": self.seed,
            "steps": self.step,
            "total_steps": self.total_steps,
            "finished": done,
            "interrupted": self.stop_signal,
            "episodes": len(rows),
            "unsafe_episodes": unsafe,
            "pct_unsafe": 100.0 * unsafe / len(rows) if rows else math.nan,
            "reward_first_10s_last5": float(np.mean(last)) if last else math.nan,
            "filter": self.filter_info,
            "wall_s_this_part": wall,
            "steps_per_s_this_part": (self.step - start_step) / wall if wall > 0 else math.nan,
            "wall_s": self.wall_before + wall,
            "checkpoint": str(self.checkpoint_path),
        }
        (self.output_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        if done:
            save_actor(self.output_dir / "actor.pt", self.agent, self.cfg)
        state = (
            "finished" if done else f"stopped by {summary['interrupted']} (resume=true continues)"
        )
        print(
            f"[train_agent] {state} at step {self.step}: {len(rows)} episodes, "
            f"{unsafe} unsafe; {summary['steps_per_s_this_part']:.0f} steps/s"
        )
        return summary


def train(
    cfg: Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
    callback: Callable[[Trainer], None] | None = None,
) -> dict:
    """One training run from a plain config; see the module docstring."""
    trainer = Trainer.from_config(cfg, output_dir, base_dir)
    return trainer.run(resume=trainer.settings.resume, callback=callback)
