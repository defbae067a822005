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
