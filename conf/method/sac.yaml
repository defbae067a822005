# @package _global_
# Plain SAC: no filter (the paper's "SAC" row: ~99 % unsafe episodes).
method:
  name: sac
  filter: false
