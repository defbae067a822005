# DeepReach's network and schedule (docs/reference.md, "DeepReach") with this project's two
# changes: periodic coordinates as sin/cos features and the terminal condition imposed by
# construction. Sized for a GPU: 3 x 512 sine layers, 65,000 fresh points per iteration,
# 100k iterations (on one CPU thread an iteration takes ~6 s). On the double integrator the
# exact construction lost to the boundary loss (see small.yaml); compare on the GPU with
# neural.model.boundary=loss, or neural.model.terminal_decay=0.05.
#
# Every value lives in code (deepra/neural/recipes.py, preset "deepreach_exact"); this file
# selects it, and any key below overrides it. Print the whole node with
#   python experiments/train_value.py neural=deepreach_exact --cfg job --package neural
defaults:
  - preset_deepreach_exact
  - _self_
