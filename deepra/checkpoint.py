"""Atomic file writes for artifacts and checkpoints (grid values, networks, agents), and the
signal handling that lets a long loop checkpoint before it stops."""

from __future__ import annotations

import contextlib
import os
import pickle
import re
import signal
import tempfile
import warnings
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


def load_data(
    path: str | os.PathLike, what: str, error: type[Exception], mmap: bool = False
) -> Any:
    """``torch.load`` with ``weights_only=True``: tensors and plain data only, so that no file
    can run code when loaded. A file that is not that is an ``error`` naming it and ``what``
    it should have been, without torch's advice to retry with pickle."""
    path = Path(path)
    if not path.is_file():
        raise error(f"no {what} at {path}")
    try:
        with warnings.catch_warnings():
            # a plain pickle (not a torch zip) warns about its protocol before it is refused
            warnings.simplefilter("ignore", UserWarning)
            return torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as e:
        reason = _unpickler_reason(e)
        if reason.startswith("Unsupported global"):  # a pickle of objects, i.e. of code
            raise error(
                f"{path} is not a readable deepra {what}: it holds objects other than tensors "
                f"and plain data ({reason}), and deepra loads data only"
            ) from None
        raise error(
            f"{path} is not a readable deepra {what} (truncated or corrupt?): {reason}; "
            "deepra loads data only"
        ) from None
    except Exception as e:  # noqa: BLE001 - torch raises many types for a bad file
        raise error(
            f"{path} is not a readable deepra {what} (truncated or corrupt?): {_first_line(e)}; "
            "deepra loads data only"
        ) from None


def _unpickler_reason(e: Exception) -> str:
    """What torch's weights-only unpickler refused, without its advice (which is to load
    with ``weights_only=False``, i.e. to run the file's code)."""
    text = str(e)
    m = re.search(r"WeightsUnpickler error:\s*(.*?)(?:\. |\.?\n|$)", text, re.S)
    reason = m.group(1).strip() if m else ""
    if not reason or "weights_only" in reason:
        return "objects torch will not load as data"
    return reason


def _first_line(e: Exception) -> str:
    """The first sentence of torch's error (the rest is advice)."""
    line = re.split(r"\. |\n", str(e).strip(), maxsplit=1)[0].rstrip(".")
    return line if line and "weights_only" not in line else type(e).__name__


def read_payload(
    path: str | os.PathLike,
    fmt: str,
    version: int,
    what: str,
    error: type[Exception],
    mmap: bool = False,
) -> dict[str, Any]:
    """A deepra file's dict payload (:func:`load_data`), with its ``format`` and
    ``format_version`` checked; every problem is an ``error`` naming the file and ``what``
    it should have been. ``mmap``: tensors stay backed by the file (read on use, and the
    pages can be dropped again) instead of being read into memory."""
    path = Path(path)
    payload = load_data(path, what, error, mmap)
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise error(f"{path} is not a deepra {what}")
    check_version(payload, path, version, error)
    return payload


def check_version(
    payload: dict[str, Any], path: Path, version: int, error: type[Exception]
) -> None:
    """Refuse a payload of another ``format_version``."""
    if payload.get("format_version") != version:
        raise error(
            f"{path} has format version {payload.get('format_version')}, expected {version}"
        )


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
