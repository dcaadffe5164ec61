"""Cart-pole with a DC motor and track friction (thesis eqs. 3.18-3.23, Table 3.3).

State (all SI), in this fixed order (:class:`State`, never bare indices)::

    x          cart position                       [m]
    theta      pendulum angle from the upward vertical, positive towards +x [rad]
    x_dot      cart velocity                       [m/s]
    theta_dot  pendulum angular velocity           [rad/s]

Input: the motor voltage ``V`` [V]. Measurements (Table 3.2): ``theta``,
``x``, ``V``.

Equations of motion (Hamilton's principle; pendulum a uniform rod whose
centre of mass is ``l`` from the pivot, so its moment of inertia about the
pivot is ``4/3 m l^2``)::

    (M + m) xdd - m l sin(theta) theta_dot^2 + m l cos(theta) thetadd = F_applied + F_fric   (3.18)
    m l cos(theta) xdd - m g l sin(theta) + 4/3 m l^2 thetadd = 0                            (3.19)
    F_applied = alpha V - beta x_dot     (motor force with back-EMF loss)                   (3.21)
    F_N = (m + M) g                      (normal force on the track)                         (3.22)

Eliminating ``thetadd`` with eq. 3.19, ``thetadd = 3/(4 l) (g sin(theta) - cos(theta) xdd)``,
and putting it into eq. 3.18 gives the cart acceleration::

    xdd (M + m - 3/4 m cos^2 theta) = F_applied + F_fric + m l sin(theta) theta_dot^2
                                      - 3/4 m g sin(theta) cos(theta)

The right-hand side without ``F_fric`` is the *drive force*: the force that
friction must cancel to keep the cart at rest (:func:`drive_force`, used by
the static friction of eq. 3.23). The effective mass on the left is always
positive (``>= M + m/4``).

Friction (eqs. 3.20, 3.23) is discontinuous at ``x_dot = 0``. The simulator
(:func:`simulate`) integrates it as a hybrid system: in each *mode* (sliding
forwards, sliding backwards, stuck, breaking away) the right-hand side is
smooth, and solver events end the segment where the mode changes (the edge
of the Karnopp stick band ``|x_dot| < band``, the break-away limit ``|F_drive|
= mu_s F_N``) or where the time-varying coefficients of eqs. 3.26-3.27 switch.
Entering the stuck mode sets ``x_dot`` to exactly 0 (the cart is at rest;
the jump is below ``band``), and while stuck ``xdd = 0``. Each segment is
integrated with SciPy's implicit Radau IIA method (stiff, like MATLAB's
ode23tb used in the thesis) with ``max_step`` = the sample period, so that no
event hides inside one step.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt
from scipy.integrate import solve_ivp

from .friction import (
    DEFAULT_STICK_BAND,
    FrictionCoefficients,
    FrictionSchedule,
    constant_coefficients,
)

FloatArray = npt.NDArray[np.float64]

#: Names of the state variables, in the order of every state array.
STATE_NAMES: tuple[str, ...] = ("x", "theta", "x_dot", "theta_dot")
STATE_UNITS: dict[str, str] = {"x": "m", "theta": "rad", "x_dot": "m/s", "theta_dot": "rad/s"}
N_STATES = len(STATE_NAMES)
X, THETA, X_DOT, THETA_DOT = range(N_STATES)  # positions in a state array


class State(NamedTuple):
    """One cart-pole state (SI units)."""

    x: float  # cart position [m]
    theta: float  # pendulum angle from upright, positive towards +x [rad]
    x_dot: float  # cart velocity [m/s]
    theta_dot: float  # pendulum angular velocity [rad/s]

    def as_array(self) -> FloatArray:
        """The state as a float array in :data:`STATE_NAMES` order."""
        return np.array(self, dtype=float)


@dataclass(frozen=True)
class PendulumParams:
    """System parameters, Table 3.3 (Campbell, Crawford and Morris 2008, Tables 1-2).

    Parameters
    ----------
    M : float
        Mass of the cart [kg].
    m : float
        Mass of the pendulum [kg].
    l : float
        Distance from the pivot to the pendulum's centre of mass [m].
    g : float
        Gravitational acceleration [m/s^2].
    alpha : float
        Voltage-to-force factor of the motor [N/V].
    beta : float
        Back-EMF ("electrical resistance") force factor [N s/m].
    epsilon : float
        Viscous friction coefficient [N s/m].
    v_s : float
        Stribeck velocity [m/s].
    gamma : float
        Stribeck form factor.

    Examples
    --------
    >>> round(PendulumParams().normal_force, 4)
    10.045
    """

    M: float = 0.815
    m: float = 0.210
    l: float = 0.305  # noqa: E741 - the thesis's symbol
    g: float = 9.8
    alpha: float = 1.719
    beta: float = 7.682
    epsilon: float = 3.0
    v_s: float = 0.105
    gamma: float = 2.0

    def __post_init__(self) -> None:
        for name in ("M", "m", "l", "g", "v_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"pendulum parameter {name} must be > 0, got {getattr(self, name)}")

    @property
    def normal_force(self) -> float:
        """``F_N = (m + M) g`` [N], eq. 3.22."""
        return (self.m + self.M) * self.g


def applied_force(voltage: float, x_dot: float, p: PendulumParams) -> float:
    """Motor force on the cart [N], eq. 3.21: ``alpha V - beta x_dot``."""
    return p.alpha * voltage - p.beta * x_dot


def effective_mass(theta: float, p: PendulumParams) -> float:
    """``M + m - 3/4 m cos^2(theta)`` [kg]: the cart's inertia with the pendulum attached."""
    return p.M + p.m - 0.75 * p.m * math.cos(theta) ** 2


