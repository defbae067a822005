"""Training time of the CPU recipe on the double integrator: issue 5's "trains in under 2
minutes on CPU and reaches IoU >= 0.95", timed here and not in the test that checks the IoU
(``tests/neural/test_train_value.py``), because a wall-clock assertion fails whenever the
machine is busy.

In one run, the recipe of that test (``neural=small``, 6000 iterations of 1000 points, one
thread, the truth on a 201^2 grid) with its default PDE loss and with ``loss.kind=backup``;
printed: training seconds, iterations per second, IoU and false-safe share against the grid,
and each time as a share of the 120 s target. The ratio of the two losses' times is measured
in the same run.

    .venv/bin/python benchmarks/neural_di.py
"""

from __future__ import annotations

import importlib.util
import tempfile
from pathlib import Path

from hydra import compose, initialize_config_dir

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 120.0
RECIPE = {
    "problem": "double_integrator",
    "neural": "small",
    "problem.grid.shape": "[201,201]",
    "solver.compile": "false",
    "solver.device": "cpu",
    "neural.train.progress": "false",
    "neural.train.threads": "1",
    "neural.train.eval_every": "0",
    "neural.train.image_every": "0",
}


def _load_app():
    spec = importlib.util.spec_from_file_location(
        "train_value", ROOT / "experiments" / "train_value.py"
    )
    app = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(app)
    return app


def main() -> None:
    app = _load_app()
    seconds = []
    for name, extra in {
        "pde loss (default)": {},
        "backup loss": {"neural.loss.kind": "backup"},
    }.items():
        with tempfile.TemporaryDirectory() as tmp:
            over = {**RECIPE, "cache_dir": f"{tmp}/cache", **extra}
            with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
                cfg = compose("train_value", overrides=[f"{k}={v}" for k, v in over.items()])
            s = app.run(cfg, Path(tmp) / "run")
        seconds.append(s["train_seconds"])
        ms = s["metrics_mean"]["states"]
        print(
            f"{name:>20}: {s['train_seconds']:6.1f} s training ({s['train_seconds'] / TARGET_S:.2f} "
            f"of the {TARGET_S:.0f} s target), {s['iterations_per_second']:.0f} it/s, "
            f"IoU {ms['iou']:.4f}, false-safe {100 * ms['false_safe']:.2f} %"
        )
    print(f"backup loss / pde loss training time: {seconds[1] / seconds[0]:.2f}")


if __name__ == "__main__":
    main()
