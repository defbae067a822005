# Train a DeepReach-style neural value function for a reach-avoid problem.
#
#   python experiments/train_value.py                                  # cartpole, deepreach_exact (GPU-sized)
#   python experiments/train_value.py problem=double_integrator neural=small
#   python experiments/train_value.py neural=deepreach                 # DeepReach as published
#   python experiments/train_value.py hydra.run.dir=outputs/my_run resume=true
#
# The `neural` group holds the recipe (model, loss, sampling, curriculum, optimiser, run
# settings): conf/neural/*.yaml. The problem files are `# @package _global_` and may set
# n_times and figure (used here for the grid truth and the level-set slices).
defaults:
  - _self_
  - problem: cartpole
  - neural: deepreach_exact

# false: a fresh run (refuses a run dir that already holds a checkpoint);
# true: continue from <run dir>/checkpoint.pt; auto: continue if it exists, else start.
resume: false

# What the learned value is measured against (TensorBoard eval scalars, summary.json).
truth:
  source: grid           # grid: solve on the problem's grid (cached) | file | none
  path: null             # source=file: a grid-value artifact (deepra.grid.io format)

# Grid solver settings for source=grid (as in solve_grid.yaml, so its cache is shared).
solver:
  scheme: weno5
  integrator: rk3
  dissipation: local
  cfl: 0.75
  dtype: float32
  device: auto
  compile: true
n_times: 101
cache_dir: .cache/deepra # relative to the directory the command was started from

eval:
  states: 20000          # uniform states in the grid bounds, fixed for the whole run
  seed: 12345            # their own generator: evaluating never touches the training stream
  times: null            # metric times; null: figure.slice_times

figure:                  # the slice of the level-set images (as in solve_grid.yaml)
  dims: [x, theta]
  fixed:
    xdot: 0.0
    thetadot: 0.0
  slice_times: [-0.8, -1.6, -2.4, -3.2]
  resolution: 101
  bounds: null           # null: the grid's extent of the two dims

hydra:
  run:
    dir: outputs/train_value/${problem.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/train_value/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
