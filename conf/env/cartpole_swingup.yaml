# @package _global_
# The paper's swing-up environment on the modified cartpole (docs/reference.md). Masses, pole
# length, gravity and gear come from the app's `problem` node (conf/problem/), the same
# problem object its filter uses, so the MuJoCo model and the analytic model are built from
# the same numbers. Run configs from before kept a copy as env.problem; it still loads.
env:
  id: deepra/CartpoleSwingup-v0
  timestep: 0.01             # s, one env step = one MuJoCo RK4 step
  slider_range: 1.8          # m, the rail's travel (a joint limit in MuJoCo)
  episode_steps: 1500        # 15 s episodes, ended by truncation, never termination
  reward_steps: 1000         # info["reward_first_10s"] sums the first 10 s, as in the paper
  start: target              # target: uniform in the target box (the authors' code) | hanging: dm_control's centred start
  no_reset: false            # true: each episode starts where the previous one ended (SAC-RACBF-noreset)
  observe_time: false        # true: the obs also carries the episode's phase [cos, sin](2 pi k / 1500), so a time-varying filter is Markov to the agent (not in the paper)
  disturbance: none          # none | uniform | bang_bang | adversarial: d in the problem's box each control step, as the model's D d (deepra/envs/disturbance.py); adversarial needs env.set_adversary
