"""A fitted LSTM estimator as plain data: what :mod:`roadsurface.models.onnx_export` builds a graph from.

:class:`LSTMSpec` holds NumPy arrays, sizes and names only (no torch module,
no estimator), so the exporter needs nothing from this package and this
package imports the exporter only where it builds an ONNX Runtime session.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .network import LSTMNetwork, lstm_tensors

__all__ = ["LSTMSpec", "network_spec"]


@dataclass(frozen=True)
class LSTMSpec:
    """Weights and shapes of a fitted stacked-LSTM estimator.

    Attributes
    ----------
    name : str
        Estimator class name (``"LSTMClassifier"``), used as the graph name.
    task : {"classification", "regression"}
        Classification ends in a softmax; regression in de-standardised outputs.
    cell_activation : {"relu", "tanh"}
    window, n_features : int
        Input shape of one window ``(W, C)``.
    channels : tuple of str
        Names of the ``C`` input channels.
    layers : tuple of (W_ih, W_hh, b)
        Per LSTM layer, float32, PyTorch gate order ``(i, f, g, o)``:
        ``W_ih`` (4H, C_in), ``W_hh`` (4H, H), ``b`` (4H,) (both biases summed).
    head_weight, head_bias : ndarray
        Dense layer, (n_out, H) and (n_out,).
    classes : tuple of str
        Class labels as text (classifier; empty for a regressor).
    target_mean, target_scale : ndarray or None
        The regressor's target de-standardisation ``y = raw * scale + mean``.
    """

    name: str
    task: str
    cell_activation: str
    window: int
    n_features: int
    channels: tuple[str, ...]
    layers: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]
    head_weight: np.ndarray
    head_bias: np.ndarray
    classes: tuple[str, ...] = ()
    target_mean: np.ndarray | None = None
    target_scale: np.ndarray | None = None

    @property
    def hidden_sizes(self) -> tuple[int, ...]:
        """Units of each LSTM layer."""
        return tuple(int(w_hh.shape[1]) for _, w_hh, _ in self.layers)


def _f32(t: torch.Tensor) -> np.ndarray:
    return np.array(t.detach().numpy(), dtype=np.float32)


def network_spec(
    net: LSTMNetwork,
    *,
    name: str,
    task: str,
    window: int,
    n_features: int,
    channels: tuple[str, ...],
    classes: tuple[str, ...] = (),
    target_mean: np.ndarray | None = None,
    target_scale: np.ndarray | None = None,
) -> LSTMSpec:
    """:class:`LSTMSpec` of ``net``'s weights (float32 copies) and the estimator's description."""
    layers = []
    for layer in net.lstm_layers:
        w_ih, w_hh, b = lstm_tensors(layer)
        layers.append((_f32(w_ih), _f32(w_hh), _f32(b)))
    return LSTMSpec(
        name=name, task=task, cell_activation=net.cell_activation, window=int(window),
        n_features=int(n_features), channels=tuple(channels), layers=tuple(layers),
        head_weight=_f32(net.head.weight), head_bias=_f32(net.head.bias), classes=tuple(classes),
        target_mean=target_mean, target_scale=target_scale,
    )
