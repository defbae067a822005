# Measure a trained neural value function against a truth (a grid solution).
#
#   python experiments/evaluate_value.py problem=double_integrator value=outputs/.../value.pt
#   python experiments/evaluate_value.py value=run/value.pt delta=0.05 truth.source=file truth.path=grid.pt
#   python experiments/evaluate_value.py value=run/value.pt certify.enabled=false   # metrics only
#
# The network file stores the problem it was trained for; `problem=` must name the same
# problem (the file is refused otherwise, naming the differences).
defaults:
  - solver: default      # conf/solver/: the grid truth's solver (shared with solve_grid, so is its cache)
  - figure: default      # conf/figure/: eval.times defaults to figure.slice_times
  - _self_
  - problem: cartpole

value: ???               # value.pt or checkpoint.pt from experiments/train_value.py
delta: null              # evaluate V - delta (certification level); null: the file's own
device: cpu              # where the network runs: cpu | cuda | cuda:N | auto

truth:
  source: grid           # grid: solve on the problem's grid (cached) | file
  path: null             # source=file: a grid-value artifact (deepra.grid.io format)
n_times: 101
cache_dir: .cache/deepra
progress: true

eval:
  states: 100000         # uniform states in the grid bounds
  seed: 12345
  times: null            # null: figure.slice_times

# Scenario-based certification (deepra/neural/certify.py): the level delta such that rollouts of
# the network's own optimal control from V >= delta are safe and reach the target, with a
# Clopper-Pearson bound on the violation rate there. Writes value_certified.pt (V - delta).
certify:
  enabled: true
  criterion: reach_avoid # what a violation is: reach_avoid (failed or missed) | safety (failed)
  n_calibrate: 2000      # rollouts from V >= 0 that pick delta (also the rollout check)
  n_verify: 3000         # fresh rollouts from V >= delta; 0 violations: eps <= 0.23 % at beta 1e-3
  beta: 1.0e-3           # the bound holds with confidence 1 - beta
  times: null            # start times; null: every dt step of [-T, 0]
  dt: 0.01               # control period (the env's); zero-order hold, RK4
  disturbance: worst     # worst (against grad V) | zero | random
  seed: 0
  n_volume: 200000       # uniform states x times for the shares of the safe sets
  save: true

hydra:
  run:
    dir: outputs/evaluate_value/${problem.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
