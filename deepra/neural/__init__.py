"""DeepReach-style neural reachability: SIREN value networks trained on the VI residual.

* :mod:`deepra.neural.model`: the network (periodic features, boundary by construction);
* :mod:`deepra.neural.loss`: the variational-inequality residual and the boundary loss;
* :mod:`deepra.neural.train`: sampling, curriculum, optimisation, checkpoints;
* :mod:`deepra.neural.value`: :class:`NeuralValue`, the trained network as a value function;
* :mod:`deepra.neural.metrics`: MSE, IoU, false-safe and false-unsafe shares against a truth.
"""

from deepra.neural.model import ModelConfig, ValueNetwork
from deepra.neural.value import CheckpointError, NeuralValue

__all__ = ["CheckpointError", "ModelConfig", "NeuralValue", "ValueNetwork"]
