"""The scenario certification of several values under one protocol, the grid truth included.

``deepra.neural.certify.certify`` picks the level ``delta`` above which the value's own
optimal control (bang-bang ``argmax_u grad V . G u`` at the control period, against the
disturbance worst for ``grad V``, RK4 in the problem's dynamics) never violated on
``--n-calibrate`` rollouts from ``{V >= 0}``, then bounds the violation rate in
``{V >= delta}`` from ``--n-verify`` fresh rollouts (one-sided Clopper-Pearson, confidence
``1 - beta``). A ``NAME=PATH`` may be a network or a grid artifact: certifying the truth
itself shows what the protocol allows at all, since a correct ``V`` ridden at its zero level
set by a sampled-data controller is not safe with margin 0.

    python -m experiments.analysis.neural_certify NAME=PATH [...] --out DIR \\
        [--problem cartpole_resolved] [--criteria safety,reach_avoid]

With ``n_verify = 6,905`` and no violation the bound is 0.1 % at beta 1e-3 (the issue's
certification target). The problem's cached grid is the truth for the share of the true safe
set that ``{V >= delta}`` keeps. Writes ``<out>/certificates.json`` (every certificate) and
``<out>/certification.md`` and ``.csv`` (one row per value and criterion).
"""

from __future__ import annotations

import csv
import json
import sys
import time
from pathlib import Path

import torch

from experiments.analysis.common import (
    REPO_ROOT,
    add_base_dir,
    load_cached_grid,
    load_value_file,
    named_paths,
    parser,
)

COLUMNS = (
    "value", "criterion", "calibration", "delta", "verify", "eps", "learned_at_zero",
    "learned_at_delta", "true_safe_kept", "false_safe", "seconds",
)  # fmt: skip


def row(name: str, c: dict) -> dict:
    """One table row of a certificate (shares in %)."""

    def pct(v: float | None) -> str:
        return "" if v is None else f"{100 * v:.3f}"

    return {
        "value": name,
        "criterion": c["criterion"],
        "calibration": f"{c['calibration_failures']} failed, {c['calibration_misses']} missed "
        f"of {c['n_calibrate']}",
        "delta": f"{c['delta']:.4g}",
        "verify": f"{c['verify_violations']} of {c['n_verify']}"
        + (" (none found)" * bool(c["note"])),
        "eps": pct(c["eps"]),
        "learned_at_zero": pct(c["learned_share_at_zero"]),
        "learned_at_delta": pct(c["learned_share"]),
        "true_safe_kept": pct(c["true_safe_kept"]),
        "false_safe": pct(c["false_safe"]),
        "seconds": f"{c['seconds']:.0f}",
    }


def write_tables(rows: list[dict], out: Path) -> None:
    with (out / "certification.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    head = ("value | criterion | rollouts from V >= 0 | delta | violations from V >= delta | "
            "eps bound (%) | V >= 0 (% of box x times) | V >= delta (%) | true safe kept (%) | "
            "false-safe (%) | s")  # fmt: skip
    lines = [f"| {head} |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(str(r[k]) for k in COLUMNS) + " |" for r in rows]
    (out / "certification.md").write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> None:
    from deepra.config import app_config
    from deepra.grid.grid import Grid
    from deepra.neural.certify import CRITERIA, certify
    from deepra.problem import problem_from_config

    p = parser(__doc__)
    p.add_argument("values", nargs="+", metavar="NAME=PATH")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument(
        "--problem", default="cartpole_resolved", help="the values' problem (conf/problem/)"
    )
    p.add_argument("--criteria", default="safety", help=f"comma-separated, of {CRITERIA}")
    p.add_argument("--n-calibrate", type=int, default=20_000)
    p.add_argument("--n-verify", type=int, default=7_000)
    p.add_argument("--beta", type=float, default=1e-3)
    p.add_argument("--dt", type=float, default=0.01, help="the control period (s)")
    p.add_argument("--disturbance", default="worst", choices=("worst", "zero", "random"))
    p.add_argument("--seed", type=int, default=0)
    add_base_dir(p)
    args = p.parse_args(argv)
    criteria = args.criteria.split(",")
    if unknown := [c for c in criteria if c not in CRITERIA]:
        raise SystemExit(f"unknown criteria {unknown}; expected some of {CRITERIA}")
    if args.n_calibrate < 1 or args.n_verify < 1:
        raise SystemExit("--n-calibrate and --n-verify must be >= 1")
    sys.path.insert(0, str(REPO_ROOT / "experiments"))  # user systems (Air3D)
    pcfg = app_config("solve_grid", [f"problem={args.problem}"])["problem"]
    problem = problem_from_config(pcfg)
    grid = Grid.from_config(pcfg["grid"], problem.dynamics.periodic_dims)
    lo, hi = [a.lo for a in grid.axes], [a.hi for a in grid.axes]
    truth = load_cached_grid(args.problem, args.base_dir)
    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    found, rows = {}, []
    for name, path in named_paths(args.values):
        value = load_value_file(path, raw=True)
        found[name] = {"path": str(path)}
        for crit in criteria:
            t0 = time.perf_counter()
            cert = certify(
                value, problem, lo, hi, n_calibrate=args.n_calibrate, n_verify=args.n_verify,
                beta=args.beta, dt=args.dt, disturbance=args.disturbance, seed=args.seed,
                truth=truth, criterion=crit,
            ).to_dict()  # fmt: skip
            cert["seconds"] = time.perf_counter() - t0
            found[name][crit] = cert
            rows.append(row(name, cert))
            print(" | ".join(f"{k} {v}" for k, v in rows[-1].items()), flush=True)
    (args.out / "certificates.json").write_text(json.dumps(found, indent=1) + "\n")
    write_tables(rows, args.out)
    print(f"[neural_certify] {args.out / 'certification.md'}")


if __name__ == "__main__":
    main()
