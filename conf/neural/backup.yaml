# The CPU recipe for the paper's cartpole (problem=cartpole, 10 s): the one-step backup loss on a
# 4 x 128 SIREN (since the representation study, experiments/results/neural/representation/;
# every figure below was measured with 3 x 128, neural.model.depth=3), 40,000 iterations of
# 4,000 points (30 minutes on one core at 3 x 128). Measured against the authors' 51^4 grid (experiments/results/neural_cartpole/
# backup_construction): IoU 0.36, false-safe 1.8 %, far from the issue's IoU 0.90 (README).
# Seed 1: IoU 0.37, false-safe 3.8 %. With model.input_stretch=[0,0,8,8] and
# sampling.time_power=2, seeds 0 / 1: IoU 0.42 / 0.22, false-safe 2.1 / 10.7 % (not adopted).
# Rerun at seed 0 with the code of 2026-12-17: IoU 0.30, false-safe 4.6 % (neural_cartpole/
# truth_accuracy/backup_construction_rerun). No correct V reaches 0.90 against the authors'
# grid near the deadline (truth_accuracy/README.md): it is under-resolved there.
#
#   python experiments/train_value.py problem=cartpole neural=backup
#
# Faster, the same numbers up to float rounding (docs/neural.md, "Derivative routes and
# throughput"): neural.loss.derivatives=reverse neural.train.compile=true, and on two idle
# cores neural.train.threads=2 (2.5x the points/s; beside another job keep one thread).
#
# Every value lives in code (deepra/neural/recipes.py, preset "backup"); this file selects
# it, and any key below overrides it.
defaults:
  - preset_backup
  - _self_
