"""``torch.compile`` with eager torch as the fallback, for the grid solver's step and the
neural trainer's loss."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any


def compile_or_eager(
    fn: Callable[..., Any], doing: str, fullgraph: bool = False
) -> Callable[..., Any]:
    """``torch.compile(fn)``, falling back to ``fn`` itself if compiling fails on the first call.

    Compilation is lazy, so a missing C++ compiler or an unsupported backend only shows up
    when the function first runs; eager torch computes the same answer, only slower. The
    warning says what then runs eagerly (``doing``: "solving", "training").
    """
    import torch

    state = {"fn": torch.compile(fn, dynamic=False, fullgraph=fullgraph)}

    def call(*args: Any) -> Any:
        try:
            return state["fn"](*args)
        except Exception as e:  # noqa: BLE001 - any compiler failure: eager is correct
            if state["fn"] is fn:
                raise
            warnings.warn(
                f"torch.compile failed ({type(e).__name__}: {e}); {doing} in eager mode",
                stacklevel=2,
            )
            state["fn"] = fn
            return fn(*args)

    return call
