# Solve a reach-avoid value function on a grid, cache it, and plot its zero level sets.
#
#   python experiments/solve_grid.py                          # the paper's cartpole (51^4)
#   python experiments/solve_grid.py problem=cartpole_demo    # coarse, ~1-2 min on 2 cores
#   python experiments/solve_grid.py solver.scheme=weno3 n_times=11
#
# Problem files live in conf/problem/. They are written with `# @package _global_` so that
# one `problem=NAME` choice can also set the output times and the figure of that problem
# (they override the defaults below; command-line overrides win over both).
defaults:
  - _self_
  - problem: cartpole

# How the PDE is discretised: mirrors deepra.grid.solver.SolverSettings.
solver:
  scheme: weno5          # upwind1 | eno2 | weno3 | weno5
  integrator: rk3        # rk1 | rk2 | rk3 (TVD Runge-Kutta)
  dissipation: local     # local | global (Lax-Friedrichs)
  cfl: 0.75
  dtype: float32         # float32 | float64
  device: auto           # auto (cuda if available) | cpu | cuda | cuda:0 ...
  compile: true          # torch.compile the time step (falls back to eager if unavailable)

# Output slices, evenly spaced over [-horizon, 0] (t = 0 is the deadline).
n_times: 101
# Extra slices over the last `span` seconds, `n_times` of them evenly spaced (null: none):
# the filter interpolates V and dV/dt in time, and near the deadline 0.1 s is too coarse.
dense_end: null

# Where solved grids are cached (keyed by a hash of problem, grid, times and solver).
# A relative path is taken relative to the directory the command was started from.
cache_dir: .cache/deepra

progress: true           # tqdm progress bar during the solve

figure:
  dims: [x, theta]       # the two state dims on the axes (names or indices)
  fixed:                 # values of the other dims on the slice (names or indices)
    xdot: 0.0
    thetadot: 0.0
  slice_times: [-0.8, -1.6, -2.4, -3.2]   # one panel per time, as in the paper's Fig. 2
  resolution: 201        # evaluation points per plotted axis
  bounds: null           # [[lo, hi], [lo, hi]] of the plotted dims; null = the grid's extent
                         # (e.g. [[-1.9, 1.9], [0, 2 * pi]] to centre the hanging-down target)

hydra:
  run:
    dir: outputs/solve_grid/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/solve_grid/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false         # stay in the launch directory; outputs go to the run dir