def drive_force(state: FloatArray, voltage: float, p: PendulumParams) -> float:
    """Non-friction force that accelerates the cart [N] (see the module docstring).

    ``F_applied + m l sin(theta) theta_dot^2 - 3/4 m g sin(theta) cos(theta)``:
    motor force plus the pendulum's reaction on the cart.
    """
    s, c = math.sin(state[THETA]), math.cos(state[THETA])
    return (
        applied_force(voltage, state[X_DOT], p)
        + p.m * p.l * s * state[THETA_DOT] ** 2
        - 0.75 * p.m * p.g * s * c
    )


def accelerations(state: FloatArray, voltage: float, friction: float, p: PendulumParams) -> tuple[float, float]:
    """``(xdd [m/s^2], thetadd [rad/s^2])`` from eqs. 3.18-3.19 for a given friction force [N]."""
    theta = state[THETA]
    x_dd = (drive_force(state, voltage, p) + friction) / effective_mass(theta, p)
    theta_dd = 0.75 / p.l * (p.g * math.sin(theta) - math.cos(theta) * x_dd)
    return x_dd, theta_dd


def derivatives(state: FloatArray, voltage: float, friction: float, p: PendulumParams) -> FloatArray:
    """Time derivative of the state for a given voltage [V] and friction force [N]."""
    x_dd, theta_dd = accelerations(state, voltage, friction, p)
    return np.array([state[X_DOT], state[THETA_DOT], x_dd, theta_dd])


def linearise(p: PendulumParams) -> tuple[FloatArray, FloatArray]:
    """``(A, B)`` of ``d state/dt = A state + B V`` about the upright rest state, without friction.

    With ``cos(theta) ~ 1``, ``sin(theta) ~ theta`` and ``theta_dot^2 ~ 0``,
    ``m0 = M + m/4`` (the effective mass at ``theta = 0``)::

        xdd     = (alpha V - beta x_dot - 3/4 m g theta) / m0
        thetadd = 3/(4 l) (g theta - xdd)

    Friction is left out: it is not differentiable at rest, and it is the
    unmodelled disturbance the controller has to live with (the point of
    Campbell et al. 2008). The motor's back-EMF term ``-beta x_dot`` is in.

    Examples
    --------
    >>> A, B = linearise(PendulumParams())
    >>> A.shape, B.shape
    ((4, 4), (4, 1))
    """
    m0 = p.M + 0.25 * p.m
    k = 0.75 / p.l
    A = np.zeros((N_STATES, N_STATES))
    B = np.zeros((N_STATES, 1))
    A[X, X_DOT] = 1.0
    A[THETA, THETA_DOT] = 1.0
    # xdd row
    A[X_DOT, THETA] = -0.75 * p.m * p.g / m0
    A[X_DOT, X_DOT] = -p.beta / m0
    B[X_DOT, 0] = p.alpha / m0
    # thetadd row = k (g theta - xdd)
    A[THETA_DOT, THETA] = k * (p.g - A[X_DOT, THETA])
    A[THETA_DOT, X_DOT] = -k * A[X_DOT, X_DOT]
    B[THETA_DOT, 0] = -k * B[X_DOT, 0]
    return A, B


