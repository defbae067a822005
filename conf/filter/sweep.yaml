# experiments/filter_rollouts.py: the default filter with the swept keys as lists (each
# combination is run), plus value_shift, the levels the filter keeps a grid value above
# (filter on V - shift, the starts drawn from the unshifted V; a neural value takes its
# level from value.delta instead).
#   'filter.alpha=[1,5,20]' 'filter.value_shift=[0,0.05]'
defaults:
  - default
  - _self_
alpha: [5.0]                  # alpha(V) = k V; a list runs each (the paper: 5)
margin: [0.5]                 # slack on the constraint a . u >= b + margin, in V per second (see README)
value_shift: [0.0]            # filter on V - shift: keep the state in {V >= shift}
