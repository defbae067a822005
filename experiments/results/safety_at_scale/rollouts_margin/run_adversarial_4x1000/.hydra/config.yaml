solver:
  scheme: weno5
  integrator: rk3
  dissipation: local
  cfl: 0.75
  dtype: float32
  device: auto
  compile: true
n_times: 101
dense_end:
  span: 0.5
  n_times: 101
cache_dir: .cache/deepra
progress: true
figure:
  dims:
  - x
  - theta
  fixed:
    xdot: 0.0
    thetadot: 0.0
  slice_times:
  - -0.8
  - -1.6
  - -2.4
  - -3.2
  resolution: 201
  bounds: null
problem:
  name: cartpole_resolved_margin
  dynamics:
    _target_: deepra.dynamics.CartPole
    cart_mass: 1.0
    pole_mass: 0.1
    pole_length: 1.0
    gravity: 9.81
    gear: 10.0
    disturbance:
    - 0.02
    - 0.02
    - 0.05
    - 0.05
  target:
    type: box
    lo:
    - -1.1
    - pi - 0.25
    - -0.1
    - -0.25
    hi:
    - -0.8
    - pi + 0.25
    - 0.1
    - 0.25
  failure:
    type: union
    sets:
    - type: complement
      set:
        type: box
        lo:
        - -1.5
        - null
        - null
        - null
        hi:
        - 1.5
        - null
        - null
        - null
    - type: box
      lo:
      - null
      - pi / 8
      - null
      - null
      hi:
      - null
      - pi / 4
      - null
      - null
    - type: complement
      set:
        type: box
        lo:
        - null
        - null
        - -6
        - -8
        hi:
        - null
        - null
        - 6
        - 8
  horizon: 10.0
  mode: set
  grid:
    lo:
    - -1.9
    - -pi
    - -6
    - -8
    hi:
    - 1.9
    - pi
    - 6
    - 8
    shape:
    - 51
    - 51
    - 51
    - 51
    periodic_dims:
    - 1
    stretch:
    - 0
    - 0
    - 4
    - 4
    centre:
    - 0
    - 0
    - 0
    - 0
  target_margin: 0.02
value:
  source: grid
  path: null
  delta:
  - 0.05
filter:
  alpha:
  - 5.0
  margin:
  - 0.2
  margin_band: 0.01
  lookahead_dt: 0.01
  fallback_candidates: 21
  solver: closed_form
rollouts:
  'n': 1000
  duration: null
  start_level: 0.05
  starts_file: null
  policies:
  - random
  - bang_bang
  - toward_failure
  - away_from_target
  unfiltered: false
  seed: 0
  disturbance: adversarial
  env: cartpole_swingup
results_dir: null
