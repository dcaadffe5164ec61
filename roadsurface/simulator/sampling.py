"""Output sampling: 1 kHz simulation to 10 Hz channels without aliasing.

Each output sample at ``t_k = k T`` (``T = 0.1`` s) is the weighted mean of
the simulated values over ``(t_k - T, t_k + T)`` with a triangular (Bartlett)
weight ``1 - |t - t_k| / T``: a zero-phase low-pass filter (no delay between
channels and ground truth) followed by decimation. Its response is
``sinc^2(f T)``: -3 dB at 4.4 Hz, 0.41 at the 5 Hz Nyquist frequency, zero
at 10 Hz and every multiple, and below 0.05 (-26 dB) beyond 1.5 times the
sample rate, so vibrations above the Nyquist frequency do not fold back into
the 10 Hz data. The first sample (t = 0) uses the half-window that exists;
the simulation runs one period past the last sample so the last one is
complete. Computed on line with two accumulators, so no 1 kHz history is
stored.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from . import _kernels

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class TriangleDecimator:
    """Accumulates ``(n_runs, n_quantities)`` values each step into ``n_samples`` triangular-window means.

    Parameters
    ----------
    n_runs, n_samples, n_quantities : int
        Output shape ``(n_runs, n_samples, n_quantities)``.
    steps_per_sample : int
        Simulation steps per output period (100 for 1 ms steps and 10 Hz).

    Examples
    --------
    >>> d = TriangleDecimator(1, 3, 1, 10)
    >>> for i in range(30):
    ...     d.add(i, np.array([[float(i)]]))
    >>> d.result()[0, :, 0].round(6).tolist()
    [3.0, 10.0, 20.0]
    """

    def __init__(self, n_runs: int, n_samples: int, n_quantities: int, steps_per_sample: int) -> None:
        self.m = int(steps_per_sample)
        self.n_samples = int(n_samples)
        self.acc = np.zeros((n_runs, n_samples + 1, n_quantities))
        self.wsum = np.zeros(n_samples + 1)
        # running sums over the current bin [k T, (k + 1) T): sum of v and of f v, f = (t - k T) / T
        self._s0 = np.zeros((n_runs, n_quantities))
        self._s1 = np.zeros((n_runs, n_quantities))
        self._w0 = 0.0
        self._w1 = 0.0
        self._bin = 0

    @property
    def n_steps(self) -> int:
        """Steps needed to complete every sample (one period past the last)."""
        return self.n_samples * self.m

    def _close_bin(self) -> None:
        k = self._bin
        if k < self.n_samples:
            self.acc[:, k] += self._s0 - self._s1  # weights 1 - f
            self.wsum[k] += self._w0 - self._w1
            self.acc[:, k + 1] += self._s1  # weights f
            self.wsum[k + 1] += self._w1
        self._s0[:] = 0.0
        self._s1[:] = 0.0
        self._w0 = self._w1 = 0.0

    def add(self, i_step: int, values: FloatArray) -> None:
        """Add the values of step ``i_step`` (time ``i_step * dt``); steps must come in order."""
        f = self._begin_step(i_step)
        if f is not None:
            v = np.asarray(values, dtype=np.float64)
            _kernels.accumulate_2d(self._s0, self._s1, np.broadcast_to(v, self._s0.shape), f)

    def add_columns(self, i_step: int, buf: FloatArray, blocks: tuple[FloatArray, ...], block_cols: IntArray,
                    columns: tuple[FloatArray, ...], column_cols: IntArray, pairs: FloatArray, pair_col: int) -> None:
        """Write step ``i_step``'s values into the row buffer ``buf`` ``(n_runs, n_quantities)``, then :meth:`add` it.

        ``blocks`` are contiguous ``(n_runs, 4)`` arrays for columns ``block_cols[k] .. block_cols[k] + 3``,
        ``columns`` contiguous ``(n_runs,)`` arrays for columns ``column_cols[k]``, the first two columns of
        ``pairs`` go to ``pair_col, pair_col + 1``; one compiled pass (``_kernels.fill_rows``). Columns not
        named keep their values.
        """
        f = self._begin_step(i_step)
        _kernels.fill_rows(buf, blocks, block_cols, columns, column_cols, pairs, pair_col, self._s0, self._s1,
                           0.0 if f is None else f, f is not None)

    def _begin_step(self, i_step: int) -> float | None:
        """Step ``i_step``'s weight ``f`` in its bin (closing the previous bin), or None past the last sample."""
        k, r = divmod(i_step, self.m)
        if k != self._bin:
            self._close_bin()
            self._bin = k
        if k >= self.n_samples:
            return None
        f = r / self.m
        self._w0 += 1.0
        if f > 0.0:
            self._w1 += f
        return f

    def result(self) -> FloatArray:
        """The filtered samples, shape ``(n_runs, n_samples, n_quantities)``."""
        if self._w0 > 0:
            self._close_bin()
            self._bin += 1
        w = np.where(self.wsum[: self.n_samples] > 0, self.wsum[: self.n_samples], 1.0)
        return self.acc[:, : self.n_samples] / w[None, :, None]
