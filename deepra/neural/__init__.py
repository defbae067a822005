"""DeepReach-style neural reachability: SIREN value networks trained on the VI residual.

``deepra.neural.train(problem, recipe="small", grid=grid)`` learns a value and returns it as
a :class:`NeuralValue`, the same run as ``make train-value``.

* :mod:`deepra.neural.model`: the network (periodic features, boundary by construction);
* :mod:`deepra.neural.loss`: the variational-inequality residual and the boundary loss;
* :mod:`deepra.neural.derivatives`: ``V``, ``V_t`` and ``grad V`` by four exact routes;
* :mod:`deepra.neural.settings`: a run's settings; :mod:`deepra.neural.recipes`: the presets;
* :mod:`deepra.neural.sampling`: the training states and times of each iteration;
* :mod:`deepra.neural.trainer`: the loop, checkpoints and TensorBoard; :mod:`deepra.neural.runs`:
  a run in its directory and :func:`train`;
* :mod:`deepra.neural.value`: :class:`NeuralValue`, the trained network as a value function;
* :mod:`deepra.neural.metrics`: MSE, IoU, false-safe and false-unsafe shares against a truth.
"""

from deepra.neural.model import ModelConfig, ValueNetwork
from deepra.neural.recipes import PRESETS
from deepra.neural.runs import train
from deepra.neural.settings import NeuralConfig, recipe
from deepra.neural.trainer import Trainer
from deepra.neural.value import CheckpointError, NeuralValue

__all__ = [
    "PRESETS",
    "CheckpointError",
    "ModelConfig",
    "NeuralConfig",
    "NeuralValue",
    "Trainer",
    "ValueNetwork",
    "recipe",
    "train",
]
