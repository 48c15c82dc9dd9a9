"""Classical adaptive control in continuous time: MRAC (MIT rule, Lyapunov rule) and L1 adaptive control.

Both controllers are immutable designs with a ``simulate`` method that integrates the plant and the
controller together (the adaptation law is part of the closed-loop ODE) with the classical fixed-step
Runge-Kutta scheme (RK4, step ``dt``), and returns an :class:`AdaptiveResponse` of time series.
A pure input delay ``input_delay`` (rounded to a whole number of steps) can be put between the
controller and the plant; the delayed input is interpolated linearly at the RK4 half steps.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .._frozen import Frozen, view
from .._validate import as_choice, as_float, as_matrix, as_vector, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError

__all__ = ["AdaptiveResponse", "MRAC", "StateFeedbackMRAC", "L1AdaptiveController", "projection"]

FloatArray = NDArray[np.float64]
Signal = Callable[[float], Any]


@dataclass(frozen=True)
class AdaptiveResponse:
    """Time series of one adaptive closed-loop simulation (time first, ``T = steps + 1`` samples).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Time in seconds.
    x : ndarray, shape (T, n)
        Plant state (for MRAC the output ``y``, n = 1).
    x_model : ndarray, shape (T, n)
        Reference-model state ``y_m`` (MRAC) or state-predictor state ``x_hat`` (L1).
    u : ndarray, shape (T,)
        Control signal computed by the controller (before any input delay).
    theta : ndarray, shape (T, n_params)
        Adapted parameters.
    r : ndarray, shape (T,)
        The command.
    lyapunov : ndarray, shape (T,) or None
        The Lyapunov function of the adaptation law along the run, where one is defined
        (MRAC with the Lyapunov rule, L1 with constant theta and no delay); None otherwise.
    """

    t: FloatArray
    x: FloatArray
    x_model: FloatArray
    u: FloatArray
    theta: FloatArray
    r: FloatArray
    lyapunov: FloatArray | None = None

    @property
    def error(self) -> FloatArray:
        """``x - x_model``, shape (T, n): tracking error (MRAC) or minus the prediction error (L1)."""
        return self.x - self.x_model

    def __repr__(self) -> str:
        return (f"AdaptiveResponse(T={self.t.size}, n={self.x.shape[1]}, n_params={self.theta.shape[1]}, "
                f"max|error|={np.abs(self.error).max():.4g})")


def _signal(value: Any, name: str, owner: str) -> Signal:
    if callable(value):
        return value
    level = as_float(value, name, owner=owner)
    return lambda t: level


def _grid(t_final: Any, dt: Any, input_delay: Any, owner: str) -> tuple[int, float, int]:
    tf = as_float(t_final, "t_final", owner=owner, minimum=0.0, strict=True)
    h = as_float(dt, "dt", owner=owner, minimum=0.0, strict=True)
    delay = as_float(input_delay, "input_delay", owner=owner, minimum=0.0)
    steps = int(round(tf / h))
    if steps < 1:
        raise InvalidParameterError(f"t_final={tf} of {owner} is shorter than one step dt={h}.")
    return steps, h, int(round(delay / h))


def _rk4(derivative: Callable[[float, FloatArray, float, float], FloatArray],
         control: Callable[[FloatArray, float], float], z0: FloatArray, command: Signal, steps: int,
         dt: float, delay_steps: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Integrate ``z' = derivative(t, z, u_plant, r)`` with ``u = control(z, r)`` by RK4.

    Without delay the plant sees ``control`` evaluated at every RK4 stage; with ``d`` steps of
    delay it sees the stored controller outputs ``d`` steps back (linear interpolation at half steps).
    """
    Z = np.empty((steps + 1, z0.size))
    U = np.empty(steps + 1)
    R = np.empty(steps + 1)
    Z[0] = z0

    def past(j: int) -> float:  # the plant input is zero before t = 0
        return float(U[j]) if j >= 0 else 0.0

    for k in range(steps + 1):
        t = k * dt
        z = Z[k]
        r0 = float(command(t))
        R[k] = r0
        U[k] = control(z, r0)
        if k == steps:
            break
        rh, r1 = float(command(t + 0.5 * dt)), float(command(t + dt))
        if delay_steps == 0:
            k1 = derivative(t, z, float(U[k]), r0)
            z2 = z + 0.5 * dt * k1
            k2 = derivative(t + 0.5 * dt, z2, control(z2, rh), rh)
            z3 = z + 0.5 * dt * k2
            k3 = derivative(t + 0.5 * dt, z3, control(z3, rh), rh)
            z4 = z + dt * k3
            k4 = derivative(t + dt, z4, control(z4, r1), r1)
        else:
            u0, u1 = past(k - delay_steps), past(k - delay_steps + 1)
            uh = 0.5 * (u0 + u1)
            k1 = derivative(t, z, u0, r0)
            k2 = derivative(t + 0.5 * dt, z + 0.5 * dt * k1, uh, rh)
            k3 = derivative(t + 0.5 * dt, z + 0.5 * dt * k2, uh, rh)
            k4 = derivative(t + dt, z + dt * k3, u1, r1)
        Z[k + 1] = z + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        if not np.abs(Z[k + 1]).max() <= 1e12:  # also catches NaN
            Z[k + 1:] = np.inf  # diverged: report it as +inf, never as NaN
            U[k + 1:] = np.inf
            R[k + 1:] = [float(command((j) * dt)) for j in range(k + 1, steps + 1)]
            break
    t_grid: FloatArray = np.arange(steps + 1, dtype=np.float64) * dt
    return t_grid, Z, U, R


