"""A capacity check, not a recipe: fit the CPU recipe's network to the grid truth itself.

The reach-avoid losses (VI residual, one-step backup) learn V from the dynamics alone. Here the
same network (``neural=backup``'s model, sampler, optimiser and iteration count) is
regressed on the truth's values at the sampled ``(x, tau)``, with the recipe's norm, over the
whole horizon from the first iteration. Whatever IoU this reaches bounds what any loss can get
from this network at this budget; the gap to the recipe's IoU is what the loss loses.

    python -m experiments.analysis.neural_fit_truth OUT [hydra overrides]
    python -m experiments.analysis.neural_fit_truth OUT --evaluate [overrides]

It writes ``OUT/value.pt`` and ``OUT/summary.json`` with the metrics of train_value's final
evaluation (the same evaluator: ``eval.states`` uniform states of seed ``eval.seed``, the
figure's slice, the four slice times), so ``neural_make_table`` lists it beside the recipes
when OUT is under ``experiments/results/neural_cartpole/supervised/``;
``--evaluate`` only re-evaluates an existing ``OUT/value.pt``; ``--minutes M`` trains for M
minutes (the representation study's equal wall time); ``--init PATH`` starts from a saved
network and ``--lbfgs`` polishes it with L-BFGS instead of Adam. With ``truth.path`` a coarse
grid of the same problem, the fit is the multi-fidelity distillation.

With ``neural.model.squash=c`` the labels are ``c tanh(V / c)``: the exact value of the
squashed problem (deepra.neural.model.squash), same zero level set.
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from deepra.config import app_config
from deepra.neural.loss import label_loss, teacher_values
from deepra.neural.metrics import mean_over_times, truth_and_evaluator
from deepra.neural.sampling import Sampler
from deepra.neural.settings import NeuralConfig, learning_rate
from deepra.neural.value import NeuralValue, build_network, normalisation_bounds, save_network
from deepra.problem import problem_from_config
from experiments.analysis.common import add_base_dir, parser


def main(
    out: Path,
    overrides: list[str],
    evaluate_only: bool,
    base_dir: Path,
    minutes: float | None,
    init: Path | None = None,
    lbfgs: bool = False,
) -> None:
    defaults = [d for d in ("problem=cartpole", "neural=backup")
                if not any(o.startswith(d.split("=")[0] + "=") for o in overrides)]  # fmt: skip
    plain = app_config("train_value", [*defaults, *overrides])
    problem_cfg = plain["problem"]
    neural = NeuralConfig.from_config(plain["neural"])
    if neural.model.target_scale is not None:
        raise SystemExit(
            "target_scale changes the problem's values; the truth has no labels for it"
        )
    problem = problem_from_config(problem_cfg)
    truth, truth_from, evaluator = truth_and_evaluator(
        plain, problem, base_dir / plain["cache_dir"], False
    )
    if truth is None:
        raise SystemExit("this check needs truth.source=grid or file")
    meta = {"fit": "supervised on the grid truth", "truth": truth_from, "overrides": overrides}
    if init is not None or lbfgs:
        meta.update(
            init=None if init is None else str(init), optimizer="lbfgs" if lbfgs else "adam"
        )
    if evaluate_only:
        summary = json.loads((out / "summary.json").read_text())
    else:
        summary = {**meta, **fit(problem_cfg, neural, truth, out, meta, minutes, init, lbfgs)}
    value = NeuralValue.load(out / "value.pt", problem_cfg)
    per_time = evaluator.per_time(value)
    summary["recipe"] = "supervised on the grid truth (a capacity check, not a recipe): " + (
        " ".join(["neural=backup", *overrides])
    )
    summary["metrics"] = per_time
    summary["metrics_mean"] = {k: mean_over_times(v) for k, v in per_time.items()}
    evaluator.figure(value, title="cartpole: fit to the truth vs truth").savefig(
        out / "zero_level_sets.png", dpi=120
    )
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    for where, ms in summary["metrics_mean"].items():
        print(f"{where}: IoU {ms['iou']:.3f}, false-safe {100 * ms['false_safe']:.2f} %, "
              f"false-unsafe {100 * ms['false_unsafe']:.2f} %, MSE {ms['mse']:.3g}")  # fmt: skip


def fit(
    problem_cfg: dict,
    neural: NeuralConfig,
    truth: Any,
    out: Path,
    meta: dict,
    minutes: float | None = None,
    init: Path | None = None,
    lbfgs: bool = False,
) -> dict[str, Any]:
    """Regress the recipe's network on the truth; write ``out/value.pt``.

    With ``minutes`` the fit stops after that much training time instead of after
    ``train.iterations``, and the learning-rate schedule follows the share of the time spent
    (as if the run had ``train.iterations`` iterations): variants compared at equal wall time.
    ``init`` starts from a saved network's weights; ``lbfgs`` replaces Adam by L-BFGS (strong
    Wolfe line search), each iteration up to 20 steps on one fixed batch of the sampler.
    """
    torch.set_num_threads(neural.train.threads or torch.get_num_threads())
    torch.manual_seed(neural.train.seed)
    model = build_network(problem_cfg, neural.model)
    if init is not None:
        model.load_state_dict(NeuralValue.load(init, problem_cfg).model.state_dict())
    gen = torch.Generator().manual_seed(neural.train.seed)
    lo, hi = normalisation_bounds(problem_cfg)
    sampler = Sampler(model, lo, hi, neural.sampling, gen)
    opt = torch.optim.Adam(model.parameters(), lr=neural.optim.lr, betas=neural.optim.betas)
    if lbfgs:
        opt = torch.optim.LBFGS(
            model.parameters(), lr=1.0, max_iter=20, history_size=50,
            line_search_fn="strong_wolfe",
        )  # fmt: skip
    horizon = model.problem.horizon
    start, n = time.perf_counter(), neural.train.iterations
    budget = None if minutes is None else 60.0 * minutes
    done = 0
    for it in tqdm(
        range(n) if budget is None else itertools.count(), mininterval=30, desc="fit_truth"
    ):
        if budget is not None:
            spent = time.perf_counter() - start
            if spent >= budget:
                break
            it = int(n * spent / budget)  # the schedule's position  # noqa: PLW2901
        done += 1
        x, tau = sampler.sample(horizon)
        y = teacher_values(truth, x, tau, neural.model.squash)

        def closure() -> torch.Tensor:
            opt.zero_grad(set_to_none=True)
            batch_loss = label_loss(model(x, tau), y, neural.loss)  # noqa: B023
            batch_loss.backward()
            return batch_loss

        if not lbfgs:  # L-BFGS keeps its own step size (line search)
            for group in opt.param_groups:
                group["lr"] = learning_rate(neural, it)
        loss = opt.step(closure)
    seconds = time.perf_counter() - start
    out.mkdir(parents=True, exist_ok=True)
    save_network(model, problem_cfg, out / "value.pt", metadata=meta)
    return {
        "iterations": done,
        "train_seconds": seconds,
        "last_loss": float(loss.detach()),
        "threads": torch.get_num_threads(),
        "seed": neural.train.seed,
    }


if __name__ == "__main__":
    p = parser(__doc__)
    p.add_argument("out", type=Path, metavar="OUT", help="the results directory written")
    p.add_argument("overrides", nargs="*", help="Hydra overrides of conf/train_value.yaml")
    p.add_argument("--evaluate", action="store_true", help="only re-evaluate OUT/value.pt")
    p.add_argument(
        "--minutes", type=float, metavar="M",
        help="train for M minutes (the schedule by time) instead of train.iterations",
    )  # fmt: skip
    p.add_argument("--init", type=Path, metavar="PATH", help="start from this network's weights")
    p.add_argument(
        "--lbfgs", action="store_true",
        help="L-BFGS (20 steps per fixed batch, strong Wolfe) instead of Adam: a polish",
    )  # fmt: skip
    add_base_dir(p)
    a = p.parse_intermixed_args()
    main(a.out, a.overrides, a.evaluate, a.base_dir, a.minutes, a.init, a.lbfgs)
