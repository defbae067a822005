# The filter exactly as the paper publishes it: a . u >= b with b from alpha(V) = 5 V and
# nothing of deepra's own: no margin, no one-step lookahead and no discrete-time fallback (an
# infeasible QP takes the HJ optimal control; the paper does not say). The as-published
# methods (conf/method/sac_*_published.yaml) select it.
defaults:
  - default
  - _self_
alpha: 5.0
margin: 0.0
margin_band: null
lookahead_dt: null
fallback_candidates: null
