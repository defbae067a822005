# The multi-fidelity CPU recipe for the paper's cartpole (problem=cartpole_resolved): the
# backup recipe's SIREN (4 x 128) first regressed on a 31^4 grid solve of the same problem
# for 9,000 iterations (curriculum.distill_grid; the app solves and caches it, about 10
# minutes on one core), then 9,000 iterations of the one-step backup loss from a tenth of the
# learning rate, with the teacher's labels kept for the last 2 s before the deadline
# (loss.teacher_tau), where the backup loses the thin sets. Scored against the 51^4
# cartpole_resolved grid on its nodes (experiments/results/neural/cartpole/): see that
# README for the figures. In short, it beats the distillation alone at -2.4 and -3.2 s, and
# like every backup-loss row it is false-safe on about 6 % of the box 5 s and more before the
# deadline. It misses the issue's 0.80.
#
#   python experiments/train_value.py problem=cartpole_resolved neural=multifidelity
#
# For another problem set curriculum.distill_grid to one node count per axis of its grid.
# Every value lives in code (deepra/neural/recipes.py, preset "multifidelity"); this file
# selects it, and any key below overrides it.
defaults:
  - preset_multifidelity
  - _self_
