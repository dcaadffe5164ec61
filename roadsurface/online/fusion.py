"""Recursive Bayesian fusion of per-window surface probabilities: an HMM forward filter.

The road surface ``s_k`` at tick ``k`` (ice, wet, dry: ``S = 3`` states) is a
hidden Markov chain; each window's calibrated model output ``q_k`` (a
posterior over the surfaces) is the observation. The filter keeps the belief
``b_k(s) = P(s_k = s | q_1..q_k)`` (Rabiner, *A tutorial on hidden Markov
models*, Proc. IEEE 77(2), 1989, the forward recursion; Sarkka, *Bayesian
Filtering and Smoothing*, 2013, Ch. 4).

Prediction (the surface may change between ticks ``dt`` apart)::

    p_c    = 1 - exp(-lambda * dt)                   lambda = change_rate_per_s  [1/s]
    A      = (1 - p_c) I + p_c / (S - 1) (1 - I)     (changes spread evenly)
    b_pred = A^T b_{k-1}

Update (Bayes' rule with the model's likelihood)::

    l_s    ∝ q_s / pi_s                  pi = training class shares (Calibration.class_prior)
    w      = evidence_weight * gain(e)   (excitation e, :mod:`.excitation`)
    b_k(s) ∝ b_pred(s) * l_s ** w

A classifier's posterior over-counts its training prior, so dividing it out
gives the likelihood up to a constant (the "scaled likelihood" of hybrid
HMM/ANN speech recognisers: Bourlard and Morgan, *Connectionist Speech
Recognition*, 1994, Ch. 7). The exponent ``w`` tempers the evidence:
consecutive windows share ``W - 1`` of their ``W`` samples, so they are far
from independent and full weight would make the belief over-confident; a
window that does not excite the tyres (``gain = 0``) has ``w = 0`` and leaves
``b_pred`` unchanged, so it can neither flip the answer nor raise the
confidence (the prediction only ever pulls the belief towards uniform, which
keeps its order).

Numerics: the update is done in logs, ``log b = log max(b_pred, tiny) + w *
(log max(q, eps) - log max(pi, eps))``, then normalised with the largest
term subtracted (no underflow, no ``log 0``). A window without an estimate
(a NaN row of ``q``) adds no evidence.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ..data.surfaces import N_SURFACES
from ..models.calibration import EPS

TINY = 1e-300
"""Floor of a belief before its logarithm."""

FloatArray = npt.NDArray[np.float64]


def change_probability(change_rate_per_s: float, dt_s: float) -> float:
    """``p_c = 1 - exp(-lambda dt)``: the probability that the surface changes within ``dt``.

    Examples
    --------
    >>> round(change_probability(1 / 30, 0.1), 6)
    0.003328
    """
    if not (change_rate_per_s >= 0 and math.isfinite(change_rate_per_s)):
        raise ValueError(f"change rate must be a number >= 0 per second, got {change_rate_per_s}")
    if not (dt_s >= 0 and math.isfinite(dt_s)):
        raise ValueError(f"dt must be a number >= 0 s, got {dt_s}")
    return -math.expm1(-change_rate_per_s * dt_s)


def transition_matrix(change_rate_per_s: float, dt_s: float, n_states: int = N_SURFACES) -> FloatArray:
    """``A = (1 - p_c) I + p_c / (S - 1) (1 - I)`` (module docstring); rows sum to 1.

    Examples
    --------
    >>> transition_matrix(1.0, 0.0).tolist() == np.eye(3).tolist()
    True
    """
    if n_states < 2:
        raise ValueError(f"need at least 2 states, got {n_states}")
    p = change_probability(change_rate_per_s, dt_s)
    eye = np.eye(n_states)
    return (1.0 - p) * eye + (p / (n_states - 1)) * (1.0 - eye)  # type: ignore[no-any-return]


def predict(belief: npt.ArrayLike, transition: npt.ArrayLike) -> FloatArray:
    """``b_pred = A^T b``.

    Examples
    --------
    >>> predict([1.0, 0.0, 0.0], transition_matrix(10.0, 1e9)).round(3).tolist()
    [0.0, 0.5, 0.5]
    """
    return np.asarray(transition, dtype=np.float64).T @ np.asarray(belief, dtype=np.float64)  # type: ignore[no-any-return]


def log_likelihood(q: npt.ArrayLike, prior: npt.ArrayLike, eps: float = EPS) -> FloatArray:
    """``log l_s = log max(q_s, eps) - log max(pi_s, eps)`` (up to a constant).

    Examples
    --------
    >>> log_likelihood([0.5, 0.25, 0.25], [0.5, 0.25, 0.25]).tolist()
    [0.0, 0.0, 0.0]
    """
    qa = np.asarray(q, dtype=np.float64)
    pa = np.asarray(prior, dtype=np.float64)
    return np.log(np.maximum(qa, eps)) - np.log(np.maximum(pa, eps))  # type: ignore[no-any-return]


def update(b_pred: npt.ArrayLike, log_lik: npt.ArrayLike, weight: float) -> FloatArray:
    """``b ∝ b_pred * exp(weight * log_lik)``, in logs; ``weight == 0`` returns ``b_pred`` itself.

    Examples
    --------
    >>> update([0.5, 0.5, 0.0], np.log([1.0, 3.0, 1.0]), 1.0).round(3).tolist()
    [0.25, 0.75, 0.0]
    """
    bp = np.asarray(b_pred, dtype=np.float64)
    if weight == 0:
        return bp
    z = np.log(np.maximum(bp, TINY)) + weight * np.asarray(log_lik, dtype=np.float64)
    z -= z.max()
    e = np.exp(z)
    return e / e.sum()  # type: ignore[no-any-return]


def has_evidence(q: npt.ArrayLike | None) -> bool:
    """Whether ``q`` is an estimate (not None, every entry finite)."""
    return q is not None and bool(np.isfinite(np.asarray(q, dtype=np.float64)).all())


class Filter:
    """The filter's constants for one option set, and the one step function every path uses.

    ``A^T`` and ``log max(pi, eps)`` are computed once; :meth:`step` works on
    plain floats (S = 3: a NumPy call per tick would cost more than the
    arithmetic), with the same equations as :func:`predict`, :func:`log_likelihood`
    and :func:`update`.

    Parameters
    ----------
    transition : array of shape (S, S)
        ``A``.
    prior : array of shape (S,)
        ``pi``.
    eps : float
        Floor of ``q`` and ``pi`` before their logarithms.

    Examples
    --------
    >>> f = Filter(transition_matrix(0.0, 0.1), [1/3, 1/3, 1/3])
    >>> [round(v, 3) for v in f.step([1/3, 1/3, 1/3], [0.8, 0.1, 0.1], 1.0)]
    [0.8, 0.1, 0.1]
    """

    def __init__(self, transition: npt.ArrayLike, prior: npt.ArrayLike, eps: float = EPS) -> None:
        a = np.asarray(transition, dtype=np.float64)
        pi = np.asarray(prior, dtype=np.float64)
        if a.ndim != 2 or a.shape[0] != a.shape[1] or pi.shape != (a.shape[0],):
            raise ValueError(f"transition must be (S, S) and prior (S,), got {a.shape} and {pi.shape}")
        self.columns = [list(map(float, a[:, j])) for j in range(a.shape[0])]  # rows of A^T
        self.log_prior = [math.log(max(float(v), eps)) for v in pi]
        self.eps = eps

    def step(self, belief: list[float], q: list[float] | None, weight: float) -> list[float]:
        """``b_k`` from ``b_{k-1}`` and window posterior ``q`` at ``weight`` (module docstring).

        ``q`` None, a non-finite entry or ``weight == 0``: no evidence, ``b_pred`` is returned.
        """
        if len(belief) == 3:  # the surfaces: unrolled, the same arithmetic in the same order
            (a0, a1, a2), (c0, c1, c2), (d0, d1, d2) = self.columns
            b0, b1, b2 = belief
            p0, p1, p2 = a0 * b0 + a1 * b1 + a2 * b2, c0 * b0 + c1 * b1 + c2 * b2, d0 * b0 + d1 * b1 + d2 * b2
            if weight == 0 or q is None or not math.isfinite(q[0] + q[1] + q[2]):
                return [p0, p1, p2]
            eps, log = self.eps, math.log
            l0, l1, l2 = self.log_prior
            q0, q1, q2 = q
            z0 = log(p0 if p0 > TINY else TINY) + weight * (log(q0 if q0 > eps else eps) - l0)
            z1 = log(p1 if p1 > TINY else TINY) + weight * (log(q1 if q1 > eps else eps) - l1)
            z2 = log(p2 if p2 > TINY else TINY) + weight * (log(q2 if q2 > eps else eps) - l2)
            top = max(z0, z1, z2)
            e0, e1, e2 = math.exp(z0 - top), math.exp(z1 - top), math.exp(z2 - top)
            total = e0 + e1 + e2
            return [e0 / total, e1 / total, e2 / total]
        b_pred = [sum(a * b for a, b in zip(col, belief, strict=True)) for col in self.columns]
        if weight == 0 or q is None or not math.isfinite(sum(q)):
            return b_pred
        eps = self.eps
        z = [math.log(max(bp, TINY)) + weight * (math.log(max(qs, eps)) - lp)
             for bp, qs, lp in zip(b_pred, q, self.log_prior, strict=True)]
        top = max(z)
        e = [math.exp(v - top) for v in z]
        total = sum(e)
        return [v / total for v in e]


def step(
    belief: npt.ArrayLike,
    q: npt.ArrayLike | None,
    prior: npt.ArrayLike,
    weight: float,
    transition: npt.ArrayLike,
    eps: float = EPS,
) -> FloatArray:
    """One tick of the filter: predict, then update with window posterior ``q`` at ``weight``.

    The arithmetic of :meth:`Filter.step` (which the estimator runs), on arrays.

    Parameters
    ----------
    belief : array of shape (S,)
        ``b_{k-1}``.
    q : array of shape (S,) or None
        The window's calibrated posterior; None or a NaN entry: no evidence.
    prior : array of shape (S,)
        ``pi``, the training class shares.
    weight : float
        ``w >= 0``; 0 leaves the prediction.
    transition : array of shape (S, S)
        ``A`` (:func:`transition_matrix`).
    eps : float
        Floor of ``q`` and ``pi`` before their logarithms.

    Returns
    -------
    ndarray of shape (S,)
        ``b_k``, summing to 1.

    Examples
    --------
    >>> A = transition_matrix(0.0, 0.1)
    >>> step([1/3, 1/3, 1/3], [0.8, 0.1, 0.1], [1/3, 1/3, 1/3], 1.0, A).round(3).tolist()
    [0.8, 0.1, 0.1]
    """
    f = Filter(transition, prior, eps)
    qs = None if q is None else [float(v) for v in np.asarray(q, dtype=np.float64)]
    return np.asarray(f.step([float(v) for v in np.asarray(belief, dtype=np.float64)], qs, float(weight)))
