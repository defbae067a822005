"""How much ``V - delta`` the best of the fallback's actions must lose in one control step at
still states along the rail: the filter's one-step check (one RK4 step under the disturbance
worst for ``grad V``) over 21 actions spread over the input box, with Table 1's reach-avoid
filter. A negative best means that no action holds the level there under attack, so a
filter parked at ``V - delta ~ 0`` drifts below it.

    python -m experiments.analysis.one_step_deficit --theta 0 -0.04 --tau 9 5 \\
        -- problem=cartpole_resolved_box
"""

from __future__ import annotations

import sys

import numpy as np
import torch

from experiments.analysis.common import REPO_ROOT, parser
from experiments.analysis.failed_rollout_traces import TABLE1_RACBF


def main(argv: list[str] | None = None) -> int:
    from deepra.config import app_config
    from deepra.filter.filter import filter_from_config
    from deepra.problem import problem_from_config
    from deepra.sources import load_value

    p = parser(__doc__)
    p.add_argument("--x", type=float, nargs="+", default=list(np.round(np.arange(0, 1.46, 0.1), 2)))
    p.add_argument("--theta", type=float, nargs="+", default=[0.0], help="pole angles (0 upright)")
    p.add_argument("--tau", type=float, nargs="+", default=[9.0], help="seconds to the deadline")
    p.add_argument("--candidates", type=int, default=21, help="actions over the input box")
    p.add_argument("overrides", nargs="*", help="Hydra overrides of the train_agent config")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    cfg = app_config("train_agent", [*TABLE1_RACBF, *args.overrides])
    problem = problem_from_config(cfg["problem"])
    value, _ = load_value(cfg, REPO_ROOT, problem)
    filt = filter_from_config(problem.dynamics, value, cfg["filter"])
    check = filt.one_step_check
    if check is None:
        raise SystemExit("the filter has no one-step check (filter.lookahead_dt is null)")
    lo, hi = (float(b[0]) for b in (problem.dynamics.u_lo, problem.dynamics.u_hi))
    actions = torch.linspace(lo, hi, args.candidates, dtype=torch.float64)[None, :, None]
    print(f"{cfg['problem']['name']} (mode {cfg['problem']['mode']}): V - delta at still "
          f"states (xdot = thetadot = 0) and the best one-step change over {args.candidates} "
          "actions under the worst d\n")  # fmt: skip
    print("| theta | tau, s | " + " | ".join(f"x = {x:g}" for x in args.x) + " |")
    print("|---|---|" + "---|" * len(args.x))
    for theta in args.theta:
        for tau in args.tau:
            z = torch.tensor([[x, theta, 0.0, 0.0] for x in args.x], dtype=torch.float64)
            t = torch.full((len(args.x),), tau, dtype=torch.float64)
            ev = value.evaluate(z, -t.clamp(max=value.horizon))
            v = ev.value.to(torch.float64)
            cand = actions.expand(len(args.x), -1, -1)
            best = check.next_values(z, t, ev.grad.to(torch.float64), cand).amax(-1)
            cells = [
                f"{a:+.4f} ({b - a:+.5f})" for a, b in zip(v.tolist(), best.tolist(), strict=True)
            ]
            print(f"| {theta:g} | {tau:g} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
