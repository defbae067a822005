# A trained actor behind a safety filter, without learning: compare filter settings on the
# same fixed policy and the same start states.
#
#   python experiments/evaluate_agent.py evaluate.actor=<run dir>/actor.pt method=sac_racbf \
#       problem=cartpole_resolved filter.margin=0.2 filter.lookahead_dt=0.01
#
# Everything but `evaluate` is train_agent's config (conf/train_agent.yaml), from the same
# groups: the method, the value function, the filter and the env are taken from them, not
# from the actor's run; only the network size comes from the actor file.
defaults:
  - solver: default             # the grid value, as experiments/solve_grid.py
  - grid_value: default
  - figure: default
  - problem: cartpole_demo
  - env: cartpole_swingup
  - value_source: grid          # grid | neural (needs value.path)
  - filter: default             # default | lookahead
  - train: default              # train.seed, train.threads, train.device (read as in train_agent)
  - _self_
  - method: sac_racbf
  - agent: small
  - override hydra/launcher: local

resume: false                   # as train_agent's (unused here)

evaluate:
  actor: null            # <train_agent run dir>/actor.pt (required), or a list of them (needs envs > 0)
  episodes: 30           # whole 15 s episodes (per actor)
  envs: 0                # 0: one env, episode after episode; N > 0: N rows per actor in lockstep (EnvBatch, one filter_batch call per step), each a chain of episodes / N episodes
  seed: 0                # start states (env) and action noise (torch)
  deterministic: false   # true: the squashed mean action; false: sampled, as in training

hydra:
  run:
    dir: outputs/evaluate_agent/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/evaluate_agent/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
