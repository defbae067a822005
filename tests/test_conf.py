"""conf/ is groups, not copies: no primary config includes another, and each copied block
(solver, filter, value, figure) lives in one group file."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

CONF = Path(__file__).resolve().parents[1] / "conf"
PRIMARY = sorted(p.stem for p in CONF.glob("*.yaml"))


def _defaults(name: str) -> list[str]:
    entries = OmegaConf.to_container(OmegaConf.load(CONF / f"{name}.yaml")).get("defaults", [])
    out = []
    for e in entries:
        if isinstance(e, str):
            out.append(e)
        else:  # {group: option}
            out += [f"{k}: {v}" for k, v in e.items()]
    return out


@pytest.mark.parametrize("name", PRIMARY)
def test_no_primary_config_includes_another(name):
    included = [e for e in _defaults(name) if e.strip("/") in PRIMARY]
    assert not included, f"conf/{name}.yaml includes primary config(s) {included}"


@pytest.mark.parametrize("block", ["solver", "filter", "value", "figure"])
def test_each_block_is_written_in_groups_only(block):
    """A primary config may override a key or two of a group (train_value's coarser figure
    resolution), or use the name for something else (evaluate_value's ``value`` file), but
    not write the block out again."""

    def copied(name: str) -> bool:
        node = (OmegaConf.to_container(OmegaConf.load(CONF / f"{name}.yaml")) or {}).get(block)
        return isinstance(node, dict) and len(node) > 2

    copies = [name for name in PRIMARY if copied(name)]
    assert not copies, f"a {block!r} block is copied into {copies} instead of a group"


def test_cartpole_resolved_box_puts_its_grid_box_in_the_failure_set():
    """The box variant differs from cartpole_resolved only in the speed bound of its failure
    set, which is the grid's own velocity box (so leaving the box is failure to the solve
    as it already is to the filter's reading of the value)."""
    from deepra.config import app_config
    from deepra.problem import problem_from_config

    box = app_config("solve_grid", ["problem=cartpole_resolved_box"])["problem"]
    base = app_config("solve_grid", ["problem=cartpole_resolved"])["problem"]
    assert {k: v for k, v in box.items() if k not in ("name", "failure")} == {
        k: v for k, v in base.items() if k not in ("name", "failure")
    }
    speed = box["failure"]["sets"][2]["set"]
    assert speed["lo"][2:] == box["grid"]["lo"][2:] and speed["hi"][2:] == box["grid"]["hi"][2:]
    assert box["failure"]["sets"][:2] == base["failure"]["sets"][:2]
    p = problem_from_config(box)
    inside, outside = torch.tensor([[0.0, 3.0, 5.9, 7.9]]), torch.tensor([[0.0, 3.0, 0.0, 8.1]])
    assert p.safety_function(inside).item() > 0 > p.safety_function(outside).item()


def test_cartpole_resolved_margin_is_the_set_mode_box_problem_with_a_target_margin():
    """It differs from ``problem=cartpole_resolved_box problem.mode=set`` (whose cache entry
    the set-mode study used) only in its name and the margin."""
    from deepra.config import app_config

    margin = app_config("solve_grid", ["problem=cartpole_resolved_margin"])["problem"]
    box = app_config("solve_grid", ["problem=cartpole_resolved_box", "problem.mode=set"])
    assert margin.pop("target_margin") == 0.02
    assert {k: v for k, v in margin.items() if k != "name"} == {
        k: v for k, v in box["problem"].items() if k != "name"
    }


def test_the_reach_avoid_methods_take_the_problems_own_mode():
    """SAC-RACBF runs on a set-mode problem's set-mode value (the method file once forced
    tube), on the tube problems' tube value, and SAC-CBF on the avoid value of either."""
    from deepra.config import app_config

    for problem, mode in (("cartpole_resolved_margin", "set"), ("cartpole_resolved", "tube")):
        for method in ("sac_racbf", "sac_racbf_noreset"):
            cfg = app_config("train_agent", [f"problem={problem}", f"method={method}"])
            assert cfg["problem"]["mode"] == mode, (problem, method)
        cbf = app_config("train_agent", [f"problem={problem}", "method=sac_cbf"])
        assert cbf["problem"]["mode"] == "avoid"