class Mode(enum.IntEnum):
    """Friction regime of a simulation segment."""

    SLIDE_BACKWARD = -1  # x_dot <= -band: eq. 3.20 with sgn = -1
    STUCK = 0  # |x_dot| < band, |F_drive| < mu_s F_N: eq. 3.23 first case, cart at rest
    SLIDE_FORWARD = 1  # x_dot >= band: eq. 3.20 with sgn = +1
    BREAK_BACKWARD = -2  # |x_dot| < band, F_drive <= -mu_s F_N: eq. 3.23 second case
    BREAK_FORWARD = 2  # |x_dot| < band, F_drive >= mu_s F_N


class SimulationError(RuntimeError):
    """The solver failed or the hybrid friction model did not settle into a mode."""


@dataclass
class Trajectory:
    """A simulated data set: samples at ``t`` of the state, voltage and forces.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    states : ndarray, shape (n, 4)
        ``x, theta, x_dot, theta_dot`` (:data:`STATE_NAMES`) [m, rad, m/s, rad/s].
    voltage : ndarray, shape (n,)
        Motor voltage ``V`` [V].
    applied_force : ndarray, shape (n,)
        ``alpha V - beta x_dot`` [N], eq. 3.21.
    friction : ndarray, shape (n,)
        Friction force on the cart [N]: the label the estimators learn.
    mode : ndarray of int, shape (n,)
        :class:`Mode` at each sample.
    mu_c, mu_s : ndarray, shape (n,)
        Coefficients in force at each sample.
    initial_state : State
        Where the run started.
    schedule : str
        Name of the friction schedule.
    n_segments : int
        Number of smooth segments the solver integrated.
    """

    t: FloatArray
    states: FloatArray
    voltage: FloatArray
    applied_force: FloatArray
    friction: FloatArray
    mode: npt.NDArray[np.int64]
    mu_c: FloatArray
    mu_s: FloatArray
    initial_state: State
    schedule: str
    n_segments: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    def column(self, name: str) -> FloatArray:
        """A state variable by name (``"x"``, ``"theta"``, ...)."""
        if name not in STATE_NAMES:
            raise KeyError(f"unknown state variable {name!r}; known: {', '.join(STATE_NAMES)}")
        return self.states[:, STATE_NAMES.index(name)]


def _mode_friction(
    mode: Mode, state: FloatArray, voltage: float, mu: FrictionCoefficients, p: PendulumParams
) -> float:
    """Friction force [N] in ``mode`` (smooth in the state within a mode)."""
    f_n = p.normal_force
    if mode in (Mode.SLIDE_FORWARD, Mode.SLIDE_BACKWARD):
        # eq. 3.20 with the sign of the mode (the state stays on that side of the band)
        v = state[X_DOT]
        level = mu.mu_c + (mu.mu_s - mu.mu_c) * math.exp(-((abs(v) / p.v_s) ** p.gamma))
        return -level * f_n * int(mode) - p.epsilon * v
    if mode is Mode.STUCK:
        return -drive_force(state, voltage, p)
    return -mu.mu_s * f_n * (1.0 if mode is Mode.BREAK_FORWARD else -1.0)


def _band_mode(state: FloatArray, voltage: float, mu: FrictionCoefficients, p: PendulumParams) -> Mode:
    f = drive_force(state, voltage, p)
    limit = mu.mu_s * p.normal_force
    if abs(f) < limit:
        return Mode.STUCK
    return Mode.BREAK_FORWARD if f > 0 else Mode.BREAK_BACKWARD


def _classify(
    state: FloatArray, voltage: float, mu: FrictionCoefficients, p: PendulumParams, band: float
) -> Mode:
    v = state[X_DOT]
    if v >= band:
        return Mode.SLIDE_FORWARD
    if v <= -band:
        return Mode.SLIDE_BACKWARD
    return _band_mode(state, voltage, mu, p)


