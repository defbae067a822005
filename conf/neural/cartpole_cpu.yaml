# The CPU recipe for the paper's cartpole (problem=cartpole, 10 s): the one-step backup loss on a
# 3 x 128 SIREN, 30 minutes of training on one core of this machine (40,000 iterations of
# 4,000 points). Measured against the authors' 51^4 grid (experiments/results/neural_cartpole/
# backup_construction): IoU 0.36, false-safe 1.8 %, far from the issue's IoU 0.90 (README).
# Seed 1: IoU 0.37, false-safe 3.8 %. With model.input_stretch=[0,0,8,8] and
# sampling.time_power=2, seeds 0 / 1: IoU 0.42 / 0.22, false-safe 2.1 / 10.7 % (not adopted).
# Rerun at seed 0 with the code of 2026-12-17: IoU 0.30, false-safe 4.6 % (neural_cartpole/
# truth_accuracy/backup_construction_rerun). No correct V reaches 0.90 against the authors'
# grid near the deadline (truth_accuracy/README.md): it is under-resolved there.
#
#   python experiments/train_value.py problem=cartpole neural=cartpole_cpu
defaults:
  - cpu
  - _self_

model:
  width: 128
  boundary: construction    # exact V(x, 0) = min(l, g); the backup needs no boundary loss
  terminal_decay: 0.1       # the terminal term fades over ~1 s (0.1 x the horizon)
  value_cap: null           # 0.1 (sup l, exact) was tried: false-safe 6.5 % against 1.8 % without
loss:
  kind: backup
  backup_dt: 0.1            # 100 backups carry the terminal condition over the 10 s horizon
  target_every: 360         # ... one per 360 iterations: 36,000 iterations for the horizon
sampling:
  batch_size: 4000
  near_target_share: 0.2
  near_target_margin: 3.0   # the early reach sets extend a few target widths around it
curriculum:
  widen_iterations: 36000   # tau_max follows the backups out to the horizon
train:
  iterations: 40000
  threads: 1
  eval_every: 4000
