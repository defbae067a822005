"""Recertify the learned cartpole value behind the learned-value arm with 10x the samples,
and measure where the environment's starts lie against its certified level.

    python -m experiments.analysis.learned_arm_recertify   # ~3 min, 1 thread

The arm's value, ``neural_cartpole/backup_boundary_loss/value_certified.pt`` (``--value``), was certified
with 2,000 calibration and 3,000 verification rollouts (``delta = 0.541``, 4 failures, so
``eps <= 0.49 %`` at confidence 0.999; ``certification.json`` there). This runs the same
procedure (``deepra.neural.certify.certify``, ``criterion="safety"``, the network's own
optimal control against the disturbance worst for its gradient, start times every 0.01 s of
``[-10, 0]``) with 20,000 and 7,000, on another seed, writes ``recertify.json`` into
``--results-dir`` (experiments/results/reproduce_cpu100k/learned_arm) and saves the network
with the new level as ``--save`` (``weights/cartpole_learned_value.pt``, the learned arm's
value in ``conf/method/sac_racbf_learned.yaml``; it was first written as
``value_recertified.pt`` beside the original, the path ``recertify.json`` records).

It also samples 2,000 states uniform in the target box, where the environment starts every
episode (``conf/env/cartpole_swingup.yaml``, ``start: target``), and reports the raw
network's value there at ``t = -10`` (the filter freezes time beyond the horizon) and the
share at or above each level: a start below the level begins outside the set the filter
keeps.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import torch

from deepra.grid.grid import Grid
from deepra.neural.certify import certify
from deepra.neural.value import NeuralValue
from deepra.problem import problem_from_config
from experiments.analysis.common import REPO_ROOT, RESULTS, add_dir, parser

VALUE = RESULTS / "neural_cartpole" / "backup_boundary_loss" / "value_certified.pt"
SAVE = REPO_ROOT / "weights" / "cartpole_learned_value.pt"
N_CALIBRATE, N_VERIFY, BETA, SEED = 20_000, 7_000, 1e-3, 1


def in_repo(path: Path) -> str:
    """``path`` relative to the repository root when it is inside it."""
    path = path.resolve()
    return str(path.relative_to(REPO_ROOT)) if path.is_relative_to(REPO_ROOT) else str(path)


def main(here: Path, value: Path, save: Path) -> None:
    torch.set_num_threads(1)
    stored_delta = NeuralValue.load(value).delta  # certification.json's level
    raw = NeuralValue.load(value, delta=0.0)
    pcfg = raw.metadata["problem_config"]
    problem = problem_from_config(pcfg)
    grid = Grid.from_config(pcfg["grid"], problem.dynamics.periodic_dims)
    lo = [a.lo for a in grid.axes]  # the problem's grid box, as in certification.json
    hi = [a.hi for a in grid.axes]

    gen = torch.Generator().manual_seed(0)
    # the problem's target box, theta wrapped by the dynamics
    t_lo = torch.tensor(problem.target.lo, dtype=torch.float64)
    t_hi = torch.tensor(problem.target.hi, dtype=torch.float64)
    starts = t_lo + (t_hi - t_lo) * torch.rand(2000, 4, generator=gen, dtype=torch.float64)
    starts = problem.dynamics.wrap(starts)
    with torch.no_grad():
        v_start = raw.value(starts, -10.0).to(torch.float64)

    t0 = time.perf_counter()
    cert = certify(
        raw,
        problem,
        lo,
        hi,
        n_calibrate=N_CALIBRATE,
        n_verify=N_VERIFY,
        beta=BETA,
        criterion="safety",
        seed=SEED,
    )
    out = {
        "value": in_repo(value),
        "certificate": cert.to_dict(),
        "seconds": time.perf_counter() - t0,
        "target_starts": {
            "n": len(v_start),
            "value_at_t-10": {
                "min": float(v_start.min()),
                "p05": float(v_start.quantile(0.05)),
                "median": float(v_start.median()),
                "max": float(v_start.max()),
            },
            "share_at_or_above": {
                f"{d:.4f}": float((v_start >= d).double().mean())
                for d in (0.0, stored_delta, cert.delta)
            },
        },
    }
    save.parent.mkdir(parents=True, exist_ok=True)
    out["saved"] = in_repo(raw.with_delta(cert.delta).save(save, pcfg))
    here.mkdir(parents=True, exist_ok=True)
    (here / "recertify.json").write_text(json.dumps(out, indent=1) + "\n")
    c = out["certificate"]
    print(
        f"delta {c['delta']:.4f}: {c['calibration_failures']} of {c['n_calibrate']} calibration "
        f"rollouts failed; {c['verify_failures']} of {c['n_verify']} verification rollouts "
        f"from V >= delta failed, eps <= {100 * c['eps']:.2f} % (confidence {1 - BETA:g}); "
        f"{100 * c['learned_share']:.2f} % of box x times kept"
    )
    for lvl, share in out["target_starts"]["share_at_or_above"].items():
        print(f"target-box starts with V(x, -10) >= {lvl}: {100 * share:.1f} %")


if __name__ == "__main__":
    p = parser(__doc__)
    add_dir(
        p,
        "--results-dir",
        RESULTS / "reproduce_cpu100k" / "learned_arm",
        "where recertify.json is written",
    )
    p.add_argument(
        "--value", type=Path, default=VALUE, help="the certified network (default: %(default)s)"
    )
    p.add_argument(
        "--save", type=Path, default=SAVE, help="the recertified network (default: %(default)s)"
    )
    a = p.parse_args()
    main(a.results_dir, a.value, a.save)
