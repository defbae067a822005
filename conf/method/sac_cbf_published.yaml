# @package _global_
# SAC-CBF as the paper publishes it: the avoid-only value behind the paper's filter
# (conf/filter/paper.yaml: alpha 5 on V, no margin, no lookahead, no fallback), with no
# shift of V and no dense end. With problem=cartpole (the authors' grid) this is the paper's
# method; the reproduce sweeps' SAC-CBF adds deepra's departures (Table 1's caption lists them).
#
#   python experiments/train_agent.py +experiment=reproduce_cpu_published method=sac_cbf_published
defaults:
  - sac_cbf
  - /filter/paper@filter    # its keys, whatever filter= selects; filter.<key>= still overrides
  - _self_

method:
  name: sac_cbf_published
value:
  delta: null
dense_end: null
