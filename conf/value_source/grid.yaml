# @package value
# The safety filter's value function: the grid solution of `problem` (solved, or loaded from
# the cache exactly as experiments/solve_grid.py does). deepra.sources.load_value reads it.
# Select with value_source=grid|neural, or set keys as usual (value.source=neural value.path=...).
source: grid           # grid: the grid solution of `problem` (cached) | neural: a trained network
path: null             # neural: the network file (deepra.neural.value.NeuralValue.load)
delta: null            # filter on V - delta (keep V >= delta); null: 0 (grid), the level stored in the
                       # file (neural). experiments/filter_rollouts.py takes a list of levels too.
