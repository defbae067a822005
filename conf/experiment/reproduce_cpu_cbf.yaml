# @package _global_
# `make reproduce`, part 2 of 3: SAC-CBF, the paper's baseline (the avoid-only value), with
# the filter of the reach-avoid arms (part 3) so that only the value differs:
# - cartpole_resolved: the authors' 51^4 nodes with the velocity axes packed around 0 (on the
#   authors' uniform grid the same filter let 2.5 % of the episodes fail; see
#   experiments/results/archive/reproduce_cpu100k/cbf_lookahead/);
# - the one-step lookahead (filter.lookahead_dt = the 0.01 s control period);
# - the discrete-time fallback (filter.fallback_candidates): an infeasible QP takes the best
#   of 21 actions by one RK4 step instead of the bang-bang optimal control.
# No dense end: the avoid value has no deadline to resolve.
#
#   python experiments/train_agent.py --multirun +experiment=reproduce_cpu_cbf
defaults:
  - override /filter: lookahead   # margin 0.2, lookahead_dt 0.01, fallback_candidates 21

train:
  total_steps: 100000

hydra:
  sweep:
    dir: multirun/reproduce
  sweeper:
    params:
      problem: cartpole_resolved
      method: sac_cbf
      train.seed: 13,23,33
