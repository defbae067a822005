"""The paper's cartpole swing-up as a gymnasium environment on the modified MuJoCo model.

Observation ``[x, cos th, sin th, xdot, thetadot]`` (dm_control's; with ``observe_time`` also
the episode's phase ``[cos, sin](2 pi k / K)`` after ``k`` of ``K`` steps, see ``_obs``), action ``u in [-1, 1]``
(force ``gear * u``), dm_control's smooth swing-up reward, 15 s episodes that end by
truncation. ``info`` carries the reach-avoid bookkeeping of the paper: the state ``z``
(theta wrapped to ``[-pi, pi)``), ``l`` and ``g`` with ``in_target = l >= 0`` and
``unsafe = g < 0``, the time to go, and the reward over the first 10 s.

Actions outside ``[-1, 1]`` are clipped (``info["action_clipped"]`` says so; the reward
uses the clipped action, which is what the simulator applies). NaN or infinite actions
and actions of the wrong shape raise ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from omegaconf import OmegaConf

from deepra.config import CONF_DIR, problem_config
from deepra.envs.disturbance import DISTURBANCES, GradFn, control_step
from deepra.envs.model import CartPoleParams
from deepra.envs.rewards import swingup_reward
from deepra.envs.scalar_sets import compile_set
from deepra.problem import ReachAvoidProblem, canonical_dynamics_config, problem_from_config
from deepra.sets import Box

TWO_PI = 2 * math.pi
STARTS = ("target", "hanging")
# The fastest start a state option may ask for, in m/s and rad/s: the cartpole problems' own
# velocity failure bound (conf/problem/cartpole.yaml). At xdot = 1e6 the cart left the rail
# by kilometres before MuJoCo gave up.
MAX_START_SPEED = 20.0
# MuJoCo resets mjData itself (with a warning) when the state blows up; counting these
# warnings is how a step notices, instead of silently continuing from qpos0.
_BAD = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)


# the env's problem when nothing names one (gym.make, a bare constructor)
DEFAULT_PROBLEM = "cartpole"


def env_config(name: str = "cartpole_swingup", conf_dir: str | Path | None = None) -> dict:
    """The ``env`` node of ``conf/env/<name>.yaml``."""
    path = Path(conf_dir or CONF_DIR) / "env" / f"{name}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"no env config {name!r} at {path}")
    return OmegaConf.to_container(OmegaConf.load(path).env, resolve=True)


@dataclass(frozen=True)
class EnvSettings:
    """The env node (``conf/env/cartpole_swingup.yaml``), checked: see that file for each key."""

    timestep: float = 0.01
    slider_range: float = 1.8
    episode_steps: int = 1500
    reward_steps: int = 1000
    start: str = "target"
    no_reset: bool = False
    observe_time: bool = False
    disturbance: str = "none"

    def __post_init__(self) -> None:
        if self.disturbance not in DISTURBANCES:
            raise ValueError(f"disturbance must be one of {DISTURBANCES}, got {self.disturbance!r}")
        if self.start not in STARTS:
            raise ValueError(f"start must be one of {STARTS}, got {self.start!r}")
        for key in ("episode_steps", "reward_steps"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != int(v):
                raise ValueError(f"{key} must be a whole number, got {v!r}")
            object.__setattr__(self, key, int(v))
        if self.episode_steps < 1 or self.reward_steps < 0:
            raise ValueError("episode_steps must be >= 1 and reward_steps >= 0")
        for key in ("timestep", "slider_range"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
                raise ValueError(f"{key} must be a positive number, got {v!r}")
            object.__setattr__(self, key, float(v))
        for key in ("no_reset", "observe_time"):
            if not isinstance(getattr(self, key), bool):
                raise ValueError(f"{key} must be true or false, got {getattr(self, key)!r}")

    @classmethod
    def from_config(cls, node: Mapping[str, Any]) -> EnvSettings:
        """From an env node; ``id`` is gym's and ignored, ``observe_time`` may be absent
        (runs recorded before the key existed observed no time)."""
        node = {k: v for k, v in dict(node).items() if k != "id"}
        node.setdefault("observe_time", False)
        node.setdefault("disturbance", "none")  # runs before the key had none
        known = {f.name for f in dataclasses.fields(cls)}
        missing, unknown = known - set(node), set(node) - known
        if missing or unknown:
            raise ValueError(
                f"env config: missing {sorted(missing)}, unknown {sorted(unknown)}; "
                f"expected the keys of conf/env/cartpole_swingup.yaml"
            )
        return cls(**node)


def _as_problem(p: ReachAvoidProblem | str | Mapping[str, Any]) -> ReachAvoidProblem:
    if isinstance(p, ReachAvoidProblem):
        return p
    return problem_from_config(problem_config(p) if isinstance(p, str) else dict(p))


def env_problem(
    given: ReachAvoidProblem | str | Mapping[str, Any] | None,
    legacy: str | Mapping[str, Any] | None,
) -> ReachAvoidProblem:
    """The env's problem: the one given, else an old run config's ``env.problem``, else
    :data:`DEFAULT_PROBLEM`."""
    if given is None:
        return _as_problem(legacy if legacy is not None else DEFAULT_PROBLEM)
    problem = _as_problem(given)
    if legacy is not None:
        old = _as_problem(legacy).dynamics.to_config()
        if canonical_dynamics_config(old) != canonical_dynamics_config(
            problem.dynamics.to_config()
        ):
            raise ValueError(
                "the env config's problem (env.problem, from an older run config) and the "
                f"problem given have different dynamics: {old} vs {problem.dynamics.to_config()}"
            )
    return problem


def wrap_angle(th: float) -> float:
    """``theta`` on ``[-pi, pi)``."""
    return (th + math.pi) % TWO_PI - math.pi


class CartpoleSwingupEnv(gym.Env):
    """Swing-up on the modified cartpole; keyword arguments override the env config.

    ``problem`` is the reach-avoid problem whose dynamics, target and failure set the env
    simulates and scores: a :class:`~deepra.problem.ReachAvoidProblem` (what the apps pass,
    the same object their filter uses), a ``conf/problem/`` name or a plain problem node;
    none gives ``cartpole``. Run configs written before the apps passed it kept a
    ``problem`` key in the env node; it is still read when no ``problem`` is given, and
    refused when it names other dynamics than the one given.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 100}

    def __init__(
        self,
        config: EnvSettings | str | Mapping[str, Any] = "cartpole_swingup",
        *,
        problem: ReachAvoidProblem | str | Mapping[str, Any] | None = None,
        timestep: float | None = None,
        slider_range: float | None = None,
        episode_steps: int | None = None,
        reward_steps: int | None = None,
        start: str | None = None,
        no_reset: bool | None = None,
        observe_time: bool | None = None,
        disturbance: str | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 360,
        draw_regions: bool = True,
    ) -> None:
        given = dict(
            timestep=timestep,
            slider_range=slider_range,
            episode_steps=episode_steps,
            reward_steps=reward_steps,
            start=start,
            no_reset=no_reset,
            observe_time=observe_time,
            disturbance=disturbance,
        )
        legacy = None
        if not isinstance(config, EnvSettings):
            node = dict(env_config(config) if isinstance(config, str) else config)
            legacy = node.pop("problem", None)
            config = EnvSettings.from_config(node)
        cfg = dataclasses.replace(config, **{k: v for k, v in given.items() if v is not None})
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']}")
        self.settings = cfg
        self.render_mode = render_mode
        self._size = (int(height), int(width))
        self.draw_regions = draw_regions
        self._regions = None  # computed at the first render

        self.problem: ReachAvoidProblem = env_problem(problem, legacy)
        # The MJCF is built from the problem's own CartPole: one set of numbers for both.
        self.params = CartPoleParams.from_dynamics(
            self.problem.dynamics, timestep=cfg.timestep, slider_range=cfg.slider_range
        )
        self.model = self.params.build()
        self.data = mujoco.MjData(self.model)
        self._l = compile_set(self.problem.target) if self.problem.target is not None else None
        self._s_fail = compile_set(self.problem.failure)
        self.start = cfg.start
        self._target_box = (
            self._start_box((self.problem.config or {}).get("grid"))
            if self.start == "target"
            else None
        )

        self.dt = self.params.timestep
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.dt)}
        self.episode_steps = cfg.episode_steps
        self.reward_steps = cfg.reward_steps
        self.no_reset = cfg.no_reset
        self.observe_time = cfg.observe_time
        self.disturbance = cfg.disturbance
        self._grad_fn: GradFn | None = None  # adversarial: grad V(x, time to go)

        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        hi = np.array([np.inf, 1.0, 1.0, np.inf, np.inf] + [1.0, 1.0] * self.observe_time)
        hi = hi.astype(np.float32)
        self.observation_space = gym.spaces.Box(-hi, hi, dtype=np.float32)

        self._steps = 0
        self._reward_10s = 0.0
        self._z: tuple[float, float, float, float] | None = None  # None: never reset
        self.forced_resets = 0
        self._renderer: mujoco.Renderer | None = None

    # --- start states ---------------------------------------------------------------
    def _start_box(self, grid: Mapping[str, Any] | None) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the uniform start: the target box, grid bounds where it is unbounded."""
        t = self.problem.target
        if t is None:
            raise ValueError("start 'target' needs a problem with a target set")
        if not isinstance(t, Box):
            raise ValueError(f"start 'target' needs a box target, got {type(t).__name__}")
        glo = (grid or {}).get("lo", [None] * 4)
        ghi = (grid or {}).get("hi", [None] * 4)
        lo = [a if a is not None else g for a, g in zip(t.lo, glo, strict=True)]
        hi = [a if a is not None else g for a, g in zip(t.hi, ghi, strict=True)]
        if any(v is None for v in lo + hi):
            raise ValueError("the target box is unbounded in a coordinate the grid does not bound")
        lo, hi = np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
        r = self.params.slider_range
        if lo[0] < -r or hi[0] > r:
            raise ValueError(f"the target's x range [{lo[0]}, {hi[0]}] leaves the rail +-{r}")
        return lo, hi

    def _sample_start(self) -> tuple[float, float, float, float]:
        rng = self.np_random
        if self.start == "hanging":  # dm_control's swing-up: centred, hanging, tiny noise
            x, th, xd, thd = 0.01 * rng.standard_normal(4)
            th += math.pi
        else:
            x, th, xd, thd = rng.uniform(*self._target_box)
        return float(x), wrap_angle(float(th)), float(xd), float(thd)

    def check_state(self, z: Any) -> tuple[float, float, float, float]:
        """A valid start state ``[x, theta, xdot, thetadot]``: finite, cart on the rail."""
        arr = np.asarray(z, dtype=np.float64)
        if arr.shape != (4,):
            raise ValueError(f"state must be [x, theta, xdot, thetadot], got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"state must be finite, got {arr.tolist()}")
        r = self.params.slider_range
        if abs(arr[0]) > r:
            raise ValueError(f"state x = {arr[0]} is off the rail [-{r}, {r}]")
        x, th, xd, thd = arr.tolist()
        return x, wrap_angle(th), xd, thd

    @property
    def state(self) -> np.ndarray:
        """The physical state ``[x, theta, xdot, thetadot]`` (theta wrapped), for filters."""
        if self._z is None:
            raise RuntimeError("call reset() before reading the state")
        return np.array(self._z)

    @property
    def time_to_go(self) -> float:
        """Seconds left until the episode's deadline (``tau = -t``)."""
        return (self.episode_steps - self._steps) * self.dt

    # --- snapshots (checkpoints of training runs) -------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue this episode exactly: MuJoCo's full integration
        state, the episode counters and the env's random generator (plain, picklable data)."""
        if self._z is None:
            raise RuntimeError("call reset() before taking a snapshot")
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        sim = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, sim, spec)
        return {
            "mujoco": sim,
            "steps": self._steps,
            "reward_10s": self._reward_10s,
            "z": list(self._z),
            "forced_resets": self.forced_resets,
            "np_random": self.np_random.bit_generator.state,
        }

    def set_state(self, snap: Mapping[str, Any]) -> None:
        """Continue from a :meth:`get_state` snapshot (the next step is the one that
        followed it)."""
        try:
            sim = np.asarray(snap["mujoco"], dtype=np.float64)
            steps, reward_10s = int(snap["steps"]), float(snap["reward_10s"])
            z = self.check_state(snap["z"])
            forced, rng = int(snap["forced_resets"]), snap["np_random"]
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"not a cartpole env snapshot: {e!r}") from None
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        if sim.shape != (mujoco.mj_stateSize(self.model, spec),):
            raise ValueError(f"env snapshot has a MuJoCo state of shape {sim.shape}")
        if self._z is None:
            self.reset()  # allocates the episode state; everything is overwritten below
        mujoco.mj_setState(self.model, self.data, sim, spec)
        mujoco.mj_forward(self.model, self.data)
        self._steps, self._reward_10s, self._z = steps, reward_10s, z
        self.forced_resets = forced
        self._bad = sum(self.data.warning[w].number for w in _BAD)  # as reset() counts them
        self.np_random.bit_generator.state = rng

    # --- gymnasium API ----------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: at ``options["state"]`` if given; in no-reset mode where the
        last one ended (a state off the rail forces a real reset, counted in
        ``info["forced_resets"]``); otherwise a fresh start. A seed always starts fresh."""
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"state"}
        if unknown:
            raise ValueError(f"unknown reset option(s) {sorted(unknown)}; known: ['state']")
        if options.get("state") is not None:
            z, kind = self.check_state(options["state"]), "given"
            for name, v in (("xdot", z[2]), ("thetadot", z[3])):
                if abs(v) > MAX_START_SPEED:
                    raise ValueError(
                        f"state {name} = {v} is beyond the start-speed bound "
                        f"+-{MAX_START_SPEED:g} (the cartpole problems' velocity failure "
                        "bound; MuJoCo cannot integrate much faster starts)"
                    )
        elif self.no_reset and seed is None and self._z is not None:
            try:
                z, kind = self.check_state(self._z), "continued"
            except ValueError:
                self.forced_resets += 1
                z, kind = self._sample_start(), "forced"
        else:
            z, kind = self._sample_start(), "fresh"

        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = z[:2]
        d.qvel[:] = z[2:]
        mujoco.mj_forward(self.model, d)
        self._bad = sum(d.warning[w].number for w in _BAD)
        self._steps, self._reward_10s, self._z = 0, 0.0, z
        info = self._info(z)
        info["reset_kind"] = kind
        return self._obs(z), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._z is None:
            raise RuntimeError("call reset() before step()")
        if self._steps >= self.episode_steps:  # gymnasium: a truncated episode needs a reset
            raise RuntimeError(
                f"the episode was truncated at its deadline ({self.episode_steps} steps); "
                "call reset() before step()"
            )
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (1,):
            raise ValueError(f"action must have shape (1,), got {a.shape}")
        u = float(a[0])
        if not math.isfinite(u):
            raise ValueError(f"action must be finite, got {u}")
        clipped = u > 1.0 or u < -1.0
        if clipped:
            u = 1.0 if u > 1.0 else -1.0

        d = self.data
        d.ctrl[0] = u
        w = self._disturb(d)
        bad = sum(d.warning[w].number for w in _BAD)
        if bad != self._bad:
            raise RuntimeError(f"MuJoCo reported an unstable state after {self._steps} steps")
        x, th = d.qpos.tolist()
        xd, thd = d.qvel.tolist()
        z = (x, wrap_angle(th), xd, thd)
        self._z = z

        reward = swingup_reward(x, math.cos(th), thd, u)
        if self._steps < self.reward_steps:
            self._reward_10s += reward
        self._steps += 1
        info = self._info(z)
        info["action_clipped"] = clipped
        info["disturbance"] = w.tolist()
        truncated = self._steps >= self.episode_steps
        return self._obs(z), reward, False, truncated, info

    def set_adversary(self, grad_fn: GradFn | None) -> None:
        """``grad_fn(x, time_to_go) -> grad V`` of the value whose worst case
        ``disturbance: adversarial`` applies (the Hamiltonian's ``d*``)."""
        self._grad_fn = grad_fn

    def _disturb(self, d: mujoco.MjData) -> np.ndarray:
        """One control step under this env's disturbance; the ``d`` applied."""
        grad = None
        if self.disturbance == "adversarial":
            if self._grad_fn is None:
                raise RuntimeError(
                    "disturbance 'adversarial' needs the value it attacks: call "
                    "env.set_adversary(grad_fn) first"
                )
            grad = np.asarray(self._grad_fn(np.array(self._z), self.time_to_go), dtype=np.float64)
        return control_step(
            self.disturbance, self.model, d, self.problem.dynamics, self.np_random, grad
        )

    def _obs(self, z: Sequence[float]) -> np.ndarray:
        x, th, xd, thd = z
        obs = [x, math.cos(th), math.sin(th), xd, thd]
        if self.observe_time:
            # A reach-avoid filter acts differently at the same state as the deadline nears,
            # so without the time the filtered environment is not Markov for the agent. The
            # phase is periodic: the obs at truncation (tau = 0) equals a fresh episode's
            # (tau = T), which is what the bootstrapped truncation assumes comes next.
            phase = TWO_PI * self._steps / self.episode_steps
            obs += [math.cos(phase), math.sin(phase)]
        return np.array(obs, dtype=np.float32)

    def _info(self, z: tuple[float, float, float, float]) -> dict[str, Any]:
        g = self.problem.scalar_safety(self._s_fail(z))
        lv = self._l(z) if self._l is not None else -math.inf
        return {
            "z": np.array(z),
            "l": lv,
            "g": g,
            "in_target": lv >= 0,
            "unsafe": g < 0,
            "time_to_go": self.time_to_go,
            "steps": self._steps,
            "reward_first_10s": self._reward_10s,
            "forced_resets": self.forced_resets,
        }

    # --- rendering ----------------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        """An RGB frame from the fixed side camera, target (green) and failure (red) regions
        drawn in (see :mod:`deepra.envs.regions`). Needs a GL backend: MUJOCO_GL=egl or osmesa."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        if self._renderer is None:
            h, w = self._size
            self._renderer = mujoco.Renderer(self.model, height=h, width=w)
        self._renderer.update_scene(self.data, camera="fixed")
        if self.draw_regions:
            self._tint_cart(self._renderer.scene)
            if self._regions is None:
                from deepra.envs.regions import Regions

                self._regions = Regions.from_env(self)
            self._regions.draw(
                self._renderer.scene, float(self.data.qpos[0]), self.params.pole_length
            )
        return self._renderer.render()

    def _tint_cart(self, scene: mujoco.MjvScene) -> None:
        """Cart red in the failure set, green in the target, as in the paper's Fig. 1."""
        info = self._info(self._z) if self._z is not None else {}
        if info.get("unsafe"):
            rgba = (0.9, 0.15, 0.1, 1.0)
        elif info.get("in_target"):
            rgba = (0.15, 0.8, 0.25, 1.0)
        else:
            return
        gid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "cart")
        for i in range(scene.ngeom):  # the material's colour is baked into the scene geom
            g = scene.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid == gid:
                g.rgba[:] = rgba

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
