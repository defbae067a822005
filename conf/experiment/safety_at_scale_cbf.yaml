# @package _global_
# Issue 26's safety at scale for SAC-CBF: Table 1's CBF filter (the avoid-only value on
# cartpole_resolved, lookahead, best-of-21 fallback, margin 0.2; no shift, no band, no dense
# end) behind the same 10 actors and 10,000 episodes as conf/experiment/safety_at_scale.yaml.
#
#   python experiments/evaluate_agent.py --multirun +experiment=safety_at_scale_cbf
defaults:
  - safety_at_scale
  - _self_

filter:
  margin_band: null
dense_end: null
value:
  delta: null

hydra:
  sweeper:
    params:
      problem: cartpole_resolved
      method: sac_cbf
      env.disturbance: none,adversarial
