"""The stacked LSTM of the thesis (Sections 3.4, 3.5 and 5.2): networks, training and estimators.

Modules, each doing one thing:

* :mod:`.presets` - training schedules (``"thesis"``, ``"fast"``);
* :mod:`.network` - the PyTorch modules (the ReLU LSTM cell, the stacked network);
* :mod:`.numpy_forward` - pure-NumPy inference of the network;
* :mod:`.training` - the training loop, early stopping, checkpoints;
* :mod:`.inference` - ONNX Runtime / NumPy / PyTorch inference backends and their cache;
* :mod:`.spec` - a fitted network as plain arrays (what the ONNX exporter reads);
* :mod:`.inputs` - checks of windows and class labels;
* :mod:`.saving` - ``model.json`` + safetensors persistence;
* :mod:`.base`, :mod:`.estimators` - :class:`LSTMClassifier` and :class:`LSTMRegressor`.
"""

from __future__ import annotations

from .estimators import LSTMClassifier, LSTMRegressor
from .network import LSTMLayer, LSTMNetwork
from .numpy_forward import numpy_forward, numpy_weights
from .presets import PRESETS, TrainingPreset
from .spec import LSTMSpec

__all__ = [
    "PRESETS",
    "LSTMClassifier",
    "LSTMLayer",
    "LSTMNetwork",
    "LSTMRegressor",
    "LSTMSpec",
    "TrainingPreset",
    "numpy_forward",
    "numpy_weights",
]
