# @package _global_
# SAC-RACBF as the paper publishes it: the reach-avoid tube value filtered on V itself with
# alpha 5 and nothing of deepra's own: no margin, no one-step lookahead, no discrete-time
# fallback (an infeasible QP takes the HJ optimal control; the paper does not say), no shift
# of V and no dense end. With problem=cartpole (the authors' grid) this is the paper's
# method; the reproduce sweeps' SAC-RACBF adds those departures (Table 1's caption lists them).
#
#   python experiments/train_agent.py +experiment=reproduce_cpu_published method=sac_racbf_published
defaults:
  - sac_racbf
  - _self_

method:
  name: sac_racbf_published
filter:
  alpha: 5.0
  margin: 0.0
  margin_band: null
  lookahead_dt: null
  fallback_candidates: null
value:
  delta: null
dense_end: null
