"""Training throughput of the neural recipes: points per second of the whole training step
(sampling, forward, input derivatives, loss, backward, Adam step), as ``Trainer.step`` runs
it, under each derivative route (``neural.loss.derivatives``), thread count
(``neural.train.threads``) and ``neural.train.compile``; and DeepReach's published step
(3 x 512 SIREN, VI residual with the boundary loss, autograd's double backward) on the same
machine in the same run.

Each ratio is against that recipe's baseline measured in this run: autograd derivatives,
eager, the recipe's thread setting as of issue 24 (``backup``: 1 thread; ``small`` and
``deepreach``: torch's default, all cores). Variants are measured in interleaved rounds and the best round
is kept, because another job on the cores slows whichever variant happens to run beside it
(and more than one thread then collapses unless ``OMP_WAIT_POLICY=PASSIVE``, docs/neural.md).

    .venv/bin/python benchmarks/neural_throughput.py                  # about 3 minutes
    .venv/bin/python benchmarks/neural_throughput.py --seconds 10 --rounds 3
    .venv/bin/python benchmarks/neural_throughput.py --no-compile --recipes backup
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "neural"))  # the tests' config composition

from neural_helpers import compose_app  # noqa: E402

from deepra.neural.derivatives import ROUTES  # noqa: E402
from deepra.neural.settings import NeuralConfig  # noqa: E402
from deepra.neural.trainer import Trainer  # noqa: E402

# recipe -> (problem, preset, iteration to time from (past the boundary-only pretraining),
# label); the step's cost does not depend on the iteration after that
RECIPES = {
    "backup": ("cartpole", "backup", 20000, "backup, cartpole, 4 x 128, 4,000 points"),
    "small": ("double_integrator", "small", 3000, "small, double integrator, 3 x 64, 1,000 points"),
    "deepreach": ("cartpole", "deepreach", 5000, "DeepReach published, cartpole, 3 x 512"),
}

BASELINE_THREADS: dict[str, int | None] = {"backup": 1, "small": None, "deepreach": None}


@dataclass
class Variant:
    recipe: str
    route: str
    threads: int
    compile: bool = False
    rates: list[float] = field(default_factory=list)

    @property
    def label(self) -> str:
        comp = " + compile" if self.compile else ""
        return f"{self.route}{comp}, {self.threads} thread{'s' * (self.threads > 1)}"


def default_threads(recipe: str, torch_default: int) -> int:
    """The baseline's threads: the recipe's ``train.threads`` as of issue 24 (null: torch's
    choice), fixed here so the ratios stay against the same baseline if a preset changes."""
    threads = BASELINE_THREADS[recipe]
    return torch_default if threads is None else threads


def trainer(v: Variant, batch: int | None) -> Trainer:
    problem, name, start, _ = RECIPES[v.recipe]
    over = [
        f"problem={problem}",
        f"neural={name}",
        "truth.source=none",
        f"neural.loss.derivatives={v.route}",
        f"neural.train.compile={str(v.compile).lower()}",
        f"neural.train.threads={v.threads}",
    ]
    if batch is not None:
        over.append(f"neural.sampling.batch_size={batch}")
    cfg = compose_app("train_value", over)
    tr = Trainer(cfg["problem"], NeuralConfig.from_config(cfg["neural"]), tempfile.gettempdir())
    tr.iteration = start
    return tr


def measure(v: Variant, seconds: float, batch: int | None, cache: dict[tuple, Trainer]) -> float:
    """Points per second of ``Trainer.step`` over about ``seconds`` (after warm-up steps).

    One trainer per recipe, route and compile setting serves every thread count (the
    threads are torch's global setting, as ``Trainer.fit`` sets them), so each compiles once.
    """
    key = (v.recipe, v.route, v.compile)
    first = key not in cache
    if first:
        cache[key] = trainer(v, batch)
    tr = cache[key]
    threads = torch.get_num_threads()
    torch.set_num_threads(v.threads)
    try:
        start = tr.iteration
        for _ in range(2 if first else 1):  # compiles on the first call; warms the caches
            tr.step()
        n, t0 = 0, time.perf_counter()
        while n < 2 or time.perf_counter() - t0 < seconds:
            tr.step()
            n += 1
        rate = n * tr.cfg.sampling.batch_size / (time.perf_counter() - t0)
        tr.iteration = start  # the same curriculum point every round
    finally:
        torch.set_num_threads(threads)
    return rate


def variants(
    recipes: list[str], routes: list[str], comp: bool, thread_counts: list[int], torch_default: int
) -> tuple[list[Variant], dict[str, Variant]]:
    """Every variant to time, and each recipe's baseline among them. The forward-mode routes
    (tangent, jvp) only on one thread: they lose there already."""
    out, base = [], {}
    for r in recipes:
        default = default_threads(r, torch_default)
        base[r] = Variant(r, "autograd", default)
        out.append(base[r])
        if r == "deepreach":  # the published step only
            continue
        for threads in sorted({*thread_counts, default}):
            for route in routes:
                if (route, threads) == ("autograd", default):
                    continue
                if threads == 1 or route in ("autograd", "reverse"):
                    out.append(Variant(r, route, threads))
            if comp:
                out.append(Variant(r, "reverse", threads, compile=True))
    return out, base


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="timed seconds per variant, round")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds (the best is kept)")
    ap.add_argument("--recipes", nargs="+", default=list(RECIPES), choices=list(RECIPES))
    ap.add_argument("--routes", nargs="+", default=list(ROUTES), choices=list(ROUTES))
    ap.add_argument("--threads", nargs="+", type=int, default=None, help="default: 1 and all")
    ap.add_argument("--no-compile", action="store_true", help="skip neural.train.compile")
    ap.add_argument(
        "--deepreach-batch",
        type=int,
        default=4000,
        help="points per DeepReach step (published: 65,000, one step ~18 s on one core here)",
    )
    args = ap.parse_args()
    torch_default = torch.get_num_threads()
    thread_counts = args.threads or sorted({1, torch_default})
    todo, base = variants(
        args.recipes, args.routes, not args.no_compile, thread_counts, torch_default
    )
    print(
        f"torch {torch.__version__}, {os.cpu_count()} cores (torch's default: {torch_default} "
        f"threads, OMP_WAIT_POLICY={os.environ.get('OMP_WAIT_POLICY', 'unset')}), load average "
        f"{os.getloadavg()[0]:.2f} at the start; {args.rounds} "
        f"interleaved rounds of {args.seconds:g} s per variant, the best kept"
    )
    cache: dict[tuple, Trainer] = {}
    t_start = time.perf_counter()
    for _ in range(args.rounds):
        for v in todo:
            batch = args.deepreach_batch if v.recipe == "deepreach" else None
            v.rates.append(measure(v, args.seconds, batch, cache))
    best = {id(v): max(v.rates) for v in todo}
    for r in args.recipes:
        label = RECIPES[r][3]
        if r == "deepreach":
            label += f", {args.deepreach_batch:,} points"
        print(f"\n{label} (ratios against: {base[r].label}):")
        for v in (v for v in todo if v.recipe == r):
            rate = best[id(v)]
            print(f"  {v.label:>27}: {rate:9.0f} points/s  {rate / best[id(base[r])]:5.2f}x")
    if "deepreach" in args.recipes:
        dr = best[id(base["deepreach"])]
        for r in (r for r in args.recipes if r != "deepreach"):
            top = max(best[id(v)] for v in todo if v.recipe == r)
            print(f"fastest {r} / DeepReach's published step: {top / dr:.1f}x the points/s")
    print(
        f"\n{time.perf_counter() - t_start:.0f} s, load average {os.getloadavg()[0]:.2f} at the end"
    )


if __name__ == "__main__":
    main()