def sample_times(duration: float = 0.5, dt: float = 1e-3) -> FloatArray:
    """Sample times ``dt, 2 dt, ..., duration`` [s]: 500 samples for 0.5 s at 1 ms.

    The initial instant ``t = 0`` is not a sample, so a data set covers
    ``(0, 0.5]`` s with exactly ``duration / dt`` samples (Sec. 3.5: "500
    data points per data set").
    """
    n = int(round(duration / dt))
    if n < 1 or abs(n * dt - duration) > 1e-9:
        raise ValueError(f"duration {duration} s is not a whole number of {dt} s samples")
    return np.arange(1, n + 1, dtype=np.float64) * dt


def simulate(
    initial_state: State | FloatArray,
    gain: FloatArray,
    schedule: FrictionSchedule | None = None,
    params: PendulumParams | None = None,
    duration: float = 0.5,
    dt: float = 1e-3,
    band: float = DEFAULT_STICK_BAND,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_segments: int = 5000,
) -> Trajectory:
    """Simulate the LQR-controlled cart-pole with friction and sample it every ``dt``.

    Parameters
    ----------
    initial_state : State or array of 4
        ``x, theta, x_dot, theta_dot`` at ``t = 0``.
    gain : array, shape (4,) or (1, 4)
        State feedback ``V = -gain @ state`` [V per state unit]
        (:func:`roadsurface.pendulum.lqr.lqr_gain`).
    schedule : FrictionSchedule, optional
        Friction coefficients over time; default constant (eqs. 3.24-3.25).
    params : PendulumParams, optional
        Table 3.3 by default.
    duration, dt : float
        Length [s] and sample period [s]; samples at :func:`sample_times`.
    band : float
        Karnopp stick band half-width [m/s].
    rtol, atol : float
        Radau tolerances.
    max_segments : int
        Give up (:class:`SimulationError`) after this many mode switches.

    Returns
    -------
    Trajectory

    Examples
    --------
    >>> from roadsurface.pendulum.lqr import lqr_gain
    >>> traj = simulate(State(0.0, 0.05, 0.0, 0.0), lqr_gain().K)
    >>> traj.states.shape
    (500, 4)
    """
    p = params or PendulumParams()
    sched = schedule or constant_coefficients()
    k = np.asarray(gain, dtype=float).reshape(-1)
    if k.shape != (N_STATES,):
        raise ValueError(f"gain must have {N_STATES} entries (one per state), got shape {np.shape(gain)}")
    s0 = np.asarray(initial_state, dtype=float).reshape(-1)
    if s0.shape != (N_STATES,) or not np.all(np.isfinite(s0)):
        raise ValueError(f"initial state must be 4 finite numbers ({', '.join(STATE_NAMES)}), got {initial_state!r}")
    t_samples = sample_times(duration, dt)
    n = t_samples.size
    out_states = np.empty((n, N_STATES))
    out_mode = np.empty(n, dtype=np.int64)
    filled = np.zeros(n, dtype=bool)

    def voltage_of(state: FloatArray) -> float:
        return -float(k @ state)

    boundaries = [b for b in sched.breaks if 0.0 < b < duration] + [duration]
    t0 = 0.0
    state = s0.copy()
    segments = 0
    for t_stop in boundaries:
        mu = sched.at(t0)
        mode: Mode | None = None  # re-classify at the start and at each coefficient switch
        while t0 < t_stop - 1e-15:
            if mode is None:
                mode = _classify(state, voltage_of(state), mu, p, band)
            if mode is Mode.STUCK:
                state[X_DOT] = 0.0  # the cart is at rest
            segments += 1
            if segments > max_segments:
                raise SimulationError(
                    f"friction mode switched more than {max_segments} times before t = {t0:.6f} s "
                    f"(state {state.tolist()})"
                )

            def rhs(_t: float, y: FloatArray, mode: Mode = mode, mu: FrictionCoefficients = mu) -> FloatArray:
                v_in = voltage_of(y)
                d = derivatives(y, v_in, _mode_friction(mode, y, v_in, mu, p), p)
                if mode is Mode.STUCK:
                    d[X_DOT] = 0.0  # numerically exact rest: drive and friction cancel
                return d

            events, transitions = _mode_events(mode, mu, p, band, voltage_of)
            sol = solve_ivp(
                rhs, (t0, t_stop), state, method="Radau", dense_output=True, events=events,
                rtol=rtol, atol=atol, max_step=dt,
            )
            if sol.status < 0 or sol.sol is None:
                raise SimulationError(f"Radau failed at t = {sol.t[-1]:.6f} s: {sol.message}")
            t_end = float(sol.t[-1])
            final = t_end >= duration - 1e-12
            upper = (t_samples <= t_end + 1e-12) if final else (t_samples < t_end)
            sel = (t_samples >= t0 - 1e-12) & upper & ~filled
            if np.any(sel):
                out_states[sel] = sol.sol(t_samples[sel]).T
                out_mode[sel] = int(mode)
                filled |= sel
            state = np.asarray(sol.y[:, -1], dtype=float).copy()
            t0 = t_end
            if sol.status == 1:  # an event ended the segment: follow the transition table
                fired = [i for i, te in enumerate(sol.t_events or []) if len(te)]
                mode = transitions[fired[0]](state, voltage_of(state), mu)
        t0 = t_stop
    if not filled.all():
        raise SimulationError(f"{int((~filled).sum())} samples were not reached by the solver")
    if not np.all(np.isfinite(out_states)):
        raise SimulationError("the simulation diverged (non-finite state)")

    voltage = -out_states @ k
    applied = p.alpha * voltage - p.beta * out_states[:, X_DOT]
    mu_c, mu_s = sched.mu_arrays(t_samples)
    friction = np.empty(n)
    for i in range(n):
        coeffs = FrictionCoefficients(float(mu_c[i]), float(mu_s[i]))
        friction[i] = _mode_friction(Mode(int(out_mode[i])), out_states[i], float(voltage[i]), coeffs, p)
    return Trajectory(
        t=t_samples, states=out_states, voltage=voltage, applied_force=applied, friction=friction,
        mode=out_mode, mu_c=mu_c, mu_s=mu_s, initial_state=State(*(float(v) for v in s0)),
        schedule=sched.name, n_segments=segments,
    )


