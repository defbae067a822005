"""How much room a grid value leaves a filter on ``V - delta``, and whether its first slice
may be frozen: per grid file, the largest ``V(x, -T)`` over the nodes, the nodes at
``V >= 0`` and ``V >= delta``, and the share of the nodes at ``V(-T) >= delta`` whose value
at the next stored slice is below ``delta`` (the filters freeze ``V`` at ``-T`` while more
than ``T`` is left, which is sound where that share is 0).

A set-mode value cannot exceed the largest ``l`` (the target's half-width less any
``target_margin``), so ``max V - delta`` is the most a filter on ``V - delta`` ever has in
hand: its margin and ``alpha V`` work inside that band.

``--times`` adds a table per file: at the stored slice nearest each time to go, the largest
``V`` and the nodes at ``V >= delta`` (how far the filter's level set shrinks towards the
deadline; a dense end is its own file).

    python -m experiments.analysis.value_headroom \\
        "Table 1's value=.cache/deepra/grid-8bc69a075957349b.pt" \\
        margin=.cache/deepra/grid-0b2cf366c7642b76.pt --delta 0.05
"""

from __future__ import annotations

import sys

import torch

from experiments.analysis.common import named_paths, parser


def headroom(value, delta: float) -> dict:
    """The row of one :class:`~deepra.grid.GridValue` (see the module's docstring)."""
    nxt = min(1, len(value.times) - 1)
    first, after = value.values[0].float(), value.values[nxt].float()
    inside = first >= delta
    n_in = int(inside.sum())
    problem, top = value.problem, float(first.max())
    return {
        "mode": problem.mode.value if problem is not None else "?",
        "target_margin": problem.target_margin if problem is not None else 0.0,
        "max_v": top,
        "headroom": top - delta,
        "nodes_v_ge_0": int((first >= 0).sum()),
        "nodes_v_ge_delta": n_in,
        "next_slice_dt": float(value.times[nxt] - value.times[0]),
        "share_dropping": float((inside & (after < delta)).sum()) / n_in if n_in else float("nan"),
    }


def by_time(value, delta: float, taus: list[float]) -> list[dict]:
    """Per time to go, the nearest stored slice's time, largest ``V`` and nodes at
    ``V >= delta``; each slice once, and none for a time outside the file's span (a dense
    end stores only its last seconds)."""
    times = value.times.double()
    half = float((times[1:] - times[:-1]).abs().max()) / 2 if len(times) > 1 else 0.0
    span = (-float(times.max()) - half, -float(times.min()) + half)
    rows, seen = [], set()
    for tau in taus:
        i = int(torch.argmin((times + float(tau)).abs()))
        if not span[0] <= tau <= span[1] or i in seen:
            continue
        seen.add(i)
        v = value.values[i].float()
        rows.append({"tau": abs(float(times[i])), "max_v": float(v.max()),
                     "nodes_v_ge_delta": int((v >= delta).sum())})  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> int:
    from deepra.grid.io import load

    p = parser(__doc__)
    p.add_argument("values", nargs="+", metavar="NAME=PATH", help="grid-value files")
    p.add_argument("--delta", type=float, default=0.05, help="the filter's level (value.delta)")
    p.add_argument("--times", type=float, nargs="*", default=[], metavar="TAU",
                   help="times to go (s) for the per-slice table")  # fmt: skip
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    print(
        f"| value | mode | target margin | max V(-T) | max V - {args.delta:g} | nodes V >= 0 | "
        f"nodes V >= {args.delta:g} | of those, below {args.delta:g} one slice later |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, path in named_paths(args.values):
        r = headroom(load(path, mmap=True), args.delta)
        print(
            f"| {name} | {r['mode']} | {r['target_margin']:g} | {r['max_v']:.4f} | "
            f"{r['headroom']:.4f} | {r['nodes_v_ge_0']:,} | {r['nodes_v_ge_delta']:,} | "
            f"{100 * r['share_dropping']:.3f} % ({r['next_slice_dt']:g} s) |"
        )
    for name, path in named_paths(args.values) if args.times else ():
        print(f"\n{name}: | time to go, s | max V | nodes V >= {args.delta:g} |\n|---|---|---|")
        for r in by_time(load(path, mmap=True), args.delta, args.times):
            print(f"| {r['tau']:.2f} | {r['max_v']:.4f} | {r['nodes_v_ge_delta']:,} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
