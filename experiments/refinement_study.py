"""Refinement study of the cartpole ground truth (see conf/refinement_study.yaml).

For every (layout, size) it solves the paper's problem over the study horizon (cached),
evaluates V on a common x-theta lattice at xdot = thetadot = 0 for each slice time, and
writes a CSV, a Markdown table and a PNG of the zero level sets into ``results_dir``:
share of the slice inside the set, IoU with the reference solve, and the Hausdorff
distance of the zero level set to the reference (in units of the lattice's x and theta
spacing turned into metres / radians by taking the larger).
"""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import hydra
import numpy as np
import torch
from hydra.utils import to_absolute_path
from omegaconf import DictConfig, OmegaConf
from scipy import ndimage

from deepra.grid import Grid, SolverSettings
from deepra.grid.io import solve_cached


def _slice_states(n: int, x_lim: float) -> tuple[np.ndarray, np.ndarray, torch.Tensor]:
    xs = np.linspace(-x_lim, x_lim, n)
    ths = np.linspace(-math.pi, math.pi, n, endpoint=False)
    X, TH = np.meshgrid(xs, ths, indexing="ij")
    z = np.zeros_like(X)
    states = torch.tensor(np.stack([X, TH, z, z], -1), dtype=torch.float64)
    return xs, ths, states


def _hausdorff(a: np.ndarray, b: np.ndarray, dx: float, dth: float) -> float:
    """Hausdorff distance between the boundaries of two masks, in physical units (L2 in x, theta)."""

    def boundary(m: np.ndarray) -> np.ndarray:
        return m & ~ndimage.binary_erosion(m, border_value=1)

    ba, bb = boundary(a), boundary(b)
    if not ba.any() or not bb.any():
        return math.inf if ba.any() != bb.any() else 0.0
    da = ndimage.distance_transform_edt(~ba, sampling=(dx, dth))
    db = ndimage.distance_transform_edt(~bb, sampling=(dx, dth))
    return float(max(da[bb].max(), db[ba].max()))


@hydra.main(config_path="../conf", config_name="refinement_study", version_base=None)
def main(cfg: DictConfig) -> None:
    run(cfg)


def run(cfg: DictConfig) -> list[dict]:
    """Solve every configured run (cached), compare slices, write CSV/Markdown/PNG."""
    base = OmegaConf.to_container(cfg.base.problem, resolve=True)
    problem_cfg = {k: v for k, v in base.items() if k != "grid"}
    problem_cfg["horizon"] = float(cfg.horizon)
    settings = SolverSettings(**OmegaConf.to_container(cfg.solver))
    times = sorted({float(t) for t in cfg.slice_times} | {-float(cfg.horizon), 0.0})
    xs, ths, states = _slice_states(int(cfg.lattice), float(base["grid"]["hi"][0]))
    out_dir = Path(to_absolute_path(cfg.results_dir))
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = to_absolute_path(cfg.cache_dir)

    runs = list(cfg.runs)
    ref = cfg.reference
    if ref not in runs:
        raise ValueError(f"reference {ref!r} is not one of the runs {runs}")
    masks: dict[str, dict[float, np.ndarray]] = {}
    info: dict[str, dict] = {}
    for name in runs:
        lay = cfg.runs[name]
        g = dict(base["grid"])
        g["shape"] = list(lay.shape)
        g["lo"] = [g["lo"][0], g["lo"][1], -lay.vel_bounds[0], -lay.vel_bounds[1]]
        g["hi"] = [g["hi"][0], g["hi"][1], lay.vel_bounds[0], lay.vel_bounds[1]]
        g["stretch"] = list(lay.stretch)
        g["centre"] = [0.0, 0.0, 0.0, 0.0]
        grid = Grid.from_config(g)
        t0 = time.perf_counter()
        gv, path, cached = solve_cached(problem_cfg, grid, times, settings, cache, progress=True)
        secs = gv.metadata.get("solve_seconds", time.perf_counter() - t0)
        info[name] = {
            "shape": "x".join(str(v) for v in lay.shape),
            "seconds": secs,
            "steps": gv.metadata.get("steps"),
            "cached": cached,
            "min_vel_spacing": min(grid.axes[2].min_spacing(), grid.axes[3].min_spacing()),
        }
        masks[name] = {t: (gv.value(states, t).numpy() >= 0) for t in cfg.slice_times}
        print(
            f"{name:>14}: {'cached' if cached else f'{secs:.0f} s'}  "
            + "  ".join(f"t={t:g}: {masks[name][t].mean():.4f}" for t in cfg.slice_times)
        )

    dx, dth = xs[1] - xs[0], ths[1] - ths[0]
    rows = []
    for key in runs:
        for t in cfg.slice_times:
            m, r = masks[key][t], masks[ref][t]
            union = (m | r).sum()
            rows.append(
                {
                    "run": key,
                    "shape": info[key]["shape"],
                    "t": t,
                    "share_in_set": round(float(m.mean()), 5),
                    "iou_vs_reference": round(float((m & r).sum() / union) if union else 1.0, 4),
                    "hausdorff_vs_reference": round(_hausdorff(m, r, dx, dth), 4),
                    # share of the slice called safe here but unsafe by the reference, and back
                    "false_safe": round(float((m & ~r).mean()), 5),
                    "false_unsafe": round(float((~m & r).mean()), 5),
                    "solve_seconds": round(float(info[key]["seconds"]), 1),
                    "steps": info[key]["steps"],
                    "min_velocity_spacing": round(info[key]["min_vel_spacing"], 4),
                }
            )
    with open(out_dir / "refinement.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(out_dir / "refinement.md", "w") as fh:
        fh.write(f"Reference: {ref}. Horizon {cfg.horizon} s. Slices at xdot = thetadot = 0.\n\n")
        fh.write("| " + " | ".join(rows[0]) + " |\n|" + "---|" * len(rows[0]) + "\n")
        for r in rows:
            fh.write("| " + " | ".join(str(v) for v in r.values()) + " |\n")
    highlight = [h for h in cfg.get("highlight", []) if h in runs] or [ref]
    _plot(masks, runs, highlight, cfg.slice_times, xs, ths, out_dir / "refinement.png")
    OmegaConf.save(cfg, out_dir / "config.yaml")
    print(f"wrote {out_dir}/refinement.csv, .md, .png")
    return rows


def _plot(masks, runs, highlight, slice_times, xs, ths, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, len(slice_times), figsize=(5.5 * len(slice_times), 5.0), squeeze=False
    )
    colours = dict(
        zip(highlight, ["tab:red", "tab:blue", "black", "tab:green", "tab:orange"], strict=False)
    )
    for j, t in enumerate(slice_times):
        ax = axes[0, j]
        for key in [k for k in runs if k not in colours] + [k for k in runs if k in colours]:
            c, lw = (colours[key], 2.0) if key in colours else ("0.7", 0.8)
            ls = "--" if key.startswith("uniform") else "-"
            ax.contour(
                xs,
                ths,
                masks[key][t].T.astype(float),
                levels=[0.5],
                colors=[c],
                linewidths=lw,
                linestyles=ls,
            )
            if j == 0 and key in colours:
                ax.plot([], [], color=c, lw=lw, ls=ls, label=key)
        ax.set_title(f"t = {t:g} s (xdot = thetadot = 0)")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("theta [rad]")
    axes[0, 0].plot([], [], color="0.7", lw=0.8, label="other runs")
    fig.legend(loc="lower center", ncol=4, fontsize=9, frameon=False)
    fig.suptitle("Zero level set of V across resolutions (inside: V >= 0)")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
