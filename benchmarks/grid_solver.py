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
    import hj_reachability as hj
    import jax
    import jax.numpy as jnp

    dyn = problem.dynamics

    class HJCartPole(hj.ControlAndDisturbanceAffineDynamics):
        def __init__(self):
            super().__init__(
                "max",
                "min",
                hj.sets.Box(jnp.array(dyn.u_lo.tolist()), jnp.array(dyn.u_hi.tolist())),
                hj.sets.Box(jnp.array(dyn.d_lo.tolist()), jnp.array(dyn.d_hi.tolist())),
            )

        def open_loop_dynamics(self, state, time):
            _, th, xd, thd = state
            s, c = jnp.sin(th), jnp.cos(th)
            den = dyn.M + dyn.m * s**2
            xdd = dyn.m * s * (dyn.l * thd**2 - dyn.g * c) / den
            thdd = ((dyn.M + dyn.m) * dyn.g * s - dyn.m * dyn.l * thd**2 * s * c) / (dyn.l * den)
            return jnp.array([xd, thd, xdd, thdd])

        def control_jacobian(self, state, time):
            th = state[1]
            s, c = jnp.sin(th), jnp.cos(th)
            den = dyn.M + dyn.m * s**2
            return jnp.array([[0.0], [0.0], [dyn.gear / den], [-dyn.gear * c / (dyn.l * den)]])

        def disturbance_jacobian(self, state, time):
            return jnp.eye(4)

    hj_grid = hj.Grid.from_lattice_parameters_and_boundary_conditions(
        hj.sets.Box(np.array(grid.lo), np.array(grid.hi)),
        grid.shape,
        periodic_dims=grid.periodic_dims,
    )
    states = torch.tensor(np.array(hj_grid.states), dtype=torch.float64)
    l = jnp.asarray(problem.target_function(states).numpy(), dtype=jnp.float32)
    g = jnp.asarray(problem.safety_function(states).numpy(), dtype=jnp.float32)
    v0 = jnp.minimum(l, g)
    settings = hj.SolverSettings.with_accuracy(
        "very_high", value_postprocessor=lambda t, v: jnp.minimum(jnp.maximum(v, l), g)
    )
    t0 = time.perf_counter()
    out = hj.solve(
        settings, HJCartPole(), hj_grid, jnp.array([0.0, -horizon]), v0, progress_bar=False
    )
    out = jax.block_until_ready(out)
    return np.asarray(out[-1]), time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--n", type=int, default=31, help="nodes per axis")
    ap.add_argument("--horizon", type=float, default=3.2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--skip-hj", action="store_true")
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
        agree = float(np.mean(np.sign(v) == np.sign(v_hj)))
        print(
            f"hj_reachability {t_hj:8.1f} s  ~{steps} steps  {upd_hj / 1e6:7.1f} M node-updates/s  peak RSS {peak_rss_gb():.2f} GB (process)"
        )
        print(f"time ratio deepra / hj_reachability = {t_deepra / t_hj:.3f}  (target <= 0.8)")
        print(
            f"answers: sign agreement {100 * agree:.3f}% of nodes, max |dV| = {np.abs(v - v_hj).max():.3e}"
        )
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
