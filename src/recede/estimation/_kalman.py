"""Kalman filters in the measurement-update / time-update form of the notes."""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .._validate import as_weight, format_mode
from ..errors import InvalidParameterError
from ..systems import LinearSystem
from ._observer import EstimatorState, _frozen, _LinearObserver, undetectable_mode

__all__ = ["KalmanFilter", "SteadyStateKalmanFilter"]

FloatArray = NDArray[np.float64]


def _noise(observer: _LinearObserver, Q: Any, R: Any, owner: str) -> tuple[FloatArray, FloatArray]:
    nm = len(observer.measured)
    Q = as_weight(Q, "Q", owner=owner, size=observer.nx, label="nx")
    R = as_weight(R, "R", owner=owner, size=nm, label="len(measured)", definite=True)
    return Q, R


class KalmanFilter(_LinearObserver):
    """The time-varying Kalman filter of ``x+ = A x + B u + Bv v + w``, ``y_m = C_m x + D_m u + Dv_m v + e``.

    ``w ~ N(0, Q)`` and ``e ~ N(0, R)`` are white and uncorrelated; ``_m`` takes the rows of the
    measured outputs. With the prior ``x(k|k-1)``, ``P(k|k-1)``:

    - measurement update (:meth:`update`): ``M(k) = P C_m' (C_m P C_m' + R)^{-1}``,
      ``x(k|k) = x(k|k-1) + M(k) (y_m(k) - yhat_m(k))``,
      ``P(k|k) = (I - M C_m) P (I - M C_m)' + M R M'`` (Joseph form);
    - time update (:meth:`predict`): ``x(k+1|k) = A x(k|k) + B u(k) + Bv v(k)``,
      ``P(k+1|k) = A P(k|k) A' + Q``.

    Parameters
    ----------
    system : LinearSystem
        The model; use :func:`recede.estimation.augment` to add disturbance states.
    Q : array_like, shape (nx, nx)
        Process-noise covariance, symmetric PSD (a vector means a diagonal, a scalar s*I).
    R : array_like, shape (len(measured), len(measured))
        Measurement-noise covariance of the measured outputs, symmetric positive definite.
    x0 : array_like, shape (nx,), optional
        Initial prior mean ``x(0|-1)``; zeros when omitted.
    P0 : array_like, shape (nx, nx), optional
        Initial prior covariance ``P(0|-1)``, symmetric PSD; the identity when omitted.
    measured : sequence of int, optional
        Indices of the measured outputs (rows of C); all outputs when omitted.

    Raises
    ------
    DimensionError
        Q, R, P0 or x0 has the wrong shape.
    InvalidParameterError
        Q or P0 not PSD, R not positive definite, a non-finite entry, or a bad ``measured``.
    UnknownParameterError
        An unknown keyword argument.

    See Also
    --------
    SteadyStateKalmanFilter : the same filter with the limiting (constant) gain.
    """

    __slots__ = ("Q", "R", "_P0")

    Q: FloatArray
    R: FloatArray
    _P0: FloatArray

    def __init__(
        self, system: LinearSystem, Q: Any, R: Any, *, x0: Any = None, P0: Any = None, measured: Any = None
    ) -> None:
        owner = "KalmanFilter"
        self._setup(system, x0, measured, owner)
        Q, R = _noise(self, Q, R, owner)
        P0 = np.eye(self.nx) if P0 is None else as_weight(P0, "P0", owner=owner, size=self.nx, label="nx")
        for key, value in (("Q", Q), ("R", R), ("_P0", P0)):
            object.__setattr__(self, key, _frozen(value))

    def _initial_covariance(self) -> FloatArray | None:
        return self._P0

    def _covariance(self, P: FloatArray | None) -> FloatArray:
        if P is None:
            raise InvalidParameterError(
                "KalmanFilter needs a state with a covariance P; got an EstimatorState with P=None. "
                "Start from kf.initial_state()."
            )
        return P

    def innovation_gain(self, state: EstimatorState) -> FloatArray:
        """The gain ``M(k) = P C_m' (C_m P C_m' + R)^{-1}`` that :meth:`update` applies to ``state``.

        Parameters
        ----------
        state : EstimatorState
            A prior ``x(k|k-1)``, ``P(k|k-1)``.

        Returns
        -------
        ndarray, shape (nx, len(measured))
        """
        P = self._covariance(self._state(state, "innovation_gain")[1])
        return self._gain(P)

    def _gain(self, P: FloatArray) -> FloatArray:
        Cm = self._Cm
        S = Cm @ P @ Cm.T + self.R
        M: FloatArray = scipy.linalg.solve(S, Cm @ P, assume_a="pos").T
        return M

    def _correct(self, x: FloatArray, P: FloatArray | None, innovation: FloatArray) -> EstimatorState:
        P = self._covariance(P)
        M = self._gain(P)
        IMC = np.eye(self.nx) - M @ self._Cm
        P_post = IMC @ P @ IMC.T + M @ self.R @ M.T
        return EstimatorState(x + M @ innovation, 0.5 * (P_post + P_post.T))

    def _propagate(self, P: FloatArray | None) -> FloatArray | None:
        P = self._covariance(P)
        A = self.system.A
        P_next = A @ P @ A.T + self.Q
        return 0.5 * (P_next + P_next.T)

    def _describe(self) -> str:
        return super()._describe() + ", time-varying"