def _mode_events(
    mode: Mode, mu: FrictionCoefficients, p: PendulumParams, band: float, voltage_of: Any
) -> tuple[list[Any], list[Any]]:
    """Terminal events that end a segment in ``mode``, and for each the mode that follows.

    Transition table: sliding -> (band edge) -> stuck or breaking away, by
    the drive force; stuck -> (``|F_drive|`` reaches ``mu_s F_N``) -> breaking
    away in the drive's direction; breaking away -> (band edge) -> sliding
    that way, or -> (``|F_drive|`` falls below the limit) -> stuck.
    """
    limit = mu.mu_s * p.normal_force

    def make(fn: Any, direction: float) -> Any:
        fn.terminal = True
        fn.direction = direction
        return fn

    def to_band(y: FloatArray, v: float, m: FrictionCoefficients) -> Mode:
        return _band_mode(y, v, m, p)

    def to_break(y: FloatArray, v: float, m: FrictionCoefficients) -> Mode:
        return Mode.BREAK_FORWARD if drive_force(y, v, p) > 0 else Mode.BREAK_BACKWARD

    def excess(_t: float, y: FloatArray) -> float:
        return abs(drive_force(y, voltage_of(y), p)) - limit

    if mode is Mode.SLIDE_FORWARD:
        return [make(lambda _t, y: y[X_DOT] - band, -1.0)], [to_band]
    if mode is Mode.SLIDE_BACKWARD:
        return [make(lambda _t, y: y[X_DOT] + band, 1.0)], [to_band]
    if mode is Mode.STUCK:
        return [make(excess, 1.0)], [to_break]
    return (
        [make(lambda _t, y: y[X_DOT] - band, 1.0), make(lambda _t, y: y[X_DOT] + band, -1.0), make(excess, -1.0)],
        [lambda *_: Mode.SLIDE_FORWARD, lambda *_: Mode.SLIDE_BACKWARD, lambda *_: Mode.STUCK],
    )
