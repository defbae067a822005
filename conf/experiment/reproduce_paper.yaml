# @package _global_
# The paper's own sweep for a GPU or a cluster: pytorch_sac's 2x1024 networks and batch 1024
# (agent=paper), 200k environment steps, the five seeds 13..53, the paper's 51^4, 10 s grid
# values and the authors' filter (alpha 5, no margin). The learned-value arm is included.
#
#   python experiments/train_agent.py --multirun +experiment=reproduce_paper train.device=cuda
#   python experiments/train_agent.py --multirun +experiment=reproduce_paper hydra/launcher=slurm
filter:
  margin: 0.0

hydra:
  sweep:
    dir: multirun/reproduce_paper
  sweeper:
    params:
      problem: cartpole
      agent: paper
      method: sac,sac_cbf,sac_racbf,sac_racbf_noreset,sac_racbf_learned
      train.seed: 13,23,33,43,53
