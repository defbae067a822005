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
  - 'y'
  fixed: null
  slice_times:
  - -0.25
  - -0.5
  - -0.75
  - -1.0
  resolution: 101
  bounds: null
resume: false
truth:
  source: grid
  path: null
n_times: 11
cache_dir: .cache/deepra
eval:
  states: 20000
  seed: 12345
  times: null
problem:
  name: air3d
  dynamics:
    _target_: my_systems.Air3D
    velocity: 0.6
    omega_max: 3.0
  target: null
  failure:
    type: ball
    dims:
    - 0
    - 1
    centre:
    - 0.0
    - 0.0
    radius: 0.25
  horizon: 1.0
  mode: avoid
  grid:
    lo:
    - -1.0
    - -1.0
    - -pi
    hi:
    - 1.0
    - 1.0
    - pi
    shape:
    - 101
    - 101
    - 101
    periodic_dims:
    - 2
    stretch: null
    centre: null
neural:
  model:
    width: 128
    depth: 3
    omega_0: 10.0
    init: deepreach
    input: features
    angle_margin: 1.2
    boundary: construction
    terminal_decay: null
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
    kind: residual
    backup_dt: 0.1
    target_every: 200
    backup_control: vertices
    pessimistic: false
    norm: l1
    boundary_weight: 1.0
    adaptive_weight: true
    adaptive_every: 10
    adaptive_momentum: 0.9
    max_boundary_weight: 10000.0
    derivatives: reverse
    causal_eps: 10
    causal_bins: 16
    level_eps: 0.0
    teacher_tau: 0.0
  sampling:
    batch_size: 4000
    terminal_share: 0.1
    near_target_share: 0
    near_target_margin: 1.0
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
    pretrain_iterations: 500
    widen_iterations: 2000
    distill_iterations: 0
    distill_grid: null
  optim:
    lr: 0.002
    lr_final: 1.0e-05
    schedule: cosine
    betas:
    - 0.9
    - 0.999
    grad_clip: null
    refine_lr: null
  train:
    iterations: 6000
    seed: 0
    device: auto
    dtype: float32
    threads: 1
    checkpoint_every: 1000
    log_every: 50
    eval_every: 1000
    image_every: 3000
    progress: true
    tensorboard: true
    compile: false
    init_from: null
