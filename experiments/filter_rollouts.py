"""Count the filter's failures and deadline misses in MuJoCo rollouts (conf/filter_rollouts.yaml).

    python experiments/filter_rollouts.py                                # the paper's 51^4 grid
    python experiments/filter_rollouts.py problem=cartpole_resolved 'filter.alpha=[1,5,20]'
    python experiments/filter_rollouts.py problem=cartpole_demo rollouts.n=200

Writes into the Hydra run dir: ``rollouts.csv`` (one row per problem, alpha, margin, value
level (``value.delta``), policy and filtered/unfiltered), ``rollouts.md`` (the same as a table) and
``starts.csv`` (one row per start and configuration: the start, its value and whether that
rollout failed or missed, to see where the failures begin). With
``results_dir`` set the rows are appended to ``<results_dir>/rollouts.csv`` as well, and
``<results_dir>/rollouts.md`` is rewritten from everything there. Never prompts.
"""

from __future__ import annotations

import csv
import itertools
import os
import re
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from deepra.config import SOLVE_GRID_KEYS, check_keys, original_cwd, resolve_path, run_app
from deepra.filter import FilterSettings, SafetyFilter
from deepra.filter.rollouts import POLICIES, run_rollouts, sample_safe_states
from deepra.grid.grid import Grid
from deepra.problem import problem_from_config
from deepra.sources import load_value
from deepra.value import ShiftedValue

TOP = SOLVE_GRID_KEYS | {"filter", "rollouts", "results_dir", "value"}
ROLLOUTS = {
    "n", "duration", "start_level", "starts_file", "policies", "unfiltered", "seed", "env",
    "disturbance",
}  # fmt: skip
COLUMNS = [
    "problem",
    "grid",
    "alpha",
    "margin",
    "delta",
    "lookahead_dt",
    "fallback_candidates",
    "margin_band",
    "start_level",
    "duration",
    "disturbance",
    "policy",
    "filtered",
    "rollouts",
    "failures",
    "misses",
    "steps",
    "interventions",
    "fallbacks",
    "min_value",
    "rate_error_p01",
    "wall_s",
]


def _as_list(v: Any, name: str, null: bool = False) -> list[Any]:
    vals = list(v) if isinstance(v, list | tuple) else [v]
    try:
        return [None if x is None and null else float(x) for x in vals]
    except (TypeError, ValueError):
        what = "a number (or null)" if null else "a number"
        raise ValueError(f"{name} must be {what} or a list of them, got {v!r}") from None


_STORED = re.compile(r"^neural .*\(delta ([^)]+)\)$")


def legacy_row(r: dict) -> dict:
    """A row written before ``filter.value_shift`` became ``value.delta``, in today's terms.

    Then a network's rows gave the shift on top of the level stored in its file (the ``grid``
    column ends in ``(delta <level>)``) and drew the starts from ``V - level``; a grid's
    shift was already the whole level. ``delta`` and ``start_level`` are now levels of the
    unshifted value, so a network's rows add its stored level to both."""
    if not r.get("disturbance"):  # rows from before the simulator had disturbances
        r = {**r, "disturbance": "none"}
    if "value_shift" not in r or r.get("delta") not in (None, ""):
        return r
    out = {k: v for k, v in r.items() if k != "value_shift"}
    stored = _STORED.match(str(r.get("grid", "")))
    level = float(stored.group(1)) if stored else 0.0
    out["delta"] = level + float(r["value_shift"])
    out["start_level"] = level + float(r["start_level"])
    return out


