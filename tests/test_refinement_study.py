"""Smoke test of the refinement-study app on tiny grids (the real study is committed)."""

import csv
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import open_dict
from reference import load_experiment

ROOT = Path(__file__).resolve().parents[1]


def test_refinement_study_tiny(tmp_path):
    app = load_experiment("refinement_study")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(
            config_name="refinement_study",
            overrides=[
                "horizon=0.1",
                "slice_times=[-0.1]",
                "lattice=41",
                "solver.compile=false",
                f"cache_dir={tmp_path / 'cache'}",
                f"results_dir={tmp_path / 'out'}",
            ],
        )
    with open_dict(cfg):
        cfg.runs = {
            "coarse": {"shape": [9, 9, 9, 9], "stretch": [0, 0, 0, 0], "vel_bounds": [10, 10]},
            "fine": {"shape": [9, 9, 13, 13], "stretch": [0, 0, 3, 3], "vel_bounds": [6, 8]},
        }
        cfg.reference = "fine"
    rows = app.run(cfg)
    assert {r["run"] for r in rows} == {"coarse", "fine"}
    ref = next(r for r in rows if r["run"] == "fine")
    assert ref["iou_vs_reference"] == 1.0 and ref["hausdorff_vs_reference"] == 0.0
    for name in ("refinement.csv", "refinement.md", "refinement.png", "config.yaml"):
        assert (tmp_path / "out" / name).is_file(), name
    with open(tmp_path / "out" / "refinement.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 2 and 0.0 <= float(table[0]["share_in_set"]) <= 1.0


def test_refinement_study_rejects_unknown_reference(tmp_path):
    import pytest

    app = load_experiment("refinement_study")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(
            config_name="refinement_study", overrides=[f"results_dir={tmp_path}", "reference=nope"]
        )
    with pytest.raises(ValueError, match="reference 'nope'"):
        app.run(cfg)
