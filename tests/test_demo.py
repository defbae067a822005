"""experiments/demo.py (`make demo`) at a tiny size: 2 episodes per arm on a coarser copy of
the demo's grid (21, not 29, nodes on the velocity axes: half the solve of a fresh clone).

The nominal policy is the trained SAC actor weights/demo_actor.pt (mean action). Behind the
filter (23 x 37 x 21 x 21 nodes over 6.4 s; alpha 5, margin 0.2, lookahead 0.01,
best of 21, the filter it was trained with) it swings the pole up (cos(theta) >= 0.9 after
about 3 s) and never enters the failure set; the same actor unfiltered swings up the
forbidden way and is unsafe after about 1.5 s from every seeded start we tried (0 to 19).
Back at base is checked on the counts only (the 20-episode figure is in docs/filter.md).
"""

from __future__ import annotations

import csv
import math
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
    "problem.grid.shape=[23,37,21,21]",  # half the demo grid's solve; it still swings up safely
    "progress=false",
]

pytestmark = pytest.mark.usefixtures("one_thread")


def test_demo_actor_swings_up_safely_behind_the_filter_and_fails_without_it(tmp_path):
    app = load_experiment("demo")
    out = tmp_path / "run"
    summary = app.run(app_config("demo", TINY), out, ROOT)  # the shared demo grid cache
    assert summary["policy"] == "actor" and summary["deterministic"] is True
    assert Path(summary["actor"]) == ROOT / "weights" / "demo_actor.pt"

    table = {row["arm"]: row for row in summary["table"]}
    assert set(table) == {"filtered", "unfiltered"}
    on, off = table["filtered"], table["unfiltered"]
    assert on["episodes"] == off["episodes"] == 2
    assert on["unsafe_pct"] == 0.0, on
    assert on["swung_up_pct"] == 100.0, on  # the trained actor, not a random policy
    assert off["unsafe_pct"] == 100.0, off
    assert on["intervention_rate_pct"] > 0.0
    assert off["intervention_rate_pct"] == off["fallback_rate_pct"] == 0.0
    # unfiltered, it leaves the rail's safe part early (on the demo's own grid the filtered
    # reward is 3.7 times the unfiltered one, docs/filter.md; on this coarser one 1.8 times)
    assert on["reward"] > 1.5 * off["reward"]
    for row in (on, off):
        assert row["reward_first_10s"] <= row["reward"] + 1e-9  # rewards are >= 0

    # The same table on disk, as CSV and Markdown, and one row per episode.
    with open(out / "demo.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["arm"] for r in rows] == ["filtered", "unfiltered"]
    assert float(rows[0]["unsafe_pct"]) == 0.0 and float(rows[1]["unsafe_pct"]) == 100.0
    md = (out / "demo.md").read_text()
    assert "| arm | episodes | unsafe | swings up | back at base |" in md
    assert "| filtered | 2 | 0 % | 100 % |" in md and "| unfiltered | 2 | 100 % |" in md
    with open(out / "episodes.csv") as fh:
        eps = list(csv.DictReader(fh))
    assert len(eps) == 4 and {int(e["steps"]) for e in eps} == {1500}  # 15 s episodes
    assert [e["seed"] for e in eps] == ["0", "1", "0", "1"]  # the same starts in both arms
    for e in eps[:2]:  # filtered: up after a couple of seconds, at the top
        assert 1.0 < float(e["first_upright_s"]) < 6.0 and float(e["max_height"]) > 0.99
    for e in eps[2:]:  # unfiltered: unsafe within the first seconds
        assert 0.0 < float(e["first_unsafe_s"]) < 5.0
    assert all(math.isnan(float(e["first_unsafe_s"])) for e in eps[:2])
    # back at base: the table's share is the episodes' own count; unfiltered, none (0 of 20 in
    # the full demo)
    for arm, half in (("filtered", eps[:2]), ("unfiltered", eps[2:])):
        at_base = [e["in_target_end"] in ("True", "1") for e in half]
        assert table[arm]["target_end_pct"] == 100.0 * sum(at_base) / 2
    assert not any(e["in_target_end"] in ("True", "1") for e in eps[2:])
    assert (out / "zero_level_sets.png").stat().st_size > 0

    if summary["gif"] is None:
        pytest.skip(f"no GIF: {summary['gif_note']}")
    assert summary["gif_note"].startswith("swings up")  # the GIF shows a swing-up
    assert summary["render_wall_s"] > 0
    from PIL import Image

    with Image.open(summary["gif"]) as im:
        assert im.format == "GIF"
        assert im.n_frames == 16  # the first frame and every 100th of 1500 steps
        assert im.size == (64, 48)


def test_demo_rejects_unknown_keys_and_a_missing_actor(tmp_path):
    app = load_experiment("demo")
    for bad, where in (("+demo.episodez=3", "in demo"), ("+demo.gif.fps=9", "in demo.gif")):
        cfg = app_config("demo", [*TINY, bad])
        with pytest.raises(ValueError, match=where):
            app.run(cfg, tmp_path / "run", ROOT)
    cfg = app_config("demo", [*TINY, "demo.policy=greedy"])
    with pytest.raises(ValueError, match="demo.policy"):
        app.run(cfg, tmp_path / "run", ROOT)
    cfg = app_config("demo", [*TINY, f"demo.actor={tmp_path / 'none.pt'}"])
    with pytest.raises(FileNotFoundError, match="no actor file"):
        app.run(cfg, tmp_path / "run", ROOT)
