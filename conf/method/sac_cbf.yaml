# @package _global_
# SAC-CBF: the filter on the avoid-only value (V(x, 0) = g; the target is ignored).
method:
  name: sac_cbf
  filter: true
problem:
  mode: avoid
