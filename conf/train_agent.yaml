# Train SAC on the modified cartpole, with or without the VB-CBF safety filter in front of
# the actor (the paper's Table 1 and Figs. 3-4).
#
#   python experiments/train_agent.py                                  # SAC-RACBF, small agent, demo grid
#   python experiments/train_agent.py method=sac_cbf train.seed=23
#   python experiments/train_agent.py -m method=sac,sac_cbf,sac_racbf,sac_racbf_noreset \
#       train.seed=13,23,33,43,53                                      # the sweep (joblib, 2 jobs)
#   python experiments/train_agent.py -m hydra/launcher=slurm ...      # the same sweep on SLURM
#   python experiments/train_agent.py agent=paper problem=cartpole     # the paper's setting
#   python experiments/train_agent.py hydra.run.dir=<run dir> resume=true   # continue a run
#   python experiments/aggregate.py multirun/train_agent/<date>/<time> # Table 1, Figs. 3 and 4
#
# The filter's value is the grid solution of `problem` (conf/problem/), solved or loaded from
# the cache exactly as experiments/solve_grid.py does. The default, cartpole_demo (25^4,
# 3.2 s), solves in about a minute; beyond its horizon the filter uses the frozen
# V(x, -3.2 s). The paper's problem is `cartpole` (51^4, 10 s; a 20 min solve, then cached).
# The value (value.source=grid|neural, value.path, value.delta), the filter (filter.alpha,
# filter.margin, ...) and the run (train.seed, ...) are groups: value_source/, filter/, train/.
defaults:
  - solver: default             # conf/solver/, grid_value/, figure/: the grid value, as experiments/solve_grid.py
  - grid_value: default         # n_times, dense_end, cache_dir, progress
  - figure: default
  - problem: cartpole_demo      # conf/problem/ (problem=cartpole: the paper's 51^4, 10 s)
  - env: cartpole_swingup       # the MuJoCo env (15 s episodes, starts at base)
  - value_source: grid          # the filter's value function: grid | neural (needs value.path)
  - filter: default             # the VB-CBF filter: default (margin 0.5) | lookahead (0.2, one-step lookahead, fallback) | paper
  - train: default              # the SAC run: seed, steps, checkpoints, device, threads
  - _self_
  - method: sac_racbf           # sac | sac_cbf | sac_racbf | sac_racbf_noreset | sac_racbf_learned
  - agent: small                # small (2x256, batch 256) | paper (2x1024, batch 1024, 200k steps)
  - override hydra/launcher: local   # joblib, 2 jobs; hydra/launcher=slurm on a cluster

method:
  name: sac_racbf
  filter: true                  # false: plain SAC, no value function needed

resume: false                   # true: continue from <run dir>/checkpoint.pt (fresh start if none)

hydra:
  run:
    dir: outputs/train_agent/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/train_agent/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${method.name}_seed${train.seed}
  job:
    chdir: false                # stay in the launch directory; outputs go to the run dir
