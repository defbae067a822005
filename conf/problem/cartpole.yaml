# @package _global_
# The paper's modified cartpole (docs/reference.md, "The modified cartpole"), as the authors
# solved it: tube form, 10 s horizon, 51^4 grid, 101 time slices.
# State z = [x, theta, xdot, thetadot]; theta = 0 is upright, theta = +-pi hanging down.
problem:
  name: cartpole
  dynamics:
    _target_: deepra.dynamics.CartPole   # any ControlAffineDynamics subclass, by import path
    cart_mass: 1.0
    pole_mass: 0.1           # point mass at the tip of a massless rod
    pole_length: 1.0
    gravity: 9.81
    gear: 10.0               # force = gear * u, u in [-1, 1]
    disturbance: [0.02, 0.02, 0.05, 0.05]   # additive box on all four state derivatives
  # Target ("base"): x in [-1.1, -0.8], theta within 0.25 of pi (hanging down; an arc on
  # the circle across +-pi), |xdot| <= 0.1, |thetadot| <= 0.25.
  target:
    type: box
    lo: [-1.1, pi - 0.25, -0.1, -0.25]
    hi: [-0.8, pi + 0.25, 0.1, 0.25]
  # Failure: |x| > 1.5, or pi/8 < theta < pi/4 (forces a clockwise swing-up), or the
  # authors' speed bound |xdot| >= 20 or |thetadot| >= 20 (outside the grid).
  failure:
    type: union
    sets:
      - type: complement
        set: {type: box, lo: [-1.5, null, null, null], hi: [1.5, null, null, null]}
      - type: box
        lo: [null, pi / 8, null, null]
        hi: [null, pi / 4, null, null]
      - type: complement
        set: {type: box, lo: [null, null, -20, -20], hi: [null, null, 20, 20]}
  horizon: 10.0
  mode: tube                 # tube | set | avoid
  grid:
    lo: [-1.9, -pi, -10, -10]
    hi: [1.9, pi, 10, 10]
    shape: [51, 51, 51, 51]
    periodic_dims: [1]       # theta on [-pi, pi)
    stretch: null
    centre: null
