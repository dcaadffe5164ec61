"""ONNX export of the fitted LSTM estimators, for deployment with ONNX Runtime.

The graph is built directly with ``onnx.helper`` from the network's weights,
one ONNX ``LSTM`` operator per layer. The ONNX operator takes the cell
activations as an attribute (``activations = [f, g, h]``), so the thesis's ReLU
LSTM (gates sigmoid, candidate and cell output ReLU; see :mod:`.lstm`) is
``["Sigmoid", "Relu", "Relu"]`` and the standard LSTM ``["Sigmoid", "Tanh",
"Tanh"]``; no custom operator and no tracing exporter is needed.

Graph: input ``windows`` float32 ``(batch, W, C)`` -> transpose to time-major
-> LSTM layers (dropout is inactive at inference) -> last hidden state ->
dense layer -> ``probabilities`` (softmax, classifier) or ``outputs``
(de-standardised targets, regressor). The batch axis is dynamic.

Gate order: PyTorch stacks ``(i, f, g, o)``, ONNX ``(i, o, f, c)``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from .._io import atomic_path

OPSET = 17
INPUT_NAME = "windows"

_TORCH_TO_ONNX_GATES = (0, 3, 1, 2)  # i, f, g, o -> i, o, f, c


def _reorder_gates(a: np.ndarray) -> np.ndarray:
    blocks = np.split(a, 4, axis=0)
    return np.concatenate([blocks[k] for k in _TORCH_TO_ONNX_GATES], axis=0)


def build_onnx(model: Any, raw: bool = False) -> onnx.ModelProto:
    """Build the ONNX graph of a fitted :class:`~.lstm.LSTMClassifier` or :class:`~.lstm.LSTMRegressor`.

    Parameters
    ----------
    model : LSTMClassifier or LSTMRegressor
        A fitted estimator.
    raw : bool
        Output the dense layer's pre-activation (``raw``: logits, or
        standardised targets) instead; what the estimators' small-batch
        inference path uses.

    Returns
    -------
    onnx.ModelProto
        Checked model with one input ``windows`` and one output
        (``probabilities`` or ``outputs``).
    """
    from .lstm import LSTMClassifier

    model._check_fitted()
    net = model.network_
    act = "Relu" if model.cell_activation == "relu" else "Tanh"
    inits: list[onnx.TensorProto] = []
    nodes: list[onnx.NodeProto] = []

    def const(name: str, arr: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(arr), name))
        return name

    nodes.append(helper.make_node("Transpose", [INPUT_NAME], ["x_tm"], perm=[1, 0, 2]))
    axes0 = const("axes0", np.array([0], dtype=np.int64))
    axes1 = const("axes1", np.array([1], dtype=np.int64))
    seq = "x_tm"
    layers = net.numpy_layers()
    last_h = ""
    for k, (w_ih_t, w_hh_t, bias) in enumerate(layers):
        hs = w_hh_t.shape[0]
        w = const(f"W{k}", _reorder_gates(w_ih_t.T)[None].astype(np.float32))
        r = const(f"R{k}", _reorder_gates(w_hh_t.T)[None].astype(np.float32))
        b = np.concatenate([_reorder_gates(bias), np.zeros(4 * hs, dtype=np.float32)])
        bn = const(f"B{k}", b[None].astype(np.float32))
        nodes.append(
            helper.make_node(
                "LSTM", [seq, w, r, bn], [f"Y{k}", f"Yh{k}"], name=f"lstm{k}", hidden_size=hs,
                activations=["Sigmoid", act, act], direction="forward",
            )
        )
        nodes.append(helper.make_node("Squeeze", [f"Y{k}", axes1], [f"seq{k}"]))
        seq = f"seq{k}"
        last_h = f"Yh{k}"
    nodes.append(helper.make_node("Squeeze", [last_h, axes0], ["h_last"]))
    head_w = net.head.weight.detach().numpy()
    head_b = net.head.bias.detach().numpy()
    if raw:
        nodes.append(helper.make_node("Gemm", ["h_last", const("Wd", head_w), const("bd", head_b)],
                                      ["raw"], transB=1))
        out_name = "raw"
    elif isinstance(model, LSTMClassifier):
        nodes.append(helper.make_node("Gemm", ["h_last", const("Wd", head_w), const("bd", head_b)],
                                      ["logits"], transB=1))
        nodes.append(helper.make_node("Softmax", ["logits"], ["probabilities"], axis=-1))
        out_name = "probabilities"
    else:
        scale = np.asarray(model.target_scale_, dtype=np.float32)
        mean = np.asarray(model.target_mean_, dtype=np.float32)
        # Fold the target de-standardisation into the dense layer.
        nodes.append(helper.make_node("Gemm", ["h_last", const("Wd", head_w * scale[:, None]),
                                               const("bd", head_b * scale + mean)], ["outputs"], transB=1))
        out_name = "outputs"
    n_out = head_w.shape[0]
    graph = helper.make_graph(
        nodes,
        f"roadsurface_{type(model).__name__}",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT,
                                       ["batch", int(model.window_), int(model.n_features_in_)])],
        [helper.make_tensor_value_info(out_name, TensorProto.FLOAT, ["batch", n_out])],
        initializer=inits,
    )
    onnx_model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                                   producer_name="roadsurface")
    onnx_model.ir_version = 8
    meta = {
        "channels": ",".join(str(s) for s in model.feature_names_in_),
        "cell_activation": model.cell_activation,
        "hidden_sizes": ",".join(str(h) for h in net.hidden_sizes),
    }
    if isinstance(model, LSTMClassifier):
        meta["classes"] = ",".join(str(int(c)) for c in model.classes_)
    for key, value in meta.items():
        entry = onnx_model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(onnx_model)
    return onnx_model


def export_onnx(model: Any, path: str | Path, force: bool = False) -> Path:
    """Write ``model`` as ONNX to ``path`` atomically (refusing to overwrite unless ``force``).

    Examples
    --------
    >>> export_onnx(clf, "surface.onnx")  # doctest: +SKIP
    """
    proto = build_onnx(model)
    with atomic_path(path, force=force) as tmp:
        onnx.save_model(proto, str(tmp))
    return Path(path)


def onnx_session(path: str | Path | bytes, threads: int = 1) -> Any:
    """An ONNX Runtime CPU session tuned for low-latency single queries (a file or model bytes)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    source = path if isinstance(path, bytes) else str(path)
    return ort.InferenceSession(source, sess_options=opts, providers=["CPUExecutionProvider"])
