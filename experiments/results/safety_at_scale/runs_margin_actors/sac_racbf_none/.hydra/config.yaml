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
