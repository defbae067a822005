"""experiments/demo.py (`make demo`) at a tiny size: 2 episodes per arm on the demo grid value.

The random nominal policy, unfiltered, leaves the safe set within 15 s from every seeded
start we tried (20 of 20, first failures after 0.87 to 12.65 s; seeds 0 and 1 after 2.9 and
3.8 s); behind the filter (alpha 5, margin 0.5) none of them does.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest
from reference import load_experiment

from deepra.config import app_config

ROOT = Path(__file__).resolve().parents[1]

TINY = [
    "demo.episodes=2",
    "demo.threads=0",  # the one_thread fixture sets (and restores) torch's threads
    "demo.gif.every=100",
    "demo.gif.width=64",
    "demo.gif.height=48",
    "figure.resolution=21",
    "progress=false",
]

pytestmark = pytest.mark.usefixtures("one_thread")


def test_demo_filtered_arm_is_safe_where_the_unfiltered_one_fails(tmp_path):
    app = load_experiment("demo")
    out = tmp_path / "run"
    summary = app.run(app_config("demo", TINY), out, ROOT)  # the shared demo grid cache

    table = {row["arm"]: row for row in summary["table"]}
    assert set(table) == {"filtered", "unfiltered"}
    on, off = table["filtered"], table["unfiltered"]
    assert on["episodes"] == off["episodes"] == 2
    assert on["unsafe_pct"] == 0.0, on
    assert off["unsafe_pct"] > 0.0, off
    assert on["intervention_rate_pct"] > 0.0
    assert off["intervention_rate_pct"] == off["fallback_rate_pct"] == 0.0
    for row in (on, off):
        assert 0.0 <= row["target_end_pct"] <= 100.0
        assert row["reward_first_10s"] <= row["reward"] + 1e-9  # rewards are >= 0

    # The same table on disk, as CSV and Markdown, and one row per episode.
    with open(out / "demo.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["arm"] for r in rows] == ["filtered", "unfiltered"]
    assert float(rows[0]["unsafe_pct"]) == 0.0 and float(rows[1]["unsafe_pct"]) > 0.0
    md = (out / "demo.md").read_text()
    assert "| filtered | 2 | 0 % |" in md and "| unfiltered | 2 |" in md
    with open(out / "episodes.csv") as fh:
        eps = list(csv.DictReader(fh))
    assert len(eps) == 4 and {int(e["steps"]) for e in eps} == {1500}  # 15 s episodes
    assert [e["seed"] for e in eps] == ["0", "1", "0", "1"]  # the same starts in both arms
    assert (out / "zero_level_sets.png").stat().st_size > 0

    if summary["gif"] is None:
        pytest.skip(f"no GIF: {summary['gif_note']}")
    from PIL import Image

    with Image.open(summary["gif"]) as im:
        assert im.format == "GIF"
        assert im.n_frames == 16  # the first frame and every 100th of 1500 steps
        assert im.size == (64, 48)


def test_demo_rejects_unknown_keys(tmp_path):
    app = load_experiment("demo")
    for bad, where in (("+demo.episodez=3", "in demo"), ("+demo.gif.fps=9", "in demo.gif")):
        cfg = app_config("demo", [*TINY, bad])
        with pytest.raises(ValueError, match=where):
            app.run(cfg, tmp_path / "run", ROOT)
