# The filter's guarantee, counted in MuJoCo: from states with V(x, -T) >= start_level,
# adversarial nominal policies drive the cartpole through the VB-CBF filter until the
# deadline; failures (any step in the failure set) and misses (not in the target at t = 0)
# are counted, with and without the filter.
#
#   python experiments/filter_rollouts.py                                  # the paper's grid
#   python experiments/filter_rollouts.py problem=cartpole_resolved
#   python experiments/filter_rollouts.py problem=cartpole_demo rollouts.n=200 'filter.alpha=[1,5,20]'
#   python experiments/filter_rollouts.py 'value.delta=[0,0.05]'     # two levels of the same value
#
# The value function is the grid solution of `problem` (conf/problem/), solved or loaded from
# the cache exactly as experiments/solve_grid.py does, or a trained network (value.source=neural).
# value.delta is the level the filter keeps the value above, as in every app; here it may be a
# list (each level is run). The starts are drawn from the unshifted value.
defaults:
  - solver: default      # the grid value of `problem`, as experiments/solve_grid.py
  - grid_value: default
  - figure: default
  - problem: cartpole
  - value_source: grid   # grid | neural (value.path)
  - filter: sweep        # conf/filter/sweep.yaml: alpha and margin as lists
  - _self_

rollouts:
  n: 1000                # rollouts per policy
  duration: null         # seconds from start to deadline; null = the value's horizon
  start_level: null      # starts are uniform in the grid box with V(x, -duration) >= this, V unshifted;
                         # null: the value's own level (0 for a grid, the level stored in a network's file)
  starts_file: null      # a starts.csv of an earlier run: start from its states (another filter's
                         # starts), not from fresh draws; n and start_level are then unused
  policies: [random, bang_bang, toward_failure, away_from_target]
  unfiltered: true       # also run each policy without the filter (the check can fail)
  seed: 0
  disturbance: none      # none | uniform | bang_bang | adversarial (the worst case for the filter's
                         # value): d in the problem's box at every control step (conf/env/)
  env: cartpole_swingup  # conf/env/<name>.yaml (timestep, rail); the problem comes from above

results_dir: null        # also append the rows to <results_dir>/rollouts.csv (and rewrite the table)

hydra:
  run:
    dir: outputs/filter_rollouts/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/filter_rollouts/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
