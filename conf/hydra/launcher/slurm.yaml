# SLURM sweeps: one job per run through submitit (hydra-submitit-launcher). Override what the
# cluster needs on the command line, e.g. hydra.launcher.partition=gpu hydra.launcher.gpus_per_node=1.
# A preempted job gets SIGTERM: the run checkpoints and stops; resubmit with resume=true and
# the same hydra.sweep.dir to continue every run from its checkpoint.
defaults:
  - submitit_slurm
timeout_min: 720
cpus_per_task: 2
mem_gb: 8
tasks_per_node: 1
nodes: 1
