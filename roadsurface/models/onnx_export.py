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

Raw input (deployment)
----------------------
:func:`export_onnx` folds the model's normaliser (``normaliser.json``) into
the graph, so that a deployed model takes the channels as a run file or the
CAN bus carries them: input ``raw_windows`` float32 ``(batch, W, 15)``, the
15 channels of Table 5.1 in :data:`~roadsurface.data.channels.CHANNEL_NAMES`
order, in the **thesis's units** (rpm, deg/s, g, Nm, deg, km/h; the
``channel_units`` metadata lists them). Two per-channel element-wise
operators come first::

    windows = (raw_windows - offset / u) * (u / scale)

with ``u`` the thesis-to-SI factor of each channel (:func:`~roadsurface.data.channels.to_si`)
and ``offset``, ``scale`` the normaliser's (SI units), which equals
``normaliser.transform(to_si(raw_windows))``. Subtracting before scaling
keeps float32 exact where a channel's offset is large against its spread. A
model whose channels are not the 15 of Table 5.1 (the pendulum) takes its
inputs in the SI units it was trained on; a model without a normaliser takes
normalised windows (input ``windows``). ``metadata_props`` name the input,
its shape, units and channel order, the normalisation and the output.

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
from ..data.channels import CHANNEL_BY_NAME, CHANNEL_NAMES

OPSET = 17
INPUT_NAME = "windows"
"""Input of a graph that takes normalised windows (and the estimators' own inference graph)."""
RAW_INPUT_NAME = "raw_windows"
"""Input of an exported graph with the normaliser folded in (raw channels; module docstring)."""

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


def input_units(spec: GraphSpec) -> tuple[str, np.ndarray]:
    """Units of a raw-input graph's channels and their factors to SI.

    ``("thesis", u)`` for the 15 channels of Table 5.1 (``u`` the factor of
    :func:`~roadsurface.data.channels.to_si`); ``("SI", ones)`` for any other inputs.
    """
    channels = tuple(str(c) for c in spec.channels)
    if channels == CHANNEL_NAMES:
        return "thesis", np.array([CHANNEL_BY_NAME[c].scale for c in channels], dtype=np.float64)
    return "SI", np.ones(int(spec.n_features))


