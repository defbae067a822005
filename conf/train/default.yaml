# The SAC run (deepra/agents/train.py): experiments/train_agent.py and, for the env and the
# threads, experiments/evaluate_agent.py. The agent group (conf/agent/) sets total_steps.
seed: 13                      # the paper's seeds: 13, 23, 33, 43, 53
total_steps: 30000            # env steps (set by agent=...)
seed_steps: 5000              # uniform random actions first (filtered too, as the authors did)
updates_per_step: 1
buffer_size: null             # null: total_steps (nothing is ever overwritten)
buffer_action: executed       # executed: the filtered action (default) | nominal: the policy's own | both: executed, plus nominal when changed
intervention_penalty: 0.0     # c: the buffer's reward is r - c |u - u_nom|^2 (the logs keep r)
checkpoint_every: 10000       # env steps; also at the end and on SIGINT/SIGTERM
log_every: 250                # SAC updates between loss logs (TensorBoard + losses.csv)
device: cpu                   # cpu | cuda
threads: 1                    # torch threads per run (0: leave torch's default)
