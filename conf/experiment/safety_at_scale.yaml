# @package _global_
# Issue 26's safety at scale, for experiments/evaluate_agent.py: the reach-avoid arms of
# Table 1 (the resolved tube grid with its dense end, lookahead, best-of-21 fallback,
# margin 0.2 faded out over a band of 0.01, V - 0.05) behind 10 trained actors, 1,000
# episodes each in lockstep (100 rows per actor, 10 consecutive episodes per row), with no
# disturbance and with the adversarial one at the bound. SAC-RACBF starts each episode
# afresh in the target box; SAC-RACBF-noreset runs each row as a hands-off chain.
#
#   python experiments/evaluate_agent.py --multirun +experiment=safety_at_scale
#   python experiments/evaluate_agent.py --multirun +experiment=safety_at_scale_cbf
#   python -m experiments.analysis.safety_at_scale experiments/results/safety_at_scale/runs/* \
#       --out experiments/results/safety_at_scale
#
# The actors: Table 1's own final actors were not kept, so these are the 10 nearest trained
# ones (experiments/results/safety_at_scale/README.md): the 5 seeds of the earlier SAC-RACBF
# sweep on the same value (V - 0.05, band 0.04) and the 5 of the learned-value arm.
defaults:
  - override /filter: lookahead   # margin 0.2, lookahead_dt 0.01, fallback_candidates 21

filter:
  margin_band: 0.01
dense_end:
  span: 0.5
  n_times: 101
value:
  delta: 0.05
train:
  threads: 1
evaluate:
  actor:
    - experiments/results/archive/reproduce_cpu100k/value_buffer/actors/sac_racbf_seed13.pt
    - experiments/results/archive/reproduce_cpu100k/value_buffer/actors/sac_racbf_seed23.pt
    - experiments/results/archive/reproduce_cpu100k/value_buffer/actors/sac_racbf_seed33.pt
    - experiments/results/archive/reproduce_cpu100k/value_buffer/actors/sac_racbf_seed43.pt
    - experiments/results/archive/reproduce_cpu100k/value_buffer/actors/sac_racbf_seed53.pt
    - experiments/results/reproduce_cpu100k/learned_distilled/actors/sac_racbf_learned_seed13.pt
    - experiments/results/reproduce_cpu100k/learned_distilled/actors/sac_racbf_learned_seed23.pt
    - experiments/results/reproduce_cpu100k/learned_distilled/actors/sac_racbf_learned_seed33.pt
    - experiments/results/reproduce_cpu100k/learned_distilled/actors/sac_racbf_learned_seed43.pt
    - experiments/results/reproduce_cpu100k/learned_distilled/actors/sac_racbf_learned_seed53.pt
  episodes: 1000
  envs: 100

hydra:
  launcher:
    n_jobs: 1                     # each job holds two 2.7 GB grids
  sweep:
    dir: experiments/results/safety_at_scale/runs
    subdir: ${method.name}_${env.disturbance}
  sweeper:
    params:
      problem: cartpole_resolved
      method: sac_racbf,sac_racbf_noreset
      env.disturbance: none,adversarial