def build_onnx(model: Any, raw: bool = False, normaliser: Any = None) -> onnx.ModelProto:
    """Build the ONNX graph of a fitted LSTM estimator (or of its :class:`GraphSpec`).

    Parameters
    ----------
    model : LSTMClassifier, LSTMRegressor or GraphSpec
        A fitted estimator (its ``lstm_spec()`` is used) or the spec itself.
    raw : bool
        Output the dense layer's pre-activation (``raw``: logits, or
        standardised targets) instead; what the estimators' inference uses.
    normaliser : Normaliser, optional
        Fold this per-channel affine normalisation (``offset_``, ``scale_``,
        SI units) into the graph: the input is then ``raw_windows`` in the
        thesis's units (module docstring). None: the input is normalised ``windows``.

    Returns
    -------
    onnx.ModelProto
        Checked model with one input (``windows`` or ``raw_windows``) and one
        output (``probabilities``, ``outputs`` or ``raw``).
    """
    spec = as_spec(model)
    act = "Relu" if spec.cell_activation == "relu" else "Tanh"
    inits: list[onnx.TensorProto] = []
    nodes: list[onnx.NodeProto] = []

    def const(name: str, arr: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.ascontiguousarray(arr), name))
        return name

    graph_input = INPUT_NAME
    units = "normalised"
    if normaliser is not None:
        offset = np.asarray(getattr(normaliser, "offset_", None), dtype=np.float64)
        scale = np.asarray(getattr(normaliser, "scale_", None), dtype=np.float64)
        n_feat = int(spec.n_features)
        if offset.shape != (n_feat,) or scale.shape != (n_feat,):
            raise ValueError(f"the normaliser has {offset.shape} offsets and {scale.shape} scales; the model "
                             f"takes {n_feat} channels (is the normaliser fitted?)")
        if not (np.isfinite(offset).all() and np.isfinite(scale).all() and (scale > 0).all()):
            raise ValueError("the normaliser's offsets and scales must be finite, the scales positive")
        units, to_si = input_units(spec)
        graph_input = RAW_INPUT_NAME
        nodes.append(helper.make_node("Sub", [RAW_INPUT_NAME, const("norm_offset", (offset / to_si).astype(np.float32))],
                                      ["centred"]))
        nodes.append(helper.make_node("Mul", ["centred", const("norm_gain", (to_si / scale).astype(np.float32))],
                                      [INPUT_NAME]))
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
        [helper.make_tensor_value_info(graph_input, TensorProto.FLOAT,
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
        "input_name": graph_input,
        "input_shape": f"batch,{int(spec.window)},{int(spec.n_features)}",
        "input_units": units,
        "output_name": out_name,
    }
    if normaliser is not None:
        meta["normalisation"] = str(getattr(normaliser, "method", "affine"))
        meta["normalisation_formula"] = f"{INPUT_NAME} = ({graph_input} - norm_offset) * norm_gain"
        if units == "thesis":
            meta["channel_units"] = ",".join(CHANNEL_BY_NAME[str(c)].unit for c in spec.channels)
    if classifier:
        meta["classes"] = ",".join(str(c) for c in spec.classes)
        if tuple(str(c) for c in spec.classes) == ("0", "1", "2"):
            meta["surfaces"] = "ice,wet,dry"
    for key, value in meta.items():
        entry = onnx_model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(onnx_model)
    return onnx_model


def export_onnx(model: Any, path: str | Path, force: bool = False, normalise: bool = True) -> Path:
    """Write ``model`` (a fitted LSTM estimator or its spec) as ONNX to ``path`` atomically.

    With ``normalise`` (default) and a model that carries its normaliser
    (``model.normaliser``, restored from ``normaliser.json``), the graph takes
    raw windows in the thesis's units (input ``raw_windows``, module
    docstring); otherwise normalised ``windows``. Refuses to overwrite an
    existing file unless ``force``.

    Examples
    --------
    >>> export_onnx(clf, "surface.onnx")  # doctest: +SKIP
    """
    norm = getattr(model, "normaliser", None) if normalise else None
    proto = build_onnx(model, normaliser=norm)
    with atomic_path(path, force=force) as tmp:
        onnx.save_model(proto, str(tmp))
    return Path(path)


def check_onnx_export(path: str | Path, model: Any, n: int = 64, seed: int = 0) -> float:
    """Largest relative difference between the exported graph and ``model`` on random windows.

    For a raw-input graph (``raw_windows``), windows are drawn in SI units
    inside the normaliser's training range (``stats_`` min / max, else
    ``offset +- 2 scale``), converted to the graph's input units, and the
    graph's output is compared with the model on
    ``normaliser.transform(windows)``; for a normalised-input graph, windows
    are drawn in [-1, 0] and fed to both. Differences are
    ``|onnx - model| / max(1, |model|)``.

    Returns
    -------
    float
        The largest difference (1e-5 or less for a faithful export).
    """
    proto = onnx.load(str(path))
    meta = {p.key: p.value for p in proto.metadata_props}
    input_name = proto.graph.input[0].name
    spec = as_spec(model)
    shape = (n, int(spec.window), int(spec.n_features))
    rng = np.random.default_rng(seed)
    if input_name == RAW_INPUT_NAME:
        norm = model.normaliser
        stats = getattr(norm, "stats_", None) or {}
        lo = np.asarray(stats.get("min", norm.offset_ - 2 * norm.scale_), dtype=np.float64)
        hi = np.asarray(stats.get("max", norm.offset_ + 2 * norm.scale_), dtype=np.float64)
        si = rng.uniform(lo, np.maximum(hi, lo + 1e-9), size=shape)
        _, to_si = input_units(spec)
        feed = (si / to_si).astype(np.float32)
        x = norm.transform(feed.astype(np.float64) * to_si)
    else:
        feed = rng.uniform(-1, 0, size=shape).astype(np.float32)
        x = feed
    got = np.asarray(onnx_session(path).run(None, {input_name: feed})[0], dtype=np.float64)
    if meta.get("output_name", "probabilities") == "probabilities" and hasattr(model, "predict_proba"):
        ref = np.asarray(model.predict_proba(x), dtype=np.float64)
    else:
        ref = np.asarray(model.predict(x), dtype=np.float64).reshape(len(x), -1)
    return float(np.max(np.abs(got - ref) / np.maximum(1.0, np.abs(ref))))


def onnx_session(path: str | Path | bytes, threads: int = 1) -> Any:
    """An ONNX Runtime CPU session tuned for low-latency single queries (a file or model bytes)."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    source = path if isinstance(path, bytes) else str(path)
    return ort.InferenceSession(source, sess_options=opts, providers=["CPUExecutionProvider"])