def write_table(rows: list[dict], path: Path) -> None:
    """The rows as a Markdown table, one line per configuration and policy."""
    head = [
        "problem",
        "alpha",
        "margin",
        "delta",
        "lookahead",
        "disturbance",
        "policy",
        "filter",
        "rollouts",
        "failures",
        "misses",
        "interventions",
        "fallbacks",
        "min V",
        "rate err p1",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in map(legacy_row, rows):
        steps = max(int(r["steps"]), 1)
        lines.append(
            "| "
            + " | ".join(
                [
                    str(r["problem"]),
                    f"{float(r['alpha']):g}",
                    f"{float(r['margin']):g}",
                    f"{float(r['delta']):g}",
                    str(r.get("lookahead_dt") or "off"),
                    str(r["disturbance"]),
                    str(r["policy"]),
                    "on" if str(r["filtered"]) in ("True", "true", "1") else "off",
                    str(r["rollouts"]),
                    str(r["failures"]),
                    str(r["misses"]),
                    f"{100 * int(r['interventions']) / steps:.1f} %",
                    f"{100 * int(r['fallbacks']) / steps:.2f} %",
                    f"{float(r['min_value']):.3f}",
                    f"{float(r.get('rate_error_p01', 'nan')):.2f}",
                ]
            )
            + " |"
        )
    path.write_text("\n".join(lines) + "\n")


def write_summary(rows: list[dict], path: Path) -> None:
    """Per problem, alpha, margin, level, lookahead and rollout count: totals over the policies
    (the README table)."""
    groups: dict[tuple, list[int]] = {}
    for r in map(legacy_row, rows):
        on = str(r["filtered"]) in ("True", "true", "1")
        key = (
            str(r["problem"]),
            f"{float(r['alpha']):g}" if on else "off",
            f"{float(r['margin']):g}" if on else "-",
            f"{float(r['delta']):g}",
            str(r.get("lookahead_dt") or "off") if on else "-",
            str(r["disturbance"]),
            int(r["rollouts"]),
        )
        g = groups.setdefault(key, [0, 0, 0, 0, 0, 0, 0])
        g[0] += int(r["rollouts"])
        g[1] += int(r["failures"])
        g[2] += int(r["misses"])
        g[3] += int(r["steps"])
        g[4] += int(r["interventions"])
        g[5] += int(r["fallbacks"])
        g[6] += 1
    head = [
        "problem",
        "alpha",
        "margin",
        "delta",
        "lookahead",
        "disturbance",
        "policies x rollouts",
        "failures",
        "misses",
        "steps changed",
        "fallback steps",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (prob, alpha, margin, delta, ahead, dist, n), g in sorted(groups.items()):
        lines.append(
            f"| {prob} | {alpha} | {margin} | {delta} | {ahead} | {dist} | {g[6]} x {n} | "
            f"{g[1]} / {g[0]} | "
            f"{g[2]} / {g[0]} | {100 * g[4] / g[3]:.0f} % | {100 * g[5] / g[3]:.0f} % |"
        )
    path.write_text("\n".join(lines) + "\n")


def read_starts(path: Path, dims: list[str]) -> np.ndarray:
    """The distinct start states of an earlier run's ``starts.csv``, in its start order."""
    if not path.is_file():
        raise FileNotFoundError(f"rollouts.starts_file: no file at {path} (a starts.csv)")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    missing = ({"start"} | set(dims)) - set(rows[0] if rows else ())
    if not rows or missing:
        raise ValueError(f"rollouts.starts_file {path}: no rows, or no column(s) {sorted(missing)}")
    by_start: dict[int, list[float]] = {}
    for r in rows:
        by_start.setdefault(int(r["start"]), [float(r[k]) for k in dims])
    return np.array([by_start[i] for i in sorted(by_start)], dtype=np.float64)


def _write_csv(rows: list[dict], path: Path, append: bool = False) -> None:
    new = not (append and path.is_file())
    if not new:
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            if reader.fieldnames != COLUMNS:  # written before a column was added: rewrite
                old = map(legacy_row, reader)
                rows = [{k: r.get(k, "") for k in COLUMNS} for r in old] + rows
                new, append = True, False
    with path.open("a" if append else "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new:
            w.writeheader()
        w.writerows(rows)


def run(
    cfg: DictConfig | Mapping[str, Any],
    output_dir: str | os.PathLike,
    base_dir: str | os.PathLike | None = None,
) -> list[dict]:
    plain = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    plain.pop("hydra", None)
    check_keys(plain, TOP, "the filter_rollouts config")
    fcfg, rcfg = dict(plain["filter"]), dict(plain["rollouts"])
    check_keys(rcfg, ROLLOUTS, "rollouts")
    # alpha and margin are lists here: one filter per combination, each checked by
    # FilterSettings before the value is loaded
    alphas, margins = (_as_list(fcfg.get(k), f"filter.{k}") for k in ("alpha", "margin"))
    settings = {
        (a, m): FilterSettings.from_config({**fcfg, "alpha": a, "margin": m})
        for a, m in itertools.product(alphas, margins)
    }
    fset = settings[alphas[0], margins[0]]
    if fset.solver != "closed_form":
        raise ValueError("filter.solver: the batched rollouts use the closed form ('closed_form')")
    unknown = set(rcfg["policies"]) - set(POLICIES)
    if unknown:
        raise ValueError(f"rollouts.policies: unknown {sorted(unknown)}; known: {list(POLICIES)}")
    n = int(rcfg["n"])
    if n < 1:
        raise ValueError(f"rollouts.n must be >= 1, got {n}")
    plain.setdefault("value", {"source": "grid"})
    vcfg = dict(plain["value"])
    check_keys(vcfg, {"source", "path", "delta"}, "value")
    # value.delta may be a list here too: the levels the filter keeps the value above
    deltas = _as_list(vcfg.get("delta"), "value.delta", null=True)
    start_level = rcfg["start_level"]
    if start_level is not None:
        start_level = _as_list(start_level, "rollouts.start_level")
        if len(start_level) != 1:
            raise ValueError(f"rollouts.start_level must be one number or null, got {start_level}")
        start_level = start_level[0]

    base_dir = Path(base_dir) if base_dir is not None else original_cwd()
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    pcfg = plain["problem"]
    problem = problem_from_config(pcfg)
    grid = Grid.from_config(pcfg["grid"], problem.dynamics.periodic_dims)
    # The unshifted value, which the starts are drawn from, and the value at each level:
    # a grid's is V - delta (null: V); a network's is loaded at that level (null: the level
    # stored in its file, e.g. its certified one).
    neural = vcfg.get("source") == "neural"

    def load_at(d: float | None) -> Any:
        return load_value({**plain, "value": {**vcfg, "delta": d}}, base_dir, problem)

    value, path = load_at(0.0 if neural else None)
    own = load_at(None)[0].delta if neural else 0.0  # the value's own level
    levels = {
        d: load_at(d)[0] if neural else ShiftedValue(value, d) if d else value for d in deltas
    }
    if start_level is None:  # null: start inside the value's own safe set
        start_level = own
    duration = float(rcfg["duration"] or value.horizon)
    name = pcfg.get("name", "problem")
    print(f"[filter_rollouts] {name}: {value!r} from {path}")

    rng = np.random.default_rng(int(rcfg["seed"]))
    lo = np.array([a.lo for a in grid.axes])
    hi = np.array([a.hi for a in grid.axes])
    rows: list[dict] = []
    per_start: list[dict] = []
    dims = list(problem.dynamics.state_names)
    given = (
        read_starts(resolve_path(rcfg["starts_file"], base_dir), dims)
        if rcfg.get("starts_file")
        else None
    )
    for d in deltas:
        level = float(start_level)
        if given is not None:  # another filter's starts: the two compare on the same states
            starts = given
        else:
            starts = sample_safe_states(value, lo, hi, n, duration, rng, level=level)
        n = len(starts)
        v0 = value.value(torch.as_tensor(starts, dtype=torch.float64), -duration).numpy()
        shifted = levels[d]
        delta = float(getattr(shifted, "delta", 0.0))  # null: the file's own level
        for alpha, margin in itertools.product(alphas, margins):
            filt = SafetyFilter.from_settings(settings[alpha, margin], problem.dynamics, shifted)
            for policy in rcfg["policies"]:
                for filtered in (True, False) if rcfg["unfiltered"] else (True,):
                    if not filtered and (alpha, margin) != (alphas[0], margins[0]):
                        continue  # the unfiltered run does not depend on the filter settings
                    t0 = time.perf_counter()
                    stats = run_rollouts(
                        problem,
                        filt,
                        starts,
                        duration,
                        policy,
                        seed=int(rcfg["seed"]),
                        filtered=filtered,
                        env_config=rcfg["env"],
                        progress=bool(plain["progress"]),
                        disturbance=str(rcfg.get("disturbance") or "none"),
                    )
                    row = dict(
                        problem=name,
                        grid=grid.describe() if path.startswith("grid") else path,
                        alpha=alpha,
                        margin=margin,
                        delta=delta,
                        lookahead_dt=fset.lookahead_dt or "",
                        fallback_candidates=fset.fallback_candidates or "",
                        margin_band=fset.margin_band or "",
                        start_level=level,
                        duration=duration,
                        **{k: v for k, v in stats.row().items() if k in COLUMNS},
                    )
                    rows.append(row)
                    which = {"delta": delta, "alpha": alpha, "margin": margin}
                    which |= {"policy": policy, "filtered": filtered}
                    for i, x in enumerate(starts):
                        state = dict(zip(dims, (float(c) for c in x), strict=True))
                        flags = {"failed": stats.failed[i], "missed": stats.missed[i]}
                        per_start.append(
                            {**which, "start": i, **state, "value": float(v0[i]), **flags}
                        )
                    print(
                        f"[filter_rollouts] alpha {alpha:g} margin {margin:g} delta {delta:g} "
                        f"lookahead {fset.lookahead_dt or 'off'} "
                        f"{policy:>16} filter {'on ' if filtered else 'off'}: "
                        f"{stats.failures}/{n} failed, {stats.misses}/{n} missed, "
                        f"{100 * stats.interventions / stats.steps:.1f} % steps changed, "
                        f"{stats.fallbacks} fallbacks ({time.perf_counter() - t0:.0f} s)"
                    )
                    sys.stdout.flush()
    _write_csv(rows, output_dir / "rollouts.csv")
    if per_start:  # none when rollouts.policies is empty
        with (output_dir / "starts.csv").open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(per_start[0]))
            writer.writeheader()
            writer.writerows(per_start)
    write_table(rows, output_dir / "rollouts.md")
    if plain.get("results_dir"):
        res = Path(plain["results_dir"])
        res = res if res.is_absolute() else base_dir / res
        res.mkdir(parents=True, exist_ok=True)
        _write_csv(rows, res / "rollouts.csv", append=True)
        with (res / "rollouts.csv").open() as fh:
            every = list(csv.DictReader(fh))
        write_table(every, res / "rollouts.md")
        write_summary(every, res / "summary.md")
    return rows


@hydra.main(config_path="../conf", config_name="filter_rollouts", version_base=None)
def main(cfg: DictConfig) -> None:
    run_app(run, cfg)


if __name__ == "__main__":
    main()
