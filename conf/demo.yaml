# `make demo`: the whole story at small scale, in about a minute on 2 CPU cores (plus about a
# minute for the grid solve the first time; it is cached in cache_dir).
#
#   python experiments/demo.py                                    # 20 episodes per arm
#   python experiments/demo.py demo.episodes=50 demo.policy=bang_bang
#   python experiments/demo.py 'filter.margin=0.2' demo.gif.every=10
#
# 1. the coarse demo value (problem cartpole_demo: 25^4 grid, 3.2 s horizon), solved or loaded
#    from the cache exactly as experiments/solve_grid.py does, and its zero level sets plotted;
# 2. a nominal policy (random by default) on the MuJoCo cartpole for 15 s episodes that start
#    at base (the target box), with the VB-CBF safety filter and without it, on the same starts
#    and the same nominal actions; beyond the value's 3.2 s horizon the filter uses the frozen
#    V(x, -3.2 s) (its own rule, driven by the env's time to go);
# 3. a table per arm (printed, and as demo.csv / demo.md in the run dir);
# 4. a GIF of one filtered episode (one that ends in the target if any does).
defaults:
  - solve_grid                  # problem, solver, n_times, cache_dir, progress, figure
  - env: cartpole_swingup       # the MuJoCo env (15 s episodes, starts at base)
  - _self_
  - override problem: cartpole_demo

filter:
  alpha: 5.0                    # alpha(V) = k V (the paper: 5), as conf/train_agent.yaml
  margin: 0.5                   # slack on the constraint, in V per second (README)
  margin_band: null             # V0: fade the margin out over 0 <= V <= V0; null: constant
  lookahead_dt: null            # control period (0.01): one-step RK4 check of each action (README); null: off
  fallback_candidates: null     # N: an infeasible QP takes the best one-step action of N (needs lookahead_dt); null: bang-bang
  solver: closed_form           # closed_form | cvxpy

demo:
  episodes: 20                  # per arm (filtered and unfiltered), ~0.15 s each
  policy: random                # random | bang_bang | toward_failure | away_from_target (deepra/filter/rollouts.py)
  seed: 0                       # episode i: env reset and nominal policy seeded with seed + i, in both arms
  threads: 1                    # torch threads for the episodes (after the grid solve); 0: leave torch's default
  plot_value: true              # zero_level_sets.png / .csv of the value (the `figure` node)
  gif:
    enabled: true               # needs a GL backend (MUJOCO_GL=egl, set by deepra); skipped with a note if none
    every: 5                    # keep every 5th 10 ms step: 20 frames per second, real time
    width: 320
    height: 240

hydra:
  run:
    dir: outputs/demo/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/demo/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
