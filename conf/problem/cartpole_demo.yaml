# @package _global_
# The paper's cartpole sets and dynamics on a coarse grid and a short horizon, so that
# `make demo` solves in about a minute on a laptop CPU. Everything not set here comes
# from cartpole.yaml. 3.2 s covers the paper's Fig. 2 slice times; 17 slices are 0.2 s apart.
# The velocity axes use the layout of cartpole_resolved.yaml (packed around 0 over
# xdot +-6, thetadot +-8): on a uniform 25^4 grid the target would hold no node at all.
defaults:
  - cartpole
  - _self_

problem:
  name: cartpole_demo
  horizon: 3.2
  grid:
    lo: [-1.9, -pi, -6, -8]
    hi: [1.9, pi, 6, 8]
    shape: [25, 25, 25, 25]
    stretch: [0, 0, 4, 4]
    centre: [0, 0, 0, 0]

n_times: 17
