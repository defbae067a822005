"""Figures of value functions: zero level sets on 2-D slices (the paper's Fig. 2).

Everything here goes through the :class:`~deepra.value.ValueFunction` interface
(``value_fn.value(x, t)`` on a dense mesh of states), so a grid solution and a learned
value function are drawn the same way.

matplotlib is imported lazily; set ``MPLBACKEND=Agg`` (the Makefile does) on a headless
machine, or rely on :func:`plot_zero_level_sets` selecting a non-interactive canvas.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from deepra.value import ValueFunction

# Axis labels and units of the state names used by the bundled dynamics.
LABELS: dict[str, tuple[str, str]] = {
    "x": (r"$x$", "m"),
    "theta": (r"$\theta$", "rad"),
    "xdot": (r"$\dot{x}$", "m/s"),
    "thetadot": (r"$\dot{\theta}$", "rad/s"),
    "v": (r"$v$", "m/s"),
}


@dataclass(frozen=True)
class SliceData:
    """A dense 2-D slice: mesh axes ``(n0,)``, ``(n1,)`` and ``V`` per time, ``(n_t, n0, n1)``."""

    times: tuple[float, ...]
    dims: tuple[int, int]
    state_names: tuple[str, ...]
    fixed: dict[int, float]
    axis0: Tensor
    axis1: Tensor
    values: Tensor
    target: Tensor | None  # l on the slice, (n0, n1); >= 0 in the target
    safety: Tensor | None  # g on the slice, (n0, n1); < 0 in the failure set

    @property
    def names(self) -> tuple[str, str]:
        """Names of the two plotted dims."""
        return self.state_names[self.dims[0]], self.state_names[self.dims[1]]

    def share_nonnegative(self) -> list[float]:
        """Share of the slice's mesh points with ``V >= 0``, per slice time."""
        return [float((v >= 0).double().mean()) for v in self.values]


def state_label(name: str) -> str:
    sym, unit = LABELS.get(name, (name, ""))
    return f"{sym} [{unit}]" if unit else sym


def resolve_dim(key: int | str, names: Sequence[str]) -> int:
    """A state dimension from an index or a state name, with a clear error."""
    n = len(names)
    if isinstance(key, bool):
        raise ValueError(f"state dim must be an index or a name, got {key!r}")
    if isinstance(key, int) or (isinstance(key, str) and key.lstrip("-").isdigit()):
        i = int(key)
        if not 0 <= i < n:
            raise ValueError(f"state dim {i} out of range for states [{', '.join(names)}]")
        return i
    if key in names:
        return list(names).index(key)
    raise ValueError(f"unknown state {key!r}; this system's states are [{', '.join(names)}]")


