"""experiments/analysis/safety_at_scale.py on hand-made run dirs: counts, exact bounds and
the separation verdict."""

from __future__ import annotations

import csv
import json

import pytest
from scipy import stats as sps

from experiments.analysis import safety_at_scale as sas


def _run(path, method, unsafe, missed, n, chains, disturbance="none", continued=False):
    path.mkdir(parents=True)
    rows = []
    for i in range(n):
        rows.append({"actor": "a", "chain": i % chains, "episode": i // chains,
                     "unsafe": int(i < unsafe), "in_target_final": int(i >= missed),
                     "start": "continued" if continued and i >= chains else "fresh"})  # fmt: skip
    with (path / "episodes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    summary = {"actor": ["a.pt", "b.pt"], "method": method, "episodes": n,
               "disturbance": disturbance, "interventions_per_episode": 3.0,
               "fallbacks_per_episode": 1.0, "reward_first_10s": 500.0}  # fmt: skip
    (path / "summary.json").write_text(json.dumps(summary))
    return path


def test_table_counts_bounds_and_separation(tmp_path):
    runs = [
        _run(tmp_path / "cbf", "sac_cbf", 40, 1000, 1000, 100),
        _run(tmp_path / "racbf", "sac_racbf", 0, 12, 1000, 100),
        _run(tmp_path / "chain", "sac_racbf_noreset", 1, 3, 1000, 100, continued=True),
        _run(tmp_path / "cbf_adv", "sac_cbf", 0, 1000, 1000, 100, "adversarial"),
        _run(tmp_path / "racbf_adv", "sac_racbf", 1, 20, 1000, 100, "adversarial"),
    ]
    assert sas.main([*map(str, runs), "--out", str(tmp_path / "out")]) == 0
    with (tmp_path / "out" / "table.csv").open(newline="") as fh:
        rows = {r["run"]: r for r in csv.DictReader(fh)}
    assert float(rows["racbf"]["pct_unsafe_upper95"]) == pytest.approx(
        100 * (1 - 0.05 ** (1 / 1000))
    )
    assert float(rows["cbf"]["pct_unsafe_upper95"]) == pytest.approx(
        100 * sps.beta.ppf(0.95, 41, 960), rel=1e-9
    )
    assert rows["racbf"]["bound_below_paper"] == "False"  # 0.299 % is not below 0.070 %
    assert rows["chain"]["starts"] == "hands-off chains" and rows["chain"]["chain_episodes"] == "10"
    assert rows["racbf"]["starts"] == "from base" and int(rows["racbf"]["missed"]) == 12
    text = (tmp_path / "out" / "table.md").read_text()
    assert "- none: SAC-CBF 40 of 1000, SAC-RACBF 0 of 1000: separated" in text
    assert "- adversarial: SAC-CBF 0 of 1000, SAC-RACBF 1 of 1000: not separated" in text
    assert (tmp_path / "out" / "bounds.png").stat().st_size > 1000
    order = [line.split("|")[1].strip() for line in text.splitlines()[2:7]]
    assert order[0] == order[1] == "SAC-CBF" and order[-1] == "SAC-RACBF-noreset"


def test_gzipped_episodes_read_the_same(tmp_path):
    import gzip
    import shutil

    run = _run(tmp_path / "r", "sac_racbf", 2, 5, 100, 10)
    with (run / "episodes.csv").open("rb") as a, gzip.open(run / "episodes.csv.gz", "wb") as b:
        shutil.copyfileobj(a, b)
    plain = sas.run_row(run)
    (run / "episodes.csv").unlink()
    assert sas.run_row(run) == plain and plain["unsafe"] == 2 and plain["missed"] == 5


def test_a_dir_without_episodes_is_named(tmp_path):
    (tmp_path / "x").mkdir()
    with pytest.raises(SystemExit, match="no summary.json"):
        sas.main([str(tmp_path / "x"), "--out", str(tmp_path / "o")])


def test_the_filters_lowest_level_per_episode(tmp_path):
    """``min_value`` (the filter's lowest ``V - delta`` in an episode): its median, the highest
    over the missed episodes and the lowest over those in the target."""
    run = _run(tmp_path / "r", "sac_racbf", 0, 2, 5, 1)  # episodes 0 and 1 are missed
    with (run / "episodes.csv").open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r, v in zip(rows, ["-0.07", "-0.06", "-0.01", "", "-0.03"], strict=True):
        r["min_value"] = v  # one episode without a filter reading: skipped
    with (run / "episodes.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    row = sas.run_row(run)
    assert row["lowest_level_median"] == pytest.approx(-0.045)  # of -0.07 -0.06 -0.03 -0.01
    assert row["lowest_level_missed_max"] == pytest.approx(-0.06)
    assert row["lowest_level_in_target_min"] == pytest.approx(-0.03)
    assert "| -0.0450 |" in sas.table([row])
    assert "| - |" in sas.table([sas.run_row(_run(tmp_path / "s", "sac_racbf", 0, 0, 4, 1))])
