# Train SAC on the modified cartpole, with or without the VB-CBF safety filter in front of
# the actor (the paper's Table 1 and Figs. 3-4).
#
#   python experiments/train_agent.py                                  # SAC-RACBF, CPU-sized, demo grid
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
defaults:
  - solve_grid                  # problem, solver, n_times, cache_dir, progress
  - env: cartpole_swingup       # the MuJoCo env (15 s episodes, starts at base)
  - _self_
  - method: sac_racbf           # sac | sac_cbf | sac_racbf | sac_racbf_noreset
  - agent: cpu                  # cpu (2x256, batch 256) | paper (2x1024, batch 1024, 200k steps)
  - override problem: cartpole_demo
  - override hydra/launcher: local   # joblib, 2 jobs; hydra/launcher=slurm on a cluster

method:
  name: sac_racbf
  filter: true                  # false: plain SAC, no value function needed

# The filter's value function.
value:
  source: grid                  # grid: the grid solution of `problem` (cached) | neural: a trained network
  path: null                    # neural: the network file (deepra.neural.value.NeuralValue.load)
  delta: null                   # filter on V - delta; null: 0 (grid), the level stored in the file (neural)

filter:
  alpha: 5.0                    # alpha(V) = k V (the paper: 5)
  # slack on the constraint, in V per second. 0.5: no failure in 4,000 adversarial rollouts on
  # the paper's grid (README), but it freezes a learning agent (10 s reward 1.7). 0.2 lets SAC
  # learn (10 s reward ~500 after 30k steps) with 2 unsafe episodes in 40 (2 seeds); 0 had
  # 5 in 20. experiments/results/archive/sac_margin/. Safety first: 0.5 stays the default.
  margin: 0.5
  margin_band: null             # V0: fade the margin out over 0 <= V <= V0; null: constant
  lookahead_dt: null            # control period (0.01): one-step RK4 check of each action; null: off
  fallback_candidates: null     # N: an infeasible QP takes the best one-step action of N (needs lookahead_dt); null: bang-bang
  solver: closed_form           # closed_form | cvxpy

train:
  seed: 13                      # the paper's seeds: 13, 23, 33, 43, 53
  total_steps: 30000            # env steps (set by agent=...)
  seed_steps: 5000              # uniform random actions first (filtered too, as the authors did)
  updates_per_step: 1
  buffer_size: null             # null: total_steps (nothing is ever overwritten)
  buffer_action: executed       # executed: the filtered action (default) | nominal: the policy's own | both: executed, plus nominal when changed
  intervention_penalty: 0.0     # c: the buffer's reward is r - c |u - u_nom|^2 (the logs keep r)
  checkpoint_every: 10000       # env steps; also at the end and on SIGINT/SIGTERM
  log_every: 250                # SAC updates between loss logs (TensorBoard + losses.csv)
  device: cpu                   # cpu | cuda
  threads: 1                    # torch threads per run (0: leave torch's default)

resume: false                   # true: continue from <run dir>/checkpoint.pt (fresh start if none)

hydra:
  run:
    dir: outputs/train_agent/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/train_agent/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${method.name}_seed${train.seed}
