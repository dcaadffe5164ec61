"""Linear quadratic regulator that keeps the pendulum upright (Sec. 3.5, Campbell et al. 2008).

The thesis applies "a linear quadratic regulator, with details found in [3]"
without giving its weights. This module designs one on the frictionless
linearisation :func:`roadsurface.pendulum.dynamics.linearise` (state ``x,
theta, x_dot, theta_dot``; input the motor voltage ``V``) by solving the
continuous algebraic Riccati equation with SciPy::

    A^T P + P A - P B R^-1 B^T P + Q = 0,    K = R^-1 B^T P,    V = -K state

Weights (Bryson's rule: one over the square of the largest acceptable
excursion):

=============  ==========================  =========
quantity       largest excursion           weight
=============  ==========================  =========
x              0.1 m                       100
theta          0.05 rad                    400
x_dot          0.5 m/s                     4
theta_dot      1 rad/s                     1
V              5 V                         R = 0.04
=============  ==========================  =========

They hold the pendulum from every initial state of the study with voltages of
a few volts (no saturation is modelled: the thesis names none). Friction is
not in the design model; it acts on the closed loop as a disturbance, which
is the situation Campbell et al. study.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.linalg import solve_continuous_are

from .dynamics import N_STATES, PendulumParams, linearise

FloatArray = npt.NDArray[np.float64]

#: Diagonal of Q in state order (x, theta, x_dot, theta_dot).
DEFAULT_Q_DIAG: tuple[float, float, float, float] = (100.0, 400.0, 4.0, 1.0)
#: R (one input: the voltage).
DEFAULT_R = 0.04


@dataclass(frozen=True)
class LQRDesign:
    """A designed regulator.

    Attributes
    ----------
    K : ndarray, shape (4,)
        Feedback gain, ``V = -K @ state`` [V/m, V/rad, V s/m, V s/rad].
    P : ndarray, shape (4, 4)
        Riccati solution.
    A, B : ndarray
        The design model.
    Q, R : ndarray
        The weights.
    closed_loop_eigenvalues : ndarray of complex, shape (4,)
        Eigenvalues of ``A - B K`` [1/s]; all have negative real parts.
    """

    K: FloatArray
    P: FloatArray
    A: FloatArray
    B: FloatArray
    Q: FloatArray
    R: FloatArray
    closed_loop_eigenvalues: npt.NDArray[np.complex128]

    def as_dict(self) -> dict[str, object]:
        """JSON-ready summary (gain, weights, eigenvalues)."""
        return {
            "K": self.K.tolist(),
            "Q_diag": np.diag(self.Q).tolist(),
            "R": float(self.R[0, 0]),
            "closed_loop_eigenvalues": [[float(e.real), float(e.imag)] for e in self.closed_loop_eigenvalues],
        }


def lqr_gain(
    params: PendulumParams | None = None,
    q_diag: tuple[float, float, float, float] = DEFAULT_Q_DIAG,
    r: float = DEFAULT_R,
) -> LQRDesign:
    """Design the LQR for the cart-pole of Table 3.3.

    Parameters
    ----------
    params : PendulumParams, optional
        System parameters (Table 3.3 by default).
    q_diag : 4 floats
        State weights, all > 0 (x, theta, x_dot, theta_dot).
    r : float
        Voltage weight, > 0.

    Returns
    -------
    LQRDesign

    Examples
    --------
    >>> design = lqr_gain()
    >>> bool(np.all(design.closed_loop_eigenvalues.real < 0))
    True
    """
    if len(q_diag) != N_STATES or min(q_diag) <= 0:
        raise ValueError(f"q_diag must be {N_STATES} positive weights, got {q_diag}")
    if not r > 0:
        raise ValueError(f"r must be > 0, got {r}")
    A, B = linearise(params or PendulumParams())
    Q = np.diag(np.asarray(q_diag, dtype=float))
    R = np.array([[float(r)]])
    P = solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    eig = np.asarray(np.linalg.eigvals(A - B @ K), dtype=np.complex128)
    return LQRDesign(K=K.reshape(-1), P=P, A=A, B=B, Q=Q, R=R, closed_loop_eigenvalues=eig)
