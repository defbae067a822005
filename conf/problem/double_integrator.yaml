# @package _global_
# A small 2-D example: xdot = v, vdot = u + d with |u| <= 1. Reach |x|, |v| <= 0.25
# within 2 s without leaving |x| <= 1. Solves in seconds.
problem:
  name: double_integrator
  dynamics:
    _target_: deepra.dynamics.DoubleIntegrator
    u_max: 1.0
    disturbance: 0.1
  target:
    type: box
    lo: [-0.25, -0.25]
    hi: [0.25, 0.25]
  failure:
    type: complement
    set: {type: box, lo: [-1.0, null], hi: [1.0, null]}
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
