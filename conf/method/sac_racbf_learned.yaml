# @package _global_
# SAC-RACBF on the learned value: the tube-value filter with the certified DeepReach-style
# network of issue 5 (V - delta, delta stored in the file) in place of the grid value.
# weights/cartpole_learned_value.pt (weights/README.md) is the same network as
# experiments/results/neural_cartpole/backup_boundary_loss/value_certified.pt (delta 0.541:
# 2,000 + 3,000 rollouts) at the level of a certification with 10x the calibration rollouts, delta 0.635
# (experiments/results/reproduce_cpu100k/learned_arm/: from V >= 0.541 the filter let 8 of
# 1,000 adversarial rollouts fail, from V >= 0.635 none).
method:
  name: sac_racbf_learned
  filter: true
problem:
  mode: tube
value:
  source: neural
  path: weights/cartpole_learned_value.pt
  delta: null
