# A small recipe that trains in about half a minute on one CPU core for a 2-D problem (tuned
# on the double integrator, conf/problem/double_integrator.yaml), and is a smoke-test size
# for the cartpole. Everything not set here comes from deepreach_exact (deepra/neural/recipes.py).
#
# Measured on the double integrator (1 thread, 6000 iterations of 1000 points, ~27 s; IoU of
# V >= 0 against a 201^2 grid, mean over t = -0.5, -1, -1.5, -2):
#   this recipe                                   0.984
#   ... without near-target samples               0.979 / 0.977 (seeds 0 / 1)
#   boundary: construction, terminal_decay 0.05   0.911
#   boundary: construction, terminal_decay null   0.813  (DeepReach's exact form)
# The box target's L-infinity distance has ridges that an exact-construction V keeps in place
# for every tau (see deepra/neural/model.py), hence the boundary loss here. Widening the time
# range over the first third and then training on the full horizon beat widening over the
# whole run (0.956 at 8000 iterations).
#
# Every value lives in code (deepra/neural/recipes.py, preset "small"); this file selects
# it, and any key below overrides it.
defaults:
  - preset_small
  - _self_
