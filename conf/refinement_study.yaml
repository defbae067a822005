# Is the cartpole ground truth converged? Solve the paper's problem at several resolutions
# and axis layouts over a shorter horizon and compare the paper's x-theta slices
# (xdot = thetadot = 0) on one common lattice.
#
#   python experiments/refinement_study.py                       # the committed study
#   python experiments/refinement_study.py 'sizes=[21,31]' horizon=0.8
defaults:
  - solver: default      # conf/solver/ (shared with solve_grid)
  - _self_
  - problem@base: cartpole

horizon: 1.6
slice_times: [-0.8, -1.6]
# Each run: nodes per axis [x, theta, xdot, thetadot], sinh stretch of each axis around 0
# (see deepra.grid.grid.Axis), and the half-widths of the xdot and thetadot axes.
runs:
  # the authors' layout: uniform axes, velocities over +-10
  uniform_31:          {shape: [31, 31, 31, 31], stretch: [0, 0, 0, 0], vel_bounds: [10, 10]}
  uniform_41:          {shape: [41, 41, 41, 41], stretch: [0, 0, 0, 0], vel_bounds: [10, 10]}
  uniform_51:          {shape: [51, 51, 51, 51], stretch: [0, 0, 0, 0], vel_bounds: [10, 10]}  # the authors' grid
  # velocity axes packed around 0 (sinh stretch 4) over xdot +-6, thetadot +-8
  stretched_31x31_31x31: {shape: [31, 31, 31, 31], stretch: [0, 0, 4, 4], vel_bounds: [6, 8]}
  stretched_31x31_51x51: {shape: [31, 31, 51, 51], stretch: [0, 0, 4, 4], vel_bounds: [6, 8]}
  stretched_31x31_71x71: {shape: [31, 31, 71, 71], stretch: [0, 0, 4, 4], vel_bounds: [6, 8]}
  stretched_41x41_51x51: {shape: [41, 41, 51, 51], stretch: [0, 0, 4, 4], vel_bounds: [6, 8]}
  stretched_51x51_31x31: {shape: [51, 51, 31, 31], stretch: [0, 0, 4, 4], vel_bounds: [6, 8]}
  stretched_51x51_51x51: {shape: [51, 51, 51, 51], stretch: [0, 0, 4, 4], vel_bounds: [6, 8]}
  stretched_61x61_51x51: {shape: [61, 61, 51, 51], stretch: [0, 0, 4, 4], vel_bounds: [6, 8]}
  stretched_51x51_71x71: {shape: [51, 51, 71, 71], stretch: [0, 0, 4, 4], vel_bounds: [6, 8]}
  # does narrowing the velocity axes change the answer? +-10 with the centre spacing of
  # stretched_31x31_51x51
  bounds10_31x31_61x61:  {shape: [31, 31, 61, 61], stretch: [0, 0, 5.2, 4.2], vel_bounds: [10, 10]}
reference: stretched_51x51_71x71       # the finest solve; the others are compared with it
highlight: [uniform_51, stretched_51x51_51x51, stretched_51x51_71x71]   # drawn in colour
lattice: 241                               # evaluation points per slice axis
cache_dir: .cache/deepra
results_dir: experiments/results/refinement

hydra:
  run:
    dir: outputs/refinement_study/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
