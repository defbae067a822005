# DeepReach as published (REFERENCE.md), for comparison: angles scaled by 1.2 pi with no
# sin/cos features, a free network with the adaptive boundary loss, 2000 pretraining
# iterations. Everything else (3 x 512 SIREN, omega_0 30, 65,000 points, lr 2e-5, 100k
# iterations, L1) is gpu.yaml.
defaults:
  - gpu
  - _self_

model:
  input: raw
  boundary: loss
