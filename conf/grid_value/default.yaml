# @package _global_
# Which slices of the grid value of `problem` are stored, and where: the top-level keys that
# every app that solves or loads a grid value shares with experiments/solve_grid.py (with
# solver/ and figure/, deepra.config.SOLVE_GRID_KEYS). A problem file may set n_times.

# Output slices, evenly spaced over [-horizon, 0] (t = 0 is the deadline).
n_times: 101
# Extra slices over the last `span` seconds, `n_times` of them evenly spaced (null: none):
# the filter interpolates V and dV/dt in time, and near the deadline 0.1 s is too coarse.
dense_end: null

# Where solved grids are cached (keyed by a hash of problem, grid, times and solver).
# A relative path is taken relative to the directory the command was started from.
cache_dir: .cache/deepra

progress: true           # tqdm progress bar during the solve
