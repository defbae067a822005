# The DeepReach recipe (REFERENCE.md, "DeepReach") with this project's two changes: periodic
# coordinates as sin/cos features and the terminal condition imposed by construction.
# Sized for a GPU: 3 x 512 sine layers, 65,000 fresh points per iteration, 100k iterations
# (on one CPU thread an iteration takes ~6 s). On the double integrator the exact
# construction lost to the boundary loss (see cpu.yaml); compare on the GPU with
# neural.model.boundary=loss, or neural.model.terminal_decay=0.05.
model:
  width: 512
  depth: 3                  # sine layers; a linear output layer follows
  omega_0: 30.0
  init: deepreach           # deepreach: first layer U(+-1/n), others U(+-sqrt(6/n)/omega_0) | torch
  input: features           # features: periodic dims as sin/cos | raw: angles / (angle_margin pi)
  angle_margin: 1.2         # raw input only
  boundary: construction    # construction: V = w min(l, g) + tau NN | loss: DeepReach's boundary loss
  terminal_decay: null      # construction: w = exp(-tau / (terminal_decay horizon)); null: w = 1
  output_scale: 1.0
  value_cap: null           # V <- min(V, cap), an exact bound (tube/set: sup l, e.g. 0.1 on the cartpole)
  squash: null              # c: learn c tanh(V / c) (same zero set, values within +-c); null: V itself
  input_stretch: null       # [per-coordinate sinh stretch, 0 = linear]: more input range near the
                            # centre of the grid bounds (features input; as the stretched grids)
  target_scale: null        # unit | [per-coordinate factors]: learn the value of the box target
                            # measured in its own half-widths (same zero set, values of order 1)
loss:
  kind: residual            # residual: the VI residual (DeepReach) | backup: one-step dynamic programming
  backup_dt: 0.1            # backup: seconds per backup step
  target_every: 200         # backup: iterations between refreshes of the frozen target network
  backup_control: vertices  # backup: vertices (best by the target's values) | gradient (the one its grad V picks)
  pessimistic: false        # backup: min of the target and the one before it, per candidate (vs the max bias)
  norm: l1                  # l1 | l2 of the VI residual (and of the boundary error)
  boundary_weight: 1.0      # boundary: loss only; the starting weight
  adaptive_weight: true     # weight <- ratio of the PDE and boundary gradient norms (EMA)
  adaptive_every: 10
  adaptive_momentum: 0.9
  max_boundary_weight: 1.0e4
sampling:
  batch_size: 65000
  terminal_share: 0.02      # always some points at tau = 0
  near_target_share: 0.0    # share drawn uniformly around the (box) target
  near_target_margin: 1.0   # ... grown on each constrained side by this times its width
  near_failure_share: 0.0   # share drawn near the failure boundary (|g| < band)
  near_failure_band: 0.1
  near_failure_pool: 4      # uniform candidates per near sample: >= 1 / (share of states in the band)
  time_power: 1.0           # tau = tau_max U^p: 1 uniform; > 1 more samples near the deadline
curriculum:
  pretrain_iterations: 2000 # tau_max = 0 for these
  widen_iterations: null    # tau_max grows to the horizon over the rest of training
optim:
  lr: 2.0e-5
  lr_final: 2.0e-5
  schedule: constant        # constant | cosine (from lr to lr_final)
  betas: [0.9, 0.999]
  grad_clip: null
train:
  iterations: 100000
  seed: 0
  device: auto              # auto: cuda if available | cpu | cuda | cuda:N
  dtype: float32
  threads: null             # torch CPU threads; null: torch's default
  checkpoint_every: 1000
  log_every: 100
  eval_every: 2000
  image_every: 10000
  progress: true
  tensorboard: true
