"""Pure-NumPy inference of :class:`~.network.LSTMNetwork`: the small-batch path without onnxruntime.

It avoids PyTorch's per-operation overhead (0.38 vs 0.92 ms for one Table 5.7
window; ``benchmarks/bench_lstm.py``). Gates are reordered from PyTorch's
``(i, f, g, o)`` to ``(i, f, o, g)`` so that one sigmoid covers the three gates.
"""

from __future__ import annotations

import numpy as np

from .network import LSTMNetwork

__all__ = ["NumpyWeights", "numpy_forward", "numpy_weights"]

NumpyWeights = tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], tuple[np.ndarray, np.ndarray]]
"""``(layers, head)``: per LSTM layer ``(W_ih^T, W_hh^T, b)`` gates (i, f, o, g); head ``(W^T, b)``."""


def _ifgo_to_ifog(a: np.ndarray, axis: int) -> np.ndarray:
    i, f, g, o = np.split(a, 4, axis=axis)
    return np.ascontiguousarray(np.concatenate([i, f, o, g], axis=axis))


def numpy_weights(net: LSTMNetwork) -> NumpyWeights:
    """Weights of ``net`` for :func:`numpy_forward`: gates reordered to (i, f, o, g)."""
    layers = [
        (_ifgo_to_ifog(w_ih_t, 1), _ifgo_to_ifog(w_hh_t, 1), _ifgo_to_ifog(b, 0))
        for w_ih_t, w_hh_t, b in net.numpy_layers()
    ]
    head = net.head
    return layers, (np.ascontiguousarray(head.weight.detach().numpy().T), head.bias.detach().numpy().copy())


def numpy_forward(
    layers: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    head: tuple[np.ndarray, np.ndarray],
    x: np.ndarray,
    activation: str,
) -> np.ndarray:
    """Pure-NumPy forward pass of :class:`~.network.LSTMNetwork` (inference, no dropout).

    ``layers`` and ``head`` come from :func:`numpy_weights` (gates ordered
    ``(i, f, o, g)``); ``x`` is (B, W, C); returns the dense layer's
    pre-activation (B, n_out).
    """
    from scipy.special import expit

    relu = activation == "relu"
    seq = x
    n_layers = len(layers)
    batch, steps = x.shape[0], x.shape[1]
    h = np.zeros((batch, 0), dtype=np.float32)
    for k, (w_ih_t, w_hh_t, b) in enumerate(layers):
        hs = w_hh_t.shape[0]
        h3 = 3 * hs
        xp = seq @ w_ih_t
        xp += b  # (B, W, 4H): input projection of every step in one product
        h = np.zeros((batch, hs), dtype=np.float32)
        c = np.zeros((batch, hs), dtype=np.float32)
        gates = np.empty((batch, 4 * hs), dtype=np.float32)
        keep = k < n_layers - 1
        outs = np.empty((batch, steps, hs), dtype=np.float32) if keep else None
        for t in range(steps):
            np.dot(h, w_hh_t, out=gates)
            gates += xp[:, t]
            s = expit(gates[:, :h3])
            g = gates[:, h3:]
            g = np.maximum(g, 0.0) if relu else np.tanh(g)
            c *= s[:, hs : 2 * hs]
            c += s[:, :hs] * g
            h = s[:, 2 * hs : h3] * (np.maximum(c, 0.0) if relu else np.tanh(c))
            if outs is not None:
                outs[:, t] = h
        if outs is not None:
            seq = outs
    w, b_out = head
    return h @ w + b_out
