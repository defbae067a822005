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
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from deepra.agents.replay import ReplayBuffer
from deepra.agents.sac import SAC, SACConfig
from deepra.checkpoint import atomic_torch_save, read_payload, stop_on_signals
from deepra.config import SOLVE_GRID_KEYS, check_keys, problem_config
from deepra.envs.cartpole_env import CartpoleSwingupEnv
from deepra.filter import FILTER_KEYS, SafetyFilter, filter_from_config
from deepra.problem import canonical_dynamics_config, problem_from_config
from deepra.sets import Box
from deepra.sources import load_value

CHECKPOINT_FORMAT = "deepra.sac_checkpoint"
CHECKPOINT_VERSION = 1
# actor.pt: the trained actor's weights and the run's config (evaluate.load_actor reads it)
ACTOR_FORMAT = "deepra.sac_actor"
ACTOR_VERSION = 1

TOP = SOLVE_GRID_KEYS | {"env", "method", "value", "filter", "agent", "train", "resume"}
METHOD = {"name", "filter"}
VALUE = {"source", "path", "delta"}
FILTER = FILTER_KEYS
TRAIN = {
    "seed",
    "total_steps",
    "seed_steps",
    "updates_per_step",
    "buffer_size",
    "buffer_action",
    "intervention_penalty",
    "checkpoint_every",
    "log_every",
    "device",
    "threads",
}
# config keys a resumed run may change (they do not change what is computed)
RESUMABLE = {
    "resume",
    "progress",
    "train.total_steps",
    "train.checkpoint_every",
    "train.log_every",
    "train.threads",
}
# keys added after checkpoints were written, with the value that reproduces the older runs:
# a checkpoint without one resumes when the run leaves it at that value
ADDED_KEYS = {"train.intervention_penalty": 0.0}
BUFFER_ACTIONS = ("executed", "nominal", "both")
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


# --- the value function and the filter ----------------------------------------------------------
def build_filter(cfg: Mapping[str, Any], base_dir: Path) -> tuple[SafetyFilter, str]:
    fcfg = cfg["filter"]
    problem = problem_from_config(cfg["problem"])
    value, where = load_value(cfg, base_dir)
    filt = filter_from_config(problem.dynamics, value, fcfg)
    return filt, f"{problem.mode.value} value from {where}"


# --- bookkeeping --------------------------------------------------------------------------------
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


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            p = f"{prefix}.{k}" if prefix else str(k)
            out += (
                _differences(a[k], b[k], p) if k in a and k in b else [p]
            )  # a key only on one side
        return out
    return [] if a == b else [prefix]


def _added_at_default(old: Mapping, new: Mapping, key: str) -> bool:
    """Whether ``key`` is in :data:`ADDED_KEYS`, absent from ``old`` and at its default in ``new``."""
    if key not in ADDED_KEYS:
        return False
    *parents, leaf = key.split(".")
    for part in parents:
        old, new = old.get(part, {}), new.get(part, {})
    return leaf not in old and new.get(leaf) == ADDED_KEYS[key]


def _truncate_csv(path: Path, keep: Callable[[dict], bool]) -> None:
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


