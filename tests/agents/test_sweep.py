"""A two-job Hydra multirun through the submitit_local launcher, then Table 1 and Figs. 3-4."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
from agent_helpers import TINY
from omegaconf import OmegaConf
from reference import load_experiment

from deepra.neural.value import NeuralValue

ROOT = Path(__file__).resolve().parents[2]


def test_submitit_local_sweep_then_aggregate(tmp_path, grid_cache):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    sweep = tmp_path / "sweep"
    cmd = [
        sys.executable,
        str(ROOT / "experiments" / "train_agent.py"),
        "-m",
        "hydra/launcher=submitit_local",
        "hydra.launcher.cpus_per_task=1",
        "hydra.launcher.timeout_min=5",
        f"hydra.sweep.dir={sweep}",
        "method=sac,sac_cbf",
        *[o for o in TINY if not o.startswith("train.total_steps")],
        "train.total_steps=200",
        f"cache_dir={grid_cache}",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    res = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    runs = sorted(p.name for p in sweep.iterdir() if (p / "episodes.csv").is_file())
    assert runs == ["0_sac_seed13", "1_sac_cbf_seed13"]
    for r in runs:
        with open(sweep / r / "episodes.csv", newline="") as fh:
            assert len(list(csv.DictReader(fh))) == 2
        assert (sweep / r / "checkpoint.pt").is_file()

    agg = load_experiment("aggregate")
    out = tmp_path / "agg"
    assert agg.main([str(sweep), "--out", str(out)]) == 0
    with open(out / "table1.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert [r["method"] for r in table] == ["sac", "sac_cbf"]
    assert all(r["seeds"] == "1" for r in table)
    assert float(table[0]["paper_pct_unsafe"]) == 99.437
    assert "SAC-CBF" in (out / "table1.md").read_text()
    for f in ("figure3.png", "figure4.png"):
        assert (out / f).stat().st_size > 10_000
    with open(out / "figure4.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["quantity"] for r in rows} == {"dist_x", "dist_theta", "dist_xdot", "dist_thetadot"}
    assert len(rows) == 4 * 2 * 2  # quantities x methods x episodes


@pytest.mark.parametrize(
    "experiment, steps, margin, seeds, methods, problem",
    [
        ("reproduce_cpu", 100_000, 0.2, 3, ["sac"], "cartpole"),
        ("reproduce_cpu_cbf", 100_000, 0.2, 3, ["sac_cbf"], "cartpole_resolved"),
        (
            "reproduce_cpu_racbf",
            100_000,
            0.2,
            3,
            ["sac_racbf", "sac_racbf_noreset", "sac_racbf_learned"],
            "cartpole_resolved",
        ),
        (
            "reproduce_paper",
            200_000,
            0.0,
            5,
            ["sac", "sac_cbf", "sac_racbf", "sac_racbf_noreset", "sac_racbf_learned"],
            "cartpole",
        ),
    ],
)
def test_reproduce_experiments_compose_every_job(
    experiment, steps, margin, seeds, methods, problem
):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        hcfg = compose(
            "train_agent", overrides=[f"+experiment={experiment}"], return_hydra_config=True
        ).hydra
        sweep = hcfg.sweeper.params
        assert len(str(sweep["train.seed"]).split(",")) == seeds
        assert str(sweep["method"]).split(",") == methods
        if experiment.startswith("reproduce_cpu"):  # make reproduce: both parts, one sweep dir
            assert hcfg.sweep.dir == "multirun/reproduce"
        fixed = [f"{k}={v}" for k, v in sweep.items() if k not in ("method", "train.seed")]
        for m in methods:
            cfg = compose(
                "train_agent", overrides=[f"+experiment={experiment}", *fixed, f"method={m}"]
            )
            assert cfg.method.name == m and cfg.problem.name == problem
            assert cfg.train.total_steps == steps and cfg.filter.margin == margin
            assert cfg.problem.mode == ("avoid" if m == "sac_cbf" else "tube")
            if experiment == "reproduce_cpu_racbf":  # dense slices before the deadline, buffer
                assert cfg.dense_end.span == 0.5 and cfg.dense_end.n_times == 101
                assert cfg.value.delta == 0.05 and cfg.filter.margin_band == 0.01
            elif cfg.value.source == "grid":
                assert cfg.value.delta is None and cfg.filter.margin_band is None
            if experiment.startswith("reproduce_cpu"):
                assert cfg.filter.lookahead_dt == 0.01 and cfg.filter.fallback_candidates == 21
            if cfg.value.source == "neural":  # the learned arm's network is in the repository
                assert (ROOT / cfg.value.path).is_file()
                # ... the distilled network, filtered at the grid arm's level (no network has
                # a certified level: experiments/results/neural/certification/)
                assert NeuralValue.load(ROOT / cfg.value.path).delta == 0.0
                assert cfg.value.delta == 0.05
    GlobalHydra.instance().clear()


def test_published_methods_are_the_papers_filter_whatever_the_filter_group():
    """The "as published" rows run the paper's filter on the authors' grid: composed with
    deepra's own filter group on the command line, the method file still wins, and the
    caption's reading of the config finds no departure but the unspecified infeasible case."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    agg = load_experiment("aggregate")
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        hcfg = compose(
            "train_agent", overrides=["+experiment=reproduce_cpu_published"],
            return_hydra_config=True,
        ).hydra  # fmt: skip
        sweep = hcfg.sweeper.params
        methods = str(sweep["method"]).split(",")
        assert methods == ["sac_cbf_published", "sac_racbf_published"]
        for m, mode in zip(methods, ("avoid", "tube"), strict=True):
            cfg = compose(
                "train_agent",
                overrides=["+experiment=reproduce_cpu_published", f"problem={sweep['problem']}",
                           f"method={m}", "filter=lookahead"],
            )  # fmt: skip
            assert cfg.problem.name == "cartpole" and cfg.problem.mode == mode
            assert cfg.train.total_steps == 100_000
            plain = OmegaConf.to_container(cfg, resolve=True)
            assert agg.departures(plain) == [
                "an infeasible QP takes the HJ optimal (bang-bang) control"
            ]
            assert agg.LABELS[m].endswith("(as published)")
            assert agg.PAPER_PCT_UNSAFE[m] == agg.PAPER_PCT_UNSAFE[m.removesuffix("_published")]
    GlobalHydra.instance().clear()


