"""Model predictive controllers.

Linear
LinearMPC    DESIGN.md's linear MPC problem, condensed or sparse, on DAQP or OSQP
LPMPC        the same problem with 1- or inf-norm costs, as an LP on HiGHS
OffsetFreeMPC offset-free output feedback: output integrators + steady-state Kalman filter + LinearMPC
IntegralMPC  offset-free by error feedback: integrals of the measured outputs as states (Kwakernaak)
ExplicitMPC  a LinearMPC's exact piecewise-affine law (multiparametric QP), with point location
PartialEnumerationMPC  partial enumeration: a table of the critical regions met online, the QP for the rest

Robust, adaptive, stochastic
TubeMPC      robust tube MPC (Mayne, Seron, Rakovic 2005) for x+ = A x + B u + w, w in W
RobustMPC    robust "open-loop" MPC: nominal predictions, X tightened by the reachable sets of A
ConstraintTighteningMPC  Chisci, Rossiter, Zappa 2001: X and U tightened by the reachable sets of A + B K
DisturbanceFeedbackMPC   affine disturbance feedback (Goulart, Kerrigan, Maciejowski 2006), dualised
OutputFeedbackTubeMPC    tube MPC on a Luenberger estimate (Mayne, Rakovic, Findeisen, Allgower 2006)
RobustCertificate, Check what a robust controller's ``certificate()`` checked, by LPs
AdaptiveTighteningMPC    adaptive constraint tightening: tightened nominal model for safety, learned model in the cost
AdaptiveRobustMPC        adaptive robust MPC by matched-uncertainty cancellation (Sinha et al.), D shrinking online
StochasticMPC  chance constraints by tightening with the error law of A + B K (indirect feedback or reset)
ScenarioMPC    scenario MPC, the scenario count from the Campi-Garatti bound (scenario_count)
Gaussian, Empirical      disturbance laws (mean and covariance; a sample array) with sample(rng, n)

Nonlinear and hybrid
NonlinearMPC multiple-shooting nonlinear MPC of a NonlinearSystem: SQP, real-time iterations or LTV;
             NonlinearSolution, its Solution with the KKT residual
DCTubeMPC    difference-of-convex tube MPC (successive convexification, box/simplex tubes, W, set membership);
             DCTubeResult, one solve with its tube
HybridMPC    MPC of an MLD/PWA system as a MIQP (DAQP or our branch-and-bound) or MILP (HiGHS); HybridSolution

Analysis and shared types
linear_law   the unconstrained MPC law u = K theta + k, by parameter block
closed_loop  the plant under that law, as an LTI system (poles, frequency responses)
linear_controller  the unconstrained controller with its observer as an LTI system (y, r) -> u ("ss(mpc)")
closed_loop_poles, sensitivity, complementary_sensitivity, frequency_response, FrequencyResponse
             poles and discrete-time frequency responses of that loop
scaled_mpc   the same LinearMPC solved in scaled units (ScaledMPC), taking and returning physical ones
review       a design review: a list of Findings (also RecedeWarnings) about risky choices
Weights      cost weights (y, x, u, du, terminal)
Constraints  bounds, polytopes, soft constraints and the terminal set
Solution     the frozen result of ``ctrl.solve(x)``
Status       the outcome enum (re-exported from recede.qp)
"""

from ..qp import Status
from ._adaptive import AdaptiveTighteningMPC
from ._analysis import (FrequencyResponse, LinearLaw, closed_loop, closed_loop_poles, complementary_sensitivity,
                        frequency_response, linear_controller, linear_law, sensitivity)
from ._constraints import Constraints
from ._dc import DCTubeMPC, DCTubeResult
from ._distributions import Empirical, Gaussian
from ._disturbance_feedback import DisturbanceFeedbackMPC
from ._explicit import ExplicitMPC
from ._hybrid import HybridMPC, HybridSolution
from ._integral import IntegralMPC
from ._linear import LinearMPC
from ._lp_mpc import LPMPC
from ._nonlinear import NonlinearMPC, NonlinearSolution
from ._offset_free import OffsetFreeMPC
from ._output_feedback import OutputFeedbackTubeMPC
from ._partial import PartialEnumerationMPC
from ._review import CHECKS, Finding, review
from ._robust_design import Check, RobustCertificate
from ._scaling import ScaledMPC, scaled_mpc
from ._scenario import ScenarioMPC, scenario_count
from ._solution import Solution
from ._stochastic import StochasticMPC
from ._tightening import ConstraintTighteningMPC, RobustMPC
from ._tube import TubeMPC
from ._uncertainty_cancellation import AdaptiveRobustMPC
from ._weights import Weights

__all__ = [
    "LinearMPC", "LPMPC", "OffsetFreeMPC", "IntegralMPC", "ExplicitMPC", "PartialEnumerationMPC",
    "TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "OutputFeedbackTubeMPC",
    "RobustCertificate", "Check", "AdaptiveTighteningMPC", "AdaptiveRobustMPC",
    "StochasticMPC", "ScenarioMPC", "scenario_count", "Gaussian", "Empirical",
    "NonlinearMPC", "NonlinearSolution", "DCTubeMPC", "DCTubeResult", "HybridMPC", "HybridSolution",
    "linear_law", "closed_loop", "LinearLaw", "linear_controller", "closed_loop_poles", "sensitivity",
    "complementary_sensitivity", "frequency_response", "FrequencyResponse", "review", "Finding", "CHECKS",
    "scaled_mpc", "ScaledMPC", "Weights", "Constraints", "Solution", "Status",
]
