"""How close a learned value function is to a truth (a grid solution or an analytic ``V``).

Everything goes through :class:`~deepra.value.ValueFunction` ``.value``, so any pair of value
functions can be compared: on sampled states (:func:`compare_on_states`) or on the dense 2-D
slice lattices of the figures (:func:`compare_on_slice`). Per time:

* ``mse``: mean of ``(V_learned - V_true)^2``;
* ``iou``: Jaccard index of the safe sets ``{V >= 0}`` (1 when both are empty);
* ``false_safe``: share of *all* evaluated points with ``V_learned >= 0 > V_true`` (the
  dangerous error: the filter would trust an unsafe state);
* ``false_unsafe``: share of all points with ``V_learned < 0 <= V_true`` (conservatism).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import Tensor

from deepra.neural.model import squash
from deepra.plotting import slice_values
from deepra.value import ValueFunction

METRICS = ("mse", "iou", "false_safe", "false_unsafe")


def set_metrics(
    learned: Tensor, truth: Tensor, squash_c: float | None = None, comparable: bool = True
) -> dict[str, float]:
    """The four metrics of two value arrays of the same shape. A network that learned the
    squashed value (``squash_c``, see :func:`deepra.neural.model.squash`) is compared in MSE
    with the squashed truth; the set metrics do not depend on it. ``comparable=False`` (a
    network trained on a rescaled target, whose values are another function with the same
    zero level set) gives ``mse = nan``."""
    if learned.shape != truth.shape:
        raise ValueError(
            f"value arrays differ in shape: {tuple(learned.shape)} vs {tuple(truth.shape)}"
        )
    a, b = learned.to(torch.float64), squash(truth.to(torch.float64), squash_c)
    n = max(a.numel(), 1)
    sa, sb = a >= 0, b >= 0
    union = int((sa | sb).sum())
    return {
        "mse": (float((a - b).square().mean()) if a.numel() else 0.0) if comparable else math.nan,
        "iou": float((sa & sb).sum()) / union if union else 1.0,
        "false_safe": float((sa & ~sb).sum()) / n,
        "false_unsafe": float((~sa & sb).sum()) / n,
    }


def value_map(learned: ValueFunction) -> dict[str, Any]:
    """How ``learned``'s values relate to a truth's: the ``squash_c`` and ``comparable``
    arguments of :func:`set_metrics`."""
    return {
        "squash_c": getattr(learned, "squash", None),
        "comparable": getattr(learned, "target_scale", None) is None,
    }


def sample_states(
    lo: Sequence[float], hi: Sequence[float], n: int, seed: int, dtype: torch.dtype = torch.float64
) -> Tensor:
    """``n`` states uniform in the box, from their own generator (so evaluating never
    disturbs a training run's random stream)."""
    gen = torch.Generator().manual_seed(int(seed))
    lo_t = torch.as_tensor(lo, dtype=dtype)
    hi_t = torch.as_tensor(hi, dtype=dtype)
    return lo_t + (hi_t - lo_t) * torch.rand(int(n), lo_t.numel(), generator=gen, dtype=dtype)


def compare_on_states(
    learned: ValueFunction,
    truth: ValueFunction,
    states: Tensor,
    times: Sequence[float],
) -> dict[str, dict[str, float]]:
    """Metrics per time (keys ``f"{t:g}"``) on the given states."""
    out = {}
    with torch.no_grad():
        for t in times:
            a = learned.value(states, float(t)).detach().cpu()
            b = truth.value(states, float(t)).detach().cpu()
            out[f"{float(t):g}"] = set_metrics(a, b, **value_map(learned))
    return out


def compare_on_slice(
    learned: ValueFunction,
    truth: ValueFunction,
    times: Sequence[float],
    dims: Sequence[int | str],
    fixed: Mapping[int | str, float] | None,
    bounds: Sequence[Sequence[float]],
    resolution: int,
    problem: Any = None,
) -> tuple[dict[str, dict[str, float]], Any, Any]:
    """Metrics per time on a dense 2-D slice; also returns both ``SliceData`` (for figures)."""
    da = slice_values(learned, times, dims, fixed, bounds, resolution, problem)
    db = slice_values(truth, times, dims, fixed, bounds, resolution, problem)
    out = {
        f"{t:g}": set_metrics(va, vb, **value_map(learned))
        for t, va, vb in zip(da.times, da.values, db.values, strict=True)
    }
    return out, da, db


def mean_over_times(per_time: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """Each metric averaged over the evaluated times."""
    if not per_time:
        return {}
    return {m: sum(v[m] for v in per_time.values()) / len(per_time) for m in METRICS}


def draw_comparison(learned_slice: Any, truth_slice: Any | None, title: str) -> Any:
    """Learned ``{V >= 0}`` (filled) and zero contour vs the truth's zero contour (dashed),
    one panel per time, with the target and failure sets; a matplotlib ``Figure``."""
    import math

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from deepra.plotting import state_label

    d = learned_slice
    X, Y = torch.meshgrid(d.axis0, d.axis1, indexing="ij")
    X, Y = X.numpy(), Y.numpy()
    n = len(d.times)
    ncols = min(n, 4)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(3.2 * ncols + 0.4, 3.0 * nrows + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False)
    for k, t in enumerate(d.times):
        ax = axes[k // ncols][k % ncols]
        v = d.values[k].numpy()
        if v.max() >= 0:
            ax.contourf(X, Y, v, levels=[0.0, float(v.max()) + 1.0], colors=["#9ecae1"])
            if v.min() < 0:
                ax.contour(X, Y, v, levels=[0.0], colors=["#08519c"], linewidths=1.4)
        if truth_slice is not None:
            w = truth_slice.values[k].numpy()
            if w.min() < 0 <= w.max():
                ax.contour(X, Y, w, levels=[0.0], colors=["k"], linewidths=1.2, linestyles="--")
        if d.target is not None and d.target.min() < 0 <= d.target.max():
            ax.contour(X, Y, d.target.numpy(), levels=[0.0], colors=["#1b9e3a"], linewidths=1.2)
        if d.safety is not None and d.safety.min() < 0 <= d.safety.max():
            ax.contour(X, Y, d.safety.numpy(), levels=[0.0], colors=["#d62728"], linewidths=1.0)
        ax.set_title(f"$t = {t:g}$ s", fontsize=10)
        if k % ncols == 0:
            ax.set_ylabel(state_label(d.names[1]))
        if k // ncols == nrows - 1:
            ax.set_xlabel(state_label(d.names[0]))
    for k in range(n, nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    fig.suptitle(
        title + "  (blue: learned V >= 0; dashed: truth V = 0; green: target; red: failure)",
        fontsize=9,
    )
    return fig


def figure_to_array(fig: Any) -> Any:
    """An ``(H, W, 3)`` uint8 image of a figure (for TensorBoard), without pyplot."""
    import numpy as np

    canvas = fig.canvas
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


class Evaluator:
    """Fixed evaluation states and slices, with the truth's values computed once.

    ``metrics(learned)`` gives flat scalars ``states/<metric>/t=<t>``, ``states/<metric>/mean``
    and the same under ``slice/`` (empty without a truth); ``figure(learned)`` draws the
    learned zero level sets over the truth's on the slice.
    """

    def __init__(
        self,
        truth: ValueFunction | None,
        problem: Any,
        lo: Sequence[float],
        hi: Sequence[float],
        times: Sequence[float],
        n_states: int,
        seed: int,
        dims: Sequence[int | str],
        fixed: Mapping[int | str, float] | None,
        bounds: Sequence[Sequence[float]],
        resolution: int,
    ) -> None:
        self.truth, self.problem = truth, problem
        self.lo, self.hi = [float(v) for v in lo], [float(v) for v in hi]
        self.times = [float(t) for t in times]
        self.slice_args = (dims, fixed, bounds, int(resolution))
        self.states = sample_states(lo, hi, n_states, seed)
        self.truth_states: dict[float, Tensor] = {}
        self.truth_slice = None
        if truth is not None:
            with torch.no_grad():
                for t in self.times:
                    self.truth_states[t] = truth.value(self.states, t).detach().cpu()
            self.truth_slice = slice_values(
                truth, self.times, dims, fixed, bounds, resolution, problem
            )

    def per_time(self, learned: ValueFunction) -> dict[str, dict[str, dict[str, float]]]:
        """``{"states": {t: metrics}, "slice": {t: metrics}}``."""
        if self.truth is None:
            return {}
        c = value_map(learned)
        with torch.no_grad():
            on_states = {
                f"{t:g}": set_metrics(learned.value(self.states, t).detach().cpu(), ref, **c)
                for t, ref in self.truth_states.items()
            }
        d = self._learned_slice(learned)
        on_slice = {
            f"{t:g}": set_metrics(va, vb, **c)
            for t, va, vb in zip(d.times, d.values, self.truth_slice.values, strict=True)
        }
        return {"states": on_states, "slice": on_slice}

    def metrics(self, learned: ValueFunction) -> dict[str, float]:
        out = {}
        for where, per_time in self.per_time(learned).items():
            for t, ms in per_time.items():
                for m, v in ms.items():
                    out[f"{where}/{m}/t={t}"] = v
            for m, v in mean_over_times(per_time).items():
                out[f"{where}/{m}/mean"] = v
        return out

    def _learned_slice(self, learned: ValueFunction) -> Any:
        dims, fixed, bounds, res = self.slice_args
        return slice_values(learned, self.times, dims, fixed, bounds, res, self.problem)

    def figure(self, learned: ValueFunction, title: str = "") -> Any:
        return draw_comparison(self._learned_slice(learned), self.truth_slice, title)


TRUTH_KEYS = {"source", "path"}
TRUTH_SOURCES = ("grid", "file", "none")


def load_truth(
    truth_cfg: Mapping[str, Any],
    problem_cfg: Mapping[str, Any],
    solver_cfg: Mapping[str, Any],
    n_times: int,
    cache_dir: Any,
    progress: bool,
    dense_end: Mapping[str, Any] | None = None,
) -> tuple[ValueFunction | None, str]:
    """The reference value function a config names, and a description of where it came from.

    ``source: grid`` solves the problem on its own grid (cached by ``solve_cached``, so it is
    shared with ``experiments/solve_grid.py`` for the same settings); ``file`` loads a grid
    artifact and checks it was solved for this problem; ``none`` gives ``None``.
    """
    from dataclasses import fields

    from deepra.grid.grid import Grid
    from deepra.grid.io import load, solve_to_deadline
    from deepra.grid.solver import SolverSettings
    from deepra.problem import problem_from_config

    truth_cfg = dict(truth_cfg)
    unknown = set(truth_cfg) - TRUTH_KEYS
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} in truth; known: {sorted(TRUTH_KEYS)}")
    source = truth_cfg.get("source")
    if source not in TRUTH_SOURCES:
        raise ValueError(f"unknown truth source {source!r}; expected one of {TRUTH_SOURCES}")
    if source == "none":
        return None, "none"
    if source == "file":
        if not truth_cfg.get("path"):
            raise ValueError("truth.source=file needs truth.path (a grid-value artifact)")
        return load(truth_cfg["path"], expect_problem=problem_cfg), str(truth_cfg["path"])
    known = {f.name for f in fields(SolverSettings)}
    unknown = set(solver_cfg) - known
    if unknown:
        raise ValueError(f"unknown key(s) {sorted(unknown)} in solver; known: {sorted(known)}")
    problem = problem_from_config(problem_cfg)
    grid = Grid.from_config(problem_cfg["grid"], problem.dynamics.periodic_dims)
    value, path, _ = solve_to_deadline(
        problem,
        grid,
        n_times,
        dense_end,
        SolverSettings(**dict(solver_cfg)),
        cache_dir,
        progress=progress,
    )
    return value, str(path)


def truth_and_evaluator(
    app_cfg: Mapping[str, Any], problem: Any, cache_dir: Any, progress: bool
) -> tuple[ValueFunction | None, str, Evaluator]:
    """:func:`load_truth` and :func:`evaluator_from_config` from one app config (its
    ``truth``, ``problem``, ``solver``, ``n_times``, ``eval`` and ``figure`` nodes), as
    ``train_value`` and ``evaluate_value`` both need them."""
    pcfg = app_cfg["problem"]
    truth, truth_from = load_truth(
        app_cfg["truth"],
        pcfg,
        app_cfg["solver"],
        app_cfg["n_times"],
        cache_dir,
        progress,
        app_cfg.get("dense_end"),
    )
    evaluator = evaluator_from_config(truth, problem, pcfg, app_cfg["eval"], app_cfg["figure"])
    return truth, truth_from, evaluator


EVAL_KEYS = {"states", "seed", "times"}
FIGURE_KEYS = {"dims", "fixed", "slice_times", "resolution", "bounds"}


def evaluator_from_config(
    truth: ValueFunction | None,
    problem: Any,
    problem_cfg: Mapping[str, Any],
    eval_cfg: Mapping[str, Any],
    figure_cfg: Mapping[str, Any],
) -> Evaluator:
    """An :class:`Evaluator` from the ``eval`` and ``figure`` config nodes.

    Metric (and image) times are ``eval.times``, or ``figure.slice_times`` when null; the
    slice is ``figure.dims`` / ``figure.fixed`` over ``figure.bounds`` (default: the grid's
    extent of those dims) at ``figure.resolution`` points per axis.
    """
    from deepra.neural.value import normalisation_bounds
    from deepra.plotting import resolve_dim
    from deepra.sets import parse_number

    eval_cfg, figure_cfg = dict(eval_cfg), dict(figure_cfg)
    for cfg, known, where in ((eval_cfg, EVAL_KEYS, "eval"), (figure_cfg, FIGURE_KEYS, "figure")):
        unknown = set(cfg) - known
        if unknown:
            raise ValueError(f"unknown key(s) {sorted(unknown)} in {where}; known: {sorted(known)}")
    times = eval_cfg.get("times")
    if times is None:
        times = figure_cfg["slice_times"]
    times = [float(t) for t in times]
    bad = [t for t in times if not -problem.horizon - 1e-9 <= t <= 1e-9]
    if bad or not times:
        raise ValueError(
            f"evaluation times {times} must be non-empty and lie in [-{problem.horizon:g}, 0]"
        )
    lo, hi = normalisation_bounds(problem_cfg)
    names = problem.dynamics.state_names
    dims = [resolve_dim(d, names) for d in figure_cfg["dims"]]
    bounds = figure_cfg.get("bounds")
    if bounds is None:
        bounds = [[lo[d], hi[d]] for d in dims]
    else:
        if len(bounds) != 2 or any(len(b) != 2 for b in bounds):
            raise ValueError(f"figure.bounds must be [[lo0, hi0], [lo1, hi1]], got {bounds!r}")
        bounds = [[parse_number(v) for v in b] for b in bounds]
    return Evaluator(
        truth,
        problem,
        lo,
        hi,
        times,
        int(eval_cfg["states"]),
        int(eval_cfg["seed"]),
        dims,
        figure_cfg.get("fixed") or {},
        bounds,
        int(figure_cfg["resolution"]),
    )
