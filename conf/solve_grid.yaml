# Solve a reach-avoid value function on a grid, cache it, and plot its zero level sets.
#
#   python experiments/solve_grid.py                          # the paper's cartpole (51^4)
#   python experiments/solve_grid.py problem=cartpole_demo    # coarse, ~1-2 min on 2 cores
#   python experiments/solve_grid.py solver.scheme=weno3 n_times=11
#
# Problem files live in conf/problem/. They are written with `# @package _global_` so that
# one `problem=NAME` choice can also set the output times and the figure of that problem
# (they come last in the defaults list, so they override the groups' values; command-line
# overrides win over both). Every key of this app comes from a group: conf/solver/,
# conf/grid_value/, conf/figure/ and conf/problem/, shared with the other apps.
defaults:
  - solver: default      # conf/solver/: how the PDE is discretised
  - grid_value: default  # conf/grid_value/: n_times, dense_end, cache_dir, progress
  - figure: default      # conf/figure/: the slice of the level-set figure
  - _self_
  - problem: cartpole

hydra:
  run:
    dir: outputs/solve_grid/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/solve_grid/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false         # stay in the launch directory; outputs go to the run dir
