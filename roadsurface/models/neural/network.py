"""The PyTorch modules: the thesis's LSTM cell (Sec. 3.4, eqs. 3.12-3.17) and the stacked network.

Readings of the thesis (see ``ERRATA.md``):

* **ReLU LSTM.** "ReLU for all LSTM layers" is Keras ``LSTM(units,
  activation="relu")``: the candidate ``g_t`` (eq. 3.15) and the squashing of
  the cell in ``h_t = o_t * act(c_t)`` (eq. 3.17) use ReLU; the gates (eqs.
  3.12-3.14) stay sigmoid. ``torch.nn.LSTM`` cannot do this, so
  ``cell_activation="relu"`` uses :class:`LSTMLayer`, this module's own cell;
  ``cell_activation="tanh"`` uses the fused ``torch.nn.LSTM``.
* **Initialisation** follows Keras: Glorot-uniform input kernels, orthogonal
  recurrent kernels, zero biases except 1 for the forget gate.

Gate layout of every weight matrix is PyTorch's ``(i, f, g, o)`` stacked on
the first axis, so a tanh :class:`LSTMLayer` and ``torch.nn.LSTM`` with the
same weights compute the same function.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import nn

__all__ = ["ACTIVATIONS", "LSTMLayer", "LSTMNetwork", "check_activation", "keras_init_", "lstm_tensors"]

ACTIVATIONS = ("relu", "tanh")


def check_activation(name: str) -> Callable[[torch.Tensor], torch.Tensor]:
    """The torch function of cell activation ``name``; ``ValueError`` for an unknown name."""
    if name == "relu":
        return torch.relu
    if name == "tanh":
        return torch.tanh
    raise ValueError(f"cell_activation must be one of {ACTIVATIONS}, got {name!r}")


class LSTMLayer(nn.Module):
    """One LSTM layer with a chosen cell activation (eqs. 3.12-3.17).

    ``i, f, o = sigmoid(.)``, ``g = act(W_xg x_t + W_hg h_{t-1} + b_g)``,
    ``c_t = f c_{t-1} + i g``, ``h_t = o act(c_t)``. The input projection of all
    time steps is one matrix product; the loop over time does one fused
    ``(B, H) x (H, 4H)`` product per step.

    Parameters
    ----------
    input_size, hidden_size : int
        Features in, units out.
    activation : {"relu", "tanh"}
        ``act`` above; ``"tanh"`` is the standard LSTM of ``torch.nn.LSTM``.

    Examples
    --------
    >>> layer = LSTMLayer(15, 8, "relu")
    >>> layer(torch.zeros(2, 10, 15), return_sequences=False).shape
    torch.Size([2, 8])
    """

    def __init__(self, input_size: int, hidden_size: int, activation: str = "relu") -> None:
        super().__init__()
        check_activation(activation)
        self.input_size = input_size
        self.hidden_size = hidden_size
        self.activation = activation
        self.weight_ih = nn.Parameter(torch.empty(4 * hidden_size, input_size))
        self.weight_hh = nn.Parameter(torch.empty(4 * hidden_size, hidden_size))
        self.bias = nn.Parameter(torch.empty(4 * hidden_size))
        keras_init_(self.weight_ih, self.weight_hh, self.bias)

    def forward(self, x: torch.Tensor, return_sequences: bool = True) -> torch.Tensor:
        """``x`` (B, W, input_size) -> (B, W, H) or, without sequences, (B, H)."""
        act = torch.relu if self.activation == "relu" else torch.tanh
        hs = self.hidden_size
        batch, steps, _ = x.shape
        xp = torch.nn.functional.linear(x, self.weight_ih, self.bias)  # (B, W, 4H)
        w_hh_t = self.weight_hh.t()
        h = x.new_zeros(batch, hs)
        c = x.new_zeros(batch, hs)
        outs: list[torch.Tensor] = []
        # unbind / chunk (not indexing): their backward is one stack / cat, where
        # slicing would materialise a zero gradient of the whole tensor per slice.
        for xp_t in xp.unbind(1):
            i, f, g, o = torch.addmm(xp_t, h, w_hh_t).chunk(4, 1)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * act(g)
            h = torch.sigmoid(o) * act(c)
            if return_sequences:
                outs.append(h)
        return torch.stack(outs, dim=1) if return_sequences else h


def keras_init_(weight_ih: torch.Tensor, weight_hh: torch.Tensor, *biases: torch.Tensor) -> None:
    """Keras's LSTM initialisation, in place, on PyTorch-layout (i, f, g, o) tensors.

    Glorot-uniform input kernel, orthogonal recurrent kernel (per gate block
    as Keras's ``(H, 4H)`` matrix), zero bias with the forget gate at 1
    (``unit_forget_bias``). With several bias tensors (``nn.LSTM`` has two)
    the first gets the forget bias and the others zero.
    """
    four_h, n_in = weight_ih.shape
    hs = four_h // 4
    with torch.no_grad():
        limit = math.sqrt(6.0 / (n_in + four_h))
        weight_ih.uniform_(-limit, limit)
        # Keras: orthogonal (H, 4H) recurrent kernel; ours is its transpose.
        q = torch.empty(four_h, hs)
        nn.init.orthogonal_(q)
        weight_hh.copy_(q)
        for k, b in enumerate(biases):
            b.zero_()
            if k == 0:
                b[hs : 2 * hs] = 1.0


def lstm_tensors(layer: nn.Module) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``(W_ih, W_hh, b)`` of an ``nn.LSTM`` (its two biases summed) or an :class:`LSTMLayer`."""
    if isinstance(layer, nn.LSTM):
        p = dict(layer.named_parameters())
        return p["weight_ih_l0"], p["weight_hh_l0"], p["bias_ih_l0"] + p["bias_hh_l0"]
    if not isinstance(layer, LSTMLayer):
        raise TypeError(f"not an LSTM layer: {type(layer).__name__}")
    return layer.weight_ih, layer.weight_hh, layer.bias


class LSTMNetwork(nn.Module):
    """Stacked LSTM layers, dropout between them, and a dense output layer.

    Parameters
    ----------
    n_features : int
        Channels per time step.
    hidden_sizes : sequence of int
        Units of each LSTM layer, first to last.
    n_outputs : int
        Width of the dense output (3 surfaces; 1 for a scalar regression).
    cell_activation : {"relu", "tanh"}
        ``"relu"``: :class:`LSTMLayer`; ``"tanh"``: fused ``torch.nn.LSTM``.
    dropout : float
        Dropout rate between consecutive LSTM layers (not after the last).

    The forward pass returns the dense layer's pre-activation (logits for the
    classifier; the softmax of eq. 5.2 is applied by the loss and by
    ``predict_proba``).
    """

    def __init__(
        self,
        n_features: int,
        hidden_sizes: Sequence[int],
        n_outputs: int,
        cell_activation: str = "relu",
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        check_activation(cell_activation)
        self.cell_activation = cell_activation
        self.hidden_sizes = tuple(int(h) for h in hidden_sizes)
        layers: list[nn.Module] = []
        n_in = n_features
        for hs in self.hidden_sizes:
            if cell_activation == "tanh":
                lstm = nn.LSTM(n_in, hs, batch_first=True)
                p = dict(lstm.named_parameters())
                keras_init_(p["weight_ih_l0"], p["weight_hh_l0"], p["bias_ih_l0"], p["bias_hh_l0"])
                layers.append(lstm)
            else:
                layers.append(LSTMLayer(n_in, hs, cell_activation))
            n_in = hs
        self.lstm_layers = nn.ModuleList(layers)
        self.dropout = nn.Dropout(dropout)
        self.head = nn.Linear(n_in, n_outputs)
        with torch.no_grad():
            limit = math.sqrt(6.0 / (n_in + n_outputs))
            self.head.weight.uniform_(-limit, limit)
            self.head.bias.zero_()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` (B, W, n_features) -> (B, n_outputs)."""
        last = len(self.lstm_layers) - 1
        for k, layer in enumerate(self.lstm_layers):
            if isinstance(layer, nn.LSTM):
                seq, (h_n, _) = layer(x)
                x = seq if k < last else h_n[0]
            else:
                x = layer(x, return_sequences=k < last)
            if k < last:
                x = self.dropout(x)
        return self.head(x)

    def input_kernels(self) -> list[torch.Tensor]:
        """The input kernels ``W^(x*)`` of every LSTM layer (what L1 penalises)."""
        return [lstm_tensors(layer)[0] for layer in self.lstm_layers]

    def numpy_layers(self) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per LSTM layer ``(W_ih^T, W_hh^T, bias)`` as float32 NumPy arrays."""
        out = []
        for layer in self.lstm_layers:
            w_ih, w_hh, b = lstm_tensors(layer)
            out.append(
                (
                    np.ascontiguousarray(w_ih.detach().numpy().T),
                    np.ascontiguousarray(w_hh.detach().numpy().T),
                    b.detach().numpy().copy(),
                )
            )
        return out