class MRAC(Frozen):
    """Model-reference adaptive control of a first-order plant, with the MIT rule or the Lyapunov rule.

    Plant ``dy/dt = -a y + b u`` (``a``, ``b`` unknown to the controller, ``b > 0`` assumed by the
    Lyapunov rule); reference model ``dy_m/dt = -a_m y_m + b_m u_c``; control law
    ``u = theta_1 u_c - theta_2 y``. Perfect model following needs
    ``theta_1 = b_m / b``, ``theta_2 = (a_m - a) / b``. With ``e = y - y_m``:

    - ``rule="mit"`` (gradient of ``e^2 / 2`` with the sensitivities approximated by filtering through
      the reference model's pole): ``dtheta_1/dt = -gamma e [a_m / (p + a_m)] u_c``,
      ``dtheta_2/dt = gamma e [a_m / (p + a_m)] y``;
    - ``rule="lyapunov"``: ``dtheta_1/dt = -gamma e u_c``, ``dtheta_2/dt = gamma e y``, for which
      ``V = e^2/2 + ((b theta_2 + a - a_m)^2 + (b theta_1 - b_m)^2) / (2 b gamma)`` has
      ``dV/dt = -a_m e^2 <= 0``.

    Parameters
    ----------
    a_m : float
        Reference-model pole (1/s), > 0.
    b_m : float
        Reference-model gain (1/s); the DC gain is ``b_m / a_m``.
    gamma : float
        Adaptation gain, >= 0 (0 freezes the parameters: no adaptation).
    rule : {"lyapunov", "mit"}, default "lyapunov"
        The adaptation law.

    See Also
    --------
    L1AdaptiveController : fast adaptation decoupled from the control loop by a low-pass filter.
    """

    __slots__ = ("a_m", "b_m", "gamma", "rule")

    a_m: float
    b_m: float
    gamma: float
    rule: str
    _immutable = "{cls} is immutable; build a new one instead."
    _fields = ("a_m", "b_m", "gamma", "rule")

    @checked_keywords
    def __init__(self, a_m: float, b_m: float, gamma: float, *, rule: str = "lyapunov") -> None:
        owner = "MRAC"
        set_ = object.__setattr__
        set_(self, "a_m", as_float(a_m, "a_m", owner=owner, minimum=0.0, strict=True))
        set_(self, "b_m", as_float(b_m, "b_m", owner=owner))
        set_(self, "gamma", as_float(gamma, "gamma", owner=owner, minimum=0.0))
        set_(self, "rule", as_choice(rule, "rule", owner=owner, choices=("lyapunov", "mit")))

    def ideal_parameters(self, a: float, b: float) -> FloatArray:
        """``(theta_1, theta_2) = (b_m / b, (a_m - a) / b)`` for the plant ``dy/dt = -a y + b u``."""
        a_, b_ = as_float(a, "a", owner="MRAC"), as_float(b, "b", owner="MRAC")
        if b_ == 0.0:
            raise InvalidParameterError("The 'b' parameter of MRAC must be nonzero. Got 0.0 instead.")
        return np.array([self.b_m / b_, (self.a_m - a_) / b_])

    @checked_keywords
    def simulate(self, a: float, b: float, command: Any, t_final: float, *, dt: float = 1e-3,
                 theta0: Any = (0.0, 0.0), y0: float = 0.0, input_delay: float = 0.0) -> AdaptiveResponse:
        """Simulate the adaptive loop on the plant ``dy/dt = -a y + b u`` (RK4, fixed step).

        Parameters
        ----------
        a, b : float
            The true plant (unknown to the adaptation law; used only to integrate the plant and the
            Lyapunov function).
        command : float or callable
            ``u_c(t)``; a number is a constant command.
        t_final : float
            Duration (s).
        dt : float, default 1e-3
            RK4 step (s).
        theta0 : array_like, shape (2,), default (0, 0)
            Initial ``(theta_1, theta_2)``.
        y0 : float, default 0
            Initial plant output (the reference model starts at 0).
        input_delay : float, default 0
            Pure delay (s) between the controller and the plant, rounded to whole steps.

        Returns
        -------
        AdaptiveResponse
            ``x`` is ``y``, ``x_model`` is ``y_m``; ``lyapunov`` holds ``V`` for the Lyapunov rule.
            A diverged run is reported as ``inf`` from the step it blew up.
        """
        owner = "MRAC.simulate"
        a_, b_ = as_float(a, "a", owner=owner), as_float(b, "b", owner=owner)
        th0 = as_vector(theta0, "theta0", owner=owner, size=2, label="2")
        uc = _signal(command, "command", owner)
        steps, h, d = _grid(t_final, dt, input_delay, owner)
        am, bm, g, mit = self.a_m, self.b_m, self.gamma, self.rule == "mit"

        def control(z: FloatArray, r: float) -> float:
            return self.law(z[1:], z[:1], r)

        def derivative(t: float, z: FloatArray, u: float, r: float) -> FloatArray:
            out = np.empty(6)
            out[0] = -a_ * z[0] + b_ * u
            out[1:] = self.rate(z[1:], z[:1], r)
            return out

        y_init = as_float(y0, "y0", owner=owner)
        z0 = np.concatenate([[y_init], self.initial_state([y_init], th0)])
        t, Z, U, R = _rk4(derivative, control, z0, uc, steps, h, d)
        V = None
        if not mit and g > 0 and b_ > 0:
            e = Z[:, 0] - Z[:, 1]
            V = 0.5 * e**2 + ((b_ * Z[:, 3] + a_ - am) ** 2 + (b_ * Z[:, 2] - bm) ** 2) / (2.0 * b_ * g)
        return AdaptiveResponse(t, Z[:, :1], Z[:, 1:2], U, Z[:, 2:4], R, V)

    # The controller as an ODE driven by the measured plant state, for sampled-data use
    # (recede.sim.SampledController) and for simulate above. z = (y_m, theta_1, theta_2, the two
    # MIT-rule sensitivity filters).
    nx = 1

    def initial_state(self, x0: Any, theta0: Any = None) -> FloatArray:
        """Controller state at t = 0: reference model at 0, ``theta0`` (zeros), filters at (0, y0)."""
        th0 = np.zeros(2) if theta0 is None else as_vector(theta0, "theta0", owner="MRAC", size=2, label="2")
        y0 = as_vector(x0, "x0", owner="MRAC", size=1, label="1")[0]
        return np.array([0.0, th0[0], th0[1], 0.0, y0])

    def law(self, z: FloatArray, x: FloatArray, r: float) -> float:
        """``u = theta_1 u_c - theta_2 y``."""
        return float(z[1] * r - z[2] * x[0])

    def rate(self, z: FloatArray, x: FloatArray, r: float) -> FloatArray:
        """``dz/dt`` for the measured output ``y = x[0]`` and the command ``r``."""
        y, am = float(x[0]), self.a_m
        e = y - z[0]
        out = np.empty(5)
        out[0] = -am * z[0] + self.b_m * r
        if self.rule == "mit":
            out[1] = -self.gamma * e * z[3]
            out[2] = self.gamma * e * z[4]
            out[3] = -am * z[3] + am * r
            out[4] = -am * z[4] + am * y
        else:
            out[1] = -self.gamma * e * r
            out[2] = self.gamma * e * y
            out[3] = out[4] = 0.0
        return out

    def __repr__(self) -> str:
        return f"MRAC(rule={self.rule!r}, a_m={self.a_m:g}, b_m={self.b_m:g}, gamma={self.gamma:g})"


