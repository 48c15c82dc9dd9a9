"""State estimation for MPC: observers and disturbance models for offset-free tracking.

EstimatorState             frozen ``(x, P)`` carried between observer calls (prior after
                           ``initial_state()``/``predict``, filtered after ``update``)
KalmanFilter               time-varying Kalman filter, measurement update + time update
SteadyStateKalmanFilter    the limiting gain from the filter DARE; ``M`` (innovation gain) and
                           ``L = A M`` (predictor form)
LuenbergerObserver         fixed gain by pole placement (``poles=``) or given (``gain=``)
DisturbanceModel           unmeasured disturbance states ``x_d+ = Abar x_d``, ``d = Cbar x_d``
                           entering via ``Bd`` (state) and ``Dd`` (outputs), optional noise model
augment                    the augmented observer-design model ``[[A, Bd Cbar], [0, Abar]]``,
                           checked for detectability
output_disturbance_model   integrators on the measured outputs, falling back to input
                           integrators where an output integrator is undetectable
input_disturbance_model    integrators on every input (``Bd = B``)
RLS                        recursive least squares for ``y = Phi a + v``: forgetting factor, covariance
                           reset on a trace floor; state ``EstimatorState(a_hat, P)``
BayesianRLS                Gaussian posterior of ``a`` (known noise covariance) with chi-square
                           confidence ellipsoids (``recede.sets.Ellipsoid``)
SetMembershipEstimator     parameter set ``Theta_t`` intersected with ``{theta : y - Phi theta in V}``
                           each sample, kept as a fixed-direction outer polytope (LPs)
SetMembershipState         ``Theta_t`` with its Chebyshev-centre estimate and radius

Every observer has ``initial_state()``, ``update(state, y, u=None, v=None)``,
``predict(state, u, v=None)`` and ``step(state, y, u, v=None) -> (x_filtered, next_state)``.
"""

from typing import TYPE_CHECKING

from .._lazy import attach

__getattr__, __dir__ = attach(__name__, {
    "._disturbance": ("DisturbanceModel", "augment", "input_disturbance_model", "output_disturbance_model"),
    "._kalman": ("KalmanFilter", "SteadyStateKalmanFilter"),
    "._observer": ("EstimatorState", "LuenbergerObserver"),
    "._rls": ("RLS", "BayesianRLS"),
    "._set_membership": ("SetMembershipEstimator", "SetMembershipState"),
})

if TYPE_CHECKING:  # what mypy and editors see; at run time each name loads on first use
    from ._disturbance import DisturbanceModel, augment, input_disturbance_model, output_disturbance_model
    from ._kalman import KalmanFilter, SteadyStateKalmanFilter
    from ._observer import EstimatorState, LuenbergerObserver
    from ._rls import RLS, BayesianRLS
    from ._set_membership import SetMembershipEstimator, SetMembershipState

__all__ = [
    "EstimatorState",
    "KalmanFilter",
    "SteadyStateKalmanFilter",
    "LuenbergerObserver",
    "DisturbanceModel",
    "augment",
    "output_disturbance_model",
    "input_disturbance_model",
    "RLS",
    "BayesianRLS",
    "SetMembershipEstimator",
    "SetMembershipState",
]
