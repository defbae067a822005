# @package _global_
# DeepReach's Air3D benchmark (two-aircraft collision avoidance): an avoid-only BRT in the
# evader's frame, x, y relative position, psi relative heading (periodic). The dynamics are a
# user's class (experiments/my_systems.py), reached by import path. DeepReach's example:
# collision radius 0.25, speed 0.6, turn rates 3.0, 1 s, the box [-1, 1]^2 x [-pi, pi).
#   python experiments/solve_grid.py problem=air3d          # the 101^3 truth
#   python experiments/train_value.py problem=air3d neural=small
problem:
  name: air3d
  dynamics:
    _target_: my_systems.Air3D
    velocity: 0.6
    omega_max: 3.0
  target: null
  failure:                   # the collision cylinder |(x, y)| <= 0.25
    type: ball
    dims: [0, 1]
    centre: [0.0, 0.0]
    radius: 0.25
  horizon: 1.0
  mode: avoid
  grid:
    lo: [-1.0, -1.0, -pi]
    hi: [1.0, 1.0, pi]
    shape: [101, 101, 101]
    periodic_dims: [2]
    stretch: null
    centre: null

n_times: 11

figure:
  dims: [x, y]
  fixed: null
  slice_times: [-0.25, -0.5, -0.75, -1.0]