def projection(theta: Any, y: Any, bound: float, epsilon: float = 0.1) -> FloatArray:
    """The smooth projection operator ``Proj(theta, y)`` onto the ball ``||theta|| <= bound``.

    With the convex ``f(theta) = ((1 + eps) ||theta||^2 - theta_max^2) / (eps theta_max^2)`` and
    ``theta_max = bound sqrt(1 + eps)``: ``f <= 0`` is the ball of radius ``bound`` (where the true
    parameter must lie) and ``f <= 1`` the ball of radius ``theta_max``, which the adapted parameter
    never leaves. ``Proj(theta, y) = y - f grad f (grad f' y) / ||grad f||^2`` when ``f > 0`` and
    ``grad f' y > 0``, else ``y``.

    Parameters
    ----------
    theta : array_like, shape (p,)
        Current parameter estimate.
    y : array_like, shape (p,)
        The unprojected update direction.
    bound : float
        Radius of the ball known to hold the true parameter, > 0.
    epsilon : float, default 0.1
        Width of the boundary layer, > 0.

    Returns
    -------
    ndarray, shape (p,)
    """
    th = np.asarray(theta, dtype=np.float64)
    yv = np.asarray(y, dtype=np.float64)
    tmax2 = bound**2 * (1.0 + epsilon)
    f = ((1.0 + epsilon) * (th @ th) - tmax2) / (epsilon * tmax2)
    grad = 2.0 * (1.0 + epsilon) * th / (epsilon * tmax2)
    slope = float(grad @ yv)
    if f > 0.0 and slope > 0.0:
        out: FloatArray = yv - grad * (slope * f / float(grad @ grad))
        return out
    return yv


