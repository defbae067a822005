"""``compile_or_eager``: a compiler failure on the first call falls back to eager, once, with
a warning; the function's own errors are not swallowed."""

from __future__ import annotations

import pytest
import torch

from deepra.compiling import compile_or_eager


def test_a_failing_compiler_falls_back_to_eager_with_a_warning(monkeypatch):
    def broken(fn, **kw):
        def call(*args):
            raise RuntimeError("no C++ compiler")

        return call

    monkeypatch.setattr(torch, "compile", broken)
    calls = []

    def double(x):
        calls.append(x)
        if x < 0:
            raise ValueError("negative")
        return 2 * x

    f = compile_or_eager(double, "solving")
    with pytest.warns(UserWarning, match="no C\\+\\+ compiler.*solving in eager mode"):
        assert f(3) == 6
    assert f(4) == 8 and calls == [3, 4]  # eager from then on, no second warning
    with pytest.raises(ValueError, match="negative"):
        f(-1)