def slice_values(
    value_fn: ValueFunction,
    slice_times: Sequence[float],
    dims: Sequence[int | str] = (0, 1),
    fixed: Mapping[int | str, float] | None = None,
    bounds: Sequence[Sequence[float]] | None = None,
    resolution: int | Sequence[int] = 201,
    problem: Any = None,
    state_names: Sequence[str] | None = None,
    batch_size: int = 65536,
) -> SliceData:
    """Evaluate ``V`` (and the problem's ``l`` and ``g``) on a dense 2-D slice.

    ``dims`` are the two plotted state dims, ``fixed`` the values of the others (missing
    ones are 0). ``bounds`` is ``((lo0, hi0), (lo1, hi1))`` for the plotted dims; by default
    the extent of ``value_fn.grid``. ``problem`` defaults to ``value_fn.problem``.
    """
    n = value_fn.state_dim
    problem = problem if problem is not None else getattr(value_fn, "problem", None)
    if state_names is None:
        dyn = getattr(problem, "dynamics", None)
        state_names = tuple(getattr(dyn, "state_names", ())) or tuple(f"x{i}" for i in range(n))
    state_names = tuple(state_names)
    if len(state_names) != n:
        raise ValueError(f"{len(state_names)} state names for a {n}-D value function")
    if len(dims) != 2:
        raise ValueError(f"a slice plot needs exactly two dims, got {list(dims)}")
    d0, d1 = (resolve_dim(d, state_names) for d in dims)
    if d0 == d1:
        raise ValueError(f"the two plotted dims must differ, got {list(dims)}")
    fixed_idx: dict[int, float] = {}
    for k, v in (fixed or {}).items():
        i = resolve_dim(k, state_names)
        if i in (d0, d1):
            raise ValueError(f"state {state_names[i]!r} is plotted, so it cannot also be fixed")
        fixed_idx[i] = float(v)
    for i in range(n):
        if i not in (d0, d1):
            fixed_idx.setdefault(i, 0.0)

    if bounds is None:
        grid = getattr(value_fn, "grid", None)
        if grid is None:
            raise ValueError(
                "give bounds=((lo0, hi0), (lo1, hi1)) for a value function without a grid"
            )
        bounds = ((grid.lo[d0], grid.hi[d0]), (grid.lo[d1], grid.hi[d1]))
    res = (resolution, resolution) if isinstance(resolution, int) else tuple(resolution)
    if len(res) != 2 or min(res) < 2:
        raise ValueError(f"resolution must be an int >= 2 or a pair of them, got {resolution!r}")
    times = tuple(float(t) for t in slice_times)
    if not times:
        raise ValueError("slice_times is empty")
    horizon = getattr(value_fn, "horizon", None)
    if horizon is not None:
        bad = [t for t in times if t > 1e-9 or t < -horizon - 1e-9]
        if bad:
            raise ValueError(
                f"slice times {bad} lie outside the value function's [-{horizon:g}, 0]"
            )

    a0 = torch.linspace(float(bounds[0][0]), float(bounds[0][1]), res[0], dtype=torch.float64)
    a1 = torch.linspace(float(bounds[1][0]), float(bounds[1][1]), res[1], dtype=torch.float64)
    m0, m1 = torch.meshgrid(a0, a1, indexing="ij")
    states = torch.zeros(*m0.shape, n, dtype=torch.float64)
    states[..., d0], states[..., d1] = m0, m1
    for i, v in fixed_idx.items():
        states[..., i] = v
    flat = states.reshape(-1, n)

    def batched(fn) -> Tensor:
        return torch.cat(
            [fn(flat[s : s + batch_size]) for s in range(0, flat.shape[0], batch_size)]
        ).reshape(m0.shape)

    with torch.no_grad():
        values = torch.stack(
            [
                batched(lambda x, t=t: value_fn.value(x, t).detach().to(torch.float64).cpu())
                for t in times
            ]
        )
        target = safety = None
        if problem is not None:
            safety = batched(lambda x: problem.safety_function(x).to(torch.float64))
            if getattr(problem, "target", None) is not None:
                target = batched(lambda x: problem.target.signed_distance(x).to(torch.float64))
    return SliceData(times, (d0, d1), state_names, fixed_idx, a0, a1, values, target, safety)