class L1AdaptiveController(Frozen):
    """L1 adaptive state-feedback control with a state predictor, projection adaptation and a low-pass filter.

    Plant ``dx/dt = A_m x + b (u + theta' x)`` with ``A_m`` Hurwitz (the desired closed loop),
    ``theta`` unknown with ``||theta|| <= theta_bound``, output ``y = c' x``. The controller:

    - state predictor ``dx_hat/dt = A_m x_hat + b (u + theta_hat' x)``, ``x_hat(0) = x(0)``;
    - adaptation ``dtheta_hat/dt = Gamma Proj(theta_hat, -(x_tilde' P b) x)`` with
      ``x_tilde = x_hat - x`` and ``A_m' P + P A_m = -I`` (see :func:`projection`);
    - control ``u = C(s) (k_g r - theta_hat' x)`` with ``C(s) = omega / (s + omega)`` and
      ``k_g = -1 / (c' A_m^{-1} b)`` (unit DC gain from ``r`` to ``y``).

    For constant ``theta`` the prediction error obeys the a priori bound
    ``||x_tilde||_inf <= theta_tilde_max / sqrt(lambda_min(P) Gamma)`` (:meth:`error_bound`), so it
    shrinks as ``1/sqrt(Gamma)``, while the filter keeps the control signal within its bandwidth.

    Parameters
    ----------
    A_m : array_like, shape (n, n)
        Desired (Hurwitz) state matrix.
    b : array_like, shape (n,)
        Input vector.
    adaptation_rate : float
        ``Gamma`` > 0.
    bandwidth : float
        Filter bandwidth ``omega`` (rad/s) > 0.
    theta_bound : float
        Radius of the ball holding the true ``theta``, > 0.
    c : array_like, shape (n,), optional
        Output vector; the first state when omitted.
    epsilon : float, default 0.1
        Projection boundary layer.

    Raises
    ------
    InvalidParameterError
        ``A_m`` not Hurwitz, ``c' A_m^{-1} b = 0``, a non-positive rate, bandwidth or bound.
    DimensionError
        Mismatched shapes.
    """

    __slots__ = ("A_m", "b", "c", "adaptation_rate", "bandwidth", "theta_bound", "epsilon", "P", "k_g")

    A_m: FloatArray
    b: FloatArray
    c: FloatArray
    adaptation_rate: float
    bandwidth: float
    theta_bound: float
    epsilon: float
    P: FloatArray
    k_g: float
    _immutable = "{cls} is immutable; build a new one instead."
    _fields = ("A_m", "b", "adaptation_rate", "bandwidth", "theta_bound", "c", "epsilon")

    @checked_keywords
    def __init__(self, A_m: Any, b: Any, *, adaptation_rate: float, bandwidth: float, theta_bound: float,
                 c: Any = None, epsilon: float = 0.1) -> None:
        owner = "L1AdaptiveController"
        A = as_matrix(A_m, "A_m", owner=owner)
        n = A.shape[0]
        if A.shape != (n, n):
            raise DimensionError(f"A_m of {owner} must be square; got shape {A.shape}.")
        eig = np.linalg.eigvals(A)
        if np.max(eig.real) >= 0:
            raise InvalidParameterError(
                f"A_m of {owner} must be Hurwitz (all eigenvalues with negative real part); got eigenvalues "
                f"{describe(eig)}.")
        bv = as_vector(b, "b", owner=owner, size=n, label="n")
        cv = np.eye(n)[0] if c is None else as_vector(c, "c", owner=owner, size=n, label="n")
        dc = float(cv @ np.linalg.solve(A, bv))
        if abs(dc) < 1e-12:
            raise InvalidParameterError(f"c' A_m^-1 b of {owner} is zero: no static gain k_g can track r.")
        P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(n))
        set_ = object.__setattr__
        for key, value in (("A_m", A), ("b", bv), ("c", cv), ("P", 0.5 * (P + P.T))):
            value = np.array(value)
            value.flags.writeable = False
            set_(self, key, value)
        rate = as_float(adaptation_rate, "adaptation_rate", owner=owner, minimum=0.0, strict=True)
        set_(self, "adaptation_rate", rate)
        set_(self, "bandwidth", as_float(bandwidth, "bandwidth", owner=owner, minimum=0.0, strict=True))
        set_(self, "theta_bound", as_float(theta_bound, "theta_bound", owner=owner, minimum=0.0, strict=True))
        set_(self, "epsilon", as_float(epsilon, "epsilon", owner=owner, minimum=0.0, strict=True))
        set_(self, "k_g", -1.0 / dc)

    @property
    def n(self) -> int:
        """State dimension."""
        return int(self.A_m.shape[0])

    def error_bound(self) -> float:
        """A priori bound on ``||x_hat - x||`` for constant theta.

        ``(1 + sqrt(1 + eps)) theta_bound / sqrt(lambda_min(P) Gamma)``: ``V = x_tilde' P x_tilde +
        ||theta_tilde||^2 / Gamma`` does not increase, starts at ``||theta_tilde(0)||^2 / Gamma`` and the
        projection keeps ``||theta_tilde|| <= (1 + sqrt(1 + eps)) theta_bound``.
        """
        tilde = self.theta_bound * (1.0 + np.sqrt(1.0 + self.epsilon))
        return float(tilde / np.sqrt(np.linalg.eigvalsh(self.P).min() * self.adaptation_rate))

    @checked_keywords
    def simulate(self, theta: Any, command: Any, t_final: float, *, dt: float = 1e-3, x0: Any = None,
                 theta0: Any = None, input_delay: float = 0.0) -> AdaptiveResponse:
        """Simulate the L1 loop on ``dx/dt = A_m x + b (u(t - delay) + theta(t)' x)`` (RK4, fixed step).

        Parameters
        ----------
        theta : array_like, shape (n,), or callable
            The true parameter (constant) or ``theta(t)``.
        command : float or callable
            The reference ``r(t)``.
        t_final : float
            Duration (s).
        dt : float, default 1e-3
            RK4 step (s); keep ``dt sqrt(Gamma) max|x|`` well below 1.
        x0 : array_like, shape (n,), optional
            Initial state (zeros); the predictor starts there too.
        theta0 : array_like, shape (n,), optional
            Initial estimate (zeros).
        input_delay : float, default 0
            Pure delay (s) between the filter output and the plant, rounded to whole steps.

        Returns
        -------
        AdaptiveResponse
            ``x_model`` is the predictor state ``x_hat``; ``lyapunov`` is
            ``x_tilde' P x_tilde + ||theta_hat - theta||^2 / Gamma`` for constant theta and no delay.
        """
        t, Z, U, R, th_true, d = _state_feedback_loop(self, self.A_m, self.b, "L1AdaptiveController.simulate", theta,
                                                      command, t_final, dt, x0, theta0, input_delay)
        n, P, G = self.n, self.P, self.adaptation_rate
        V = None
        if th_true is not None and d == 0:
            xt = Z[:, n:2 * n] - Z[:, :n]
            V = np.einsum("ti,ij,tj->t", xt, P, xt) + np.sum((Z[:, 2 * n:3 * n] - th_true) ** 2, axis=1) / G
        return AdaptiveResponse(t, Z[:, :n], Z[:, n:2 * n], U, Z[:, 2 * n:3 * n], R, V)

    # The controller as an ODE driven by the measured plant state (see MRAC): z = (x_hat, theta_hat, u).
    nx: int = view("n", "Plant state dimension (what the controller measures).")

    def initial_state(self, x0: Any, theta0: Any = None) -> FloatArray:
        """Controller state at t = 0: the predictor at ``x0``, ``theta0`` (zeros), the filter at 0."""
        owner, n = "L1AdaptiveController", self.n
        x_init = as_vector(x0, "x0", owner=owner, size=n, label="n")
        th = np.zeros(n) if theta0 is None else as_vector(theta0, "theta0", owner=owner, size=n, label="n")
        return np.concatenate([x_init, th, [0.0]])

    def law(self, z: FloatArray, x: FloatArray, r: float) -> float:
        """The filter output: ``u = z[-1]``."""
        return float(z[-1])

    def rate(self, z: FloatArray, x: FloatArray, r: float) -> FloatArray:
        """``dz/dt`` for the measured state ``x`` and the reference ``r``."""
        n, A, bv = self.n, self.A_m, self.b
        xh, th, u = z[:n], z[n:2 * n], z[2 * n]
        out = np.empty(2 * n + 1)
        out[:n] = A @ xh + bv * (u + th @ x)
        out[n:2 * n] = self.adaptation_rate * projection(
            th, -float((xh - x) @ (self.P @ bv)) * x, self.theta_bound, self.epsilon)
        out[2 * n] = self.bandwidth * (self.k_g * r - th @ x - u)
        return out

    def __repr__(self) -> str:
        return (f"L1AdaptiveController(n={self.n}, adaptation_rate={self.adaptation_rate:g}, "
                f"bandwidth={self.bandwidth:g}, theta_bound={self.theta_bound:g})")


