"""Scenario-based certification of a learned value: the level ``delta`` whose superlevel set
``{V >= delta}`` is empirically safe, with a stated confidence (after Lin and Bansal's
verification of DeepReach).

A learned ``V`` is only an estimate, so ``{V >= 0}`` can hold states from which no control
reaches the target safely. The check is the value's own promise: from a state it calls safe,
its optimal control ``argmax_u grad V . G u`` (against the disturbance that is worst for
``grad V``) must keep the true system out of the failure set and bring it into the target by
the deadline. :func:`simulate_optimal` rolls that out in the problem's own dynamics (RK4 at
the control period, zero-order hold; the cartpole model matches MuJoCo's step to 2e-10, see
``tests/envs``) and scores each rollout with its realised reach-avoid outcome ``J``
(``J >= 0`` iff it stayed safe and reached the target).

:func:`certify` then works in two stages on independent samples:

1. *calibrate*: ``n_calibrate`` states ``(x, t0)`` uniform among those with ``V >= 0``;
   ``delta`` is the largest learned value of a rollout that violated (0 if none), so no
   calibration sample above ``delta`` violates;
2. *verify*: ``n_verify`` fresh states uniform in ``{V >= delta}``; with ``k`` violations
   among them, the violation probability ``eps`` of a state drawn from that set satisfies
   ``P(eps > eps_hat) <= beta`` for the one-sided Clopper-Pearson bound ``eps_hat``
   (for ``k = 0``: ``(1 - eps_hat)^N = beta``).

``delta`` is chosen on data the bound never sees, so the bound is a plain binomial one.
A violation is the reach-avoid promise broken (``criterion="reach_avoid"``: failed or missed
the target) or only the safety part (``"safety"``: entered the failure set), which is what a
safety filter running on ``V - delta`` relies on; the deadline misses are reported either way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import torch
from scipy import stats
from torch import Tensor

from deepra.problem import Mode, ReachAvoidProblem
from deepra.value import ValueFunction

DISTURBANCES = ("worst", "zero", "random")
CRITERIA = ("reach_avoid", "safety")


@dataclass(frozen=True)
class Outcomes:
    """Per rollout (shape ``(N,)``): ``failed`` (some step in the failure set), ``reached``
    (in the target by the deadline, before any failure for tube problems), and ``cost``, the
    realised reach-avoid value (``>= 0`` iff safe and reached; avoid-only: ``min g``)."""

    failed: Tensor
    reached: Tensor
    cost: Tensor

    @property
    def violated(self) -> Tensor:
        """Failed or missed the target (the reach-avoid promise broken)."""
        return self.cost < 0

    def violations(self, criterion: str) -> Tensor:
        """``reach_avoid``: :attr:`violated`; ``safety``: only entering the failure set."""
        if criterion not in CRITERIA:
            raise ValueError(f"unknown criterion {criterion!r}; expected one of {CRITERIA}")
        return self.violated if criterion == "reach_avoid" else self.failed


def simulate_optimal(
    value: ValueFunction,
    problem: ReachAvoidProblem,
    x0: Tensor,
    t0: Tensor | float,
    dt: float = 0.01,
    disturbance: str = "worst",
    seed: int = 0,
) -> Outcomes:
    """Roll out ``value``'s optimal control from states ``x0`` ``(N, n)`` at times ``t0``
    (``<= 0``, one per state or one for all; rounded to multiples of ``dt``) to ``t = 0``.

    ``disturbance``: ``worst`` (``argmin_d grad V . D d``, the value's own adversary),
    ``zero`` (the box centre), or ``random`` (uniform in the box each step, from ``seed``).
    """
    if disturbance not in DISTURBANCES:
        raise ValueError(f"unknown disturbance {disturbance!r}; expected one of {DISTURBANCES}")
    if not dt > 0:
        raise ValueError(f"dt must be positive, got {dt}")
    x = torch.as_tensor(x0, dtype=torch.float64).clone()
    n = problem.dynamics.state_dim
    if x.ndim != 2 or x.shape[1] != n:
        raise ValueError(f"start states must have shape (N, {n}), got {tuple(x.shape)}")
    t0 = torch.broadcast_to(torch.as_tensor(t0, dtype=torch.float64), x.shape[:1])
    if not bool((t0 <= 0).all()):
        raise ValueError("start times must be <= 0 (t = 0 is the deadline)")
    steps = torch.round(-t0 / dt).long()
    gen = torch.Generator().manual_seed(int(seed))
    dyn = problem.dynamics
    min_g = problem.safety_function(x)
    mode = problem.mode
    best = torch.minimum(problem.target_function(x), min_g)  # tube: best reach so far
    for r in range(int(steps.max()) if len(steps) else 0, 0, -1):
        act = steps >= r
        if not bool(act.any()):
            continue
        xa = x[act]
        p = value.gradient(xa, -r * dt).to(torch.float64)
        u = dyn.optimal_control(xa, p)
        if disturbance == "worst":
            d = dyn.optimal_disturbance(xa, p)
        else:
            cd, rd = dyn.disturbance_box(xa)  # centre and radius
            cd = torch.broadcast_to(cd, (len(xa), cd.shape[-1]))
            if disturbance == "zero":
                d = cd
            else:
                d = cd + rd * (2 * torch.rand(cd.shape, generator=gen, dtype=torch.float64) - 1)
        xa = dyn.rk4_step(xa, u, d, dt)
        x[act] = xa
        g = problem.safety_function(xa)
        min_g[act] = torch.minimum(min_g[act], g)
        if mode is Mode.TUBE:
            reach = torch.minimum(problem.target_function(xa), min_g[act])
            best[act] = torch.maximum(best[act], reach)
    failed = min_g < 0
    if mode is Mode.TUBE:
        cost = best
    elif mode is Mode.SET:
        cost = torch.minimum(problem.target_function(x), min_g)
    else:
        cost = min_g
    reached = (
        problem.target_function(x) >= 0 if mode is Mode.SET else (cost >= 0) | (mode is Mode.AVOID)
    )
    return Outcomes(failed=failed, reached=reached & ~failed, cost=cost)


def sample_superlevel(
    value: ValueFunction,
    lo: Sequence[float],
    hi: Sequence[float],
    n: int,
    level: float,
    times: Sequence[float],
    gen: torch.Generator,
    chunk: int = 100_000,
    max_draws: int = 50_000_000,
) -> tuple[Tensor, Tensor, Tensor]:
    """``n`` pairs ``(x, t0)`` uniform in ``box x times`` restricted to ``V(x, t0) >= level``,
    by rejection; also returns their values. ``times`` are the candidate start times."""
    lo_t, hi_t = torch.as_tensor(lo, dtype=torch.float64), torch.as_tensor(hi, dtype=torch.float64)
    times_t = torch.as_tensor(list(times), dtype=torch.float64)
    xs, ts, vs, drawn = [], [], [], 0
    while sum(len(v) for v in vs) < n:
        if drawn >= max_draws:
            raise RuntimeError(
                f"found only {sum(len(v) for v in vs)} of {n} states with V >= {level:g} in "
                f"{drawn} uniform draws: the learned safe set is (nearly) empty"
            )
        x = lo_t + (hi_t - lo_t) * torch.rand(chunk, len(lo), generator=gen, dtype=torch.float64)
        t = times_t[torch.randint(len(times_t), (chunk,), generator=gen)]
        with torch.no_grad():
            v = value.value(x, t).to(torch.float64)
        keep = v >= level
        xs.append(x[keep]), ts.append(t[keep]), vs.append(v[keep])
        drawn += chunk
    return torch.cat(xs)[:n], torch.cat(ts)[:n], torch.cat(vs)[:n]


def violation_bound(k: int, n: int, beta: float) -> float:
    """One-sided Clopper-Pearson upper bound on a violation probability after ``k`` violations
    in ``n`` independent samples, holding with confidence ``1 - beta``."""
    if not 0 < beta < 1:
        raise ValueError(f"beta must be in (0, 1), got {beta}")
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got k={k}, n={n}")
    if k == n:
        return 1.0
    return float(stats.beta.ppf(1 - beta, k + 1, n - k))


@dataclass(frozen=True)
class Certificate:
    """What :func:`certify` found; ``to_dict`` is JSON-ready."""

    delta: float
    beta: float
    n_calibrate: int
    calibration_violations: int  # the rollout check: from states with V >= 0 ...
    calibration_failures: int  # ... rollouts that entered the failure set
    calibration_misses: int  # ... and that stayed safe but missed the target
    n_verify: int
    verify_violations: int
    verify_failures: int
    verify_misses: int
    eps: float  # violation probability bound in {V >= delta}, with confidence 1 - beta
    learned_share: float  # share of box x times with V >= delta
    learned_share_at_zero: float  # ... with V >= 0
    true_safe_kept: float | None  # share of the truth's safe states with V >= delta
    false_safe: float | None  # share of all states with V >= delta > V_true
    times: list[float]
    dt: float
    disturbance: str
    criterion: str
    note: str = ""  # why there is no bound (eps = 1), if so

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def certify(
    value: ValueFunction,
    problem: ReachAvoidProblem,
    lo: Sequence[float],
    hi: Sequence[float],
    times: Sequence[float] | None = None,
    n_calibrate: int = 2000,
    n_verify: int = 2000,
    beta: float = 1e-3,
    dt: float = 0.01,
    disturbance: str = "worst",
    seed: int = 0,
    truth: ValueFunction | None = None,
    n_volume: int = 100_000,
    max_draws: int = 20_000_000,
    criterion: str = "reach_avoid",
) -> Certificate:
    """Pick ``delta`` and bound the violation probability in ``{V >= delta}`` (module doc).

    Start states are uniform in the box ``lo``/``hi``; start times uniform over ``times``
    (default: every ``dt`` step of ``[-T, 0]`` for the value's horizon ``T``). ``truth`` (e.g.
    the grid value) adds how much of the true safe set ``{V >= delta}`` keeps. ``criterion``:
    what counts as a violation, ``reach_avoid`` (failed or missed the target) or ``safety``
    (entered the failure set; the guarantee a safety filter needs from the value).
    """
    if criterion not in CRITERIA:
        raise ValueError(f"unknown criterion {criterion!r}; expected one of {CRITERIA}")
    if times is None:
        k = int(round(problem.horizon / dt))
        times = [-i * dt for i in range(k + 1)]
    times = [float(t) for t in times]
    if not times or any(t > 0 or t < -problem.horizon - 1e-9 for t in times):
        raise ValueError(f"certification times must lie in [-{problem.horizon:g}, 0], got {times}")
    gen = torch.Generator().manual_seed(int(seed))
    x, t, v = sample_superlevel(value, lo, hi, n_calibrate, 0.0, times, gen, max_draws=max_draws)
    out = simulate_optimal(value, problem, x, t, dt, disturbance, seed)
    bad = out.violations(criterion)
    delta = math.nextafter(float(v[bad].max()), math.inf) if bool(bad.any()) else 0.0

    note = ""
    try:
        xv, tv, _ = sample_superlevel(
            value, lo, hi, n_verify, delta, times, gen, max_draws=max_draws
        )
    except RuntimeError as e:  # nothing (or nearly) is left above delta: no bound to give
        note = str(e)
        xv = torch.zeros(0, len(lo), dtype=torch.float64)
        tv = torch.zeros(0, dtype=torch.float64)
    ver = simulate_optimal(value, problem, xv, tv, dt, disturbance, seed + 1)
    k_bad = int(ver.violations(criterion).sum())

    lo_t, hi_t = torch.as_tensor(lo, dtype=torch.float64), torch.as_tensor(hi, dtype=torch.float64)
    xs = lo_t + (hi_t - lo_t) * torch.rand(n_volume, len(lo), generator=gen, dtype=torch.float64)
    ts = torch.as_tensor(times, dtype=torch.float64)[
        torch.randint(len(times), (n_volume,), generator=gen)
    ]
    with torch.no_grad():
        vl = value.value(xs, ts).to(torch.float64)
        kept = fs = None
        if truth is not None:
            vt = truth.value(xs, ts).to(torch.float64)
            safe = vt >= 0
            kept = float((safe & (vl >= delta)).sum()) / max(int(safe.sum()), 1)
            fs = float(((vl >= delta) & ~safe).double().mean())
    return Certificate(
        delta=delta,
        beta=float(beta),
        n_calibrate=int(n_calibrate),
        calibration_violations=int(bad.sum()),
        calibration_failures=int(out.failed.sum()),
        calibration_misses=int((~out.reached & ~out.failed).sum()),
        n_verify=len(xv),
        verify_violations=k_bad,
        verify_failures=int(ver.failed.sum()),
        verify_misses=int((~ver.reached & ~ver.failed).sum()),
        eps=violation_bound(k_bad, len(xv), float(beta)) if len(xv) else 1.0,
        learned_share=float((vl >= delta).double().mean()),
        learned_share_at_zero=float((vl >= 0).double().mean()),
        true_safe_kept=kept,
        false_safe=fs,
        times=times if len(times) <= 16 else [times[0], times[-1]],
        dt=float(dt),
        disturbance=disturbance,
        criterion=criterion,
        note=note,
    )
