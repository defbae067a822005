# @package _global_
# A user's own system, reached by import path: experiments/my_systems.py (nothing in deepra
# names it; every app in experiments/ has that folder on its path). Bring the cart to rest
# near the middle, |x|, |v| <= 0.25, within 2 s without leaving |x| <= 1. The walkthrough is
# experiments/add_a_system.py (docs/adding_a_system.md).
#   make train-value ARGS="problem=damped_cart neural=small"
problem:
  name: damped_cart
  dynamics:
    _target_: my_systems.DampedCart
    drag: 0.5
    u_max: 1.0
    d_max: 0.05
  target:
    type: box
    lo: [-0.25, -0.25]
    hi: [0.25, 0.25]
  failure:                          # |x| > 1
    type: complement
    set: {type: box, lo: [-1.0, null], hi: [1.0, null]}
  failure_closed: true              # |x| = 1 exactly is a failure too
  horizon: 2.0
  mode: tube
  grid:
    lo: [-1.5, -2.0]
    hi: [1.5, 2.0]
    shape: [101, 101]
    periodic_dims: []
    stretch: null
    centre: null

n_times: 41

figure:
  dims: [x, v]
  fixed: null
  slice_times: [-0.5, -1.0, -1.5, -2.0]