class StateFeedbackMRAC(Frozen):
    """Direct state-feedback MRAC with projection for ``dx/dt = A_m x + b (u + theta' x)``: L1's MRAC counterpart.

    Reference model ``dx_m/dt = A_m x_m + b k_g r``; control ``u = k_g r - theta_hat' x``;
    adaptation ``dtheta_hat/dt = Gamma Proj(theta_hat, (e' P b) x)`` with ``e = x - x_m`` and
    ``A_m' P + P A_m = -I``, so that ``V = e' P e + ||theta_hat - theta||^2 / Gamma`` does not increase
    (constant theta, no delay). The same plant, ``k_g`` and projection as :class:`L1AdaptiveController`,
    without the predictor's decoupling and the low-pass filter.

    Parameters
    ----------
    A_m : array_like, shape (n, n)
        Reference-model (Hurwitz) state matrix.
    b : array_like, shape (n,)
        Input vector.
    adaptation_rate : float
        ``Gamma`` > 0.
    theta_bound : float
        Radius of the ball holding the true ``theta``, > 0.
    c : array_like, shape (n,), optional
        Output vector (first state when omitted), used for ``k_g = -1 / (c' A_m^-1 b)``.
    epsilon : float, default 0.1
        Projection boundary layer.
    """

    __slots__ = ("_design",)

    _design: L1AdaptiveController
    _immutable = "{cls} is immutable; build a new one instead."

    def __init__(self, A_m: Any, b: Any, *, adaptation_rate: float, theta_bound: float, c: Any = None,
                 epsilon: float = 0.1) -> None:
        design = L1AdaptiveController(A_m, b, adaptation_rate=adaptation_rate, bandwidth=1.0,
                                      theta_bound=theta_bound, c=c, epsilon=epsilon)
        object.__setattr__(self, "_design", design)

    adaptation_rate: float = view("_design.adaptation_rate", "``Gamma``.")
    P: FloatArray = view("_design.P", "Solution of ``A_m' P + P A_m = -I``.")
    k_g: float = view("_design.k_g", "Feedforward gain ``-1 / (c' A_m^-1 b)``.")

    @checked_keywords
    def simulate(self, theta: Any, command: Any, t_final: float, *, dt: float = 1e-3, x0: Any = None,
                 theta0: Any = None, input_delay: float = 0.0) -> AdaptiveResponse:
        """Simulate the loop on ``dx/dt = A_m x + b (u(t - delay) + theta(t)' x)`` (RK4, fixed step).

        Parameters
        ----------
        theta, command, t_final, dt, theta0, input_delay : see L1AdaptiveController.simulate
            As in :meth:`L1AdaptiveController.simulate`.
        x0 : array_like, shape (n,), optional
            Initial plant state (zeros); the reference model starts at zero.

        Returns
        -------
        AdaptiveResponse
            ``x_model`` is the reference-model state ``x_m``; ``lyapunov`` is ``V`` for constant theta
            and no delay.
        """
        des = self._design
        t, Z, U, R, th_true, d = _state_feedback_loop(self, des.A_m, des.b, "StateFeedbackMRAC.simulate", theta,
                                                      command, t_final, dt, x0, theta0, input_delay)
        n = des.n
        V = None
        if th_true is not None and d == 0:
            e = Z[:, :n] - Z[:, n:2 * n]
            V = np.einsum("ti,ij,tj->t", e, des.P, e) + np.sum((Z[:, 2 * n:] - th_true) ** 2, axis=1) / des.adaptation_rate
        return AdaptiveResponse(t, Z[:, :n], Z[:, n:2 * n], U, Z[:, 2 * n:], R, V)

    # The controller as an ODE driven by the measured plant state (see MRAC): z = (x_m, theta_hat).
    nx: int = view("_design.n", "Plant state dimension (what the controller measures).")

    def initial_state(self, x0: Any, theta0: Any = None) -> FloatArray:
        """Controller state at t = 0: the reference model at 0 and ``theta0`` (zeros)."""
        owner, n = "StateFeedbackMRAC", self._design.n
        as_vector(x0, "x0", owner=owner, size=n, label="n")
        th = np.zeros(n) if theta0 is None else as_vector(theta0, "theta0", owner=owner, size=n, label="n")
        return np.concatenate([np.zeros(n), th])

    def law(self, z: FloatArray, x: FloatArray, r: float) -> float:
        """``u = k_g r - theta_hat' x``."""
        n = self._design.n
        return float(self.k_g * r - z[n:] @ x)

    def rate(self, z: FloatArray, x: FloatArray, r: float) -> FloatArray:
        """``dz/dt`` for the measured state ``x`` and the reference ``r``."""
        des = self._design
        n = des.n
        xm, th = z[:n], z[n:]
        out = np.empty(2 * n)
        out[:n] = des.A_m @ xm + des.b * (des.k_g * r)
        out[n:] = des.adaptation_rate * projection(th, float((x - xm) @ (des.P @ des.b)) * x,
                                                   des.theta_bound, des.epsilon)
        return out

    def __repr__(self) -> str:
        return f"StateFeedbackMRAC(n={self._design.n}, adaptation_rate={self.adaptation_rate:g})"


