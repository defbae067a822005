"""Peak process memory of loading a grid value with a dense end: the memory-mapped splice of
``deepra.grid.io.solve_to_deadline`` against reading both cached pieces into memory first
(the baseline), each in its own process, in the same run.

    python benchmarks/splice_memory.py                                   # the demo problem
    python benchmarks/splice_memory.py --problem cartpole_resolved --span 0.5 --n-times 101

Solves (and caches) the long value and its end first if they are not cached yet. Memory is
RssAnon (the process's own memory, not the file pages it maps), sampled every 50 ms.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _config(problem: str, span: float, n_times: int) -> dict:
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    over = [f"problem={problem}", f"dense_end={{span:{span},n_times:{n_times}}}", "progress=false"]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        return OmegaConf.to_container(compose("solve_grid", overrides=over), resolve=True)


def _measure(problem: str, span: float, n_times: int, mode: str) -> None:
    """In a child process: load one way, print the peak RssAnon (GB) and the seconds."""
    peak = [0]

    def poll() -> None:
        while True:
            for line in open("/proc/self/status"):
                if line.startswith("RssAnon"):
                    peak[0] = max(peak[0], int(line.split()[1]))
            time.sleep(0.05)

    cfg = _config(problem, span, n_times)
    threading.Thread(target=poll, daemon=True).start()
    t0 = time.perf_counter()
    if mode == "mmap":
        from deepra.grid.io import solve_from_config

        value = solve_from_config(cfg, ROOT, progress=False)[0]
    else:
        from deepra.config import resolve_path
        from deepra.grid.grid import Grid
        from deepra.grid.io import output_times, solve_cached
        from deepra.grid.solver import SolverSettings
        from deepra.grid.value import splice_end
        from deepra.problem import problem_from_config

        pcfg, end = cfg["problem"], cfg["dense_end"]
        grid = Grid.from_config(pcfg["grid"], problem_from_config(pcfg).dynamics.periodic_dims)
        settings, cache = SolverSettings(**cfg["solver"]), resolve_path(cfg["cache_dir"], ROOT)
        long = solve_cached(
            pcfg, grid, output_times(pcfg["horizon"], cfg["n_times"]), settings, cache, False
        )[0]
        short = solve_cached(dict(pcfg, horizon=end["span"]), grid, output_times(end["span"], end["n_times"]), settings, cache, False)[0]  # fmt: skip
        value = splice_end(long, short)
    seconds = time.perf_counter() - t0
    time.sleep(0.2)
    print(
        f"{peak[0] / 1e6:.3f} {seconds:.1f} {value.values.numel() * value.values.element_size() / 1e9:.3f}"
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problem", default="cartpole_demo")
    ap.add_argument("--span", type=float, default=1.0)
    ap.add_argument("--n-times", type=int, default=101)
    ap.add_argument("--child", choices=["mmap", "read"], help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        _measure(args.problem, args.span, args.n_times, args.child)
        return
    base = [sys.executable, __file__, "--problem", args.problem, "--span", str(args.span),
            "--n-times", str(args.n_times)]  # fmt: skip
    subprocess.run([*base, "--child", "mmap"], check=True, capture_output=True)  # warm the cache
    out = {}
    for mode in ("read", "mmap"):
        res = subprocess.run([*base, "--child", mode], check=True, capture_output=True, text=True)
        out[mode] = [float(v) for v in res.stdout.split()[-3:]]
    (r_gb, r_s, size), (m_gb, m_s, _) = out["read"], out["mmap"]
    print(
        f"[splice_memory] {args.problem}, end {args.span:g} s x {args.n_times}: spliced value {size:.2f} GB"
    )
    print(f"  read both pieces, then splice (baseline): peak {r_gb:.2f} GB, {r_s:.1f} s")
    print(f"  memory-mapped splice (solve_to_deadline):  peak {m_gb:.2f} GB, {m_s:.1f} s")
    print(f"  ratio of peaks: {m_gb / r_gb:.2f}")


if __name__ == "__main__":
    main()
