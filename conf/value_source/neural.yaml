# @package value
# The safety filter's value function: a trained network (experiments/train_value.py, certified
# by experiments/evaluate_value.py). Needs value.path:
#   value_source=neural value.path=<run dir>/value_certified.pt
defaults:
  - grid
  - _self_
source: neural
