"""ONNX export of the fitted LSTM estimators, for deployment with ONNX Runtime.

The graph is built directly with ``onnx.helper`` from a plain description of
the network (:class:`GraphSpec`: NumPy weights, sizes, activation; the
estimators' ``lstm_spec()`` returns one, see
:class:`roadsurface.models.neural.spec.LSTMSpec`), one ONNX ``LSTM`` operator
per layer. This module imports nothing from the estimators. The ONNX operator
takes the cell activations as an attribute (``activations = [f, g, h]``), so
the thesis's ReLU LSTM (gates sigmoid, candidate and cell output ReLU; see
:mod:`roadsurface.models.neural.network`) is ``["Sigmoid", "Relu", "Relu"]``
and the standard LSTM ``["Sigmoid", "Tanh", "Tanh"]``; no custom operator and
no tracing exporter is needed.

Graph: input ``windows`` float32 ``(batch, W, C)`` -> transpose to time-major
-> LSTM layers (dropout is inactive at inference) -> last hidden state ->
dense layer -> ``probabilities`` (softmax, classifier) or ``outputs``
(de-standardised targets, regressor). The batch axis is dynamic.

Gate order: PyTorch stacks ``(i, f, g, o)``, ONNX ``(i, o, f, c)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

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


class GraphSpec(Protocol):
    """What the exporter needs of a fitted network (:class:`~roadsurface.models.neural.spec.LSTMSpec`)."""

    @property
    def name(self) -> str: ...  # graph name suffix (the estimator class)

    @property
    def task(self) -> str: ...  # "classification" (softmax) or "regression"

    @property
    def cell_activation(self) -> str: ...  # "relu" or "tanh"

    @property
    def window(self) -> int: ...

    @property
    def n_features(self) -> int: ...

    @property
    def channels(self) -> Sequence[str]: ...

    @property
    def layers(self) -> Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]: ...  # (W_ih, W_hh, b), (i, f, g, o)

    @property
    def head_weight(self) -> np.ndarray: ...  # (n_out, H)

    @property
    def head_bias(self) -> np.ndarray: ...

    @property
    def hidden_sizes(self) -> tuple[int, ...]: ...

    @property
    def classes(self) -> Sequence[str]: ...

    @property
    def target_mean(self) -> np.ndarray | None: ...

    @property
    def target_scale(self) -> np.ndarray | None: ...


def as_spec(model: Any) -> GraphSpec:
    """``model.lstm_spec()`` for a fitted estimator; a :class:`GraphSpec` is returned as is."""
    spec = model.lstm_spec() if hasattr(model, "lstm_spec") else model
    for attr in ("layers", "head_weight", "head_bias", "task", "cell_activation"):
        if not hasattr(spec, attr):
            raise TypeError(f"cannot export a {type(model).__name__} to ONNX: it has no lstm_spec() (no {attr!r})")
    return spec  # type: ignore[no-any-return]


def build_onnx(model: Any, raw: bool = False) -> onnx.ModelProto:
    """Build the ONNX graph of a fitted LSTM estimator (or of its :class:`GraphSpec`).

    Parameters
    ----------
    model : LSTMClassifier, LSTMRegressor or GraphSpec
        A fitted estimator (its ``lstm_spec()`` is used) or the spec itself.
    raw : bool
        Output the dense layer's pre-activation (``raw``: logits, or
        standardised targets) instead; what the estimators' inference uses.

    Returns
    -------
    onnx.ModelProto
        Checked model with one input ``windows`` and one output
        (``probabilities``, ``outputs`` or ``raw``).
    """
    spec = as_spec(model)
    act = "Relu" if spec.cell_activation == "relu" else "Tanh"
    inits: list[onnx.TensorProto] = []
    nodes: list[onnx.NodeProto] = []

    def const(name: str, arr: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(arr), name))
        return name

    nodes.append(helper.make_node("Transpose", [INPUT_NAME], ["x_tm"], perm=[1, 0, 2]))
    axes0 = const("axes0", np.array([0], dtype=np.int64))
    axes1 = const("axes1", np.array([1], dtype=np.int64))
    seq = "x_tm"
    last_h = ""
    for k, (w_ih, w_hh, bias) in enumerate(spec.layers):
        hs = w_hh.shape[1]
        w = const(f"W{k}", _reorder_gates(w_ih)[None].astype(np.float32))
        r = const(f"R{k}", _reorder_gates(w_hh)[None].astype(np.float32))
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
    head_w = np.asarray(spec.head_weight, dtype=np.float32)
    head_b = np.asarray(spec.head_bias, dtype=np.float32)
    classifier = spec.task == "classification"
    if raw:
        nodes.append(helper.make_node("Gemm", ["h_last", const("Wd", head_w), const("bd", head_b)],
                                      ["raw"], transB=1))
        out_name = "raw"
    elif classifier:
        nodes.append(helper.make_node("Gemm", ["h_last", const("Wd", head_w), const("bd", head_b)],
                                      ["logits"], transB=1))
        nodes.append(helper.make_node("Softmax", ["logits"], ["probabilities"], axis=-1))
        out_name = "probabilities"
    else:
        if spec.target_scale is None or spec.target_mean is None:
            raise ValueError("a regression spec needs target_mean and target_scale")
        scale = np.asarray(spec.target_scale, dtype=np.float32)
        mean = np.asarray(spec.target_mean, dtype=np.float32)
        # Fold the target de-standardisation into the dense layer.
        nodes.append(helper.make_node("Gemm", ["h_last", const("Wd", head_w * scale[:, None]),
                                               const("bd", head_b * scale + mean)], ["outputs"], transB=1))
        out_name = "outputs"
    n_out = head_w.shape[0]
    graph = helper.make_graph(
        nodes,
        f"roadsurface_{spec.name}",
        [helper.make_tensor_value_info(INPUT_NAME, TensorProto.FLOAT,
                                       ["batch", int(spec.window), int(spec.n_features)])],
        [helper.make_tensor_value_info(out_name, TensorProto.FLOAT, ["batch", n_out])],
        initializer=inits,
    )
    onnx_model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                                   producer_name="roadsurface")
    onnx_model.ir_version = 8
    meta = {
        "channels": ",".join(str(s) for s in spec.channels),
        "cell_activation": spec.cell_activation,
        "hidden_sizes": ",".join(str(h) for h in spec.hidden_sizes),
    }
    if classifier:
        meta["classes"] = ",".join(str(c) for c in spec.classes)
    for key, value in meta.items():
        entry = onnx_model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(onnx_model)
    return onnx_model


def export_onnx(model: Any, path: str | Path, force: bool = False) -> Path:
    """Write ``model`` (a fitted LSTM estimator or its spec) as ONNX to ``path`` atomically.

    Refuses to overwrite an existing file unless ``force``.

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
