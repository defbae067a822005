# @package _global_
# Small SAC: pytorch_sac's settings with 2x256 networks and batch 256 (the default; a run of
# 100k steps takes ~17 min on one CPU thread). agent=paper is the paper's 2x1024.
agent:
  hidden: [256, 256]
  batch_size: 256
  actor_lr: 1.0e-4
  critic_lr: 1.0e-4
  temperature_lr: 1.0e-4
  betas: [0.9, 0.999]
  gamma: 0.99
  tau: 0.005
  target_update_every: 2
  actor_update_every: 1
  init_temperature: 0.1
  learn_temperature: true
  target_entropy: null          # null: -|A|
  log_std_bounds: [-5.0, 2.0]
train:
  total_steps: 30000            # 20 episodes of 15 s
