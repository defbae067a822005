"""Filter latency: one state per call (value lookup included), and batched throughput.

In one run, on the same states of the cartpole grid value (``problem=cartpole_demo``, solved
once and cached; ``--problem`` picks another):

- the closed form (``FilterSettings(solver="closed_form")``) per call; target <= 50 us;
- the closed form with the one-step lookahead (``lookahead_dt=0.01``) per call;
- the same plus the discrete-time fallback (``fallback_candidates=21``) per call, and per
  call that falls back (where it does its work);
- the deployed configuration of Table 1's reach-avoid rows (conf/experiment/
  reproduce_cpu_racbf.yaml): the closed form with the lookahead and the fallback, margin 0.2
  faded over ``margin_band = 0.01``, on ``V - 0.05`` of the value with a dense end (the last
  0.5 s from a 101-slice solve spliced in; on the demo grid the end solve takes ~15 s once,
  then comes from the cache), per call and per call that falls back;
- the cvxpy QP built once with parameters (DPP), OSQP, per call;
- the baseline of building a fresh cvxpy problem every call (what the authors' filter
  library does), per call, with the same value lookup;
- ``filter_batch`` over 4096 states: states per second.

Each figure is the best of several rounds (the least disturbed by other load); ratios are
against the closed form measured in the same run. The last line says PASS or MISS for the
closed form against its 50 us target.

    .venv/bin/python benchmarks/filter_latency.py [--problem cartpole_demo] [--calls 5000]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import cvxpy as cp
import numpy as np
import torch

from deepra.config import app_config
from deepra.filter import FilterSettings, SafetyFilter
from deepra.grid import Grid
from deepra.grid.io import solve_from_config
from deepra.problem import problem_from_config
from deepra.value import ShiftedValue

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 50e-6  # the closed form's per-call budget (value lookup included)


def fresh_cvxpy_filter(filt: SafetyFilter, x: np.ndarray, tau: float, u_nom: np.ndarray):
    """The baseline: the same constraint, a new cvxpy problem built and solved per call."""
    v, a, b, _ = filt.constraint(x, tau)
    u = cp.Variable(len(u_nom))
    prob = cp.Problem(
        cp.Minimize(cp.sum_squares(u - u_nom)), [u >= filt.lo, u <= filt.hi, a @ u >= b]
    )
    prob.solve(solver="OSQP")
    return u.value


def per_call(fn, states, taus, u_noms, calls: int, rounds: int) -> float:
    """Best-of-rounds mean seconds per call over ``calls`` calls cycling through the states."""
    n = len(states)
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        for i in range(calls):
            j = i % n
            fn(states[j], taus[j], u_noms[j])
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="cartpole_demo")
    ap.add_argument("--calls", type=int, default=5000)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--batch", type=int, default=4096)
    args = ap.parse_args()
    torch.set_num_threads(1)  # one control loop, one core: what a robot's filter gets

    # The same config (and so the same cache entry) as `experiments/solve_grid.py problem=...`.
    overrides = [f"problem={args.problem}", "progress=false"]
    cfg = app_config("solve_grid", overrides)
    problem = problem_from_config(cfg["problem"])
    grid = Grid.from_config(cfg["problem"]["grid"], problem.dynamics.periodic_dims)
    value, path, _ = solve_from_config(cfg, ROOT)
    print(f"value: {value!r}")
    # Table 1's deployed value: the same problem with a dense end, filtered on V - 0.05
    end_cfg = app_config("solve_grid", [*overrides, "dense_end={span:0.5,n_times:101}"])
    deployed_value = ShiftedValue(solve_from_config(end_cfg, ROOT)[0], 0.05)
    print(f"deployed value: {deployed_value!r}")

    # States where the filter has work to do: near the zero level, with random nominal actions.
    rng = np.random.default_rng(0)
    lo = np.array([a.lo for a in grid.axes])
    hi = np.array([a.hi for a in grid.axes])
    x = rng.uniform(lo, hi, (200_000, 4))
    taus = rng.uniform(0.1, value.horizon * 1.5, len(x))
    v = value.value(torch.tensor(x), torch.tensor(-np.minimum(taus, value.horizon))).numpy()
    near = np.flatnonzero(np.abs(v) < 0.2)[:1000]
    states, taus = x[near], taus[near]
    u_noms = rng.uniform(-1, 1, (len(states), 1))

    base = FilterSettings(solver="closed_form")
    closed = SafetyFilter.from_settings(base, problem.dynamics, value)
    dpp = SafetyFilter.from_settings(
        replace(base, solver="cvxpy", cvxpy_solver="OSQP"), problem.dynamics, value
    )
    ahead = SafetyFilter.from_settings(replace(base, lookahead_dt=0.01), problem.dynamics, value)
    discrete = SafetyFilter.from_settings(
        replace(base, lookahead_dt=0.01, fallback_candidates=21), problem.dynamics, value
    )
    table1 = replace(base, margin=0.2, margin_band=0.01, lookahead_dt=0.01, fallback_candidates=21)
    deployed = SafetyFilter.from_settings(table1, problem.dynamics, deployed_value)
    changed = np.mean(
        [closed(s, t, u).intervened for s, t, u in zip(states, taus, u_noms, strict=True)]
    )
    print(f"{len(states)} states near V = 0, filter intervenes on {100 * changed:.0f} %")

    t_closed = per_call(closed, states, taus, u_noms, args.calls, args.rounds)
    t_lookup = per_call(
        lambda s, t, u: value.evaluate_one(s, -min(t, value.horizon)),
        states,
        taus,
        u_noms,
        args.calls,
        args.rounds,
    )
    few = max(args.calls // 10, 200)
    t_ahead = per_call(ahead, states, taus, u_noms, few, args.rounds)
    t_disc = per_call(discrete, states, taus, u_noms, few, args.rounds)
    falls = [
        i
        for i, (s, t, u) in enumerate(zip(states, taus, u_noms, strict=True))
        if ahead(s, t, u).fallback
    ]
    t_disc_fb = per_call(
        discrete, states[falls], taus[falls], u_noms[falls], max(few // 4, 50), args.rounds
    )
    t_ahead_fb = per_call(
        ahead, states[falls], taus[falls], u_noms[falls], max(few // 4, 50), args.rounds
    )
    print(f"the lookahead falls back on {100 * len(falls) / len(states):.0f} % of them")
    t_dep = per_call(deployed, states, taus, u_noms, few, args.rounds)
    dep_falls = [
        i
        for i, (s, t, u) in enumerate(zip(states, taus, u_noms, strict=True))
        if deployed(s, t, u).fallback
    ]
    print(f"the deployed filter falls back on {100 * len(dep_falls) / len(states):.0f} % of them")
    t_dep_fb = per_call(
        deployed,
        states[dep_falls],
        taus[dep_falls],
        u_noms[dep_falls],
        max(few // 4, 50),
        args.rounds,
    )
    t_dpp = per_call(dpp, states, taus, u_noms, few, args.rounds)
    t_fresh = per_call(
        lambda s, t, u: fresh_cvxpy_filter(closed, s, t, u),
        states,
        taus,
        u_noms,
        max(few // 5, 50),
        max(args.rounds // 2, 1),
    )

    xb = torch.tensor(rng.uniform(lo, hi, (args.batch, 4)))
    tb = torch.tensor(rng.uniform(0, value.horizon * 1.5, args.batch))
    ub = torch.tensor(rng.uniform(-1, 1, (args.batch, 1)))
    closed.filter_batch(xb, tb, ub)  # warm-up
    best = float("inf")
    for _ in range(args.rounds):
        t0 = time.perf_counter()
        closed.filter_batch(xb, tb, ub)
        best = min(best, time.perf_counter() - t0)

    print()
    print(f"{'path':66} {'per call':>12} {'vs closed form':>15}")
    rows = [
        ("closed form, value lookup included (target <= 50 us)", t_closed),
        ("  of which the GridValue lookup", t_lookup),
        ("closed form + one-step lookahead (RK4, 5 candidates)", t_ahead),
        ("  + discrete fallback (21 candidates)", t_disc),
        ("  lookahead, on the states that fall back", t_ahead_fb),
        ("  + discrete fallback, on the states that fall back", t_disc_fb),
        ("deployed (Table 1): + margin 0.2/band 0.01, V - 0.05, dense end", t_dep),
        ("  deployed, on the states that fall back", t_dep_fb),
        ("cvxpy DPP problem built once, OSQP", t_dpp),
        ("cvxpy problem rebuilt every call, OSQP (baseline)", t_fresh),
    ]
    for name, t in rows:
        print(f"{name:66} {1e6 * t:9.1f} us {t / t_closed:14.1f}x")
    print(
        f"filter_batch over {args.batch} states: {1e3 * best:.1f} ms, "
        f"{args.batch / best:,.0f} states/s (1 thread)"
    )
    print(f"rebuild-every-call baseline / closed form: {t_fresh / t_closed:.0f}x")
    verdict = "PASS" if t_closed <= TARGET_S else "MISS"
    print(
        f"{verdict}: closed form {1e6 * t_closed:.1f} us per call against the "
        f"{1e6 * TARGET_S:.0f} us target ({t_closed / TARGET_S:.2f} of it); the deployed "
        f"configuration {1e6 * t_dep:.1f} us (no target)"
    )


if __name__ == "__main__":
    main()