def write_slice_csv(data: SliceData, path: str | os.PathLike) -> Path:
    """One row per slice time and mesh point: ``t, <dim0>, <dim1>, V``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    m0, m1 = torch.meshgrid(data.axis0, data.axis1, indexing="ij")
    c0, c1 = m0.reshape(-1).tolist(), m1.reshape(-1).tolist()
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", data.names[0], data.names[1], "V"])
        for t, v in zip(data.times, data.values, strict=True):
            for a, b, val in zip(c0, c1, v.reshape(-1).tolist(), strict=True):
                w.writerow([f"{t:.6g}", f"{a:.6g}", f"{b:.6g}", f"{val:.6g}"])
    return path


def _pi_ticks(ax_set_ticks, ax_set_labels, lo: float, hi: float) -> None:
    """Ticks at multiples of pi/2 for an angle axis."""
    k0, k1 = math.ceil(lo / (math.pi / 2) - 1e-9), math.floor(hi / (math.pi / 2) + 1e-9)
    names = {-4: r"$-2\pi$", -3: r"$-3\pi/2$", -2: r"$-\pi$", -1: r"$-\pi/2$", 0: "0",
             1: r"$\pi/2$", 2: r"$\pi$", 3: r"$3\pi/2$", 4: r"$2\pi$"}  # fmt: skip
    ks = [k for k in range(k0, k1 + 1) if k in names]
    if len(ks) >= 2:
        ax_set_ticks([k * math.pi / 2 for k in ks])
        ax_set_labels([names[k] for k in ks])


def plot_zero_level_sets(
    value_fn: ValueFunction,
    slice_times: Sequence[float],
    fixed: Mapping[int | str, float] | None = None,
    dims: Sequence[int | str] = (0, 1),
    *,
    bounds: Sequence[Sequence[float]] | None = None,
    resolution: int | Sequence[int] = 201,
    problem: Any = None,
    state_names: Sequence[str] | None = None,
    title: str | None = None,
    path: str | os.PathLike | None = None,
    csv_path: str | os.PathLike | None = None,
    dpi: int = 150,
) -> tuple[Any, SliceData]:
    """Filled ``V >= 0`` regions and the ``V = 0`` contour, one panel per slice time.

    The target (``l >= 0``, green outline) and failure set (``g < 0``, red hatching) of the
    problem are drawn on the same slice. Saves the PNG to ``path`` and the sampled data to
    ``csv_path`` (default: ``path`` with ``.csv``) when ``path`` is given. Returns
    ``(figure, slice data)``.
    """
    import matplotlib

    data = slice_values(
        value_fn, slice_times, dims, fixed, bounds, resolution, problem, state_names
    )
    safe_colour, edge_colour = "#9ecae1", "#08519c"
    target_colour, fail_colour = "#1b9e3a", "#d62728"
    with matplotlib.rc_context({"hatch.color": fail_colour, "hatch.linewidth": 0.7}):
        avoid = problem is not None and getattr(problem.mode, "value", None) == "avoid"
        safe_label = (
            r"$V \geq 0$ (stays out of the failure set)"
            if avoid
            else r"$V \geq 0$ (reach base in time, safely)"
        )
        fig = _draw(data, title, safe_label, safe_colour, edge_colour, target_colour, fail_colour)
        if path is not None:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(path, dpi=dpi)
    if path is not None or csv_path is not None:
        write_slice_csv(data, csv_path if csv_path is not None else Path(path).with_suffix(".csv"))
    return fig, data


def _draw(
    data: SliceData,
    title: str | None,
    safe_label: str,
    safe_colour: str,
    edge_colour: str,
    target_colour: str,
    fail_colour: str,
):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    X, Y = torch.meshgrid(data.axis0, data.axis1, indexing="ij")
    X, Y = X.numpy(), Y.numpy()
    n_panels = len(data.times)
    ncols = min(n_panels, 4)
    nrows = math.ceil(n_panels / ncols)
    fig = Figure(figsize=(3.2 * ncols + 0.4, 3.0 * nrows + 1.0), layout="constrained")
    FigureCanvasAgg(fig)  # no pyplot, no GUI backend: works headless
    axes = fig.subplots(nrows, ncols, sharex=True, sharey=True, squeeze=False)

    for k, (t, v) in enumerate(zip(data.times, data.values, strict=True)):
        ax = axes[k // ncols][k % ncols]
        vn = v.numpy()
        share = float((v >= 0).double().mean())
        if vn.max() >= 0:
            ax.contourf(
                X, Y, vn, levels=[0.0, max(float(vn.max()), 0.0) + 1.0], colors=[safe_colour]
            )
            if vn.min() < 0:
                ax.contour(X, Y, vn, levels=[0.0], colors=[edge_colour], linewidths=1.4)
        if data.safety is not None:
            g = data.safety.numpy()
            if g.min() < 0:
                ax.contourf(
                    X, Y, g, levels=[float(g.min()) - 1.0, 0.0], colors="none", hatches=["////"]
                )
                ax.contourf(
                    X, Y, g, levels=[float(g.min()) - 1.0, 0.0], colors=[fail_colour], alpha=0.18
                )
                if g.max() >= 0:
                    ax.contour(X, Y, g, levels=[0.0], colors=[fail_colour], linewidths=1.0)
        if data.target is not None:
            lt = data.target.numpy()
            if lt.max() >= 0:
                ax.contourf(
                    X,
                    Y,
                    lt,
                    levels=[0.0, float(lt.max()) + 1.0],
                    colors=[target_colour],
                    alpha=0.35,
                )
                if lt.min() < 0:
                    ax.contour(X, Y, lt, levels=[0.0], colors=[target_colour], linewidths=1.6)
        ax.set_title(f"$t = {t:g}$ s   ($V \\geq 0$: {100 * share:.0f}%)", fontsize=10)
        ax.set_xlim(float(data.axis0[0]), float(data.axis0[-1]))
        ax.set_ylim(float(data.axis1[0]), float(data.axis1[-1]))
        ax.grid(True, color="0.85", linewidth=0.6)
        ax.set_axisbelow(True)
        if k // ncols == nrows - 1 or k + ncols >= n_panels:
            ax.set_xlabel(state_label(data.names[0]))
        if k % ncols == 0:
            ax.set_ylabel(state_label(data.names[1]))
    for k in range(n_panels, nrows * ncols):
        axes[k // ncols][k % ncols].set_visible(False)
    for j, name in enumerate(data.names):
        if LABELS.get(name, ("", ""))[1] == "rad":
            lo, hi = float((data.axis0, data.axis1)[j][0]), float((data.axis0, data.axis1)[j][-1])
            for ax in axes.flat:
                if j == 0:
                    _pi_ticks(ax.set_xticks, ax.set_xticklabels, lo, hi)
                else:
                    _pi_ticks(ax.set_yticks, ax.set_yticklabels, lo, hi)

    handles = [
        Patch(facecolor=safe_colour, edgecolor=edge_colour, label=safe_label),
        Line2D([], [], color=edge_colour, linewidth=1.4, label=r"$V = 0$"),
    ]
    if data.target is not None:
        handles.append(
            Patch(
                facecolor=target_colour, alpha=0.5, edgecolor=target_colour, label="target (base)"
            )
        )
    if data.safety is not None:
        handles.append(
            Patch(
                facecolor=fail_colour,
                alpha=0.25,
                edgecolor=fail_colour,
                hatch="////",
                label="failure set",
            )
        )
    fig.legend(
        handles=handles, loc="outside lower center", ncols=len(handles), frameon=False, fontsize=9
    )
    fixed_txt = ", ".join(
        f"{LABELS.get(nm, (nm, ''))[0]} = {data.fixed[i]:g}"
        for i, nm in ((i, data.state_names[i]) for i in sorted(data.fixed))
    )
    heading = title or "Zero level sets of the reach-avoid value"
    fig.suptitle(heading + (f"   (slice {fixed_txt})" if fixed_txt else ""), fontsize=11)
    return fig


def figure_bounds(cfg: Any) -> list[list[float]] | None:
    """A figure node's ``bounds``: ``[[lo0, hi0], [lo1, hi1]]`` for the plotted dims (numbers
    or strings like 'pi'), or None for the grid's extent."""
    if cfg is None:
        return None
    from deepra.sets import parse_number

    if len(cfg) != 2 or any(len(b) != 2 for b in cfg):
        raise ValueError(f"figure.bounds must be [[lo0, hi0], [lo1, hi1]], got {cfg!r}")
    return [[parse_number(v) for v in b] for b in cfg]


MODE_TITLES = {"tube": "Reach-avoid tube", "set": "Reach-avoid set", "avoid": "Avoid-only value"}


def plot_figure_config(
    value_fn: ValueFunction,
    problem: Any,
    fig_cfg: Mapping[str, Any],
    name: str,
    path: str | os.PathLike,
    csv_path: str | os.PathLike | None = None,
) -> tuple[Any, SliceData]:
    """:func:`plot_zero_level_sets` as an app's ``figure`` config node asks for it (``dims``,
    ``fixed``, ``slice_times``, ``resolution``, ``bounds``), titled for problem ``name``."""
    return plot_zero_level_sets(
        value_fn,
        fig_cfg["slice_times"],
        fixed=fig_cfg.get("fixed") or {},
        dims=fig_cfg["dims"],
        bounds=figure_bounds(fig_cfg.get("bounds")),
        resolution=int(fig_cfg.get("resolution", 201)),
        problem=problem,
        title=f"{MODE_TITLES.get(problem.mode.value, problem.mode.value)} of {name}: zero level sets",
        path=path,
        csv_path=csv_path,
    )
