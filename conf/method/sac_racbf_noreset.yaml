# @package _global_
# SAC-RACBF-noreset: the tube-value filter, and each episode starts where the last one ended.
method:
  name: sac_racbf_noreset
  filter: true
problem:
  mode: tube
env:
  no_reset: true