class SteadyStateKalmanFilter(_LinearObserver):
    """The Kalman filter with its limiting, constant gain (the form of the notes).

    Same model and noise assumptions as :class:`KalmanFilter`. ``P`` is the stabilising
    solution of the filter DARE ``P = A P A' - A P C_m' (C_m P C_m' + R)^{-1} C_m P A' + Q``
    (from :func:`scipy.linalg.solve_discrete_are` on the dual pair ``(A', C_m')``), the steady
    prior covariance ``P(k|k-1)``. The innovation gain is ``M = P C_m' (C_m P C_m' + R)^{-1}``
    (measurement update ``x(k|k) = x(k|k-1) + M (y_m - yhat_m)``), and the predictor-form gain
    ``L = A M`` gives ``x(k+1|k) = A x(k|k-1) + B u + L (y_m - yhat_m)``.

    Parameters
    ----------
    system : LinearSystem
        The model; use :func:`recede.estimation.augment` to add disturbance states.
    Q : array_like, shape (nx, nx)
        Process-noise covariance, symmetric PSD.
    R : array_like, shape (len(measured), len(measured))
        Measurement-noise covariance, symmetric positive definite.
    x0 : array_like, shape (nx,), optional
        Initial prior ``x(0|-1)``; zeros when omitted.
    measured : sequence of int, optional
        Indices of the measured outputs (rows of C); all outputs when omitted.

    Attributes
    ----------
    P : ndarray, shape (nx, nx)
        Steady prior covariance ``P(k|k-1)``.
    P_filtered : ndarray, shape (nx, nx)
        Steady filtered covariance ``P(k|k) = (I - M C_m) P``.
    M : ndarray, shape (nx, len(measured))
        Innovation gain (measurement-update form).
    L : ndarray, shape (nx, len(measured))
        Predictor-form gain ``A M``; ``A - L C_m`` is stable.

    Raises
    ------
    InvalidParameterError
        (A, C_m) is not detectable (the message names the mode), the DARE has no stabilising
        solution (a marginal mode that Q does not excite), Q not PSD, R not PD, or a bad ``measured``.
    DimensionError
        Q, R or x0 has the wrong shape.
    """

    __slots__ = ("Q", "R", "P", "P_filtered", "M", "L")

    Q: FloatArray
    R: FloatArray
    P: FloatArray
    P_filtered: FloatArray
    M: FloatArray
    L: FloatArray

    def __init__(
        self, system: LinearSystem, Q: Any, R: Any, *, x0: Any = None, measured: Any = None
    ) -> None:
        owner = "SteadyStateKalmanFilter"
        self._setup(system, x0, measured, owner)
        Q, R = _noise(self, Q, R, owner)
        A, Cm = self.system.A, self._Cm
        mode = undetectable_mode(A, Cm)
        if mode is not None:
            raise InvalidParameterError(
                f"(A, C_m) of {owner} is not detectable from the measured outputs {self.measured}: the mode at "
                f"z = {format_mode(mode)} (|z| >= 1) is unobservable (rank [z I - A; C_m] < nx), so no gain makes "
                "the estimation error decay. Measure more outputs or change the model."
            )
        try:
            P = scipy.linalg.solve_discrete_are(A.T, Cm.T, Q, R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise self._no_solution(owner, f"scipy.linalg.solve_discrete_are failed ({exc})") from exc
        if not np.all(np.isfinite(P)):
            raise self._no_solution(owner, "the Riccati solution is not finite")
        P = 0.5 * (P + P.T)
        M = scipy.linalg.solve(Cm @ P @ Cm.T + R, Cm @ P, assume_a="pos").T
        L = A @ M
        radius = float(np.max(np.abs(np.linalg.eigvals(A - L @ Cm))))
        if not radius < 1.0:
            raise self._no_solution(owner, f"max|eig(A - L C_m)| is {radius:.6g} >= 1")
        P_filtered = (np.eye(self.nx) - M @ Cm) @ P
        P_filtered = 0.5 * (P_filtered + P_filtered.T)
        for key, value in (("Q", Q), ("R", R), ("P", P), ("P_filtered", P_filtered), ("M", M), ("L", L)):
            object.__setattr__(self, key, _frozen(value))

    @staticmethod
    def _no_solution(owner: str, detail: str) -> InvalidParameterError:
        return InvalidParameterError(
            f"The filter DARE of {owner} has no stabilising solution: {detail}. (A, C_m) is detectable, so A "
            "probably has a mode on the unit circle that Q does not excite; give Q a component on every "
            "marginal mode (e.g. Q positive definite)."
        )

    def _initial_covariance(self) -> FloatArray | None:
        return self.P

    def _correct(self, x: FloatArray, P: FloatArray | None, innovation: FloatArray) -> EstimatorState:
        return EstimatorState(x + self.M @ innovation, self.P_filtered)

    def _propagate(self, P: FloatArray | None) -> FloatArray | None:
        return self.P

    def _describe(self) -> str:
        return super()._describe() + ", steady-state gain"
