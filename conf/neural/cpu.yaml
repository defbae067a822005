# A small recipe that trains in about half a minute on one CPU core for a 2-D problem (tuned
# on the double integrator, conf/problem/double_integrator.yaml), and is a smoke-test size
# for the cartpole. Everything not set here comes from gpu.yaml.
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
defaults:
  - gpu
  - _self_

model:
  width: 64
  depth: 3
  omega_0: 10.0             # 30 is too rough for a 64-wide network: slower and less accurate
  boundary: loss
loss:
  norm: l1                  # beat l2 on the double integrator (0.93 vs 0.90 at 3000 iterations)
sampling:
  batch_size: 1000
  terminal_share: 0.1
  near_target_share: 0.1    # small targets are otherwise rarely sampled
curriculum:
  pretrain_iterations: 500
  widen_iterations: 2000
optim:
  lr: 2.0e-3
  lr_final: 1.0e-5
  schedule: cosine
train:
  iterations: 6000
  checkpoint_every: 1000
  log_every: 50
  eval_every: 1000
  image_every: 3000
