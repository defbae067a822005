# The multi-fidelity CPU recipe for the paper's cartpole (problem=cartpole_resolved): the
# backup recipe's SIREN (4 x 128) first regressed on a 31^4 grid solve of the same problem
# (curriculum.distill_grid; the app solves and caches it, about 10 minutes on one core), then
# refined with the one-step backup loss over the full horizon (optim.refine_lr 1e-4 down to
# 1e-5). Scored against the 51^4 cartpole_resolved grid on its nodes (experiments/results/
# neural/cartpole/), with 3 x 128, seed 0: mean IoU over t = -0.8 ... -3.2 s 0.522,
# false-safe 0.75 % (0.040 at -0.8 s, 0.920 at -3.2 s); its distilled checkpoint at
# iteration 9000 scores 0.619 with 0.02 % false-safe, and the 31^4 grid alone 0.679. The
# distillation alone with 4 x 128 (14 min, 2 seeds): see that README. Not the default: it
# misses the issue's 0.80, and the backup refinement loses the sets near the deadline.
#
#   python experiments/train_value.py problem=cartpole_resolved neural=multifidelity
#
# For another problem set curriculum.distill_grid to one node count per axis of its grid.
# Every value lives in code (deepra/neural/recipes.py, preset "multifidelity"); this file
# selects it, and any key below overrides it.
defaults:
  - preset_multifidelity
  - _self_