def test_committed_table1_runs_match_the_experiment_configs():
    """Table 1's reach-avoid rows (``band_0.01/runs``) were run with what ``make reproduce``
    runs now: the committed configs agree with ``reproduce_cpu_racbf.yaml`` key by key."""
    import yaml
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    runs = ROOT / "experiments/results/reproduce_cpu100k/band_0.01/runs"
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        for m in ("sac_racbf", "sac_racbf_noreset"):
            want = compose(
                "train_agent",
                overrides=[
                    "+experiment=reproduce_cpu_racbf",
                    "problem=cartpole_resolved",
                    f"method={m}",
                ],
            )
            dirs = sorted(runs.glob(f"{m}_seed*"))
            assert len(dirs) == 5, dirs
            for d in dirs:
                got = yaml.safe_load((d / "config.yaml").read_text())
                assert got["method"]["name"] == m and got["problem"]["name"] == want.problem.name
                for key in (
                    "margin",
                    "margin_band",
                    "lookahead_dt",
                    "fallback_candidates",
                    "alpha",
                ):
                    assert got["filter"][key] == want.filter[key], (d.name, key)
                assert got["value"]["delta"] == want.value.delta
                assert got["dense_end"] == dict(want.dense_end)
                assert got["train"]["total_steps"] == want.train.total_steps
                assert got["agent"] == dict(want.agent), d.name
    GlobalHydra.instance().clear()