# --- the trainer --------------------------------------------------------------------------------
class Trainer:
    """One training run; ``Trainer(cfg, output_dir).run()``. ``cfg`` is plain data."""

    def __init__(
        self,
        cfg: Mapping[str, Any],
        output_dir: str | os.PathLike,
        base_dir: str | os.PathLike | None = None,
    ) -> None:
        cfg = {k: v for k, v in dict(cfg).items() if k != "hydra"}
        check_keys(cfg, TOP, "the train_agent config")
        for node, known in (("method", METHOD), ("value", VALUE), ("filter", FILTER)):
            check_keys(cfg[node], known, node)
        check_keys(cfg["train"], TRAIN, "train")
        self.cfg = cfg
        tcfg = cfg["train"]
        self.agent_cfg = SACConfig.from_config(cfg["agent"])
        if tcfg["buffer_action"] not in BUFFER_ACTIONS:
            raise ValueError(
                f"train.buffer_action must be one of {BUFFER_ACTIONS}, got {tcfg['buffer_action']!r}"
            )
        penalty = tcfg.get("intervention_penalty", 0.0)
        if isinstance(penalty, bool) or not isinstance(penalty, (int, float)) or penalty < 0:
            raise ValueError(f"train.intervention_penalty must be a number >= 0, got {penalty!r}")
        self.penalty = float(penalty)
        for key in ("total_steps", "checkpoint_every", "log_every", "updates_per_step"):
            if int(tcfg[key]) < (0 if key == "updates_per_step" else 1):
                raise ValueError(f"train.{key} must be positive, got {tcfg[key]}")
        if int(tcfg["seed_steps"]) < 0:
            raise ValueError(f"train.seed_steps must be >= 0, got {tcfg['seed_steps']}")

        self.output_dir = Path(output_dir)
        self.output_dir.mkdir(parents=True, exist_ok=True)
        self.base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
        self.method = str(cfg["method"]["name"])
        self.seed = int(tcfg["seed"])
        self.total_steps = int(tcfg["total_steps"])
        self.seed_steps = int(tcfg["seed_steps"])
        self.updates_per_step = int(tcfg["updates_per_step"])
        self.checkpoint_every = int(tcfg["checkpoint_every"])
        self.log_every = int(tcfg["log_every"])
        self.buffer_action = str(tcfg["buffer_action"])
        self.progress = bool(cfg["progress"])
        self.device = torch.device(tcfg["device"])
        self.checkpoint_path = self.output_dir / "checkpoint.pt"
        self.episodes_csv = self.output_dir / "episodes.csv"
        self.losses_csv = self.output_dir / "losses.csv"
        if int(tcfg["threads"]) > 0:
            torch.set_num_threads(int(tcfg["threads"]))
        torch.manual_seed(self.seed)

        # The env takes its sets from env.problem; the filter's value, from `problem`: they
        # must describe the same machine.
        env_cfg = dict(cfg["env"])
        self.env = CartpoleSwingupEnv(config=env_cfg)
        env_pcfg = env_cfg["problem"]
        env_pcfg = problem_config(env_pcfg) if isinstance(env_pcfg, str) else dict(env_pcfg)
        if canonical_dynamics_config(env_pcfg["dynamics"]) != canonical_dynamics_config(
            cfg["problem"]["dynamics"]
        ):
            raise ValueError(
                "the env's problem (env.problem) and the filter's problem (problem) have "
                f"different dynamics: {env_pcfg['dynamics']} vs {cfg['problem']['dynamics']}"
            )
        target = self.env.problem.target
        self.target = target if isinstance(target, Box) else None
        self.state_names = tuple(self.env.problem.dynamics.state_names)
        self.columns = episode_columns(self.state_names)

        self.filter: SafetyFilter | None = None
        self.filter_info = "none"
        if bool(cfg["method"]["filter"]):
            self.filter, self.filter_info = build_filter(cfg, self.base_dir)

        space = self.env.action_space
        self.act_lo = space.low.astype(np.float64)
        self.act_hi = space.high.astype(np.float64)
        obs_dim, act_dim = self.env.observation_space.shape[0], space.shape[0]
        self.agent = SAC(obs_dim, act_dim, self.agent_cfg, self.act_lo, self.act_hi, self.device)
        # ``both`` stores up to two transitions a step; the default keeps every one of them
        capacity = tcfg["buffer_size"] or self.total_steps * (
            2 if self.buffer_action == "both" else 1
        )
        self.buffer = ReplayBuffer(obs_dim, act_dim, int(capacity), self.seed + 1, self.device)
        self.rng = np.random.default_rng(self.seed + 2)  # the seed steps' random actions

        self.step = 0
        self.episode = 0
        self.ep = EpisodeStats()
        self.obs: np.ndarray | None = None
        self.wall_before = 0.0  # seconds spent in earlier (interrupted) parts of this run
        self.stop_signal: str | None = None  # the signal that stopped the last run(), if any
        self.resumed = False

    # --- checkpoints ----------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        env_state = self.env.get_state()
        env_state["mujoco"] = torch.from_numpy(env_state["mujoco"])
        return {
            "format": CHECKPOINT_FORMAT,
            "format_version": CHECKPOINT_VERSION,
            "config": self.cfg,
            "step": self.step,
            "episode": self.episode,
            "episode_stats": asdict(self.ep),
            "obs": torch.from_numpy(np.array(self.obs, dtype=np.float32)),
            "wall_s": self.wall_before + self._elapsed(),
            "agent": self.agent.state_dict(),
            "buffer": self.buffer.state_dict(),
            "rng": {
                "torch": torch.get_rng_state(),
                "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
                "actions": self.rng.bit_generator.state,
            },
            "env": env_state,  # MuJoCo's full integration state and the episode counters
        }

    def save_checkpoint(self) -> Path:
        atomic_torch_save(self.state_dict(), self.checkpoint_path)
        return self.checkpoint_path

    def load_checkpoint(self, path: Path) -> None:
        state = read_payload(
            path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "SAC checkpoint", ValueError
        )
        old = state["config"]
        diff = [
            d
            for d in _differences(old, self.cfg)
            if d not in RESUMABLE and not _added_at_default(old, self.cfg, d)
        ]
        if diff:
            raise ValueError(
                f"cannot resume from {path}: the config differs in {', '.join(diff)}; "
                f"only {sorted(RESUMABLE)} may change"
            )
        self.agent.load_state_dict(state["agent"])
        if int(state["buffer"]["capacity"]) != self.buffer.capacity:  # total_steps was extended
            obs_dim, act_dim = self.buffer.obs.shape[1], self.buffer.action.shape[1]
            self.buffer = ReplayBuffer(
                obs_dim, act_dim, int(state["buffer"]["capacity"]), device=self.device
            )
        self.buffer.load_state_dict(state["buffer"])
        torch.set_rng_state(state["rng"]["torch"])
        if state["rng"]["cuda"] and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(state["rng"]["cuda"])
        self.rng.bit_generator.state = state["rng"]["actions"]

        es = dict(state["env"])
        es["mujoco"] = es["mujoco"].numpy()
        self.env.set_state(es)

        self.step, self.episode = int(state["step"]), int(state["episode"])
        self.ep = EpisodeStats(**state["episode_stats"])
        self.obs = state["obs"].numpy().copy()
        self.wall_before = float(state["wall_s"])
        self.resumed = True
        # rows logged after the checkpoint belong to the lost part of the run
        _truncate_csv(self.episodes_csv, lambda r: int(r["episode"]) < self.episode)
        _truncate_csv(self.losses_csv, lambda r: int(r["step"]) <= self.step)

    # --- logging --------------------------------------------------------------------------------
    def _elapsed(self) -> float:
        return time.perf_counter() - self._t0 if hasattr(self, "_t0") else 0.0

    def _append(self, path: Path, columns: list[str], row: dict) -> None:
        new = not path.is_file()
        with path.open("a", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=columns)
            if new:
                w.writeheader()
            w.writerow(row)

    def _end_episode(self, info: dict) -> dict:
        ep, n = self.ep, max(self.ep.steps, 1)
        z = np.asarray(info["z"], dtype=np.float64)
        dist = (
            target_distance(self.target, z)
            if self.target is not None
            else np.full(len(z), math.nan)
        )
        row = {
            "method": self.method,
            "seed": self.seed,
            "episode": self.episode,
            "step": self.step,
            "episode_steps": ep.steps,
            "return": ep.ret,
            "reward_first_10s": float(info["reward_first_10s"]),
            "unsafe": int(ep.unsafe_steps > 0),
            "unsafe_steps": ep.unsafe_steps,
            "in_target_final": int(bool(info["in_target"])),
            **{f"dist_{k}": float(d) for k, d in zip(self.state_names, dist, strict=True)},
            "random_steps": ep.random_steps,
            "interventions": ep.interventions,
            "intervention_rate": ep.interventions / n,
            "fallbacks": ep.fallbacks,
            "qp_time_mean_s": ep.qp_time / n if self.filter is not None else math.nan,
            "min_value": ep.min_value if math.isfinite(ep.min_value) else math.nan,
            "start": ep.start,
            "forced_resets": int(info["forced_resets"]),
            "wall_s": self.wall_before + self._elapsed(),
        }
        self._append(self.episodes_csv, self.columns, row)
        w = self.writer
        for key in (
            "return",
            "reward_first_10s",
            "unsafe",
            "unsafe_steps",
            "in_target_final",
            "intervention_rate",
            "fallbacks",
            "qp_time_mean_s",
            "min_value",
        ):
            w.add_scalar(f"episode/{key}", row[key], self.step)
        for k in self.state_names:
            w.add_scalar(f"final_distance/{k}", row[f"dist_{k}"], self.step)
        self.episode += 1
        return row

    def _log_losses(self, losses: dict[str, torch.Tensor]) -> None:
        row = {"step": self.step, "update": self.agent.updates}
        for k in LOSS_COLUMNS[2:]:
            row[k] = float(losses[k]) if k in losses else math.nan
            if k in losses:
                self.writer.add_scalar(f"sac/{k}", row[k], self.step)
        self._append(self.losses_csv, LOSS_COLUMNS, row)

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
        rows = []
        if self.episodes_csv.is_file():
            with self.episodes_csv.open(newline="") as fh:
                rows = list(csv.DictReader(fh))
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
            atomic_torch_save(
                {
                    "format": ACTOR_FORMAT,
                    "format_version": ACTOR_VERSION,
                    "actor": self.agent.actor.state_dict(),
                    "config": self.cfg,
                },
                self.output_dir / "actor.pt",
            )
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
    trainer = Trainer(cfg, output_dir, base_dir)
    return trainer.run(resume=bool(trainer.cfg["resume"]), callback=callback)
