# Local sweeps: joblib, two jobs at a time (one torch thread each; this machine has 2 cores).
# Needs the hydra-joblib-launcher package.
defaults:
  - joblib
n_jobs: 2
