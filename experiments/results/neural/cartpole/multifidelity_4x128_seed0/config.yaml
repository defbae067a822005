solver:
  scheme: weno5
  integrator: rk3
  dissipation: local
  cfl: 0.75
  dtype: float32
  device: auto
  compile: true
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
  resolution: 101
  bounds: null
resume: false
truth:
  source: grid
  path: null
n_times: 101
cache_dir: .cache/deepra
eval:
  states: 20000
  seed: 12345
  times: null
problem:
  name: cartpole_resolved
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
        - -20
        - -20
        hi:
        - null
        - null
        - 20
        - 20
  horizon: 10.0
  mode: tube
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
neural:
  model:
    width: 128
    depth: 4
    omega_0: 10.0
    init: deepreach
    input: features
    angle_margin: 1.2
    boundary: construction
    terminal_decay: 0.1
    output_scale: 1.0
    value_cap: null
    squash: null
    input_stretch: null
    target_scale: null
    failure_bound: false
    time_stretch: null
    fourier_features: 0
    fourier_scale: 1.0
  loss:
    kind: backup
    backup_dt: 0.1
    target_every: 360
    backup_control: vertices
    pessimistic: false
    norm: l1
    boundary_weight: 1.0
    adaptive_weight: true
    adaptive_every: 10
    adaptive_momentum: 0.9
    max_boundary_weight: 10000.0
    derivatives: autograd
    causal_eps: 0.0
    causal_bins: 16
    level_eps: 0.0
    teacher_tau: 2.0
  sampling:
    batch_size: 4000
    terminal_share: 0.1
    near_target_share: 0.2
    near_target_margin: 3.0
    near_failure_share: 0.0
    near_failure_band: 0.1
    near_failure_pool: 4
    time_power: 1.0
    near_level_share: 0.0
    near_level_pool: 4
    error_share: 0.0
    error_pool: 8
    error_every: 100
    error_power: 2.0
  curriculum:
    pretrain_iterations: 0
    widen_iterations: 1
    distill_iterations: 9000
    distill_grid:
    - 31
    - 31
    - 31
    - 31
  optim:
    lr: 0.002
    lr_final: 1.0e-05
    schedule: cosine
    betas:
    - 0.9
    - 0.999
    grad_clip: null
    refine_lr: 0.0001
  train:
    iterations: 18000
    seed: 0
    device: auto
    dtype: float32
    threads: 1
    checkpoint_every: 1000
    log_every: 50
    eval_every: 4000
    image_every: 3000
    progress: true
    tensorboard: true
    compile: false
    init_from: null
