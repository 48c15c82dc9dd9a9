"""Recursive least squares for linear-in-parameter models ``y = Phi a + v``.

Both estimators are immutable designs; what changes from sample to sample is an
:class:`EstimatorState` whose ``x`` is the parameter estimate ``a_hat`` (shape ``(n_params,)``)
and whose ``P`` is its covariance (shape ``(n_params, n_params)``), as for the Kalman filters.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg
import scipy.stats
from numpy.typing import NDArray

from .._frozen import Frozen
from .._validate import as_float, as_int, as_matrix, as_vector, as_weight, checked_keywords, describe
from ..errors import DimensionError, InvalidParameterError
from ..sets import Ellipsoid
from ._observer import EstimatorState, _frozen

__all__ = ["RLS", "BayesianRLS", "regressor"]

FloatArray = NDArray[np.float64]


def regressor(phi: Any, n_params: int, owner: str) -> FloatArray:
    """The regressor as a matrix of shape (ny, n_params); a vector is one row (scalar ``y``)."""
    Phi = as_matrix(phi, "phi", owner=owner)
    if Phi.shape[1] != n_params:
        raise DimensionError(
            f"phi of {owner} must have n_params={n_params} columns (a vector of {n_params} for a scalar y, "
            f"or a matrix (ny, {n_params})); got shape {np.shape(phi)}."
        )
    return Phi


def _measurement(y: Any, ny: int, owner: str) -> FloatArray:
    if np.ndim(y) == 0:
        y = [y]  # a scalar measurement
    return as_vector(y, "y", owner=owner, size=ny, label="rows of phi", broadcast=False)


def _state(state: Any, n_params: int, owner: str) -> tuple[FloatArray, FloatArray]:
    if not isinstance(state, EstimatorState):
        raise InvalidParameterError(
            f"The 'state' argument of {owner} must be an EstimatorState (start from initial_state()); "
            f"got {describe(state)}."
        )
    if state.x.size != n_params or state.P is None:
        raise DimensionError(
            f"The state given to {owner} must hold n_params={n_params} parameters and a covariance; got "
            f"{state!r}."
        )
    return state.x, state.P


def _gain_update(a: FloatArray, P: FloatArray, Phi: FloatArray, y: FloatArray, S0: FloatArray,
                 scale: float) -> tuple[FloatArray, FloatArray]:
    """One update ``K = P Phi' (S0 + Phi P Phi')^-1``, ``a+ = a + K (y - Phi a)``, ``P+ = (I - K Phi) P / scale``."""
    S = S0 + Phi @ P @ Phi.T
    K: FloatArray = scipy.linalg.solve(0.5 * (S + S.T), Phi @ P, assume_a="pos").T
    a_new = a + K @ (y - Phi @ a)
    IKP = np.eye(a.size) - K @ Phi
    P_new = (IKP @ P @ IKP.T + K @ S0 @ K.T) / scale  # Joseph form: stays symmetric PSD
    return a_new, 0.5 * (P_new + P_new.T)


class RLS(Frozen):
    """Recursive least squares with a forgetting factor and a covariance reset.

    After samples ``(Phi_1, y_1) .. (Phi_t, y_t)`` the estimate minimises

    .. math::

        \\lambda^t (a - a_0)^T P_0^{-1} (a - a_0) + \\sum_{i=1}^t \\lambda^{t-i} \\|y_i - \\Phi_i a\\|_2^2,

    (exactly, while no reset has happened), and ``P`` is the inverse of that quadratic's Hessian
    over 2. One :meth:`update` is ``K = P Phi' (lambda I + Phi P Phi')^{-1}``,
    ``a <- a + K (y - Phi a)``, ``P <- (I - K Phi) P / lambda`` (Joseph form).

    Parameters
    ----------
    n_params : int
        Number of parameters ``np`` (>= 1).
    forgetting : float, default 1.0
        Forgetting factor ``lambda`` in (0, 1]; 1 keeps all data with equal weight.
    initial_covariance : array_like, default 1e3
        ``P_0``: a scalar (``s I``), a vector (diagonal) or a symmetric positive definite matrix.
    initial_estimate : array_like, shape (n_params,), optional
        ``a_0``; zeros when omitted.
    reset : float, optional
        Covariance reset: when ``trace(P)`` falls below this floor after an update, ``P`` is set back
        to ``P_0`` (the estimate is kept), so that the gain never dies out and slowly drifting
        parameters stay trackable. None (default) never resets.

    Raises
    ------
    InvalidParameterError
        ``forgetting`` outside (0, 1], ``P_0`` not positive definite, ``reset`` not positive or not
        below ``trace(P_0)``.
    DimensionError
        ``P_0`` or ``a_0`` of the wrong size.

    See Also
    --------
    BayesianRLS : the Gaussian posterior with known noise covariance and confidence ellipsoids.
    """

    __slots__ = ("n_params", "forgetting", "initial_covariance", "initial_estimate", "reset")

    n_params: int
    forgetting: float
    initial_covariance: FloatArray
    initial_estimate: FloatArray
    reset: float | None
    _immutable = "{cls} is immutable; build a new one instead."
    _fields = ("n_params", "forgetting", "initial_covariance", "initial_estimate", "reset")

    @checked_keywords
    def __init__(self, n_params: int, *, forgetting: float = 1.0, initial_covariance: Any = 1e3,
                 initial_estimate: Any = None, reset: float | None = None) -> None:
        owner = "RLS"
        n = as_int(n_params, "n_params", owner=owner, minimum=1)
        lam = as_float(forgetting, "forgetting", owner=owner, minimum=0.0, strict=True)
        if lam > 1.0:
            raise InvalidParameterError(
                f"The 'forgetting' parameter of {owner} must be in (0, 1]. Got {lam} instead.")
        P0 = as_weight(initial_covariance, "initial_covariance", owner=owner, size=n, label="n_params",
                       definite=True)
        a0 = np.zeros(n) if initial_estimate is None else as_vector(
            initial_estimate, "initial_estimate", owner=owner, size=n, label="n_params")
        floor = None
        if reset is not None:
            floor = as_float(reset, "reset", owner=owner, minimum=0.0, strict=True)
            if floor >= float(np.trace(P0)):
                raise InvalidParameterError(
                    f"The 'reset' parameter of {owner} (a trace floor) must be below trace(initial_covariance)"
                    f" = {np.trace(P0):.4g}, or every update would reset. Got {floor} instead.")
        set_ = object.__setattr__
        set_(self, "n_params", n)
        set_(self, "forgetting", lam)
        set_(self, "initial_covariance", _frozen(P0))
        set_(self, "initial_estimate", _frozen(a0))
        set_(self, "reset", floor)

    def initial_state(self) -> EstimatorState:
        """The state before any data: ``(a_0, P_0)``."""
        return EstimatorState(self.initial_estimate, self.initial_covariance)

    def update(self, state: EstimatorState, phi: Any, y: Any) -> EstimatorState:
        """Take in one sample ``y = Phi a + v``.

        Parameters
        ----------
        state : EstimatorState
            The current ``(a_hat, P)``.
        phi : array_like, shape (ny, n_params) or (n_params,)
            The regressor; a vector means a scalar measurement.
        y : array_like, shape (ny,) or scalar
            The measurement.

        Returns
        -------
        EstimatorState
            The new estimate and covariance (after the reset, if it triggered).
        """
        owner = "RLS.update"
        a, P = _state(state, self.n_params, owner)
        Phi = regressor(phi, self.n_params, owner)
        yv = _measurement(y, Phi.shape[0], owner)
        ny = Phi.shape[0]
        a_new, P_new = _gain_update(a, P, Phi, yv, self.forgetting * np.eye(ny), self.forgetting)
        if self.reset is not None and float(np.trace(P_new)) < self.reset:
            P_new = np.array(self.initial_covariance)
        return EstimatorState(a_new, P_new)

    def predict(self, state: EstimatorState, phi: Any) -> FloatArray:
        """The model output ``Phi a_hat`` for a regressor (shape (ny,))."""
        a, _ = _state(state, self.n_params, "RLS.predict")
        out: FloatArray = regressor(phi, self.n_params, "RLS.predict") @ a
        return out

    def __repr__(self) -> str:
        reset = "none" if self.reset is None else f"trace < {self.reset:.4g}"
        return f"RLS(n_params={self.n_params}, forgetting={self.forgetting:g}, reset={reset})"


class BayesianRLS(Frozen):
    """The Gaussian posterior of ``a`` in ``y = Phi a + v``, ``v ~ N(0, R)``, ``a ~ N(a_0, Sigma_0)``.

    The state after ``t`` samples is the exact posterior ``N(a_hat, Sigma)`` with
    ``Sigma^{-1} = Sigma_0^{-1} + sum Phi_i' R^{-1} Phi_i`` and
    ``a_hat = Sigma (Sigma_0^{-1} a_0 + sum Phi_i' R^{-1} y_i)``, computed recursively (the Kalman
    measurement update of a constant state, Joseph form).

    Parameters
    ----------
    n_params : int
        Number of parameters (>= 1).
    prior_covariance : array_like
        ``Sigma_0``: scalar, vector (diagonal) or symmetric positive definite matrix.
    noise_covariance : array_like
        ``R``: the covariance of ``v`` (a scalar ``s`` means ``s I`` for every ``ny``; a vector or a
        matrix fixes ``ny``), symmetric positive definite.
    prior_mean : array_like, shape (n_params,), optional
        ``a_0``; zeros when omitted.

    Raises
    ------
    InvalidParameterError
        A covariance that is not positive definite.
    DimensionError
        A covariance or mean of the wrong size.

    Notes
    -----
    :meth:`confidence_ellipsoid` gives ``{a : (a - a_hat)' Sigma^{-1} (a - a_hat) <= chi2_np(p)}``,
    which contains the true ``a`` with probability ``p`` when the model and prior are right.
    """

    __slots__ = ("n_params", "prior_covariance", "prior_mean", "noise_covariance", "_scalar_noise")

    n_params: int
    prior_covariance: FloatArray
    prior_mean: FloatArray
    noise_covariance: FloatArray
    _scalar_noise: bool
    _immutable = "{cls} is immutable; build a new one instead."

    def __init__(self, n_params: int, *, prior_covariance: Any, noise_covariance: Any,
                 prior_mean: Any = None) -> None:
        owner = "BayesianRLS"
        n = as_int(n_params, "n_params", owner=owner, minimum=1)
        S0 = as_weight(prior_covariance, "prior_covariance", owner=owner, size=n, label="n_params",
                       definite=True)
        scalar = np.ndim(noise_covariance) == 0
        if scalar:
            s = as_float(noise_covariance, "noise_covariance", owner=owner, minimum=0.0, strict=True)
            R = np.array([[s]])
        else:
            R = as_weight(noise_covariance, "noise_covariance", owner=owner, definite=True)
        a0 = np.zeros(n) if prior_mean is None else as_vector(
            prior_mean, "prior_mean", owner=owner, size=n, label="n_params")
        set_ = object.__setattr__
        set_(self, "n_params", n)
        set_(self, "prior_covariance", _frozen(S0))
        set_(self, "prior_mean", _frozen(a0))
        set_(self, "noise_covariance", _frozen(R))
        set_(self, "_scalar_noise", scalar)

    def initial_state(self) -> EstimatorState:
        """The prior ``(a_0, Sigma_0)``."""
        return EstimatorState(self.prior_mean, self.prior_covariance)

    def _noise(self, ny: int) -> FloatArray:
        if self._scalar_noise:
            return float(self.noise_covariance[0, 0]) * np.eye(ny)
        if self.noise_covariance.shape[0] != ny:
            raise DimensionError(
                f"phi of BayesianRLS.update has ny={ny} rows but noise_covariance is "
                f"{self.noise_covariance.shape[0]}x{self.noise_covariance.shape[0]}.")
        return np.array(self.noise_covariance)

    def update(self, state: EstimatorState, phi: Any, y: Any) -> EstimatorState:
        """Condition the current Gaussian on one sample ``y = Phi a + v``.

        Parameters
        ----------
        state : EstimatorState
            The current posterior ``(a_hat, Sigma)``.
        phi : array_like, shape (ny, n_params) or (n_params,)
            The regressor.
        y : array_like, shape (ny,) or scalar
            The measurement.

        Returns
        -------
        EstimatorState
            The posterior mean and covariance.
        """
        owner = "BayesianRLS.update"
        a, P = _state(state, self.n_params, owner)
        Phi = regressor(phi, self.n_params, owner)
        yv = _measurement(y, Phi.shape[0], owner)
        a_new, P_new = _gain_update(a, P, Phi, yv, self._noise(Phi.shape[0]), 1.0)
        return EstimatorState(a_new, P_new)

    def predict(self, state: EstimatorState, phi: Any) -> FloatArray:
        """The posterior mean output ``Phi a_hat`` (shape (ny,))."""
        a, _ = _state(state, self.n_params, "BayesianRLS.predict")
        out: FloatArray = regressor(phi, self.n_params, "BayesianRLS.predict") @ a
        return out

    def confidence_ellipsoid(self, state: EstimatorState, probability: float = 0.95) -> Ellipsoid:
        """The ellipsoid ``{a : (a - a_hat)' Sigma^-1 (a - a_hat) <= chi2_np(probability)}``.

        Parameters
        ----------
        state : EstimatorState
            The posterior.
        probability : float, default 0.95
            Coverage probability in (0, 1).

        Returns
        -------
        Ellipsoid
            Centre ``a_hat``, shape matrix ``chi2.ppf(probability, n_params) * Sigma``.
        """
        a, P = _state(state, self.n_params, "BayesianRLS.confidence_ellipsoid")
        return Ellipsoid(a, self._quantile(probability) * P)

    def error_bound(self, state: EstimatorState, probability: float = 0.95) -> float:
        """Radius ``sqrt(chi2_np(p) lambda_max(Sigma))`` of the ball around ``a_hat`` holding the ellipsoid."""
        _, P = _state(state, self.n_params, "BayesianRLS.error_bound")
        return float(np.sqrt(self._quantile(probability) * np.linalg.eigvalsh(P).max()))

    def _quantile(self, probability: float) -> float:
        p = as_float(probability, "probability", owner="BayesianRLS", minimum=0.0, strict=True)
        if p >= 1.0:
            raise InvalidParameterError(
                f"The 'probability' parameter of BayesianRLS must be in (0, 1). Got {p} instead.")
        return float(scipy.stats.chi2.ppf(p, self.n_params))

    def __repr__(self) -> str:
        ny = self.noise_covariance.shape[0]
        noise = "scalar" if self._scalar_noise else f"{ny}x{ny}"
        return f"BayesianRLS(n_params={self.n_params}, noise={noise})"
