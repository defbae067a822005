hydra:
  run:
    dir: outputs/evaluate_agent/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: experiments/results/safety_at_scale/runs_margin_actors
    subdir: ${method.name}_${env.disturbance}
  launcher:
    _target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
    n_jobs: 2
    backend: null
    prefer: processes
    require: null
    verbose: 0
    timeout: null
    pre_dispatch: 2*n_jobs
    batch_size: auto
    temp_folder: null
    max_nbytes: null
    mmap_mode: r
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params:
      problem: cartpole_resolved_margin
      method: sac_racbf,sac_racbf_noreset
      env.disturbance: adversarial
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: logging.FileHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.mode=MULTIRUN
    task:
    - +experiment=safety_at_scale_margin
    - env.disturbance=none
    - progress=false
  job:
    name: evaluate_agent
    chdir: false
    override_dirname: +experiment=safety_at_scale_margin,env.disturbance=none,progress=false
    id: ???
    num: ???
    config_name: evaluate_agent
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/main
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/main/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      experiment: safety_at_scale_margin
      agent: small
      method: sac_racbf
      train: default
      filter: lookahead
      value_source: grid
      env: cartpole_swingup
      problem: cartpole_demo
      figure: default
      grid_value: default
      solver: default
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: local
      hydra/output: default
  verbose: false
solver:
  scheme: weno5
  integrator: rk3
  dissipation: local
  cfl: 0.75
  dtype: float32
  device: auto
  compile: true
n_times: 17
dense_end:
  span: 0.5
  n_times: 101
cache_dir: .cache/deepra
progress: false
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
  name: cartpole_demo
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
  horizon: 3.2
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
    - 25
    - 25
    - 25
    - 25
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
env:
  id: deepra/CartpoleSwingup-v0
  timestep: 0.01
  slider_range: 1.8
  episode_steps: 1500
  reward_steps: 1000
  start: target
  no_reset: false
  observe_time: false
  disturbance: none
value:
  source: grid
  path: null
  delta: 0.05
filter:
  alpha: 5.0
  margin: 0.2
  margin_band: 0.01
  lookahead_dt: 0.01
  fallback_candidates: 21
  solver: closed_form
train:
  seed: 13
  total_steps: 30000
  seed_steps: 5000
  updates_per_step: 1
  buffer_size: null
  buffer_action: executed
  intervention_penalty: 0.0
  checkpoint_every: 10000
  log_every: 250
  device: cpu
  threads: 1
resume: false
evaluate:
  actor:
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed13/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed23/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed33/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed43/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed53/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed13/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed23/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed33/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed43/actor.pt
  - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed53/actor.pt
  episodes: 1000
  envs: 100
  seed: 0
  deterministic: false
method:
  name: sac_racbf
  filter: true
agent:
  hidden:
  - 256
  - 256
  batch_size: 256
  actor_lr: 0.0001
  critic_lr: 0.0001
  temperature_lr: 0.0001
  betas:
  - 0.9
  - 0.999
  gamma: 0.99
  tau: 0.005
  target_update_every: 2
  actor_update_every: 1
  init_temperature: 0.1
  learn_temperature: true
  target_entropy: null
  log_std_bounds:
  - -5.0
  - 2.0
