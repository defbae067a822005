# @package _global_
# The paper's SAC (pytorch_sac's defaults, docs/reference.md): 2x1024 networks, batch 1024,
# 200k steps. Pair it with problem=cartpole for the paper's filter.
defaults:
  - small
  - _self_
agent:
  hidden: [1024, 1024]
  batch_size: 1024
train:
  total_steps: 200000
  checkpoint_every: 20000
