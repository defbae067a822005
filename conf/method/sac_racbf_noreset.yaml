# @package _global_
# SAC-RACBF-noreset: SAC-RACBF's filter (the problem's reach-avoid value), and each episode
# starts where the last one ended.
method:
  name: sac_racbf_noreset
  filter: true
env:
  no_reset: true
