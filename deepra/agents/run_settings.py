"""What one ``train_agent`` run is, as typed objects built once from its config.

:meth:`AgentRun.from_config` is the app's edge: it checks every node (unknown keys, the agent
node as :class:`~deepra.agents.sac.SACConfig`, the ``train`` node as :class:`TrainSettings`,
the filter as :class:`~deepra.filter.FilterSettings`, the env as
:class:`~deepra.envs.cartpole_env.EnvSettings`, the problem as a
:class:`~deepra.problem.ReachAvoidProblem`), each failure a ``ValueError`` that names the
key, before anything is solved or loaded. :class:`~deepra.agents.train.Trainer` takes the
result; nothing below it reads the config again.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

from deepra.agents.sac import SACConfig
from deepra.config import SOLVE_GRID_KEYS, check_keys
from deepra.envs.cartpole_env import EnvSettings, env_problem
from deepra.filter import FILTER_KEYS, FilterSettings
from deepra.problem import ReachAvoidProblem, problem_from_config

TOP = SOLVE_GRID_KEYS | {"env", "method", "value", "filter", "agent", "train", "resume"}
METHOD = {"name", "filter"}
VALUE = {"source", "path", "delta"}
FILTER = FILTER_KEYS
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
# keys older checkpoints hold that runs no longer write: env.problem, the env's copy of the
# run's problem (the env now simulates the run's own `problem`; it refuses other dynamics)
REMOVED_KEYS = {"env.problem"}
BUFFER_ACTIONS = ("executed", "nominal", "both")


def _whole(value: Any, key: str, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise ValueError(f"train.{key} must be a whole number, got {value!r}")
    if int(value) < lo:
        raise ValueError(f"train.{key} must be {'positive' if lo else '>= 0'}, got {value}")
    return int(value)


@dataclass(frozen=True)
class TrainSettings:
    """The ``train`` node (``conf/train/default.yaml`` says what each key does)."""

    seed: int = 13
    total_steps: int = 30_000
    seed_steps: int = 5_000
    updates_per_step: int = 1
    buffer_size: int | None = None  # None: every transition of the run fits
    buffer_action: str = "executed"
    intervention_penalty: float = 0.0
    checkpoint_every: int = 10_000
    log_every: int = 250
    device: str = "cpu"
    threads: int = 1

    def __post_init__(self) -> None:
        for key, lo in (
            ("seed", -(2**63)),
            ("total_steps", 1),
            ("seed_steps", 0),
            ("updates_per_step", 0),
            ("checkpoint_every", 1),
            ("log_every", 1),
            ("threads", 0),
        ):
            object.__setattr__(self, key, _whole(getattr(self, key), key, lo))
        if self.buffer_size is not None:
            object.__setattr__(self, "buffer_size", _whole(self.buffer_size, "buffer_size", 1))
        if self.buffer_action not in BUFFER_ACTIONS:
            raise ValueError(
                f"train.buffer_action must be one of {BUFFER_ACTIONS}, got {self.buffer_action!r}"
            )
        c = self.intervention_penalty
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not c >= 0:
            raise ValueError(f"train.intervention_penalty must be a number >= 0, got {c!r}")
        object.__setattr__(self, "intervention_penalty", float(c))

    @property
    def capacity(self) -> int:
        """The replay buffer's size: ``buffer_size``, or every transition of the run
        (``both`` stores up to two a step)."""
        both = 2 if self.buffer_action == "both" else 1
        return self.buffer_size or self.total_steps * both

    @classmethod
    def from_config(cls, node: Mapping[str, Any]) -> TrainSettings:
        check_keys(node, {f.name for f in fields(cls)}, "train")
        return cls(**node)


@dataclass(frozen=True)
class AgentRun:
    """One training run: the method, the problem the env simulates and the filter guards,
    the env, the filter (``None``: plain SAC), the agent and the run's settings.

    ``config`` is the plain config it was built from: checkpoints and ``actor.pt`` record it,
    and a resumed run is compared against it (:data:`RESUMABLE`)."""

    method: str
    problem: ReachAvoidProblem
    env: EnvSettings
    filter: FilterSettings | None
    agent: SACConfig
    train: TrainSettings
    progress: bool = True
    resume: bool = False
    config: Mapping[str, Any] | None = None

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> AgentRun:
        """Check a ``train_agent`` config (``hydra`` dropped) and build the run from it."""
        cfg = {k: v for k, v in dict(cfg).items() if k != "hydra"}
        check_keys(cfg, TOP, "the train_agent config")
        for node, known in (("method", METHOD), ("value", VALUE), ("filter", FILTER)):
            check_keys(cfg[node], known, node)
        agent = SACConfig.from_config(cfg["agent"])
        train = TrainSettings.from_config(cfg["train"])
        filtered = cfg["method"]["filter"]
        if not isinstance(filtered, bool):
            raise ValueError(f"method.filter must be true or false, got {filtered!r}")
        env = dict(cfg["env"])
        # an older run config's copy of the problem (see REMOVED_KEYS): checked, then dropped
        problem = env_problem(problem_from_config(cfg["problem"]), env.pop("problem", None))
        return cls(
            method=str(cfg["method"]["name"]),
            problem=problem,
            env=EnvSettings.from_config(env),
            filter=FilterSettings.from_config(cfg["filter"]) if filtered else None,
            agent=agent,
            train=train,
            progress=bool(cfg.get("progress", True)),
            resume=bool(cfg.get("resume", False)),
            config=cfg,
        )

    def record(self) -> dict[str, Any]:
        """The run as plain data, for checkpoints and ``actor.pt``: the config it was built
        from, or, for a run built in Python, its objects written out."""
        if self.config is not None:
            return dict(self.config)

        def plain(obj: Any) -> Any:
            if isinstance(obj, Mapping):
                return {k: plain(v) for k, v in obj.items()}
            if isinstance(obj, list | tuple):
                return [plain(v) for v in obj]
            return obj if obj is None or isinstance(obj, bool | int | float | str) else repr(obj)

        out = {
            "method": {"name": self.method, "filter": self.filter is not None},
            "problem": self.problem.to_config(),
            "env": asdict(self.env),
            "agent": asdict(self.agent),
            "train": asdict(self.train),
            "filter": None if self.filter is None else asdict(self.filter),
            "progress": self.progress,
            "resume": self.resume,
        }
        return plain(out)
