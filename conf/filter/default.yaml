# The VB-CBF safety filter (deepra.filter.filter_from_config): the least change to the
# nominal action that keeps a . u >= b + margin, b from alpha(V) = k V.
alpha: 5.0                    # alpha(V) = k V (the paper: 5)
# slack on the constraint, in V per second. 0.5: no failure in 4,000 adversarial rollouts on
# the paper's grid (README), but it freezes a learning agent (10 s reward 1.7). 0.2 lets SAC
# learn (10 s reward ~500 after 30k steps) with 2 unsafe episodes in 40 (2 seeds); 0 had
# 5 in 20. experiments/results/archive/sac_margin/. Safety first: 0.5 stays the default.
margin: 0.5
margin_band: null             # V0: fade the margin out over 0 <= V <= V0; null: constant
lookahead_dt: null            # control period (0.01): one-step RK4 check of each action; null: off
fallback_candidates: null     # N: an infeasible QP takes the best one-step action of N (needs lookahead_dt); null: bang-bang
solver: closed_form           # closed_form | cvxpy (the QP agrees with the closed form to 1e-6, see tests)
