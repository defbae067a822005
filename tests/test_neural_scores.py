"""The set scores of experiments/analysis/neural_scores, against counts made by hand."""

from __future__ import annotations

import pytest
import torch

from experiments.analysis.neural_scores import scores


def test_scores_count_the_sets_by_hand():
    learned = torch.tensor([1.0, 1.0, -1.0, -1.0, 0.0])  # safe: 0, 1, 4 (V = 0 is safe)
    truth = torch.tensor([2.0, -0.5, -3.0, 0.1, 0.0])  # safe: 0, 3, 4
    s = scores(learned, truth)
    assert s["iou_safe"] == pytest.approx(2 / 4)  # {0, 4} of {0, 1, 3, 4}
    assert s["iou_brt"] == pytest.approx(1 / 3)  # {2} of {1, 2, 3}
    assert s["false_safe"] == pytest.approx(1 / 5)  # node 1
    assert s["false_safe_of_learned"] == pytest.approx(1 / 3)
    assert s["false_unsafe"] == pytest.approx(1 / 5)  # node 3
    same = scores(truth, truth)
    assert same["iou_safe"] == same["iou_brt"] == 1.0 and same["false_safe"] == 0.0


def test_certifying_the_truth_itself_finds_no_false_safe_state(tmp_path):
    """experiments/analysis/neural_certify on the double integrator's own grid value: the
    value is the truth, so ``{V >= delta}`` (delta >= 0) holds no false-safe state, and the
    reach-avoid criterion counts at least the safety criterion's violations."""
    import json

    from hydra import compose, initialize_config_dir
    from reference import load_experiment

    from experiments.analysis.common import REPO_ROOT
    from experiments.analysis.neural_certify import main

    with initialize_config_dir(config_dir=str(REPO_ROOT / "conf"), version_base=None):
        cfg = compose("solve_grid", ["problem=double_integrator", "progress=false",
                                     "solver.compile=false", "solver.device=cpu"])  # fmt: skip
    summary = load_experiment("solve_grid").run(cfg, tmp_path / "run", base_dir=tmp_path)
    out = tmp_path / "cert"
    main([f"truth={summary['artifact']}", "--problem", "double_integrator", "--out", str(out),
          "--n-calibrate", "300", "--n-verify", "300", "--base-dir", str(tmp_path),
          "--criteria", "safety,reach_avoid"])  # fmt: skip
    found = json.loads((out / "certificates.json").read_text())["truth"]
    safety, reach = found["safety"], found["reach_avoid"]
    for c in (safety, reach):
        assert c["n_calibrate"] == 300 and c["delta"] >= 0 and c["false_safe"] == 0.0
        assert 0 < c["true_safe_kept"] <= 1 and c["learned_share"] <= c["learned_share_at_zero"]
        if c["delta"] == 0:
            assert c["true_safe_kept"] == 1.0
    # the same calibration rollouts (same seed): a failure is a reach-avoid violation too
    assert reach["calibration_violations"] >= safety["calibration_violations"]
    assert safety["calibration_violations"] == safety["calibration_failures"]
    lines = (out / "certification.md").read_text().splitlines()
    assert len(lines) == 4 and "| truth | safety |" in lines[2]
    with pytest.raises(SystemExit, match="unknown criteria"):
        main(["a=b.pt", "--out", str(out), "--criteria", "safe"])
