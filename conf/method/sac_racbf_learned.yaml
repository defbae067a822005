# @package _global_
# SAC-RACBF on the learned value: the tube-value filter with the certified DeepReach-style
# network of issue 5 (V - delta, delta stored in the file) in place of the grid value.
method:
  name: sac_racbf_learned
  filter: true
problem:
  mode: tube
value:
  source: neural
  path: experiments/results/neural_cartpole/backup_boundary_loss/value_certified.pt
  delta: null
