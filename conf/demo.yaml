# `make demo`: the whole story at small scale, in 9 to 10 minutes on a busy 2-core box the
# first time (4 to 6.5 of them the grid solve, then cached in cache_dir), 2.5 to 4.5 after that.
#
#   python experiments/demo.py                                    # 20 episodes per arm
#   python experiments/demo.py demo.episodes=50 demo.policy=bang_bang
#   python experiments/demo.py 'filter.margin=0.5' demo.gif.every=10
#
# 1. a coarse value on the paper's cartpole (problem cartpole_demo, regridded below: 23 x 37
#    x 29 x 29 nodes over 6.4 s, so that the pole can stay up and the target is resolved
#    well enough to land in), solved or loaded from the cache exactly as experiments/solve_grid.py does, and
#    its zero level sets plotted;
# 2. a nominal policy on the MuJoCo cartpole for 15 s episodes that start at base (the target
#    box), with the VB-CBF safety filter (the actor's training settings: margin 0.2, lookahead,
#    best of 21) and without it, on the same starts; by default the
#    trained SAC actor weights/demo_actor.pt (weights/README.md), which swings the pole up
#    and leans on the filter to get back to base by the deadline; beyond the value's 6.4 s
#    horizon the filter uses the frozen V(x, -6.4 s) (its own rule, driven by the env's time
#    to go);
# 3. a table per arm (printed, and as demo.csv / demo.md in the run dir);
# 4. a GIF of one filtered episode (one that swings up and ends at base if any does).
defaults:
  - solver: default             # conf/solver/, grid_value/, figure/: the grid value, as experiments/solve_grid.py
  - grid_value: default         # n_times, dense_end, cache_dir, progress
  - figure: default
  - problem: cartpole_demo      # regridded below
  - env: cartpole_swingup       # the MuJoCo env (15 s episodes, starts at base)
  - filter: lookahead           # conf/filter/lookahead.yaml: the actor's training filter (reproduce sweeps)
  - _self_

# The demo's grid: cartpole_demo's box and velocity packing, 23 x 37 x 29 x 29 nodes (2.3 times
# the cost of its 25^4) over 6.4 s. Over 3.2 s the upright pole at rest is outside the reach
# set (V about -0.01): the filter would never let the actor balance. 37 nodes in theta put
# nodes inside the target's +-0.25 arc around pi (25 put one, at pi); 29 (not 21) on the
# velocity axes are what let the filtered actor land in the target (docs/filter.md).
problem:
  name: cartpole_demo_6s
  horizon: 6.4
  grid:
    shape: [23, 37, 29, 29]
n_times: 33                     # 0.2 s apart, as cartpole_demo's

demo:
  episodes: 20                  # per arm (filtered and unfiltered), ~3 s each filtered, ~1.5 s unfiltered
  policy: actor                 # actor (demo.actor) | random | bang_bang | toward_failure | away_from_target (deepra/filter/rollouts.py)
  actor: weights/demo_actor.pt  # a train_agent actor file (env obs without time: env.observe_time false); relative to the launch dir
  deterministic: true           # the actor's mean action; false: sampled as in training (seeded per episode)
  upright: 0.9                  # "swings up": cos(theta) >= this at some step (theta = 0 upright)
  seed: 0                       # episode i: env reset and nominal policy seeded with seed + i, in both arms
  threads: 1                    # torch threads for the episodes (after the grid solve); 0: leave torch's default
  plot_value: true              # zero_level_sets.png / .csv of the value (the `figure` node)
  gif:
    enabled: true               # needs a GL backend (MUJOCO_GL=egl, set by deepra); skipped with a note if none
    every: 20                   # keep every 20th 10 ms step: 5 frames per second, real time (10: 10 fps, about 90 s to render on a loaded 2-core box)
    width: 256
    height: 192

hydra:
  run:
    dir: outputs/demo/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/demo/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
