"""Grid artifacts: round trip, refusing the wrong problem or a damaged file, the solve cache."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

import deepra.grid.io as gio
from deepra.grid import Grid, GridValue, SolverSettings
from deepra.grid.io import ArtifactError, config_hash, load, save, solve_cached
from deepra.problem import problem_from_config

DI = {
    "name": "di_io_test",
    "dynamics": {"name": "double_integrator", "u_max": 1.0, "disturbance": 0.1},
    "target": {"type": "box", "lo": [-0.25, -0.25], "hi": [0.25, 0.25]},
    "failure": {
        "type": "complement",
        "set": {"type": "box", "lo": [-1.0, None], "hi": [1.0, None]},
    },
    "horizon": 0.5,
    "mode": "tube",
}
GRID = Grid.from_bounds([-1.5, -2.0], [1.5, 2.0], [11, 13])
FAST = SolverSettings(compile=False, dtype="float64", device="cpu")


def make_value(cfg=DI, dtype=torch.float32, seed=0):
    rng = np.random.default_rng(seed)
    times = torch.tensor([-0.5, -0.25, 0.0], dtype=torch.float64)
    values = torch.tensor(rng.standard_normal((3, *GRID.shape)), dtype=dtype)
    return GridValue(
        GRID, times, values, problem=problem_from_config(cfg), metadata={"steps": 7, "note": "test"}
    )


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64], ids=str)
def test_save_load_round_trip(tmp_path, dtype):
    gv = make_value(dtype=dtype)
    path = save(gv, tmp_path / "sub" / "v.pt")
    assert path.is_file()
    assert [p.name for p in path.parent.iterdir()] == ["v.pt"]  # no temporary file left behind
    back = load(path, expect_problem=DI)
    assert back.values.dtype == dtype and torch.equal(back.values, gv.values)
    mapped = load(path, expect_problem=DI, mmap=True)  # file-backed, the same values
    assert torch.equal(mapped.values, gv.values)
    assert torch.equal(back.times, gv.times)
    assert back.grid == GRID
    assert back.metadata["steps"] == 7 and back.metadata["note"] == "test"
    assert back.metadata["path"] == str(path)
    # the problem comes back from its config and computes the same functions
    x = GRID.states()
    torch.testing.assert_close(back.problem.terminal_value(x), gv.problem.terminal_value(x))
    assert back.problem.mode == gv.problem.mode and back.problem.horizon == 0.5
    # and the value function itself evaluates identically
    pts = torch.tensor(np.random.default_rng(1).uniform([-1.5, -2], [1.5, 2], (50, 2)))
    torch.testing.assert_close(back.value(pts, -0.1), gv.value(pts, -0.1))


def test_load_without_expectation_and_name_is_ignored(tmp_path):
    gv = make_value()
    path = save(gv, tmp_path / "v.pt")
    x = GRID.states()
    # no expectation: the artifact loads whole, its problem rebuilt from the stored config
    plain = load(path)
    assert torch.equal(plain.values, gv.values) and torch.equal(plain.times, gv.times)
    assert plain.grid == GRID and plain.metadata["steps"] == 7
    assert plain.problem is not None
    assert plain.problem.mode == "tube" and plain.problem.horizon == 0.5
    torch.testing.assert_close(plain.problem.terminal_value(x), gv.problem.terminal_value(x))
    # label and grid are not part of the problem's math: another name and grid still load
    renamed = dict(DI, name="another_label", grid={"lo": [0], "hi": [1], "shape": [3]})
    back = load(path, expect_problem=renamed)
    assert torch.equal(back.values, gv.values) and back.grid == GRID
    assert back.problem is not None and back.problem.horizon == 0.5
    # ... while the same renamed config with other math is still refused
    with pytest.raises(ArtifactError, match=r"differs in: horizon\)$"):
        load(path, expect_problem=dict(renamed, horizon=1.0))


@pytest.mark.parametrize(
    "changes, key",
    [
        (dict(horizon=1.0), "horizon"),
        (dict(mode="set"), "mode"),
        (
            dict(dynamics={"name": "double_integrator", "u_max": 2.0, "disturbance": 0.1}),
            "dynamics",
        ),
        (dict(target={"type": "box", "lo": [-0.3, -0.25], "hi": [0.25, 0.25]}), "target"),
    ],
)
def test_load_refuses_a_different_problem_and_names_the_key(tmp_path, changes, key):
    path = save(make_value(), tmp_path / "v.pt")
    other = dict(copy.deepcopy(DI), **changes)
    with pytest.raises(ArtifactError, match=rf"differs in: {key}\)$"):
        load(path, expect_problem=other)


def test_load_refuses_several_differences_listing_all(tmp_path):
    path = save(make_value(), tmp_path / "v.pt")
    other = dict(copy.deepcopy(DI), horizon=2.0, mode="avoid")
    with pytest.raises(ArtifactError, match="differs in: horizon, mode"):
        load(path, expect_problem=other)


def test_missing_file(tmp_path):
    with pytest.raises(ArtifactError, match="no grid-value file"):
        load(tmp_path / "nothing.pt")


@pytest.mark.parametrize("keep", [0.0, 0.1, 0.5, 0.9, 0.999])
def test_truncated_file_is_an_artifact_error(tmp_path, keep):
    path = save(make_value(), tmp_path / "v.pt")
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(ArtifactError):
        load(path)


def test_flipped_byte_in_the_values_is_an_artifact_error(tmp_path):
    gv = make_value()
    path = save(gv, tmp_path / "v.pt")
    data = bytearray(path.read_bytes())
    raw = gv.values.numpy().tobytes()
    at = data.find(raw)
    assert at >= 0, "the values are stored uncompressed in the archive"
    data[at + len(raw) // 2] ^= 0x40
    path.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="corrupt"):
        load(path)


def test_checksum_catches_values_changed_behind_its_back(tmp_path):
    """A well-formed archive whose values no longer match the stored SHA-256."""
    path = save(make_value(), tmp_path / "v.pt")
    payload = torch.load(path, weights_only=True)
    payload["values"][0, 3, 4] += 1e-3
    torch.save(payload, path)
    with pytest.raises(ArtifactError, match="do not match the stored checksum"):
        load(path)


def test_not_an_artifact(tmp_path):
    p = tmp_path / "other.pt"
    torch.save({"format": "something.else", "values": torch.zeros(3)}, p)
    with pytest.raises(ArtifactError, match="not a deepra grid-value file"):
        load(p)
    payload = torch.load(save(make_value(), tmp_path / "v.pt"), weights_only=True)
    payload["format_version"] = 99
    torch.save(payload, p)
    with pytest.raises(ArtifactError, match="format version 99"):
        load(p)
    del payload["grid"]
    payload["format_version"] = gio.FORMAT_VERSION
    torch.save(payload, p)
    with pytest.raises(ArtifactError, match="malformed"):
        load(p)


def test_interrupted_save_leaves_no_file(tmp_path, monkeypatch):
    path = tmp_path / "v.pt"
    save(make_value(seed=1), path)
    before = path.read_bytes()

    def broken_save(obj, f):
        with open(f, "wb") as fh:
            fh.write(b"half an archive")
        raise OSError("disk full")

    monkeypatch.setattr(gio.torch, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        save(make_value(seed=2), path)
    assert path.read_bytes() == before  # the old artifact is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["v.pt"]


def test_solve_cached_solves_once(tmp_path, monkeypatch):
    calls = []
    real_solve = gio.solve

    def counting_solve(*args, **kwargs):
        calls.append(args)
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(gio, "solve", counting_solve)
    times = [-0.2, -0.1, 0.0]
    v1, p1, cached1 = solve_cached(DI, GRID, times, FAST, tmp_path, progress=False)
    v2, p2, cached2 = solve_cached(DI, GRID, times, FAST, tmp_path, progress=False)
    assert (cached1, cached2) == (False, True) and len(calls) == 1
    assert p1 == p2 and p1.is_file()
    assert torch.equal(v1.values, v2.values) and torch.equal(v1.times, v2.times)
    assert v1.metadata["config_hash"] == config_hash(DI, GRID, times, FAST)
    # the name is only a label: same math, same entry
    _, p3, cached3 = solve_cached(
        dict(DI, name="renamed"), GRID, times, FAST, tmp_path, progress=False
    )
    assert cached3 and p3 == p1 and len(calls) == 1
    # a different setting is a different entry
    _, p4, cached4 = solve_cached(
        DI,
        GRID,
        times,
        SolverSettings(compile=False, scheme="eno2", integrator="rk2"),
        tmp_path,
        progress=False,
    )
    assert not cached4 and p4 != p1 and len(calls) == 2
    # a damaged entry is solved again, not trusted
    p1.write_bytes(p1.read_bytes()[:100])
    with pytest.warns(UserWarning, match=f"cache entry {p1}: it is unreadable"):
        v5, _, cached5 = solve_cached(DI, GRID, times, FAST, tmp_path, progress=False)
    assert not cached5 and len(calls) == 3 and torch.equal(v5.values, v1.values)
    assert v5.metadata["numerics_version"] == gio.NUMERICS_VERSION
    # an entry solved by other numerics (an older solver) is solved again, not served
    old = torch.load(p1, weights_only=True)
    old["numerics_version"] = gio.NUMERICS_VERSION - 1
    torch.save(old, p1)
    assert load(p1).metadata["numerics_version"] == gio.NUMERICS_VERSION - 1
    with pytest.warns(UserWarning, match=f"solved by numerics {gio.NUMERICS_VERSION - 1},"):
        _, _, cached6 = solve_cached(DI, GRID, times, FAST, tmp_path, progress=False)
    assert not cached6 and len(calls) == 4
    del old["numerics_version"]  # files from before the field existed count as unknown numerics
    torch.save(old, p1)
    with pytest.warns(UserWarning, match="solved by numerics None"):
        _, _, cached7 = solve_cached(DI, GRID, times, FAST, tmp_path, progress=False)
    assert not cached7 and len(calls) == 5
    _, _, cached8 = solve_cached(DI, GRID, times, FAST, tmp_path, progress=False)
    assert cached8 and len(calls) == 5


def test_config_hash_depends_on_what_matters():
    times = [-0.5, 0.0]
    h = config_hash(DI, GRID, times, FAST)
    assert h == config_hash(dict(DI, name="x"), GRID, times, FAST)
    assert h == config_hash(
        DI, GRID, times, SolverSettings(compile=True, dtype="float64", device="cuda")
    )
    assert h != config_hash(dict(DI, horizon=1.0), GRID, times, FAST)
    assert h != config_hash(DI, Grid.from_bounds([-1.5, -2.0], [1.5, 2.0], [11, 15]), times, FAST)
    assert h != config_hash(DI, GRID, [-0.4, 0.0], FAST)
    assert h != config_hash(DI, GRID, times, SolverSettings(compile=False, dtype="float32"))
    assert not math.isnan(float(int(h, 16)))


def test_dense_end_is_checked_before_any_solve(tmp_path, monkeypatch):
    monkeypatch.setattr(gio, "solve", lambda *a, **k: pytest.fail("solved before the check"))
    call = lambda dense: gio.solve_to_deadline(  # noqa: E731
        DI, GRID, 3, dense, FAST, tmp_path, progress=False
    )
    with pytest.raises(ValueError, match=r"dense_end.span must be in \(0, horizon = 0.5\]"):
        call({"span": 2.0, "n_times": 5})
    with pytest.raises(ValueError, match="dense_end.n_times must be at least 2"):
        call({"span": 0.2, "n_times": 1})
    with pytest.raises(ValueError, match="unknown key.*'seconds'"):
        call({"seconds": 0.2, "n_times": 5})
    with pytest.raises(ValueError, match="n_times must be at least 2"):
        gio.solve_to_deadline(DI, GRID, 1, None, FAST, tmp_path, progress=False)


def test_splice_end_refuses_other_grids_and_longer_ends():
    from deepra.grid.value import splice_end

    v = make_value()
    other = GridValue(
        Grid.from_bounds([-1.5, -2.0], [1.5, 2.0], [11, 11]),
        v.times,
        torch.zeros(3, 11, 11),
    )
    with pytest.raises(ValueError, match="different grids"):
        splice_end(v, other)
    longer = GridValue(GRID, torch.tensor([-1.0, 0.0]), torch.zeros(2, *GRID.shape))
    with pytest.raises(ValueError, match="must cover"):
        splice_end(v, longer)


def test_dense_end_slices_fix_the_time_interpolation_near_the_deadline(tmp_path):
    """The double integrator's tube value, V = max(x - 1, x + v tau + tau^2 / 2 - 1), is
    quadratic in the time-to-go: read between slices 0.5 s apart it is off by ~1e-2 at
    tau = 0.05; with dense slices over the last 0.2 s it is the analytic value."""
    cfg = {
        "problem": {
            "dynamics": {"name": "double_integrator", "u_max": 1.0, "disturbance": 0.0},
            "target": {"type": "box", "lo": [1.0, None], "hi": [1000.0, None]},
            "failure": {
                "type": "complement",
                "set": {"type": "box", "lo": [-100.0, -100.0], "hi": [100.0, 100.0]},
            },
            "horizon": 1.0,
            "mode": "tube",
            "grid": {"lo": [-3.0, -2.5], "hi": [3.0, 2.5], "shape": [41, 41]},
        },
        "solver": {"compile": False, "dtype": "float64", "device": "cpu"},
        "n_times": 3,
        "cache_dir": str(tmp_path),
        "dense_end": None,
    }
    coarse, _, _ = gio.solve_from_config(cfg, tmp_path, progress=False)
    dense, _, _ = gio.solve_from_config(
        dict(cfg, dense_end={"span": 0.2, "n_times": 5}), tmp_path, progress=False
    )
    # [-1, -0.5] from the long solve, then the second solve's 5 slices over [-0.2, 0]
    assert dense.times.tolist() == pytest.approx([-1.0, -0.5, -0.2, -0.15, -0.1, -0.05, 0.0])
    assert dense.metadata["dense_end"]["n_times"] == 5
    # the two solves agree where both have a slice (t = 0 is the terminal value itself)
    torch.testing.assert_close(dense.values[-1], coarse.values[-1])
    # states where the analytic V is the smooth branch x + v tau + tau^2/2 - 1
    x = torch.tensor([[0.0, 0.5], [0.3, 1.0], [-0.5, 0.8]], dtype=torch.float64)
    tau = 0.05
    exact = x[:, 0] + x[:, 1] * tau + tau**2 / 2 - 1
    err_coarse = (coarse.evaluate(x, -tau).value - exact).abs().max()
    err_dense = (dense.evaluate(x, -tau).value - exact).abs().max()
    assert err_coarse > 5e-3, err_coarse
    assert err_dense < 1e-3, err_dense


def test_splice_end_keeps_the_earlier_slices_and_takes_the_end():
    from deepra.grid.value import splice_end

    long = GridValue(
        GRID,
        torch.tensor([-1.0, -0.5, 0.0], dtype=torch.float64),
        torch.arange(3.0).reshape(3, 1, 1).expand(3, *GRID.shape),
    )
    end = GridValue(
        GRID,
        torch.tensor([-0.4, -0.2, 0.0], dtype=torch.float64),
        10 + torch.arange(3.0).reshape(3, 1, 1).expand(3, *GRID.shape),
    )
    out = splice_end(long, end)
    assert out.times.tolist() == [-1.0, -0.5, -0.4, -0.2, 0.0]
    assert out.values[:, 0, 0].tolist() == [0.0, 1.0, 10.0, 11.0, 12.0]
