# @package _global_
# cartpole_resolved_box in set mode (be in the target *at* the deadline, the paper's eq. 4)
# with the value aiming at the target shrunk by 0.02 (target_margin): l = s_T - 0.02. On
# cartpole_resolved_box in set mode Table 1's reach-avoid filter failed 0 of 4 x 1,000
# adversarial rollouts but missed 3.45 % of the deadlines, nearly all by the cart ending
# 2-3 mm (at most 16 mm) past the target's x >= -1.1: the grid's error on a late dash across
# the rail spends the filter's V - 0.05 buffer. The margin takes that error off the target's
# side only; the env still scores the target itself. experiments/results/safety_at_scale/
# README.md. Not used by Table 1.
defaults:
  - cartpole_resolved_box
  - _self_

problem:
  name: cartpole_resolved_margin
  mode: set
  target_margin: 0.02
