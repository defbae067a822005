"""experiments/analysis/heldout_seeds.py on hand-made runs: pooled counts, exact bounds,
the separation verdict and the permutation p-value."""

from __future__ import annotations

import csv
import math

import pytest
from scipy import stats as sps

from experiments.analysis import heldout_seeds as hs


def _run(root, method, seed, n, unsafe, in_target, reward):
    d = root / f"{method}_seed{seed}"
    d.mkdir(parents=True)
    rows = [{"method": method, "seed": seed, "episode": i, "unsafe": int(i < unsafe),
             "in_target_final": int(i < in_target), "reward_first_10s": reward}
            for i in range(n)]  # fmt: skip
    with (d / "episodes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_permutation_p_matches_a_brute_force_count():
    a, b = [1.0, 2.0, 3.0], [4.0, 5.0, 6.0]
    # |mean difference| 3 is reached only by the two extreme splits of the C(6, 3) = 20
    assert hs.permutation_p(a, b) == pytest.approx(2 / 20)
    assert hs.permutation_p([1.0, 1.0], [1.0, 1.0]) == 1.0
    with pytest.raises(ValueError, match="at least one"):
        hs.permutation_p([], [1.0])


def test_compare_pools_seeds_and_bounds_them(tmp_path):
    for s in (13, 23):
        _run(tmp_path / "tuned", "sac_racbf", s, 50, 0, 49, 700.0 + s)
    for s in (63, 73):
        _run(tmp_path / "held", "sac_racbf", s, 50, 1 if s == 63 else 0, 20, 600.0 + s)
    _run(tmp_path / "sac", "sac", 13, 50, 50, 0, 800.0)
    out = tmp_path / "out"
    assert hs.main(["--tuned", str(tmp_path / "tuned"), "--heldout", str(tmp_path / "held"),
                    "--sac", str(tmp_path / "sac"), "--out", str(out)]) == 0  # fmt: skip
    rows = list(csv.DictReader((out / "compare.csv").open()))
    tuned, held = rows
    assert (tuned["group"], tuned["episodes"], tuned["in_target"]) == ("tuned", "100", "98")
    assert (held["unsafe"], held["in_target"]) == ("1", "40")
    # the exact one-sided bound against scipy's beta quantile
    assert float(held["pct_unsafe_upper95"]) == pytest.approx(
        100 * sps.beta.ppf(0.95, 2, 99), rel=1e-6
    )
    assert float(tuned["pct_unsafe_upper95"]) == pytest.approx(100 * (1 - 0.05 ** (1 / 100)))
    assert float(held["reward_last_vs_sac"]) == pytest.approx(((663 + 673) / 2) / 800)
    md = (out / "compare.md").read_text()
    assert "98 / 100 tuned against 40 / 100 held-out: separated" in md
    assert "permutation p = 0.333" in md  # 2 of the 6 splits of 2 + 2 are as far apart
    assert "SAC-RACBF-noreset: no tuned runs" in md
    assert not math.isnan(float(tuned["reward_last_std"]))


def test_one_seed_has_no_spread_as_in_table_1():
    """A group of one seed prints its mean alone (NaN spread), as ``aggregate.py`` does."""
    row = hs.summarise("held-out", "sac_racbf", [{"seed": 63, "reward_last": 640.0,
                        "episodes": 10, "unsafe": 0, "in_target": 9}], 800.0)  # fmt: skip
    assert math.isnan(row["reward_last_std"])
    column = dict(hs.COLUMNS)[f"10 s reward, last {hs.LAST} (mean ± std over seeds)"]
    assert column(row) == "640.0"


def test_any_two_groups_compare_under_their_own_names(tmp_path):
    """``--names`` and ``--title`` (Table 1's value against the margin value, say)."""
    _run(tmp_path / "a", "sac_racbf", 13, 20, 0, 20, 700.0)
    _run(tmp_path / "b", "sac_racbf", 13, 20, 0, 19, 650.0)
    _run(tmp_path / "sac", "sac", 13, 20, 20, 0, 700.0)
    out = tmp_path / "out"
    args = ["--tuned", str(tmp_path / "a"), "--heldout", str(tmp_path / "b"), "--sac",
            str(tmp_path / "sac"), "--out", str(out), "--names", "old value", "margin value",
            "--title", "Two values."]  # fmt: skip
    assert hs.main(args) == 0
    md = (out / "compare.md").read_text()
    assert md.startswith("Two values. Pooled")
    assert "| old value | SAC-RACBF |" in md and "| margin value | SAC-RACBF |" in md
    assert "20 / 20 old value against 19 / 20 margin value: not separated" in md
    assert "SAC-RACBF-noreset: no old value runs" in md
