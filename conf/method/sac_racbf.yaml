# @package _global_
# SAC-RACBF: the filter on the reach-avoid tube value (reach base by the deadline, stay safe).
method:
  name: sac_racbf
  filter: true
problem:
  mode: tube
