"""Model predictive controllers.

Linear
LinearMPC    DESIGN.md's linear MPC problem, condensed or sparse, on DAQP or OSQP
LPMPC        the same problem with 1- or inf-norm costs and convex PWA costs, as an LP on HiGHS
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
NormWeights  LPMPC's weights inside the norms, any real (m, n) matrices
PWACost      a convex piecewise-affine stage cost max_j (F_j e + g_j), for LPMPC's ``costs``
Constraints  bounds, polytopes, soft constraints and the terminal set
Solution     the frozen result of ``ctrl.solve(x)``
Status       the outcome enum (re-exported from recede.qp)
"""

from typing import TYPE_CHECKING

from .._lazy import attach

__getattr__, __dir__ = attach(__name__, {
    "..qp": ("Status",),
    "._constraints": ("Constraints",),
    "._solution": ("Solution",),
    "._weights": ("Weights",),
    "._lp_costs": ("NormWeights", "PWACost"),
    ".analysis": ("CHECKS", "Finding", "FrequencyResponse", "LinearLaw", "closed_loop", "closed_loop_poles",
                  "complementary_sensitivity", "frequency_response", "linear_controller", "linear_law", "review",
                  "sensitivity"),
    ".explicit": ("ExplicitMPC", "PartialEnumerationMPC"),
    ".linear": ("LPMPC", "IntegralMPC", "LinearMPC", "OffsetFreeMPC", "ScaledMPC", "scaled_mpc"),
    ".nonlinear": ("DCTubeMPC", "DCTubeResult", "HybridMPC", "HybridSolution", "NonlinearMPC", "NonlinearSolution"),
    ".robust": ("AdaptiveRobustMPC", "AdaptiveTighteningMPC", "Check", "ConstraintTighteningMPC",
                "DisturbanceFeedbackMPC", "OutputFeedbackTubeMPC", "RobustCertificate", "RobustMPC", "TubeMPC"),
    ".stochastic": ("Empirical", "Gaussian", "ScenarioMPC", "StochasticMPC", "scenario_count"),
})

if TYPE_CHECKING:  # what mypy and editors see; at run time each name loads on first use
    from ..qp import Status
    from ._constraints import Constraints
    from ._solution import Solution
    from ._lp_costs import NormWeights, PWACost
    from ._weights import Weights
    from .analysis import (CHECKS, Finding, FrequencyResponse, LinearLaw, closed_loop, closed_loop_poles,
                           complementary_sensitivity, frequency_response, linear_controller, linear_law, review,
                           sensitivity)
    from .explicit import ExplicitMPC, PartialEnumerationMPC
    from .linear import LPMPC, IntegralMPC, LinearMPC, OffsetFreeMPC, ScaledMPC, scaled_mpc
    from .nonlinear import DCTubeMPC, DCTubeResult, HybridMPC, HybridSolution, NonlinearMPC, NonlinearSolution
    from .robust import (AdaptiveRobustMPC, AdaptiveTighteningMPC, Check, ConstraintTighteningMPC,
                         DisturbanceFeedbackMPC, OutputFeedbackTubeMPC, RobustCertificate, RobustMPC, TubeMPC)
    from .stochastic import Empirical, Gaussian, ScenarioMPC, StochasticMPC, scenario_count

__all__ = [
    "LinearMPC", "LPMPC", "OffsetFreeMPC", "IntegralMPC", "ExplicitMPC", "PartialEnumerationMPC",
    "TubeMPC", "RobustMPC", "ConstraintTighteningMPC", "DisturbanceFeedbackMPC", "OutputFeedbackTubeMPC",
    "RobustCertificate", "Check", "AdaptiveTighteningMPC", "AdaptiveRobustMPC",
    "StochasticMPC", "ScenarioMPC", "scenario_count", "Gaussian", "Empirical",
    "NonlinearMPC", "NonlinearSolution", "DCTubeMPC", "DCTubeResult", "HybridMPC", "HybridSolution",
    "linear_law", "closed_loop", "LinearLaw", "linear_controller", "closed_loop_poles", "sensitivity",
    "complementary_sensitivity", "frequency_response", "FrequencyResponse", "review", "Finding", "CHECKS",
    "scaled_mpc", "ScaledMPC", "Weights", "NormWeights", "PWACost", "Constraints", "Solution", "Status",
]
