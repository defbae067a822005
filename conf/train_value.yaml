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
  - solver: default      # conf/solver/: the grid truth's solver (shared with solve_grid, so is its cache)
  - figure: default      # conf/figure/: the slice of the level-set images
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

# The grid truth's output times and cache (as solve_grid's, so the cache is shared).
n_times: 101
cache_dir: .cache/deepra # relative to the directory the command was started from

eval:
  states: 20000          # uniform states in the grid bounds, fixed for the whole run
  seed: 12345            # their own generator: evaluating never touches the training stream
  times: null            # metric times; null: figure.slice_times

figure:
  resolution: 101        # of conf/figure/default.yaml, coarser for the images during training

hydra:
  run:
    dir: outputs/train_value/${problem.name}/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/train_value/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
