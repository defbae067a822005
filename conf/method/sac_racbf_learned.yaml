# @package _global_
# SAC-RACBF on the learned value: the tube-value filter with a DeepReach-style network in
# place of the grid value, run with Table 1's reach-avoid settings (conf/experiment/
# reproduce_cpu_racbf.yaml: problem cartpole_resolved, lookahead, fallback of 21, margin 0.2
# faded out over a band of 0.01, V - 0.05), so that only the value differs.
# weights/cartpole_distilled_value.pt (weights/README.md) is the 4 x 128 network distilled
# from a 31^4 grid (experiments/results/neural/cartpole/distilled_4x128_seed0/). Of the
# issue-24 networks it is the one a filter can use: the backup-refined ones (neural=
# multifidelity, teacher2_*) are false-safe on 5 to 6.5 % of the box far from the deadline,
# and behind them a fixed actor was unsafe in 10 of 10 episodes. No level certifies it
# (experiments/results/neural/certification/), so the filter keeps the grid arm's level.
# Results: experiments/results/reproduce_cpu100k/learned_distilled/.
method:
  name: sac_racbf_learned
  filter: true
problem:
  mode: tube
value:
  source: neural
  path: weights/cartpole_distilled_value.pt
  delta: 0.05
