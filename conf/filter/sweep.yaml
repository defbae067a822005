# experiments/filter_rollouts.py: the default filter with the swept keys as lists (each
# combination is run). The level the filter keeps the value above is value.delta, a list there.
#   'filter.alpha=[1,5,20]' 'value.delta=[0,0.05]'
defaults:
  - default
  - _self_
alpha: [5.0]                  # alpha(V) = k V; a list runs each (the paper: 5)
margin: [0.5]                 # slack on the constraint a . u >= b + margin, in V per second (see README)
