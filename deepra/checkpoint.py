"""Atomic file writes for artifacts and checkpoints (grid values, networks, agents), and the
signal handling that lets a long loop checkpoint before it stops."""

from __future__ import annotations

import contextlib
import os
import signal
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch


def atomic_torch_save(payload: Any, path: str | os.PathLike) -> Path:
    """``torch.save`` to a temporary file beside ``path``, then rename it over ``path``.

    A reader never sees a half-written file: an interruption leaves the previous version
    (or nothing) in place, and the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        torch.save(payload, tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def read_payload(
    path: str | os.PathLike,
    fmt: str,
    version: int,
    what: str,
    error: type[Exception],
    mmap: bool = False,
) -> dict[str, Any]:
    """A deepra file's dict payload (tensors and plain data only, ``weights_only``), with its
    ``format`` and ``format_version`` checked; every problem is an ``error`` naming the file
    and ``what`` it should have been. ``mmap``: tensors stay backed by the file (read on
    use, and the pages can be dropped again) instead of being read into memory."""
    path = Path(path)
    if not path.is_file():
        raise error(f"no {what} at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except Exception as e:  # noqa: BLE001 - torch raises many types for a bad file
        raise error(f"{path} is not a readable {what} (truncated or corrupt?): {e}") from None
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise error(f"{path} is not a deepra {what}")
    if payload.get("format_version") != version:
        raise error(
            f"{path} has format version {payload.get('format_version')}, expected {version}"
        )
    return payload


@contextlib.contextmanager
def stop_on_signals(flag: dict[str, Any]) -> Iterator[None]:
    """While inside, SIGINT/SIGTERM set ``flag["stop"] = True`` and ``flag["signal"]`` (its
    name), so the loop can finish its step, checkpoint and return; a second signal aborts at
    once (``KeyboardInterrupt``). Outside the main thread signals cannot be caught, and
    nothing is installed."""

    def handler(signum: int, frame: Any) -> None:
        if flag.get("stop"):
            raise KeyboardInterrupt
        flag["stop"] = True
        flag["signal"] = signal.Signals(signum).name

    old = {}
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, handler)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
