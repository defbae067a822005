# Measure a trained neural value function against a truth (a grid solution).
#
#   python experiments/evaluate_value.py problem=double_integrator value=outputs/.../value.pt
#   python experiments/evaluate_value.py value=run/value.pt delta=0.05 truth.source=file truth.path=grid.pt
#
# The network file stores the problem it was trained for; `problem=` must name the same
# problem (the file is refused otherwise, naming the differences).
defaults:
  - _self_
  - problem: cartpole

value: ???               # value.pt or checkpoint.pt from experiments/train_value.py
delta: null              # evaluate V - delta (certification level); null: the file's own
device: cpu              # where the network runs: cpu | cuda | cuda:N | auto

truth:
  source: grid           # grid: solve on the problem's grid (cached) | file
  path: null             # source=file: a grid-value artifact (deepra.grid.io format)
solver:                  # as in solve_grid.yaml, so its cache is shared
  scheme: weno5
  integrator: rk3
  dissipation: local
  cfl: 0.75
  dtype: float32
  device: auto
  compile: true
n_times: 101
cache_dir: .cache/deepra
progress: true

eval:
  states: 100000         # uniform states in the grid bounds
  seed: 12345
  times: null            # null: figure.slice_times

figure:
  dims: [x, theta]
  fixed:
    xdot: 0.0
    thetadot: 0.0
  slice_times: [-0.8, -1.6, -2.4, -3.2]
  resolution: 201
  bounds: null

hydra:
  run:
    dir: outputs/evaluate_value/${problem.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  job:
    chdir: false
