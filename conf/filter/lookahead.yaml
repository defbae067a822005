# The filter the reproduce sweeps train behind (conf/experiment/reproduce_cpu*.yaml) and the
# demo's actor was trained behind: margin 0.2 (0.5 freezes the agent, 0 lets ~25 % of episodes
# fail: experiments/results/archive/sac_margin/), the one-step lookahead at the 0.01 s control
# period (each action checked with one RK4 step of the model) and the discrete-time fallback
# (an infeasible QP takes the best of 21 actions by one RK4 step, not the bang-bang control).
defaults:
  - default
  - _self_
margin: 0.2
lookahead_dt: 0.01
fallback_candidates: 21
