"""The notes' controller-matching example: an MPC that is a given PID whenever |u| <= 24 is not active.

Plant ``y(k) = 1.8 y(k-1) + 1.2 y(k-2) + u(k-1)`` (open-loop poles 2.318 and -0.518), input limit
``|u| <= 24``, and the notes' PID written on their state ``x(k) = [y(k-1), y(k-2), I(k-1), u(k-1)]``:

    u(k) = -(K_I I(k) + K_P y(k) + K_D / Ts (y(k) - y(k-1))),   I(k) = I(k-1) + Ts y(k),   Ts = 1,

with ``y(k) = 1.8 x1 + 1.2 x2 + x4`` predicted from the state, so that ``u(k) = K x(k)``.

What the notes' numbers give (checked in tests/examples/test_pid_matching.py):

* The printed gains ``K_I = 0.248, K_P = 0.752, K_D = 2.237`` read in this formula do not stabilise
  the printed plant: ``max |eig(A + B K)| = 2.66`` (also with Ts != 1 or y(k-1) in place of y(k)), so
  they cannot be matched (``match_controller`` refuses an unstable K).
* On this state every LQR gain lies in the row space of A, which is exactly the PID family above.
  The gain of the notes' printed ``P*`` (the N = 1 MPC law ``-(R* + B'P*B)^-1 B'P*A``, R* = 1) is the
  PID with ``K_I = 0.2486, K_P = 2.991, K_D = -1.119``, that is ``K_P + K_D = 2.989`` and ``-K_D / 2 =
  -1.1185`` of the printed gains to the printed digits. We therefore use ``MATCHED_PID_GAINS =
  (0.248, 2.989, -1.1185)`` as the stabilising PID the notes' weights were matched to.
* The printed ``Q*, R* = 1`` as LQR weights give a different gain (``K_I`` entry 0.294 instead of
  0.248) and ``P*`` is not their Riccati solution (``P*_11 = 422.7`` against 315.9); the printed
  numbers do not reproduce the PID as an LQR / long-horizon MPC. :func:`recede.control.match_controller`
  finds weights that do, to 1e-10.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._controller import Controller, Step
from .._validate import as_float, as_int, as_vector, checked_keywords
from ..control import ControllerMatch, match_controller
from ..mpc import Constraints, LinearMPC, Weights
from ..qp import Status
from ..sim import SimulationResult, simulate
from ..systems import LinearSystem

__all__ = ["PIDMatching", "pid_matching", "pid_matching_plant", "pid_gain", "NOTES_PID_GAINS",
           "MATCHED_PID_GAINS", "NOTES_Q", "NOTES_P", "U_LIMIT"]

FloatArray = NDArray[np.float64]

NOTES_PID_GAINS = (0.248, 0.752, 2.237)  # (K_I, K_P, K_D) as printed
MATCHED_PID_GAINS = (0.248, 0.752 + 2.237, -2.237 / 2)  # the PID the printed P* encodes (see above)
NOTES_Q = np.array([[6.401, 0.064, -0.001, 0.020], [0.064, 6.605, 0.006, 0.080],
                    [-0.001, 0.006, 6.647, -0.020], [0.019, 0.080, -0.020, 6.378]])  # printed (not symmetric)
NOTES_P = np.array([[422.7, 241.7, 50.39, 201.4], [241.7, 151.0, 32.13, 120.4],
                    [50.39, 32.13, 19.85, 26.75], [201.4, 120.4, 26.75, 106.6]])
U_LIMIT = 24.0
_C = np.array([1.8, 1.2, 0.0, 1.0])  # y(k) = _C @ x(k)
_X0 = (0.0, 0.0, 100.0, 0.0)  # y at rest, integrator wound up to I(-1) = 100 (the notes print no x0)
for _arr in (NOTES_Q, NOTES_P):
    _arr.flags.writeable = False


def pid_matching_plant() -> LinearSystem:
    """The notes' plant on the state ``x(k) = [y(k-1), y(k-2), I(k-1), u(k-1)]`` (Ts = 1).

    Returns
    -------
    LinearSystem
        ``x(k+1) = [y(k), y(k-1), I(k-1) + y(k), u(k)]`` with ``y(k) = 1.8 x1 + 1.2 x2 + x4``; the
        output is ``y(k)``. Open-loop unstable (eigenvalues 2.318, -0.518, 1, 0).
    """
    e = np.eye(4)
    A = np.array([_C, e[0], _C + e[2], np.zeros(4)])
    names = {"x": ("y(k-1)", "y(k-2)", "I(k-1)", "u(k-1)"), "u": ("u",), "y": ("y",)}
    return LinearSystem(A, e[:, [3]], _C[None, :], dt=1.0, names=names)


@checked_keywords
def pid_gain(ki: float, kp: float, kd: float, ts: float = 1.0) -> FloatArray:
    """The PID ``u(k) = -(K_I I(k) + K_P y(k) + K_D/Ts (y(k) - y(k-1)))`` as ``u = K x`` on the plant's state.

    Parameters
    ----------
    ki, kp, kd : float
        Integral, proportional and derivative gains.
    ts : float, default 1.0
        The sample time in the PID formula (``I(k) = I(k-1) + Ts y(k)``); the plant's state
        equation uses Ts = 1.

    Returns
    -------
    ndarray, shape (1, 4)
        ``K = -((K_I Ts + K_P + K_D/Ts) c + K_I e3 - (K_D/Ts) e1)`` with ``y(k) = c x(k)``.
    """
    ki, kp, kd = (as_float(v, n, owner="pid_gain") for v, n in ((ki, "ki"), (kp, "kp"), (kd, "kd")))
    ts = as_float(ts, "ts", owner="pid_gain", minimum=0.0, strict=True)
    e = np.eye(4)
    K: FloatArray = -((ki * ts + kp + kd / ts) * _C + ki * e[2] - (kd / ts) * e[0])[None, :]
    return K


class _StateFeedback(Controller):
    """``u = K x`` as a controller for :func:`recede.simulate` (the PID on its state): nothing is optimised
    (no cost terms), nothing constrained (the saturation is the simulation's actuator limit)."""

    __slots__ = ("K",)
    K: FloatArray

    def __init__(self, K: FloatArray) -> None:
        self._set(K=K)

    nx = property(lambda self: int(self.K.shape[1]), doc="Length of the state.")
    nu = property(lambda self: int(self.K.shape[0]), doc="Number of inputs.")
    nv = property(lambda self: 0, doc="Measured disturbances: none.")

    def _step(self, x: Any, r: Any, u_prev: Any, v: Any, detail: bool) -> Step:
        u = self.K @ np.asarray(x, dtype=np.float64)
        plan = u[None, :].copy()
        plan.flags.writeable = False
        nx = self.nx
        return Step(Status.OPTIMAL, u, plan, None, None, "static gain", 0, 0.0, float("nan"), (), 0.0,
                    lambda what: np.full((2, nx if what == "X" else 1), np.nan))

    def _summary(self) -> str:
        return f"K={np.array2string(self.K, precision=4)}"


@dataclass(frozen=True, eq=False, repr=False)
class PIDMatching:
    """The matched MPC of the notes' PID example.

    Attributes
    ----------
    plant : LinearSystem
        :func:`pid_matching_plant`.
    gains : tuple of float
        ``(K_I, K_P, K_D)`` of the PID.
    K : ndarray, shape (1, 4)
        The PID as ``u = K x``.
    match : ControllerMatch
        Weights from :func:`recede.control.match_controller` (R = 1, as in the notes).
    mpc : LinearMPC
        ``Weights(x=Q, u=R, terminal=P - Q)``, ``|u| <= 24``; equal to K while the bound is inactive.
    x0 : ndarray, shape (4,)
        The initial state of :meth:`compare` (the notes print none; see :func:`pid_matching`).
    """

    __slots__ = ("plant", "gains", "K", "match", "mpc", "x0")
    plant: LinearSystem
    gains: tuple[float, float, float]
    K: FloatArray
    match: ControllerMatch
    mpc: LinearMPC
    x0: FloatArray

    @checked_keywords
    def compare(self, x0: Any = None, steps: int = 60) -> dict[str, SimulationResult]:
        """Simulate the PID behind a ``|u| <= 24`` saturation and the constrained MPC.

        Parameters
        ----------
        x0 : array_like, shape (4,), optional
            Initial state ``[y(-1), y(-2), I(-1), u(-1)]``; :attr:`x0` when omitted.
        steps : int, default 60
            Number of samples.

        Returns
        -------
        dict of str to SimulationResult
            ``"saturated_pid"`` and ``"mpc"``.
        """
        x0 = self.x0 if x0 is None else as_vector(x0, "x0", owner="PIDMatching.compare", size=4, label="nx")
        steps = as_int(steps, "steps", owner="PIDMatching.compare", minimum=1)
        return {
            "saturated_pid": simulate(self.plant, _StateFeedback(self.K), x0, steps,
                                      actuator_limits=(-U_LIMIT, U_LIMIT)),
            "mpc": simulate(self.plant, self.mpc.replace(), x0, steps),
        }

    def __repr__(self) -> str:
        return (f"PIDMatching(gains={self.gains}, K={np.array2string(self.K, precision=4)}, "
                f"match={self.match!r}, horizon={self.mpc.horizon})")


@checked_keywords
def pid_matching(gains: Any = MATCHED_PID_GAINS, horizon: int = 10) -> PIDMatching:
    """The notes' controller-matching example: weights for a PID, and the MPC that enforces |u| <= 24.

    Parameters
    ----------
    gains : (K_I, K_P, K_D), default MATCHED_PID_GAINS
        PID gains in the notes' formula (module docstring). The default ``(0.248, 2.989, -1.1185)``
        is the PID the notes' P* encodes; the printed ``NOTES_PID_GAINS`` do not stabilise the
        plant, and match_controller raises for them.
    horizon : int, default 10
        MPC horizon; with the matched terminal weight the unconstrained law is K for any horizon.

    Returns
    -------
    PIDMatching
        Plant, PID gain, matched weights, constrained MPC and the comparison helper. The default
        initial state is ``x0 = [0, 0, 100, 0]`` (output at rest, integrator wound up to 100; the
        notes print no initial state): the saturated PID diverges from it (it does from I(-1) = 70
        on) while the constrained MPC returns to rest (up to about I(-1) = 150 with N = 10).

    Raises
    ------
    InvalidParameterError
        The gains do not stabilise the plant (as the printed ones), or are malformed.
    """
    values = as_vector(gains, "gains", owner="pid_matching", size=3, broadcast=False)
    ki, kp, kd = (float(g) for g in values)
    plant = pid_matching_plant()
    K = pid_gain(ki, kp, kd)
    match = match_controller(plant.A, plant.B, K, R=1.0)
    weights = Weights(x=match.Q, u=match.R, terminal=match.terminal)
    mpc = LinearMPC(plant, horizon, weights=weights, constraints=Constraints(u=(-U_LIMIT, U_LIMIT)))
    x0 = np.array(_X0)
    for arr in (K, x0):
        arr.flags.writeable = False
    return PIDMatching(plant, (ki, kp, kd), K, match, mpc, x0)
