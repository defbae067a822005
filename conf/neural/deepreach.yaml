# DeepReach as published (docs/reference.md, "DeepReach"), for comparison: angles scaled by
# 1.2 pi with no sin/cos features, a free network with the adaptive boundary loss, 2000
# pretraining iterations. Everything else (3 x 512 SIREN, omega_0 30, 65,000 points, lr 2e-5,
# 100k iterations, L1) is deepreach_exact's. Values: deepra/neural/recipes.py, "deepreach".
defaults:
  - preset_deepreach
  - _self_
