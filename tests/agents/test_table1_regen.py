"""The committed Table 1 of ``experiments/results/reproduce_cpu100k`` is what
``experiments/aggregate.py`` makes of the committed per-episode logs, by the command that
the directory's README documents."""

from __future__ import annotations

import csv
import math
import re
import shlex
from pathlib import Path

import pytest
from reference import load_experiment

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "experiments" / "results" / "reproduce_cpu100k"
AGG = load_experiment("aggregate")


def _expand_braces(word: str) -> list[str]:
    """Shell brace expansion of one ``{a,b,...}`` group per word (what the README uses)."""
    m = re.search(r"\{([^{}]*,[^{}]*)\}", word)
    if not m:
        return [word]
    head, tail = word[: m.start()], word[m.end() :]
    return [w for alt in m.group(1).split(",") for w in _expand_braces(head + alt + tail)]


def documented_command() -> tuple[list[Path], dict[str, str]]:
    """The run paths and options of the README's Table 1 command (the ``aggregate.py`` line
    under the ``# Table 1`` comment, with ``$R`` the results directory)."""
    lines = (RESULTS / "README.md").read_text().splitlines()
    start = next(i for i, s in enumerate(lines) if s.strip().startswith("# Table 1"))
    at = next(i for i in range(start, len(lines)) if "experiments/aggregate.py" in lines[i])
    cmd = lines[at]
    while cmd.rstrip().endswith("\\"):
        at += 1
        cmd = cmd.rstrip()[:-1] + " " + lines[at].strip()
    words = shlex.split(cmd.replace("$R", str(RESULTS)))
    words = words[words.index("experiments/aggregate.py") + 1 :]
    paths, opts = [], {}
    while words:
        w = words.pop(0)
        if w.startswith("--"):
            opts[w] = words.pop(0)
        else:
            paths += [Path(p) for p in _expand_braces(w)]
    return paths, opts


def _numbers_equal(a: str, b: str) -> bool:
    try:
        x, y = float(a), float(b)
    except ValueError:
        return a == b
    return (math.isnan(x) and math.isnan(y)) or math.isclose(x, y, rel_tol=1e-12, abs_tol=1e-12)


def test_readme_command_names_the_committed_runs():
    paths, opts = documented_command()
    assert opts == {"--out": str(RESULTS), "--last": "10"}
    assert all(p.is_dir() for p in paths), [str(p) for p in paths if not p.is_dir()]
    runs = AGG.find_runs(paths)
    per_method: dict[str, list[int]] = {}
    for m, s in sorted(runs):
        per_method.setdefault(m, []).append(s)
    five, three = [13, 23, 33, 43, 53], [13, 23, 33]
    assert per_method == {
        "sac": five,
        "sac_cbf": three,
        "sac_racbf": five,
        "sac_racbf_noreset": five,
        "sac_racbf_learned": five,
        "sac_cbf_published": [13, 23, 33],  # the paper's filter as published (issue 26)
        "sac_racbf_published": [13, 23, 33],
    }
    assert {len(rows) for rows in runs.values()} == {66}  # every run complete (100k steps)


def test_table1_regenerates_from_the_committed_logs(tmp_path, monkeypatch):
    paths, opts = documented_command()
    for fig in ("figure3", "figure4"):  # the plots take seconds and are not compared here
        monkeypatch.setattr(AGG, fig, lambda *a, **k: None)
    AGG.aggregate(paths, tmp_path, last=int(opts["--last"]))
    # no timestamp or path in the table: the text must be the committed one exactly
    assert (tmp_path / "table1.md").read_text() == (RESULTS / "table1.md").read_text()
    assert (tmp_path / "learned_vs_grid.md").read_text() == (
        RESULTS / "learned_vs_grid.md"
    ).read_text()
    with (tmp_path / "table1.csv").open(newline="") as fh:
        got = list(csv.reader(fh))
    with (RESULTS / "table1.csv").open(newline="") as fh:
        want = list(csv.reader(fh))
    assert got[0] == want[0] and len(got) == len(want)
    for g, w in zip(got[1:], want[1:], strict=True):
        bad = [(k, a, b) for k, a, b in zip(want[0], g, w, strict=True) if not _numbers_equal(a, b)]
        assert not bad, (g[0], bad)


@pytest.mark.parametrize("word, want", [("a{1,2}b", ["a1b", "a2b"]), ("plain", ["plain"])])
def test_brace_expansion(word, want):
    assert _expand_braces(word) == want
