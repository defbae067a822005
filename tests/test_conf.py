"""conf/ is groups, not copies: no primary config includes another, and each copied block
(solver, filter, value, figure) lives in one group file."""

from __future__ import annotations

from pathlib import Path

import pytest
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