def _state_feedback_loop(ctrl: Any, A: FloatArray, bv: FloatArray, owner: str, theta: Any, command: Any, t_final: Any, dt: Any, x0: Any, theta0: Any,
                         input_delay: Any) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray | None,
                                                    int]:
    """RK4 of ``dx/dt = A x + bv (u + theta(t)' x)`` under a state-feedback design's ODE (L1 or its MRAC).

    Returns ``(t, Z, U, R, theta_true, delay_steps)`` with ``Z = [x, controller state]``; ``theta_true`` is
    None when theta is a function of time.
    """
    n = A.shape[0]
    constant = not callable(theta)
    th_true = as_vector(theta, "theta", owner=owner, size=n, label="n") if constant else None
    theta_of: Callable[[float], Any] = (lambda t: th_true) if constant else theta
    x_init = np.zeros(n) if x0 is None else as_vector(x0, "x0", owner=owner, size=n, label="n")
    th_init = np.zeros(n) if theta0 is None else as_vector(theta0, "theta0", owner=owner, size=n, label="n")
    r_of = _signal(command, "command", owner)
    steps, h, d = _grid(t_final, dt, input_delay, owner)

    def control(z: FloatArray, r: float) -> float:
        return float(ctrl.law(z[n:], z[:n], r))

    def derivative(t: float, z: FloatArray, u_plant: float, r: float) -> FloatArray:
        x = z[:n]
        out = np.empty(z.size)
        out[:n] = A @ x + bv * (u_plant + np.asarray(theta_of(t), dtype=np.float64) @ x)
        out[n:] = ctrl.rate(z[n:], x, r)
        return out

    z0 = np.concatenate([x_init, ctrl.initial_state(x_init, th_init)])
    t, Z, U, R = _rk4(derivative, control, z0, r_of, steps, h, d)
    return t, Z, U, R, th_true, d
