# @package _global_
# Issue 26's safety at scale on the margin value with the actors trained behind it: Table 1's
# reach-avoid filter (conf/experiment/safety_at_scale.yaml) on problem=cartpole_resolved_margin
# (set mode, the target shrunk by 0.02 for the value), behind the 10 final actors of Table 1's
# reach-avoid configuration trained on that value (experiments/results/reproduce_cpu100k/
# margin/), 1,000 episodes each in lockstep, with the adversarial disturbance at the bound
# (env.disturbance=none on the command line for the rows without one).
#
#   python experiments/evaluate_agent.py --multirun +experiment=safety_at_scale_margin
defaults:
  - safety_at_scale
  - _self_

evaluate:
  actor:
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed13/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed23/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed33/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed43/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_seed53/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed13/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed23/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed33/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed43/actor.pt
    - experiments/results/reproduce_cpu100k/margin/runs/sac_racbf_noreset_seed53/actor.pt

hydra:
  launcher:
    n_jobs: 2
  sweep:
    dir: experiments/results/safety_at_scale/runs_margin_actors
  sweeper:
    params:
      problem: cartpole_resolved_margin
      method: sac_racbf,sac_racbf_noreset
      env.disturbance: adversarial
