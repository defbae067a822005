"""Independent reference pieces shared by several test modules."""

from __future__ import annotations

import math

from scipy.optimize import brentq

# The paper's failure set (docs/reference.md) as a set config: |x| > 1.5, or pi/8 < theta < pi/4.
PAPER_FAILURE_CONFIG = {
    "type": "union",
    "sets": [
        {
            "type": "complement",
            "set": {"type": "box", "lo": [-1.5, None, None, None], "hi": [1.5, None, None, None]},
        },
        {"type": "box", "lo": [None, "pi / 8", None, None], "hi": [None, "pi / 4", None, None]},
    ],
}


def sinh_parameters(lo: float, hi: float, c: float, beta: float) -> tuple[float, float]:
    """``x(xi) = c + A sinh(beta (xi - xi0))`` with ``x(0) = lo``, ``x(1) = hi``: ``(A, xi0)``.

    Solved with scipy's root finder, independently of ``deepra.grid.grid.Axis``.
    """
    xi0 = brentq(
        lambda z: (hi - c) * math.sinh(beta * z) - (c - lo) * math.sinh(beta * (1 - z)),
        1e-12,
        1 - 1e-12,
        xtol=1e-15,
    )
    return (hi - c) / math.sinh(beta * (1 - xi0)), xi0


def load_experiment(name: str):
    """Import ``experiments/<name>.py`` (not a package) as a module, for its ``run()``."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"experiment_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
