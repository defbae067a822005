# @package _global_
# The paper's cartpole sets and dynamics on a coarse grid and a short horizon, so that
# `make demo` solves in about a minute on a laptop CPU. Everything not set here comes
# from cartpole.yaml. 3.2 s covers the paper's Fig. 2 slice times; 17 slices are 0.2 s apart.
defaults:
  - cartpole
  - _self_

problem:
  name: cartpole_demo
  horizon: 3.2
  grid:
    shape: [25, 25, 25, 25]

n_times: 17
