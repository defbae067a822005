# @package _global_
# `make reproduce`, part 3 of 3: SAC-RACBF, SAC-RACBF-noreset and the learned-value arm
# (method sac_racbf_learned: the same filter on a network, value.path; dense_end is unused
# there) with the settings of
# reproduce_cpu.yaml plus the one-step lookahead (filter.lookahead_dt = the 0.01 s control
# period: each action checked with one RK4 step of the model) and the discrete-time
# fallback (filter.fallback_candidates: an infeasible QP takes the best of 21 actions by one
# RK4 step, not the bang-bang optimal control, which overshoots the 0.2 m/s-wide target in
# xdot by most of its width in one step), on the value that can bring the cart back to base
# on time:
# - cartpole_resolved: the authors' 51^4 nodes with the velocity axes packed around 0, so
#   the target's |xdot| <= 0.1 and |thetadot| <= 0.25 span several cells (on the uniform
#   grid they are narrower than one 0.4-wide cell);
# - dense_end: the last 0.5 s from a second solve with 101 slices (0.005 s apart, against
#   0.1 s), because the filter reads V and dV/dt linearly between slices and the reach set
#   closes in on the target fastest there.
# With the final actors of the authors'-grid runs, these two changes took the episodes that
# end in the target from 0 to 93-100 % (README, "Back to base on time").
# - value.delta = 0.05: the filter keeps V >= 0.05, not V >= 0, a buffer against the grid's
#   error. The misses left with the fallback were dips of V to -0.001..-0.05 ending at most
#   0.035 outside the target; on six fixed actors (60 held-out starts each) the buffer took
#   the worst from 82 to 100 % in target at the same reward. V <= 0.1 (the target's xdot
#   half-width), so 0.07 and more leave the agent no room and freeze it
#   (experiments/results/archive/reproduce_cpu100k/value_buffer/).
# - filter.margin_band = 0.01: the margin fades out linearly over 0 <= V - 0.05 <= 0.01. The
#   constant margin held the state near V - 0.05 = 0.2 / 5 = 0.04, i.e. V >= 0.09 of at most
#   0.11, everywhere: the agents learned to swing up into a corner at x = 1.1 m and could not
#   leave it (the detour passes states below that level), so the filter changed 54-76 % of
#   their actions and the reward stayed near 600. Faded out, the margin still acts at the
#   buffer's edge, where the deadline needs it (a constant margin of 0.05 missed the target
#   in 8 of 66 episodes), and leaves the agent room above it. Where the agent pushes into the
#   constraint the state settles at V - 0.05 = 0.2 / (5 + 0.2 / band): 0.02 with a band of
#   0.04 (5 seeds: reward 0.89 and 0.85 of SAC's), 0.008 with 0.01 (0.96 and 0.88; 0 unsafe
#   and 97 % in target either way, more dips below V = 0 with 0.01)
#   (experiments/results/reproduce_cpu100k/band_0.01/ and "The margin band").
#
#   python experiments/train_agent.py --multirun +experiment=reproduce_cpu_racbf
defaults:
  - override /filter: lookahead   # margin 0.2, lookahead_dt 0.01, fallback_candidates 21

train:
  total_steps: 100000
filter:
  margin_band: 0.01
dense_end:
  span: 0.5
  n_times: 101
value:
  delta: 0.05

hydra:
  sweep:
    dir: multirun/reproduce
  sweeper:
    params:
      problem: cartpole_resolved
      method: sac_racbf,sac_racbf_noreset,sac_racbf_learned
      train.seed: 13,23,33
