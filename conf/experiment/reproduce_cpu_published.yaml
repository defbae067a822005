# @package _global_
# Table 1's "as published" rows at the CPU sweep's size: SAC-CBF and SAC-RACBF with the
# paper's filter exactly (conf/method/sac_*_published.yaml: alpha 5 on V, no margin, no
# lookahead, no fallback, no shift) on the authors' grid (problem cartpole: uniform 51^4,
# xdot and thetadot +-10, 10 s), beside the reproduce sweeps' rows, which add deepra's
# departures. The agent, steps and seeds are those of reproduce_cpu.yaml. Each grid is a
# one-time solve (40-50 min on one thread), then cached.
#
#   python experiments/train_agent.py --multirun +experiment=reproduce_cpu_published
train:
  total_steps: 100000

hydra:
  sweep:
    dir: multirun/reproduce_published
  sweeper:
    params:
      problem: cartpole
      method: sac_cbf_published,sac_racbf_published
      train.seed: 13,23,33
