# @package _global_
# The paper's cartpole problem on a grid that resolves its target: the same 51^4 nodes and
# the same cost as the authors' grid, but the velocity axes are packed around 0 (sinh
# stretch 4) over xdot +-6 and thetadot +-8, so the 0.2-wide xdot and 0.5-wide thetadot
# extents of the target span several cells instead of one. See the README's "Ground truth
# resolution" and experiments/results/refinement/ for the study behind this choice.
defaults:
  - cartpole
  - _self_

problem:
  name: cartpole_resolved
  grid:
    lo: [-1.9, -pi, -6, -8]
    hi: [1.9, pi, 6, 8]
    shape: [51, 51, 51, 51]
    stretch: [0, 0, 4, 4]
    centre: [0, 0, 0, 0]
