# @package _global_
# The issue-sized CPU sweep behind experiments/results/reproduce_cpu100k/ (`make reproduce`),
# part 1 of 3: plain SAC (problem cartpole: the authors' uniform 51^4, 10 s setup; plain SAC
# has no filter). Part 2, reproduce_cpu_cbf.yaml, runs SAC-CBF and part 3,
# reproduce_cpu_racbf.yaml, the reach-avoid arms on the grid that resolves the target and the
# learned-value arm with the same filter settings. All: 2x256 networks and batch
# 256 (agent=small), 100k environment steps (66 episodes of 15 s), 3 seeds, the filter margin
# 0.2 (experiments/results/archive/sac_margin/: 0.5 freezes the agent, 0 lets ~25 % of episodes
# fail), the one-step lookahead and the discrete-time fallback (plain SAC has no filter to
# use them). One run takes ~17 min on one CPU thread; joblib runs 2 at a time.
#
#   python experiments/train_agent.py --multirun +experiment=reproduce_cpu
defaults:
  - override /filter: lookahead   # margin 0.2, lookahead_dt 0.01, fallback_candidates 21

train:
  total_steps: 100000

hydra:
  sweep:
    dir: multirun/reproduce
  sweeper:
    params:
      problem: cartpole   # a group choice (the primary config's default is cartpole_demo)
      method: sac
      train.seed: 13,23,33
