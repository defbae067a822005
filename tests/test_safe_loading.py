"""No deepra file runs code when loaded: every loader reads tensors and plain data only."""

from __future__ import annotations

import pathlib
from pathlib import Path

import pytest
import torch

from deepra.agents.evaluate import load_actor
from deepra.agents.train import ACTOR_FORMAT, CHECKPOINT_FORMAT, train
from deepra.checkpoint import load_data
from deepra.config import app_config
from deepra.grid import io as grid_io
from deepra.neural.value import FORMAT as NETWORK_FORMAT
from deepra.neural.value import NeuralValue

REPO = Path(__file__).resolve().parents[1]


class Touch:
    """Unpickling this creates ``marker``: what a crafted file could do instead."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (self.marker,))


def _crafted(path: Path, payload: dict) -> Path:
    torch.save(payload, path)
    return path


def _resume(path: Path) -> None:
    """The trainer's resume path on the run directory that holds ``path``."""
    cfg = app_config(
        "train_agent",
        [
            "method=sac",  # no filter, so no grid to solve
            "resume=true",
            "progress=false",
            "agent.hidden=[8,8]",
            "train.total_steps=10",
            "train.threads=1",
            f"cache_dir={path.parent / 'cache'}",
        ],
    )
    train(cfg, path.parent)


def _tagged(fmt: str, marker: Path) -> dict:
    return {"format": fmt, "format_version": 1, "payload": Touch(marker)}


# (file name, payload, loader, what the error calls the file)
CASES = {
    "network": (
        "value.pt",
        lambda m: _tagged(NETWORK_FORMAT, m),
        NeuralValue.load,
        "network file",
    ),
    "actor": (
        "actor.pt",
        lambda m: {"format": ACTOR_FORMAT, "actor": Touch(m), "config": {}},
        lambda p: load_actor(p, 5, 1),
        "actor file",
    ),
    "legacy actor": (
        "actor.pt",
        lambda m: {"actor": Touch(m), "config": {}},
        lambda p: load_actor(p, 5, 1),
        "actor file",
    ),
    "sac checkpoint": (
        "checkpoint.pt",
        lambda m: _tagged(CHECKPOINT_FORMAT, m),
        _resume,
        "SAC checkpoint",
    ),
    "grid artifact": (
        "grid.pt",
        lambda m: _tagged(grid_io.FORMAT, m),
        grid_io.load,
        "grid-value file",
    ),
}


def test_the_crafted_payload_runs_code_under_pickle(tmp_path):
    """The payload is live: loading it with pickle creates the marker."""
    marker = tmp_path / "marker"
    path = _crafted(tmp_path / "x.pt", _tagged("x", marker))
    torch.load(path, weights_only=False)
    assert marker.exists()


@pytest.mark.parametrize("kind", list(CASES))
def test_crafted_file_is_refused_without_running_code(tmp_path, kind, one_thread):
    name, payload, loader, what = CASES[kind]
    marker = tmp_path / "marker"
    path = _crafted(tmp_path / name, payload(marker))
    with pytest.raises(ValueError, match=f"not a readable deepra {what}") as err:
        loader(path)
    assert not marker.exists(), f"loading a crafted {kind} ran its code"
    msg = str(err.value)
    assert str(path) in msg and "holds objects other than tensors and plain data" in msg
    assert "deepra loads data only" in msg
    assert "weights_only=False" not in msg and "weights_only` set to `False" not in msg


@pytest.mark.parametrize("content", [b"not a torch file", b"PK\x03\x04 truncated zip"])
def test_garbage_file_error_gives_no_pickle_advice(tmp_path, content):
    path = tmp_path / "bad.pt"
    path.write_bytes(content)
    with pytest.raises(ValueError, match="not a readable deepra actor file") as err:
        load_actor(path, 5, 1)
    assert str(path) in str(err.value) and "weights_only" not in str(err.value)


def test_committed_actor_files_load_data_only():
    """The actors committed before ``actor.pt`` had a format tag load as they are."""
    files = sorted((REPO / "experiments" / "results").rglob("actors/*.pt"))
    assert files, "no committed actor files found under experiments/results"
    for path in files:
        cfg = load_data(path, "actor file", ValueError)["config"]
        obs_dim = 5 + 2 * bool(cfg["env"].get("observe_time", False))
        actor = load_actor(path, obs_dim, 1)
        assert all(torch.isfinite(p).all() for p in actor.parameters()), path
