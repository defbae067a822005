# @package _global_
# SAC-RACBF: the filter on the problem's reach-avoid value (reach base by the deadline, stay
# safe): tube or set, as the problem file says (every cartpole problem but
# cartpole_resolved_margin is tube).
method:
  name: sac_racbf
  filter: true
