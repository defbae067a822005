# @package _global_
# cartpole_resolved with its speed bound moved from +-20 to the grid's own velocity box:
# leaving |xdot| <= 6 or |thetadot| <= 8 counts as failure. The solver fills the ghost cells
# beyond the box by extrapolation, so on cartpole_resolved leaving the box is not failure to
# the PDE, while the filter reads every state outside the box as unsafe; near |thetadot| = 8
# the value called safe the states whose only way on leaves the box. With the box in the
# failure set Table 1's reach-avoid filter failed 0 of 4 x 1,000 adversarial rollouts
# (232 on cartpole_resolved), but from base under the same attack 44 of 10,000 episodes
# were unsafe (a probe: the cart crossing the rail end; cartpole_resolved: 0); experiments/results/safety_at_scale/
# README.md. Not used by Table 1. The env scores the same problem, so leaving the box is
# also unsafe in training and evaluation.
defaults:
  - cartpole_resolved
  - _self_

problem:
  name: cartpole_resolved_box
  failure:
    type: union
    sets:
      - type: complement       # off the rail's safe stretch
        set: {type: box, lo: [-1.5, null, null, null], hi: [1.5, null, null, null]}
      - type: box              # the pole's forbidden band
        lo: [null, pi / 8, null, null]
        hi: [null, pi / 4, null, null]
      - type: complement       # outside the grid's velocity box
        set: {type: box, lo: [null, null, -6, -8], hi: [null, null, 6, 8]}
