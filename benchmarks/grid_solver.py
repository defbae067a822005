"""Grid solver benchmark: deepra against hj_reachability on the same cartpole problem.

Solves the paper's cartpole problem (conf/problem/cartpole.yaml, tube mode, the authors'
disturbance box) at 31^4 over a 3.2 s horizon with WENO5 + TVD-RK3 in both libraries, in
the same run, and prints wall time, node updates per second, peak memory, the time ratio
and how far apart the two answers are.

    make bench                                   # 31^4, 3.2 s (about 3 minutes on 2 cores)
    make bench ARGS="--n 21 --horizon 1.0"       # quicker
    make bench ARGS="--paper"                    # also time deepra on the paper's 51^4, 10 s
"""

from __future__ import annotations

import argparse
import math
import resource
import time

import numpy as np
import torch

from deepra.config import problem_config
from deepra.grid import Grid, SolverSettings, solve
from deepra.problem import problem_from_config


def peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def run_deepra(problem, grid, horizon: float, compile: bool = True):
    settings = SolverSettings.with_accuracy("very_high", compile=compile)
    t0 = time.perf_counter()
    gv = solve(problem, grid, [-horizon, 0.0], settings, progress=False)
    return gv, time.perf_counter() - t0


def run_hj(problem, grid: Grid, horizon: float):
    import jax

    from deepra.crosscheck import HJCartPole, hj_solve

    d = problem.dynamics
    hj_dyn = HJCartPole(d.M, d.m, d.l, d.g, d.gear, d.d_hi.tolist())
    t0 = time.perf_counter()
    out = hj_solve(problem, grid, hj_dyn, [-horizon, 0.0], "very_high", dtype=np.float32)
    out = jax.block_until_ready(out)
    return np.asarray(out[0]), time.perf_counter() - t0


def compare(name: str, v: np.ndarray, ref: np.ndarray) -> str:
    agree = float(np.mean(np.sign(v) == np.sign(ref)))
    return f"{name}: sign agreement {100 * agree:.3f}% of nodes, max |dV| = {np.abs(v - ref).max():.3e}"


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--n", type=int, default=31, help="nodes per axis")
    ap.add_argument("--horizon", type=float, default=3.2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--skip-hj", action="store_true")
    ap.add_argument(
        "--no-reference",
        action="store_true",
        help="skip the float64 deepra solve that both float32 answers are compared with",
    )
    ap.add_argument("--paper", action="store_true", help="also time the paper's 51^4, 10 s solve")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    cfg = problem_config("cartpole")
    cfg["horizon"] = args.horizon
    problem = problem_from_config(cfg)
    gcfg = dict(cfg["grid"], shape=[args.n] * 4)
    grid = Grid.from_config(gcfg)
    print(f"cartpole {grid.describe()}, horizon {args.horizon} s, WENO5 + TVD-RK3, tube mode")

    gv, t_deepra = run_deepra(problem, grid, args.horizon)
    steps = gv.metadata["steps"]
    upd = grid.num_nodes * steps * 3 / t_deepra  # 3 Runge-Kutta stages per step
    print(
        f"deepra          {t_deepra:8.1f} s  {steps} steps  {upd / 1e6:7.1f} M node-updates/s  peak RSS {peak_rss_gb():.2f} GB"
    )
    if not args.skip_hj:
        v_hj, t_hj = run_hj(problem, grid, args.horizon)
        upd_hj = grid.num_nodes * steps * 3 / t_hj
        v = gv.values[0].numpy()
        print(
            f"hj_reachability {t_hj:8.1f} s  ~{steps} steps  {upd_hj / 1e6:7.1f} M node-updates/s  peak RSS {peak_rss_gb():.2f} GB (process)"
        )
        print(f"time ratio deepra / hj_reachability = {t_deepra / t_hj:.3f}  (target <= 0.8)")
        print(compare("deepra vs hj_reachability (both float32)", v, v_hj))
        if not args.no_reference:
            # float32 round-off is amplified by WENO's nonlinear weights near steep fronts; a
            # float64 solve shows how far each float32 answer is from the same scheme's exact one.
            settings64 = SolverSettings.with_accuracy("very_high", dtype="float64")
            ref = solve(problem, grid, [-args.horizon, 0.0], settings64, progress=False)
            ref = ref.values[0].numpy()
            print(compare("deepra float32 vs deepra float64", v, ref))
            print(compare("hj_reachability float32 vs deepra float64", v_hj, ref))
    if args.paper:
        cfg = problem_config("cartpole")
        problem = problem_from_config(cfg)
        grid = Grid.from_config(cfg["grid"])
        t0 = time.perf_counter()
        gv = solve(problem, grid, None, SolverSettings.with_accuracy("very_high"), progress=True)
        el = time.perf_counter() - t0
        print(
            f"paper problem {grid.describe()}, 10 s, 101 slices: {el / 60:.1f} min, {gv.metadata['steps']} steps, "
            f"peak RSS {peak_rss_gb():.2f} GB, share V>=0 at t=-10: {float((gv.values[0] >= 0).float().mean()):.4f}"
        )
    print(
        f"threads {torch.get_num_threads()}, torch {torch.__version__}, {math.prod(grid.shape)} nodes"
    )


if __name__ == "__main__":
    main()
