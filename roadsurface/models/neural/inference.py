"""Inference backends of the fitted LSTM estimators: ONNX Runtime, NumPy and PyTorch.

ONNX Runtime runs the exported graph when installed (single query 0.12-0.15
ms for Table 5.7, 1.8x PyTorch's batched throughput; ``benchmarks/bench_lstm.py``);
without it, NumPy (:mod:`.numpy_forward`) for up to :data:`SMALL_BATCH`
windows and PyTorch (``inference_mode``) beyond. What a backend needs (the
session, the reordered NumPy weights) is built on first use and kept in an
:class:`InferenceCache` that the estimator creates when it is fitted or
loaded; copying or pickling the estimator gives the copy an empty cache.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from .network import LSTMNetwork
from .numpy_forward import NumpyWeights, numpy_forward, numpy_weights
from .training import batched, torch_threads

__all__ = ["SMALL_BATCH", "InferenceCache", "forward"]

SMALL_BATCH = 8
"""Without onnxruntime, batches up to this size use :func:`.numpy_forward` (one Table 5.7
query 0.36 ms vs PyTorch 0.89 ms; NumPy stays faster up to 8 windows: 1.35 vs 1.65 ms)."""


class InferenceCache:
    """Lazily built inference state of one fitted network.

    Attributes
    ----------
    session : onnxruntime.InferenceSession, False or None
        The ONNX Runtime session of the raw network; False when onnxruntime
        (or onnx) is not installed; None before the first prediction.
    numpy : NumpyWeights or None
        Weights for :func:`.numpy_forward`, None before first use.
    """

    __slots__ = ("numpy", "session")

    def __init__(self) -> None:
        self.session: Any = None
        self.numpy: NumpyWeights | None = None

    def __reduce__(self) -> tuple[type[InferenceCache], tuple[()]]:
        # An ONNX Runtime session cannot be copied: a copy starts empty.
        return (InferenceCache, ())

    def __repr__(self) -> str:
        return "InferenceCache()"

    def ort_session(self, spec: Callable[[], Any], threads: int | None) -> Any:
        """The cached session (built from ``spec()`` on first use), or None without onnxruntime."""
        if self.session is None:
            try:
                from ..onnx_export import build_onnx, onnx_session

                n = 1 if threads is None else int(threads)
                self.session = onnx_session(build_onnx(spec(), raw=True).SerializeToString(), n)
            except ImportError:
                self.session = False
        return self.session or None


def forward(
    net: LSTMNetwork,
    arr: np.ndarray,
    cache: InferenceCache,
    spec: Callable[[], Any],
    num_threads: int | None,
) -> np.ndarray:
    """Dense-layer pre-activation of checked windows ``arr`` (n, W, C) float32: ONNX Runtime, NumPy or torch."""
    session = cache.ort_session(spec, num_threads)
    if session is not None:
        from ..onnx_export import INPUT_NAME

        return np.asarray(session.run(None, {INPUT_NAME: arr})[0])
    if len(arr) <= SMALL_BATCH:
        if cache.numpy is None:
            cache.numpy = numpy_weights(net)
        layers, head = cache.numpy
        return numpy_forward(layers, head, arr, net.cell_activation)
    with torch_threads(num_threads), torch.inference_mode():
        return batched(net, torch.from_numpy(arr)).numpy()
