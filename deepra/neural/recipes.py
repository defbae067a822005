"""Named training recipes: every setting of a run, in code, so a pip-installed deepra can
train without the repository's ``conf/``.

:func:`deepra.neural.settings.recipe` (``name, **overrides``) gives a ``NeuralConfig``; the YAML
files of ``conf/neural/`` select a preset (``defaults: [preset_<name>]``, registered with
Hydra's ConfigStore here) and override it, so both routes read the same numbers.

The presets (measurements in ``docs/neural.md``):

* ``deepreach_exact``: DeepReach's network and schedule (3 x 512 SIREN, omega_0 30, 65,000
  points, lr 2e-5, 100k iterations, L1) with periodic coordinates as sin/cos features and the
  terminal condition exact by construction. Sized for a GPU.
* ``deepreach``: DeepReach as published: angles scaled by 1.2 pi, a free network with the
  adaptive boundary loss.
* ``small``: 3 x 64 SIREN with the boundary loss, 6,000 iterations of 1,000 points (about
  half a minute on one core for a 2-D problem; IoU 0.98 on the double integrator).
* ``backup``: the one-step dynamic-programming backup loss on a 4 x 128 SIREN with the exact
  terminal condition, 40,000 iterations of 4,000 points (the paper's cartpole on one core).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

_DEEPREACH_EXACT: dict[str, Any] = {
    "model": {
        "width": 512,
        "depth": 3,
        "omega_0": 30.0,
        "init": "deepreach",
        "input": "features",
        "angle_margin": 1.2,
        "boundary": "construction",
        "terminal_decay": None,
        "output_scale": 1.0,
        "value_cap": None,
        "squash": None,
        "input_stretch": None,
        "target_scale": None,
        "failure_bound": False,
        "time_stretch": None,
        "fourier_features": 0,
        "fourier_scale": 1.0,
    },
    "loss": {
        "kind": "residual",
        "backup_dt": 0.1,
        "target_every": 200,
        "backup_control": "vertices",
        "pessimistic": False,
        "norm": "l1",
        "boundary_weight": 1.0,
        "adaptive_weight": True,
        "adaptive_every": 10,
        "adaptive_momentum": 0.9,
        "max_boundary_weight": 1.0e4,
        "derivatives": "autograd",
        "causal_eps": 0.0,
        "causal_bins": 16,
        "level_eps": 0.0,
        "teacher_tau": 0.0,
    },
    "sampling": {
        "batch_size": 65000,
        "terminal_share": 0.02,
        "near_target_share": 0.0,
        "near_target_margin": 1.0,
        "near_failure_share": 0.0,
        "near_failure_band": 0.1,
        "near_failure_pool": 4,
        "time_power": 1.0,
        "near_level_share": 0.0,
        "near_level_pool": 4,
        "error_share": 0.0,
        "error_pool": 8,
        "error_every": 100,
        "error_power": 2.0,
    },
    "curriculum": {
        "pretrain_iterations": 2000,
        "widen_iterations": None,
        "distill_iterations": 0,
        "distill_grid": None,
    },
    "optim": {
        "lr": 2.0e-5,
        "lr_final": 2.0e-5,
        "schedule": "constant",
        "betas": [0.9, 0.999],
        "grad_clip": None,
        "refine_lr": None,
    },
    "train": {
        "iterations": 100000,
        "seed": 0,
        "device": "auto",
        "dtype": "float32",
        "threads": None,
        "checkpoint_every": 1000,
        "log_every": 100,
        "eval_every": 2000,
        "image_every": 10000,
        "progress": True,
        "tensorboard": True,
        "compile": False,
        "init_from": None,
    },
}


def merge(base: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``overrides`` merged in, section by section; a key may be dotted
    (``"model.width"``). Unknown keys are kept, for the config's own check to name them."""
    out = copy.deepcopy(dict(base))
    for key, value in overrides.items():
        head, _, rest = str(key).partition(".")
        if rest:
            value, key = {rest: value}, head
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


_SMALL = merge(
    _DEEPREACH_EXACT,
    {
        "model": {"width": 64, "omega_0": 10.0, "boundary": "loss"},
        "sampling": {"batch_size": 1000, "terminal_share": 0.1, "near_target_share": 0.1},
        "curriculum": {"pretrain_iterations": 500, "widen_iterations": 2000},
        "optim": {"lr": 2.0e-3, "lr_final": 1.0e-5, "schedule": "cosine"},
        "train": {"iterations": 6000, "log_every": 50, "eval_every": 1000, "image_every": 3000},
    },
)

_BACKUP = merge(
    _SMALL,
    {
        # depth 4: the representation study's choice (experiments/results/neural/
        # representation/: fitted to the truth at equal wall time, 4 x 128 beats 3 x 128,
        # 3 x 256, 5 and 6 layers tie or lose)
        "model": {"width": 128, "depth": 4, "boundary": "construction", "terminal_decay": 0.1},
        "loss": {"kind": "backup", "backup_dt": 0.1, "target_every": 360},
        "sampling": {
            "batch_size": 4000,
            "near_target_share": 0.2,
            "near_target_margin": 3.0,
        },
        "curriculum": {"widen_iterations": 36000},
        "train": {"iterations": 40000, "threads": 1, "eval_every": 4000},
    },
)

# the multi-fidelity warm start on the paper's cartpole: distil a 31^4 grid solve of the same
# problem (its axes as the problem's grid: stretched velocities on cartpole_resolved), then
# refine with the backup loss from a tenth of the learning rate, the teacher's labels kept
# for the last 2 s before the deadline, where the backup loses the thin sets
_MULTIFIDELITY = merge(
    _BACKUP,
    {
        "loss": {"teacher_tau": 2.0},
        "curriculum": {
            "distill_iterations": 9000,
            "distill_grid": [31, 31, 31, 31],
            "pretrain_iterations": 0,
            "widen_iterations": 1,
        },
        "optim": {"refine_lr": 1.0e-4},
        "train": {"iterations": 18000},
    },
)

PRESETS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {
        "deepreach_exact": _DEEPREACH_EXACT,
        "deepreach": merge(_DEEPREACH_EXACT, {"model": {"input": "raw", "boundary": "loss"}}),
        "small": _SMALL,
        "backup": _BACKUP,
        "multifidelity": _MULTIFIDELITY,
    }
)


def preset(name: str) -> dict[str, Any]:
    """A copy of the preset ``name`` as plain data (the whole ``neural`` node)."""
    if name not in PRESETS:
        raise ValueError(f"unknown recipe {name!r}; presets: {sorted(PRESETS)}")
    return copy.deepcopy(dict(PRESETS[name]))


def register_with_hydra() -> None:
    """Each preset as ``neural/preset_<name>`` in Hydra's ConfigStore (idempotent), for the
    YAML files of ``conf/neural/`` to select."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for name, node in PRESETS.items():
        cs.store(group="neural", name=f"preset_{name}", node=copy.deepcopy(dict(node)))


register_with_hydra()
