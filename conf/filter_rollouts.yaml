# The filter's guarantee, counted in MuJoCo: from states with V(x, -T) >= start_level,
# adversarial nominal policies drive the cartpole through the VB-CBF filter until the
# deadline; failures (any step in the failure set) and misses (not in the target at t = 0)
# are counted, with and without the filter.
#
#   python experiments/filter_rollouts.py                                  # the paper's grid
#   python experiments/filter_rollouts.py problem=cartpole_resolved
#   python experiments/filter_rollouts.py problem=cartpole_demo rollouts.n=200 'filter.alpha=[1,5,20]'
#
# The value function is the grid solution of `problem` (conf/problem/), solved or loaded from
# the cache exactly as experiments/solve_grid.py does, or a trained network (value.source=neural;
# starts then come from the network's own safe set V - delta >= 0).
defaults:
  - solve_grid
  - _self_

value:                   # the filter's value function (as in train_agent.yaml)
  source: grid           # grid: the grid solution of `problem` (cached) | neural: a trained network
  path: null             # neural: the network file
  delta: null            # neural: filter on V - delta; null: the level stored in the file (grid: filter.value_shift)

filter:
  alpha: [5.0]           # alpha(V) = k V; a list runs each (the paper: 5)
  margin: [0.5]          # slack on the constraint a . u >= b + margin, in V per second (see README)
  margin_band: null       # V0: fade the margin out linearly over 0 <= V <= V0; null: constant
  lookahead_dt: null     # control period (0.01): check each action with one RK4 step of the model; null: off
  fallback_candidates: null  # N (needs lookahead_dt): infeasible QP takes the best one-step action of N; null: bang-bang
  value_shift: [0.0]     # filter on V - delta: keep the state in {V >= delta}
  solver: closed_form    # the batched closed form (the cvxpy QP agrees to 1e-6, see tests)

rollouts:
  n: 1000                # rollouts per policy
  duration: null         # seconds from start to deadline; null = the value's horizon
  start_level: 0.0       # starts are uniform in the grid box with V(x, -duration) >= this
  policies: [random, bang_bang, toward_failure, away_from_target]
  unfiltered: true       # also run each policy without the filter (the check can fail)
  seed: 0
  env: cartpole_swingup  # conf/env/<name>.yaml (timestep, rail); the problem comes from above

results_dir: null        # also append the rows to <results_dir>/rollouts.csv (and rewrite the table)

hydra:
  run:
    dir: outputs/filter_rollouts/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/filter_rollouts/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
